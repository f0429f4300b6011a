//! `offroad`: runs the offroad planner on simulated pianos in virtual time and prints a
//! summary (thesis chapter B). Deterministic: the same site and wind give the same output.

use anyhow::Context;
use clap::{Parser, ValueEnum};
use std::path::PathBuf;
use std::process::ExitCode;
use transhumus_bus::{config_error, exit, exit_error, main_with, LogFormat};
use transhumus_offroad::sim::{simulate, trajectories_svg, SimOptions};
use transhumus_proto::site::OffroadSite;
use transhumus_weather_protocol::{parse_replay, GustyWind, WindReplay, WindSource};

/// Simulates the three grand pianos of "offroad" driven by the wind for a number of virtual hours.
///
/// Exit codes: 0 success, 2 usage error, 65 unusable wind replay, 78 unusable site file,
/// 1 other failure (writing the SVG).
#[derive(Parser, Debug)]
#[command(name = "offroad", version, about, long_about)]
struct Cli {
    /// Virtual hours to simulate.
    #[arg(long, default_value_t = 1.0)]
    hours: f64,
    /// Virtual seconds per step (also the planner's period).
    #[arg(long, default_value_t = 0.5)]
    step: f64,
    /// Site: a built-in name or a site file (TOML) with an `[offroad]` table.
    #[arg(long, env = "TRANSHUMUS_SITE", default_value = "abattoirs-2014")]
    site: String,
    /// Wind source.
    #[arg(long, value_enum, default_value_t = WindKind::Gusty)]
    wind: WindKind,
    /// Replay file (`timestamp;speed_m_s;direction_deg` lines) for `--wind replay`.
    #[arg(long, required_if_eq("wind", "replay"))]
    replay: Option<PathBuf>,
    /// Seed of the synthetic gusty wind (the wind, not the behaviour).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Mean speed of the synthetic gusty wind, m/s.
    #[arg(long, default_value_t = 4.0)]
    mean_wind: f64,
    /// Simulated visitors walking in the room.
    #[arg(long, default_value_t = 3)]
    visitors: usize,
    /// Write an SVG of the trajectories to this file.
    #[arg(long)]
    svg: Option<PathBuf>,
    /// Log format.
    #[arg(long, value_enum, default_value_t = LogFormat::Text)]
    log_format: LogFormat,
}

/// Where the wind comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum WindKind {
    /// A synthetic gusty wind, deterministic given `--seed`.
    Gusty,
    /// A replay file given by `--replay`.
    Replay,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    main_with(cli.log_format, || run(&cli))
}

fn run(cli: &Cli) -> anyhow::Result<u8> {
    if !(cli.hours.is_finite() && cli.hours > 0.0 && cli.step.is_finite() && cli.step > 0.0) {
        return Err(exit_error(
            exit::USAGE,
            "--hours and --step must be positive",
        ));
    }
    let site = OffroadSite::load(&cli.site).map_err(config_error)?;
    let mut wind: Box<dyn WindSource> = match cli.wind {
        WindKind::Gusty => Box::new(GustyWind::new(cli.seed, cli.mean_wind)),
        WindKind::Replay => Box::new(
            load_replay(cli.replay.as_ref())
                .map_err(|error| exit_error(exit::DATA, format!("{error:#}")))?,
        ),
    };
    let options = SimOptions {
        duration_s: cli.hours * 3600.0,
        step_s: cli.step,
        trace_every_s: 5.0,
        visitors: cli.visitors,
    };
    tracing::info!(site = %site.name, hours = cli.hours, step = cli.step, "simulating");
    let summary = simulate(&site, wind.as_mut(), &options);
    print!("{summary}");
    if let Some(path) = &cli.svg {
        std::fs::write(path, trajectories_svg(&site, &summary))
            .with_context(|| format!("write {}", path.display()))?;
    }
    Ok(exit::OK)
}

fn load_replay(path: Option<&PathBuf>) -> anyhow::Result<WindReplay> {
    let path = path.context("--wind replay needs --replay")?;
    let text = std::fs::read_to_string(path).with_context(|| format!("read {}", path.display()))?;
    let readings = parse_replay(&text).with_context(|| format!("replay {}", path.display()))?;
    Ok(WindReplay::new(readings)?)
}
