//! `normaliser`: pushes gmi, gma and gm for every AGV from the granier values it reads on the bus.

use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use transhumus_bus::{main_with, Shutdown};
use transhumus_normaliser::cli::Cli;

fn main() -> ExitCode {
    let cli = Cli::parse();
    main_with(cli.bus.log_format, || {
        let shutdown = Shutdown::install().context("install signal handlers")?;
        transhumus_normaliser::service::run(&cli, &shutdown)
    })
}
