//! `transhumus`: start the whole simulated mesh on this machine. See the crate docs and README.md.

use std::path::PathBuf;
use std::process::{Command, ExitCode};
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use transhumus::keyset::{ensure_keys, KeyFolder, KeySpec, SERVER_KEY_NAME};
use transhumus::{
    bin_dir, key_specs, plan, random_token, supervise, MeshConfig, EMBEDDED_SAPFLOW_LOG,
    OPERATOR_KEY_NAME, VIEWER_KEY_NAME,
};
use transhumus_bus::{exit, init_tracing, LogFormat, Shutdown};
use transhumus_proto::auth::Role;
use transhumus_proto::site::Site;

/// Runs a simulated installation on this machine: trajectory, sim, one Granier replay of the shipped
/// sap-flow week per tree, normaliser, is-up, and the dashboard bridge when it is built. Each is a
/// separate process; a child that crashes is restarted; Ctrl-C stops them all.
///
/// The bus is authenticated (CURVE): the launcher makes a key per process in `<run-dir>/keys` (kept
/// across runs) and the trajectory accepts only those. `transhumus keygen` makes keys for a
/// deployment.
#[derive(Parser, Debug)]
#[command(version, args_conflicts_with_subcommands = true)]
struct Args {
    #[command(subcommand)]
    command: Option<Command_>,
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
    /// Run a plaintext bus (no keys), e.g. to plug in the original Python modules. The bus then
    /// stays on loopback unless --bind says otherwise, which the trajectory refuses without keys.
    #[arg(long)]
    no_keys: bool,
    /// The trajectory's audit port (every pulled patch with its verdict and sender, for the recorder).
    #[arg(long, env = "TRANSHUMUS_AUDIT_PORT", default_value_t = 1339)]
    audit_port: u16,
    /// Do not run the black box (by default `record` writes hourly MCAP files and incident files into
    /// <run-dir>/recordings when its binary is built).
    #[arg(long)]
    no_record: bool,
    /// Log line format.
    #[arg(long, value_enum, default_value = "text")]
    log_format: LogFormat,
}

#[derive(clap::Subcommand, Debug)]
enum Command_ {
    /// Make CURVE keys for an authenticated bus: one key pair (`NAME.key`, `NAME.pub`) per name, and
    /// the trajectory's allowlist `clients.toml` of every key in the folder made this way. Existing
    /// keys are kept (rotate one by deleting its two files and running keygen again).
    Keygen(KeygenArgs),
}

#[derive(clap::Args, Debug)]
struct KeygenArgs {
    /// Folder for the keys (created; keep it readable by the services only).
    #[arg(long)]
    out: PathBuf,
    /// Operator keys (every field, stops included): ws-bridge, send.
    #[arg(long, value_delimiter = ',')]
    operator: Vec<String>,
    /// Module keys (no operator field).
    #[arg(long, value_delimiter = ',')]
    module: Vec<String>,
    /// Viewer keys (read only).
    #[arg(long, value_delimiter = ',')]
    viewer: Vec<String>,
    /// Every key a built-in deployment of this site needs (the services of deploy/ and
    /// docker-compose.yml, plus `operator` and `viewer` for the staff's tools).
    #[arg(long)]
    site: Option<String>,
}

/// The keys a deployment of `site` runs with: the names the compose and systemd set-ups use.
fn deployment_specs(site: &Site) -> Vec<KeySpec> {
    let mut specs = vec![
        KeySpec::new("ws-bridge", Role::Operator),
        KeySpec::new(OPERATOR_KEY_NAME, Role::Operator),
        KeySpec::new(VIEWER_KEY_NAME, Role::Viewer),
        // The black box: reads the state and the audit, pushes nothing.
        KeySpec::new("recorder", Role::Viewer),
    ];
    for name in [
        "sim",
        "normaliser",
        "is-up",
        "uwb",
        "offroad",
        "wind",
        "lemon-service",
    ] {
        specs.push(KeySpec::new(name, Role::Module));
    }
    for host in site.hosts() {
        for prefix in ["granier", "agv-driver"] {
            specs.push(KeySpec {
                name: format!("{prefix}-{host}"),
                role: Role::Module,
                hosts: Some(vec![host]),
            });
        }
    }
    specs
}

