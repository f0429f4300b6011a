//! `transhumus` without a sub-command: builds (under `cargo run`) and starts the simulated mesh the
//! flags describe, prints how to reach it, and supervises it until Ctrl-C.

use std::process::Command;
use std::time::Duration;

use anyhow::Context;
use transhumus_bus::{exit, exit_error, Shutdown};
use transhumus_proto::site::Site;

use crate::cli::Args;
use crate::keyset::{ensure_keys, KeyFolder, SERVER_KEY_NAME};
use crate::{
    bin_dir, key_specs, plan, random_token, start_trajectory, supervise, MeshConfig,
    EMBEDDED_SAPFLOW_LOG, OPERATOR_KEY_NAME, VIEWER_KEY_NAME,
};

/// Under `cargo run`, builds the other binaries of the workspace with the same profile first, so the
/// one README command starts a complete, up-to-date mesh.
fn build_siblings(dir: &std::path::Path) -> anyhow::Result<()> {
    let Ok(cargo) = std::env::var("CARGO") else {
        return Ok(());
    };
    let release = dir.ends_with("release");
    let mut cmd = Command::new(cargo);
    cmd.args(["build", "--bins"]);
    for package in crate::MESH_PACKAGES {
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

/// Starts and supervises the mesh; returns when Ctrl-C stopped it.
pub fn launch(args: Args) -> anyhow::Result<u8> {
    let site = Site::load(&args.site).map_err(|e| exit_error(exit::CONFIG, format!("{e:#}")))?;
    if !(args.speed.is_finite() && args.speed > 0.0) {
        return Err(exit_error(
            exit::USAGE,
            format!("--speed must be a positive number, got {}", args.speed),
        ));
    }
    let dir = bin_dir().context("find the mesh's binaries")?;
    if !args.no_build {
        build_siblings(&dir)?;
    }
    std::fs::create_dir_all(&args.run_dir)
        .with_context(|| format!("create run folder {}", args.run_dir.display()))
        .map_err(|e| exit_error(exit::UNAVAILABLE, format!("{e:#}")))?;
    let sapflow_log = match args.sapflow_log {
        Some(path) => path,
        None => {
            let path = args.run_dir.join("hyytiala-2016-07-25_31.log");
            std::fs::write(&path, EMBEDDED_SAPFLOW_LOG)
                .with_context(|| format!("write {}", path.display()))
                .map_err(|e| exit_error(exit::UNAVAILABLE, format!("{e:#}")))?;
            path
        }
    };
    let dashboard = dir
        .join("ws-bridge")
        .exists()
        .then(|| args.dashboard.clone());
    let operator_token = match args.operator_token.clone() {
        Some(token) => token,
        None => random_token().context("draw an operator token")?,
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
        alerts_state: Some(args.run_dir.join("alerts.json")),
    };
    if let Some(dir) = &config.recordings {
        // The bridge lists the incident folder from the start, before the first incident.
        let incidents = dir.join("incidents");
        std::fs::create_dir_all(&incidents)
            .with_context(|| format!("create {}", incidents.display()))
            .map_err(|e| exit_error(exit::UNAVAILABLE, format!("{e:#}")))?;
    }
    let mut children = plan(&config, &site);
    if let Some(dir) = &keys {
        let specs = key_specs(&children);
        let created = ensure_keys(dir, &specs)
            .with_context(|| format!("make the bus keys in {}", dir.display()))
            .map_err(|e| exit_error(exit::UNAVAILABLE, format!("{e:#}")))?;
        tracing::info!(created, dir = %dir.display(), "bus keys ready");
        config.keys = Some(dir.clone());
        children = plan(&config, &site);
    }
    let shutdown = Shutdown::install().context("install signal handlers")?;
    // The trajectory first: the ports it bound (the system's where a port is 0) go to every other
    // child, and to the trajectory's own restarts, so the mesh keeps one address.
    let (trajectory, bound) = start_trajectory(&dir, &children[0], Duration::from_secs(30))
        .map_err(|e| exit_error(exit::UNAVAILABLE, format!("{e:#}")))?;
    config.pull_port = bound.pull;
    config.pub_port = bound.publish;
    if bound.audit != 0 {
        config.audit_port = bound.audit;
    }
    let children = plan(&config, &site);
    println!("{}", bound.listening_line());
    println!(
        "transhumus: simulated {} ({}) at {}x real time",
        site.name, site.description, args.speed
    );
    println!(
        "  bus: PULL tcp://{}:{}  PUB tcp://{}:{}",
        config.main, config.pull_port, config.main, config.pub_port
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
        config.pub_port
    );
    let restarts = supervise(
        &dir,
        children,
        Some(trajectory),
        &shutdown,
        Duration::from_secs(5),
    )
    .map_err(|e| exit_error(exit::UNAVAILABLE, format!("{e:#}")))?;
    tracing::info!(restarts, "mesh stopped");
    Ok(exit::OK)
}
