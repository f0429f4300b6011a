//! `weather-station-emulator`: the offroad weather station on a pseudo-terminal (see README.md).

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use transhumus_bus::{config_error, exit, main_with, LogFormat, Shutdown};
use transhumus_weather_protocol::{GustyWind, WindSource};
use transhumus_weather_station_emulator::{bytes_for, Pty, WhenFull};

/// Weather station emulator: opens a pseudo-terminal, prints `PTY <slave path>` on stdout, and
/// writes the station's microcontroller lines `W <speed_m_s> <direction_deg>\r\n` into it at --rate
/// lines per second, from the seeded gusty wind (sampled in real time). Point
/// `wind serial --device` at the printed path or at --link.
#[derive(Debug, Parser)]
#[command(name = "weather-station-emulator", version)]
struct Args {
    /// A stable path kept pointing at the pty's slave (like /dev/serial/by-id/...); a restarted
    /// emulator moves it to its new pty. Removed on a clean stop.
    #[arg(long, env = "TRANSHUMUS_WIND_EMULATOR_LINK")]
    link: Option<PathBuf>,
    /// Lines per second (the real station sends 1).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    rate: f64,
    /// Seed of the gusty wind (the same seed gives the same wind).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Mean wind speed, m/s, in [0, 15].
    #[arg(long, default_value_t = 4.0, allow_negative_numbers = true)]
    mean: f64,
    /// Every n-th line is followed by a malformed line (wrong tag, a word, out of range, overlong,
    /// binary noise, missing field, in turn); 0 for none.
    #[arg(long, default_value_t = 0)]
    garbage_every: u64,
    /// Stop after this many readings (default: run until SIGINT/SIGTERM).
    #[arg(long)]
    lines: Option<u64>,
    /// Log line format.
    #[arg(long, default_value = "text", value_enum)]
    log_format: LogFormat,
}

fn main() -> ExitCode {
    let args = Args::parse();
    main_with(args.log_format, || run(&args))
}

fn run(args: &Args) -> anyhow::Result<u8> {
    if !(args.rate.is_finite() && args.rate > 0.0 && args.rate <= 1000.0) {
        return Err(config_error(format!(
            "--rate must lie in (0, 1000] lines per second, got {}",
            args.rate
        )));
    }
    if !(0.0..=15.0).contains(&args.mean) {
        return Err(config_error(format!(
            "--mean must lie in [0, 15] m/s, got {}",
            args.mean
        )));
    }
    let shutdown = Shutdown::install().context("install signal handlers")?;
    let mut pty = match Pty::open(WhenFull::Drop) {
        Ok(pty) => pty,
        Err(e) => {
            tracing::error!("cannot open a pseudo-terminal: {e}");
            return Ok(exit::UNAVAILABLE);
        }
    };
    if let Some(link) = &args.link {
        if let Err(e) = pty.link(link) {
            tracing::error!("{e}");
            return Ok(exit::UNAVAILABLE);
        }
    }
    println!("PTY {}", pty.path().display());
    let _ = std::io::stdout().flush();
    tracing::info!(slave = %pty.path().display(), link = ?args.link, rate = args.rate, seed = args.seed, "weather station plugged in");
    let mut wind = GustyWind::new(args.seed, args.mean);
    let start = Instant::now();
    let (mut index, mut dropped) = (0u64, 0u64);
    while !shutdown.requested() && args.lines.is_none_or(|n| index < n) {
        let at_s = index as f64 / args.rate;
        let due = start + Duration::from_secs_f64(at_s);
        if shutdown.sleep(due.saturating_duration_since(Instant::now())) {
            break;
        }
        let sample = wind.sample_at(at_s);
        match pty.write(&bytes_for(
            index,
            sample.speed,
            sample.direction,
            args.garbage_every,
        )) {
            Ok(true) => {}
            Ok(false) => {
                dropped += 1;
                if dropped == 1 || dropped.is_multiple_of(100) {
                    tracing::warn!(dropped, "nobody reads the pty: lines dropped");
                }
            }
            Err(e) => {
                tracing::error!("write to the pty failed: {e}");
                return Ok(exit::FAILURE);
            }
        }
        index += 1;
    }
    if let Some(link) = &args.link {
        pty.unlink(link);
    }
    tracing::info!(lines = index, dropped, "weather station emulator done");
    Ok(exit::OK)
}
