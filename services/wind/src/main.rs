//! `wind`: the weather station, a replayed record or a gusty wind, pushed as room.wind (README.md).

use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use transhumus_bus::{config_error, exit, main_with, LogFormat, Shutdown};
use transhumus_weather_protocol::parse_replay;
use transhumus_wind::cli::{check_mean, Cli, Command, PushArgs};
use transhumus_wind::service::run;
use transhumus_wind::source::{Gusty, Replay, Serial, Source};
use transhumus_wind::{room_patch, Feed, Schedule};

fn main() -> ExitCode {
    let cli = Cli::parse();
    let format = match &cli.command {
        Command::Serial(a) => a.push.bus.log_format,
        Command::Replay(a) => a.push.bus.log_format,
        Command::Gusty(a) => a.push.bus.log_format,
        Command::Record(_) => LogFormat::Text,
    };
    main_with(format, || start(cli.command))
}

fn start(command: Command) -> anyhow::Result<u8> {
    match command {
        Command::Record(args) => {
            check_mean(args.mean).map_err(config_error)?;
            if !(args.seconds.is_finite() && (0.0..=1e7).contains(&args.seconds)) {
                return Err(config_error(format!(
                    "--seconds must lie in [0, 1e7], got {}",
                    args.seconds
                )));
            }
            print!(
                "{}",
                transhumus_wind::record(args.seed, args.mean, args.seconds)
            );
            Ok(exit::OK)
        }
        Command::Gusty(args) => {
            let mean = check_mean(args.mean).map_err(config_error)?;
            tracing::info!(seed = args.seed, mean, "gusty wind, one reading per second");
            serve(Gusty::new(args.seed, mean), &args.push)
        }
        Command::Replay(args) => {
            let path = args.file.display().to_string();
            let text = match std::fs::read_to_string(&args.file) {
                Ok(text) => text,
                Err(e) => {
                    tracing::error!("replay file {path}: cannot read it: {e}");
                    return Ok(exit::DATA);
                }
            };
            let readings = match parse_replay(&text) {
                Ok(readings) => readings,
                Err(e) => {
                    tracing::error!("replay file {path}: {e}");
                    return Ok(exit::DATA);
                }
            };
            let count = readings.len();
            let span = readings.last().map_or(0.0, |r| r.at_s) - readings[0].at_s;
            let schedule =
                Schedule::new(readings, args.speed, args.looping).map_err(config_error)?;
            tracing::info!(
                file = path,
                readings = count,
                span_s = span,
                speed = args.speed,
                looping = args.looping,
                "replaying"
            );
            serve(Replay::new(schedule), &args.push)
        }
        Command::Serial(args) => {
            if args.baud == 0 {
                return Err(config_error("--baud must be > 0"));
            }
            tracing::info!(device = %args.device.display(), baud = args.baud, "reading the weather station");
            serve(Serial::new(args.device.clone(), args.baud), &args.push)
        }
    }
}

fn serve(mut source: impl Source, args: &PushArgs) -> anyhow::Result<u8> {
    let shutdown = Shutdown::install().context("install signal handlers")?;
    let Some(bus) = args.bus.connect(&shutdown) else {
        return Ok(exit::OK);
    };
    let pusher = bus.pusher().context("open the push socket")?;
    let mut feed = Feed::new(args.repeat);
    let counters = run(&mut source, &mut feed, &shutdown, |wind, repeat| {
        if !repeat {
            tracing::debug!(
                speed_m_s = wind.speed_m_s,
                direction_deg = wind.direction_deg,
                acceleration_m_s2 = wind.acceleration_m_s2,
                "wind"
            );
        }
        pusher
            .send_room(&room_patch(wind))
            .map_err(|e| e.to_string())
    });
    tracing::info!(
        pushed = counters.pushed,
        repeated = counters.repeated,
        refused = counters.refused,
        bad_lines = counters.bad_lines,
        not_sent = counters.not_sent,
        "wind stopping"
    );
    drop(pusher);
    drop(bus);
    Ok(exit::OK)
}
