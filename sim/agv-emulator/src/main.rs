//! `agv-emulator`: an AGV controller on a TCP port (see the crate docs and README.md).

use std::net::TcpListener;
use std::process::ExitCode;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use transhumus_agv_emulator::cli::Args;
use transhumus_agv_emulator::controller::Emulator;
use transhumus_agv_emulator::server::{run, Config, LinkFaults, Shared};
use transhumus_bus::{config_error, exit, main_with, Shutdown};
use transhumus_proto::site::Site;

fn main() -> ExitCode {
    let args = Args::parse();
    main_with(args.bus.log_format, || body(&args))
}

fn body(args: &Args) -> anyhow::Result<u8> {
    let init_time = args.init_time().map_err(config_error)?;
    let speed = args.speed().map_err(config_error)?;
    let site =
        Site::load(&args.site).map_err(|e| config_error(format!("cannot load the site: {e}")))?;
    let Some(agv) = site.agv(args.host) else {
        return Err(config_error(format!(
            "host {} is not an AGV of site {} (its AGVs are {:?})",
            args.host,
            site.name,
            site.hosts()
        )));
    };
    let init_until = (!init_time.is_zero()).then(|| Instant::now() + init_time);
    let mut emulator = Emulator::new(agv, &site.motion, init_until);
    for fault in &args.faults {
        emulator.set_fault(*fault, true);
    }
    let listen = |address, what: &str| {
        TcpListener::bind(address)
            .map_err(|e| tracing::error!("cannot listen on {address} ({what}): {e}"))
    };
    let Ok(listener) = listen(args.listen, "controller") else {
        return Ok(exit::UNAVAILABLE);
    };
    let control = match args.control.map(|a| listen(a, "control")).transpose() {
        Ok(control) => control,
        Err(()) => return Ok(exit::UNAVAILABLE),
    };
    // The bound addresses on stdout, so a test (or an operator) using port 0 knows where to connect.
    for (line, bound) in [
        ("LISTENING", Some(&listener)),
        ("CONTROL", control.as_ref()),
    ] {
        if let Some(Ok(addr)) = bound.map(TcpListener::local_addr) {
            println!("{line} {addr}");
        }
    }
    let shutdown = Shutdown::install().context("install signal handlers")?;
    let bus = if args.pose_to_bus {
        match args.bus.connect(&shutdown) {
            Some(bus) => Some(bus),
            None => return Ok(exit::OK),
        }
    } else {
        None
    };
    tracing::info!(
        host = args.host,
        listen = %args.listen,
        control = ?args.control,
        faults = ?args.faults,
        pose_to_bus = args.pose_to_bus,
        "agv-emulator starting"
    );
    let shared = Shared {
        emulator,
        link: LinkFaults {
            slow: Duration::from_millis(args.slow_ms),
            ..LinkFaults::default()
        },
        generation: 0,
        connections: 0,
    };
    let config = Config {
        host: args.host,
        speed,
        pose_prefix: args.pose_prefix.clone(),
    };
    run(
        config,
        Arc::new(Mutex::new(shared)),
        listener,
        control,
        bus,
        &shutdown,
    )
    .context("emulator failure")?;
    Ok(exit::OK)
}
