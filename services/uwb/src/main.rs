//! `uwb`: the Ubisense localisation driver (see the crate docs and README.md).

use std::net::TcpListener;
use std::process::ExitCode;

use clap::Parser;
use transhumus_bus::{exit, init_tracing, Shutdown};
use transhumus_uwb::cli::Args;
use transhumus_uwb::service::run;

fn main() -> ExitCode {
    let args = Args::parse();
    init_tracing(args.bus.log_format);
    let (localisation, config) = match args.localisation() {
        Ok(built) => built,
        Err(e) => {
            tracing::error!("cannot start uwb: {e}");
            return ExitCode::from(exit::CONFIG);
        }
    };
    for agv in &config.agv {
        let tags: Vec<&str> = agv.tags.iter().map(|t| t.name.as_str()).collect();
        tracing::info!(
            host = agv.host,
            ?tags,
            angle_correction = agv.angle_correction,
            "localising"
        );
    }
    let service_config = match args.service_config() {
        Ok(config) => config,
        Err(e) => {
            tracing::error!("cannot start uwb: {e}");
            return ExitCode::from(exit::CONFIG);
        }
    };
    let listener = match TcpListener::bind(args.listen) {
        Ok(listener) => listener,
        Err(e) => {
            tracing::error!(
                "cannot listen for the Ubisense module on {}: {e}",
                args.listen
            );
            return ExitCode::from(exit::UNAVAILABLE);
        }
    };
    // The bound address, so a test (or an operator) using port 0 knows where to connect.
    match listener.local_addr() {
        Ok(addr) => println!("LISTENING {addr}"),
        Err(e) => tracing::warn!("cannot read the bound address: {e}"),
    }
    tracing::info!(listen = %args.listen, allow_from = ?args.allow_from, output = ?args.output, speed = args.speed, main = args.bus.main, "uwb starting");
    let shutdown = match Shutdown::install() {
        Ok(shutdown) => shutdown,
        Err(e) => {
            tracing::error!("cannot install signal handlers: {e}");
            return ExitCode::from(exit::FAILURE);
        }
    };
    let Some(bus) = args.bus.connect(&shutdown) else {
        return ExitCode::from(exit::OK);
    };
    match run(&service_config, localisation, listener, &bus, &shutdown) {
        Ok(()) => ExitCode::from(exit::OK),
        Err(e) => {
            tracing::error!("bus failure: {e}");
            ExitCode::from(exit::UNAVAILABLE)
        }
    }
}
