//! `transhumus`: start the whole simulated mesh on this machine. See the crate docs and README.md.

use std::path::PathBuf;
use std::process::{Command, ExitCode};
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use transhumus::{bin_dir, plan, random_token, supervise, MeshConfig, EMBEDDED_SAPFLOW_LOG};
use transhumus_bus::{exit, init_tracing, LogFormat, Shutdown};
use transhumus_proto::site::Site;

/// Runs a simulated installation on this machine: trajectory, sim, one Granier replay of the shipped
/// sap-flow week per tree, normaliser, is-up, and the dashboard bridge when it is built. Each is a
/// separate process; a child that crashes is restarted; Ctrl-C stops them all.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    /// Site: a built-in name (venice-2015, mona-2017, lemon-demo, abattoirs-2014) or a site TOML file.
    /// On an offroad site (abattoirs-2014) the pianos run at the real pace whatever --speed says.
    #[arg(long, env = "TRANSHUMUS_SITE", default_value = "venice-2015")]
    site: String,
    /// Simulated seconds per wall second (1 = the real, barely perceptible pace of the trees).
    #[arg(long, env = "TRANSHUMUS_SPEED", default_value_t = 10.0)]
    speed: f64,
    /// Trajectory strategy: sapflow, destination or random.
    #[arg(long, default_value = "sapflow")]
    strategy: String,
    /// Address the trajectory binds (127.0.0.1 keeps the bus on this machine).
    #[arg(long, default_value = "127.0.0.1")]
    bind: String,
    /// PULL port of the trajectory.
    #[arg(long, default_value_t = 1337)]
    pull_port: u16,
    /// PUB port of the trajectory.
    #[arg(long, default_value_t = 1338)]
    pub_port: u16,
    /// Dashboard address (ws-bridge), used when the ws-bridge binary is present.
    #[arg(long, default_value = "127.0.0.1:8080")]
    dashboard: String,
    /// Operator token the dashboard asks for before accepting commands (default: a fresh random one,
    /// printed at start).
    #[arg(long, env = "TRANSHUMUS_OPERATOR_TOKEN")]
    operator_token: Option<String>,
    /// Folder for the state file and the replayed log.
    #[arg(long, default_value = "transhumus-run")]
    run_dir: PathBuf,
    /// Sap-flow log to replay instead of the embedded week (logger format dd-mm-yy;HH:MM:SS;v1;v2;v3).
    #[arg(long)]
    sapflow_log: Option<PathBuf>,
    /// Do not rebuild the sibling binaries even when started through `cargo run`.
    #[arg(long)]
    no_build: bool,
    /// Log line format.
    #[arg(long, value_enum, default_value = "text")]
    log_format: LogFormat,
}

fn main() -> ExitCode {
    let args = Args::parse();
    init_tracing(args.log_format);
    match launch(args) {
        Ok(()) => ExitCode::from(exit::OK),
        Err((code, e)) => {
            tracing::error!("{e:#}");
            ExitCode::from(code)
        }
    }
}

/// Under `cargo run`, builds the other binaries of the workspace with the same profile first, so the
/// one README command starts a complete, up-to-date mesh.
fn build_siblings(dir: &std::path::Path) -> anyhow::Result<()> {
    let Ok(cargo) = std::env::var("CARGO") else {
        return Ok(());
    };
    let release = dir.ends_with("release");
    let mut cmd = Command::new(cargo);
    cmd.args(["build", "--bins"]);
    for package in transhumus::MESH_PACKAGES {
        cmd.args(["-p", package]);
    }
    if release {
        cmd.arg("--release");
    }
    tracing::info!(
        "building the mesh's binaries ({})",
        if release { "release" } else { "debug" }
    );
    let status = cmd.status().context("run cargo build")?;
    anyhow::ensure!(status.success(), "cargo build failed ({status})");
    Ok(())
}

fn launch(args: Args) -> Result<(), (u8, anyhow::Error)> {
    let site = Site::load(&args.site).map_err(|e| (exit::CONFIG, e.into()))?;
    if !(args.speed.is_finite() && args.speed > 0.0) {
        return Err((
            exit::USAGE,
            anyhow::anyhow!("--speed must be a positive number, got {}", args.speed),
        ));
    }
    let dir = bin_dir().map_err(|e| (exit::FAILURE, e.into()))?;
    if !args.no_build {
        build_siblings(&dir).map_err(|e| (exit::FAILURE, e))?;
    }
    std::fs::create_dir_all(&args.run_dir)
        .with_context(|| format!("create run folder {}", args.run_dir.display()))
        .map_err(|e| (exit::UNAVAILABLE, e))?;
    let sapflow_log = match args.sapflow_log {
        Some(path) => path,
        None => {
            let path = args.run_dir.join("hyytiala-2016-07-25_31.log");
            std::fs::write(&path, EMBEDDED_SAPFLOW_LOG)
                .with_context(|| format!("write {}", path.display()))
                .map_err(|e| (exit::UNAVAILABLE, e))?;
            path
        }
    };
    let dashboard = dir
        .join("ws-bridge")
        .exists()
        .then(|| args.dashboard.clone());
    let operator_token = match args.operator_token.clone() {
        Some(token) => token,
        None => random_token().map_err(|e| {
            (
                exit::FAILURE,
                anyhow::Error::from(e).context("draw an operator token"),
            )
        })?,
    };
    let config = MeshConfig {
        site: args.site.clone(),
        speed: args.speed,
        bind: args.bind.clone(),
        main: if args.bind == "*" || args.bind == "0.0.0.0" {
            "127.0.0.1".into()
        } else {
            args.bind.clone()
        },
        pull_port: args.pull_port,
        pub_port: args.pub_port,
        strategy: args.strategy.clone(),
        state_file: args.run_dir.join(format!("{}.state.json", site.name)),
        sapflow_log,
        dashboard: dashboard.clone(),
        operator_token: operator_token.clone(),
    };
    let children = plan(&config, &site);
    let shutdown = Shutdown::install().map_err(|e| (exit::FAILURE, e.into()))?;
    println!(
        "transhumus: simulated {} ({}) at {}x real time",
        site.name, site.description, args.speed
    );
    println!(
        "  bus: PULL tcp://{}:{}  PUB tcp://{}:{}",
        config.main, args.pull_port, config.main, args.pub_port
    );
    match &dashboard {
        Some(addr) => println!("  dashboard: http://{addr}/   operator token: {operator_token}"),
        None => println!("  dashboard: not built (no ws-bridge binary); watch with `tap`"),
    }
    println!("  state file: {}", config.state_file.display());
    for child in &children {
        println!(
            "  {:<11} {} {}",
            child.name,
            child.program,
            child.args.join(" ")
        );
    }
    println!(
        "  watch: {} --main {} --pub-port {}   stop: Ctrl-C",
        dir.join("tap").display(),
        config.main,
        args.pub_port
    );
    let restarts = supervise(&dir, children, &shutdown, Duration::from_secs(5))
        .map_err(|e| (exit::UNAVAILABLE, e.into()))?;
    tracing::info!(restarts, "mesh stopped");
    Ok(())
}
