//! `trajectory`: the central process of the transhumus mesh. See the crate docs and README.md.

use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use transhumus_bus::{main_with, Shutdown};
use transhumus_trajectory::cli::Cli;

fn main() -> ExitCode {
    let cli = Cli::parse();
    main_with(cli.log_format, || {
        let shutdown = Shutdown::install().context("install signal handlers")?;
        transhumus_trajectory::start::serve(&cli, &shutdown)
    })
}
