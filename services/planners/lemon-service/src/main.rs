//! `lemon-service`: answers coverage plan requests pushed on the mesh. See the crate docs and README.md.

use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use transhumus_bus::{main_with, Shutdown};
use transhumus_lemon_service::cli::Cli;

fn main() -> ExitCode {
    let cli = Cli::parse();
    main_with(cli.bus.log_format, || {
        let shutdown = Shutdown::install().context("install signal handlers")?;
        transhumus_lemon_service::service::run(&cli, &shutdown)
    })
}
