//! The `ubisense-emulator` binary's command line (clap derive; the doc comments are the help text).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use clap::{Parser, ValueEnum};
use transhumus_bus::CommonArgs;
use transhumus_proto::HostId;

use crate::scene::{Faults, Window};

/// Ubisense emulator: connects to `uwb` like the Ubisense module and streams UTF-16LE tag records for
/// several tags per tree, from the poses `sim` publishes or from a scripted circle, with noise,
/// outliers, dropouts, an outage, a glitch and garbage on request.
#[derive(Debug, Clone, Parser)]
#[command(name = "ubisense-emulator", version)]
pub struct Args {
    /// Address of uwb's TCP server.
    #[arg(long, env = "TRANSHUMUS_UWB_CONNECT", default_value = "127.0.0.1:1336")]
    pub connect: SocketAddr,
    /// Where the true poses come from.
    #[arg(long, value_enum, default_value = "bus")]
    pub source: Source,
    /// With `--source bus`: prefix of the true pose fields. Empty (default) reads `x, y, a`;
    /// `truth_` reads `truth_x, truth_y, truth_a` as pushed by `agv-emulator --pose-to-bus
    /// --pose-prefix truth_`, so `uwb` can publish `x, y, a` itself.
    #[arg(long, default_value = "")]
    pub truth_prefix: String,
    /// Site (built-in name or file): start poses of the scripted path, hosts by default.
    #[arg(long, env = "TRANSHUMUS_SITE", default_value = "venice-2015")]
    pub site: String,
    /// Tag layout (the uwb TOML file; default: uwb's default layout for the hosts).
    #[arg(long, env = "TRANSHUMUS_UWB_CONFIG")]
    pub config: Option<PathBuf>,
    /// Trees to emulate, comma-separated (default: every AGV of the site).
    #[arg(long, value_delimiter = ',')]
    pub hosts: Vec<HostId>,
    /// Rounds of records per second (every tag of every tree once per round).
    #[arg(long, default_value = "10")]
    pub rate: f64,
    /// Radius of the scripted circle, metres (`--source script`).
    #[arg(long, default_value = "2")]
    pub script_radius: f64,
    /// Speed along the scripted circle, m/s (`--source script`).
    #[arg(long, default_value = "0.0165")]
    pub script_speed: f64,
    /// 1-σ Gaussian noise on each tag coordinate, metres.
    #[arg(long, default_value = "0")]
    pub noise: f64,
    /// Probability that a tag record is an outlier thrown --outlier-size metres away.
    #[arg(long, default_value = "0")]
    pub outlier_rate: f64,
    /// Distance of an outlier, metres.
    #[arg(long, default_value = "3")]
    pub outlier_size: f64,
    /// Probability that a tag record is not sent.
    #[arg(long, default_value = "0")]
    pub dropout_rate: f64,
    /// Probability that a round also carries a burst of garbage (bad records, raw bytes).
    #[arg(long, default_value = "0")]
    pub garbage_rate: f64,
    /// Start of an outage (nothing sent), seconds after start.
    #[arg(long)]
    pub outage_at: Option<f64>,
    /// Length of the outage, seconds.
    #[arg(long, default_value = "3")]
    pub outage_for: f64,
    /// Start of a glitch (every tag shifted by --glitch-offset), seconds after start.
    #[arg(long)]
    pub glitch_at: Option<f64>,
    /// Length of the glitch, seconds.
    #[arg(long, default_value = "2")]
    pub glitch_for: f64,
    /// Shift of the glitch, metres: `dx,dy`.
    #[arg(long, default_value = "5,0", value_parser = parse_offset)]
    pub glitch_offset: (f64, f64),
    /// Seed of the noise.
    #[arg(long, default_value = "1")]
    pub seed: u64,
    /// Bus endpoints (read with `--source bus`) and logging.
    #[command(flatten)]
    pub bus: CommonArgs,
}

/// Where the true poses come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Source {
    /// `x, y, a` of each tree as published on the bus (run `sim`, and `uwb --output shadow`).
    Bus,
    /// A circle from each tree's start pose in the site (no bus needed; for uwb alone).
    Script,
}

impl Args {
    /// The faults these flags ask for.
    pub fn faults(&self) -> Faults {
        Faults {
            noise: self.noise,
            outlier_rate: self.outlier_rate,
            outlier_size: self.outlier_size,
            dropout_rate: self.dropout_rate,
            garbage_rate: self.garbage_rate,
            outage: self.outage_at.map(|start| Window {
                start,
                length: self.outage_for,
            }),
            glitch: self.glitch_at.map(|start| Window {
                start,
                length: self.glitch_for,
            }),
            glitch_offset: self.glitch_offset,
        }
    }

    /// Time between two rounds.
    pub fn round_period(&self) -> Duration {
        Duration::try_from_secs_f64(1.0 / self.rate.clamp(0.1, 1000.0))
            .unwrap_or(Duration::from_millis(100))
    }
}

/// Parses `dx,dy` in metres.
pub fn parse_offset(text: &str) -> Result<(f64, f64), String> {
    let parts: Vec<f64> = text
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("expected dx,dy in metres: {e}"))?;
    match parts.as_slice() {
        [dx, dy] if dx.is_finite() && dy.is_finite() => Ok((*dx, *dy)),
        _ => Err(format!("expected dx,dy in metres, got {text}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn flags_parse() {
        Args::command().debug_assert();
        let args = Args::try_parse_from([
            "e",
            "--glitch-at",
            "5",
            "--glitch-offset=-5,1",
            "--source",
            "script",
        ])
        .expect("valid");
        let faults = args.faults();
        assert_eq!(
            faults.glitch,
            Some(Window {
                start: 5.0,
                length: 2.0
            })
        );
        assert_eq!(faults.glitch_offset, (-5.0, 1.0));
        assert!(Args::try_parse_from(["e", "--glitch-offset", "5"]).is_err());
    }
}
