//! `uwb`: the Ubisense localisation driver (see the crate docs and README.md).

use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use transhumus_bus::{main_with, Shutdown};
use transhumus_uwb::cli::Args;

fn main() -> ExitCode {
    let args = Args::parse();
    main_with(args.bus.log_format, || {
        let shutdown = Shutdown::install().context("install signal handlers")?;
        transhumus_uwb::service::serve(&args, &shutdown)
    })
}
