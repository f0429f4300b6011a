//! `granier-emulator`: writes Granier logger lines into a pseudo-terminal (see README.md).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use transhumus_bus::{exit, main_with, LogFormat, Shutdown};
use transhumus_granier_emulator::{bytes_for, Faults, Pty, WhenFull};
use transhumus_granier_protocol::serial_line;

/// Granier logger emulator: plays a replay-format log as serial lines into a pseudo-terminal, printing
/// `PTY <slave path>` on stdout each time a pty is opened, optionally unplugging and replugging it.
#[derive(Debug, Parser)]
#[command(name = "granier-emulator", version)]
struct Args {
    /// The log to play (`dd-mm-yy;HH:MM:SS;v1;v2;v3` per line).
    #[arg(long)]
    log: PathBuf,
    /// A stable path kept pointing at the current pty's slave (like /dev/serial/by-id/...).
    #[arg(long)]
    link: Option<PathBuf>,
    /// Seconds between two lines.
    #[arg(long, default_value = "30")]
    interval: f64,
    /// Start over at the first line after the last one.
    #[arg(long = "loop")]
    looping: bool,
    /// Every n-th line is followed by garbage lines (bad date, no date); 0 for none.
    #[arg(long, default_value = "0")]
    garbage_every: u64,
    /// Do not sprinkle NUL and EOT bytes into the lines.
    #[arg(long)]
    clean: bool,
    /// Unplug the device after this many lines (then every as many lines again).
    #[arg(long)]
    unplug_every: Option<u64>,
    /// Seconds the device stays unplugged.
    #[arg(long, default_value = "1")]
    unplug_for: f64,
    /// Log line format.
    #[arg(long, default_value = "text", value_enum)]
    log_format: LogFormat,
}

fn main() -> ExitCode {
    let args = Args::parse();
    main_with(args.log_format, || run(&args).map(|()| exit::OK))
}

fn open(args: &Args) -> anyhow::Result<Pty> {
    let pty = Pty::open(WhenFull::Wait).context("open a pseudo-terminal")?;
    if let Some(link) = &args.link {
        pty.link(link)?;
    }
    println!("PTY {}", pty.path().display());
    tracing::info!(slave = %pty.path().display(), link = ?args.link, "logger plugged in");
    Ok(pty)
}

fn run(args: &Args) -> anyhow::Result<()> {
    let text = std::fs::read(&args.log).with_context(|| format!("read {}", args.log.display()))?;
    let lines: Vec<String> = String::from_utf8_lossy(&text)
        .lines()
        .filter_map(serial_line)
        .collect();
    anyhow::ensure!(!lines.is_empty(), "{} holds no line", args.log.display());
    let interval =
        Duration::try_from_secs_f64(args.interval).context("--interval must be >= 0 seconds")?;
    let unplugged = Duration::try_from_secs_f64(args.unplug_for)
        .context("--unplug-for must be >= 0 seconds")?;
    let faults = Faults {
        garbage_every: args.garbage_every,
        nul_eot: !args.clean,
    };
    let shutdown = Shutdown::install().context("install signal handlers")?;
    let mut pty = open(args)?;
    let mut index: u64 = 0;
    while !shutdown.requested() {
        let Some(line) = lines.get((index % lines.len() as u64) as usize) else {
            break;
        };
        if !args.looping && index >= lines.len() as u64 {
            break;
        }
        if let Err(e) = pty.write(&bytes_for(index, line, &faults)) {
            tracing::warn!("write to the pty failed: {e}");
        }
        index += 1;
        if args
            .unplug_every
            .is_some_and(|n| n > 0 && index.is_multiple_of(n))
        {
            drop(pty);
            println!("UNPLUGGED");
            tracing::info!(lines = index, "logger unplugged");
            if shutdown.sleep(unplugged) {
                return Ok(());
            }
            pty = open(args)?;
        }
        if shutdown.sleep(interval) {
            break;
        }
    }
    tracing::info!(lines = index, "logger emulator done");
    Ok(())
}