fn keygen(args: &KeygenArgs) -> Result<(), (u8, anyhow::Error)> {
    let mut specs: Vec<KeySpec> = Vec::new();
    if let Some(site) = &args.site {
        let site = Site::load(site).map_err(|e| (exit::CONFIG, e.into()))?;
        specs.extend(deployment_specs(&site));
    }
    for (names, role) in [
        (&args.operator, Role::Operator),
        (&args.module, Role::Module),
        (&args.viewer, Role::Viewer),
    ] {
        specs.extend(names.iter().map(|n| KeySpec::new(n, role)));
    }
    // Keys made by earlier runs stay in the allowlist with their role.
    if let Ok(old) = std::fs::read_to_string(
        KeyFolder {
            dir: args.out.clone(),
        }
        .allowlist(),
    ) {
        let old = transhumus_proto::auth::Allowlist::parse(&old)
            .map_err(|e| (exit::CONFIG, anyhow::Error::from(e)))?;
        for (_, policy) in old.clients() {
            if !specs.iter().any(|s| s.name == policy.name) {
                specs.push(KeySpec {
                    name: policy.name.clone(),
                    role: policy.role,
                    hosts: policy.hosts.as_ref().map(|h| h.iter().copied().collect()),
                });
            }
        }
    }
    if let Some(bad) = specs
        .iter()
        .map(|s| s.name.as_str())
        .find(|n| *n == SERVER_KEY_NAME)
    {
        return Err((
            exit::USAGE,
            anyhow::anyhow!("`{bad}` is the trajectory's own key, made anyway: pick another name"),
        ));
    }
    let created = ensure_keys(&args.out, &specs).map_err(|e| (exit::UNAVAILABLE, e.into()))?;
    println!(
        "{created} key(s) made in {}; {} clients in {}",
        args.out.display(),
        specs.len(),
        KeyFolder {
            dir: args.out.clone()
        }
        .allowlist()
        .display()
    );
    println!(
        "  trajectory: --key {0}/trajectory.key --clients {0}/clients.toml",
        args.out.display()
    );
    println!(
        "  each module: --key {0}/<name>.key --server-key {0}/trajectory.pub",
        args.out.display()
    );
    Ok(())
}

fn main() -> ExitCode {
    let args = Args::parse();
    init_tracing(args.log_format);
    let outcome = match &args.command {
        Some(Command_::Keygen(keygen_args)) => keygen(keygen_args),
        None => launch(args),
    };
    match outcome {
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
    let keys = (!args.no_keys).then(|| args.run_dir.join("keys"));
    let mut config = MeshConfig {
        keys: None,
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
        audit_port: args.audit_port,
        recordings: (!args.no_record && dir.join("record").exists())
            .then(|| args.run_dir.join("recordings")),
    };
    let mut children = plan(&config, &site);
    if let Some(dir) = &keys {
        let specs = key_specs(&children);
        let created = ensure_keys(dir, &specs)
            .with_context(|| format!("make the bus keys in {}", dir.display()))
            .map_err(|e| (exit::UNAVAILABLE, e))?;
        tracing::info!(created, dir = %dir.display(), "bus keys ready");
        config.keys = Some(dir.clone());
        children = plan(&config, &site);
    }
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
    match &config.recordings {
        Some(dir) => println!(
            "  black box: {} (hourly MCAP files, incidents/ on alerts; replay FILE to watch)",
            dir.display()
        ),
        None => println!("  black box: off"),
    }
    match &keys {
        Some(dir) => {
            let folder = KeyFolder { dir: dir.clone() };
            println!(
                "  bus keys: {} (CURVE; for tap: export TRANSHUMUS_KEY={} TRANSHUMUS_SERVER_KEY={}; for send: TRANSHUMUS_KEY={})",
                dir.display(),
                folder.key(VIEWER_KEY_NAME).display(),
                folder.public(SERVER_KEY_NAME).display(),
                folder.key(OPERATOR_KEY_NAME).display(),
            );
        }
        None => println!("  bus keys: none (--no-keys: plaintext bus)"),
    }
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
