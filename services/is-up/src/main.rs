//! `is-up`: pushes `is_up` for every AGV of the site, from the freshness of its `last_seen_agv`.

use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use transhumus_bus::{main_with, Shutdown};
use transhumus_is_up::cli::Cli;

fn main() -> ExitCode {
    let cli = Cli::parse();
    main_with(cli.bus.log_format, || {
        let shutdown = Shutdown::install().context("install signal handlers")?;
        transhumus_is_up::service::run(&cli, &shutdown)
    })
}
