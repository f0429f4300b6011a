//! `agv-driver`: drives one AGV over its controller's TCP protocol (see the crate docs and README.md).

use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use transhumus_agv_driver::cli::Args;
use transhumus_agv_driver::service::run;
use transhumus_bus::{config_error, exit, main_with, Shutdown};

fn main() -> ExitCode {
    let args = Args::parse();
    main_with(args.bus.log_format, || body(&args))
}

fn body(args: &Args) -> anyhow::Result<u8> {
    let config = args
        .config()
        .map_err(|e| config_error(format!("cannot start the driver: {e}")))?;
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
    let shutdown = Shutdown::install().context("install signal handlers")?;
    let Some(bus) = args.bus.connect(&shutdown) else {
        return Ok(exit::OK);
    };
    match run(&config, &bus, &shutdown) {
        Ok(()) => Ok(exit::OK),
        Err(e) => {
            tracing::error!("bus failure: {e}");
            Ok(exit::UNAVAILABLE)
        }
    }
}
