//! `agv-driver`: drives one AGV over its controller's TCP protocol (see the crate docs and README.md).

use std::process::ExitCode;

use clap::Parser;
use transhumus_agv_driver::cli::Args;
use transhumus_agv_driver::service::run;
use transhumus_bus::{exit, init_tracing, Shutdown};

fn main() -> ExitCode {
    let args = Args::parse();
    init_tracing(args.bus.log_format);
    let config = match args.config() {
        Ok(config) => config,
        Err(e) => {
            tracing::error!("cannot start the driver: {e}");
            return ExitCode::from(exit::CONFIG);
        }
    };
    tracing::info!(
        host = config.control.host,
        agv = %config.agv,
        site = args.site,
        period = ?config.control.period,
        silence_warn = ?config.control.silence_warn,
        silence_stop = ?config.control.silence_stop,
        main = args.bus.main,
        "agv-driver starting"
    );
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
    match run(&config, &bus, &shutdown) {
        Ok(()) => ExitCode::from(exit::OK),
        Err(e) => {
            tracing::error!("bus failure: {e}");
            ExitCode::from(exit::UNAVAILABLE)
        }
    }
}
