//! `transhumus`: start the whole simulated mesh on this machine. See the crate docs and README.md.

use std::process::ExitCode;

use clap::Parser;
use transhumus::cli::{Args, Command_};
use transhumus_bus::main_with;

fn main() -> ExitCode {
    let args = Args::parse();
    main_with(args.log_format, || match &args.command {
        Some(Command_::Keygen(keygen_args)) => transhumus::keygen::keygen(keygen_args),
        None => transhumus::launch::launch(args),
    })
}
