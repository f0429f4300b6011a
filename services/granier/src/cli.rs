//! Command-line flags of the `granier` binary (clap derive; the doc comments are the help text).

use std::path::PathBuf;
use std::time::Duration;

use clap::{Args, Parser, Subcommand};
use transhumus_bus::{parse_positive, CommonArgs};
use transhumus_proto::HostId;

use crate::schedule::parse_duration;

/// Default accepted range of the random source (the original simulated probe's 0..5).
pub const RANDOM_RANGE: [f64; 2] = [0.0, 5.0];
/// Default accepted range of the replay source (the site files' probe range, ΔT °C).
pub const REPLAY_RANGE: [f64; 2] = [0.0, 50.0];

/// Granier sap-flow probe input: pushes `granier: [v1, v2, v3]` for one AGV to the trajectory.
///
/// Two sources: `random`, a bounded random walk (the original simulated probe), and `replay`, a logger
/// file `dd-mm-yy;HH:MM:SS;v1;v2;v3` played at its recorded pace. Values outside the accepted range
/// are refused with a log line and never pushed.
#[derive(Debug, Parser)]
#[command(name = "granier", version)]
pub struct Cli {
    /// Where the readings come from.
    #[command(subcommand)]
    pub source: Source,
}

/// The two sources.
#[derive(Debug, Subcommand)]
pub enum Source {
    /// Bounded random walk: each probe moves by at most ±0.05 every 25 s / --speed.
    Random(RandomArgs),
    /// Replay a Granier logger file, paced by its timestamps divided by --speed.
    Replay(ReplayArgs),
}

impl Cli {
    /// The flags both sources share.
    pub fn common(&self) -> &Common {
        match &self.source {
            Source::Random(args) => &args.common,
            Source::Replay(args) => &args.common,
        }
    }

    /// The `--min`/`--max` of the chosen source.
    pub fn bounds(&self) -> (f64, f64) {
        match &self.source {
            Source::Random(args) => (args.min, args.max),
            Source::Replay(args) => (args.min, args.max),
        }
    }
}

/// Flags both sources take.
#[derive(Debug, Args)]
pub struct Common {
    /// Bus endpoints and log format.
    #[command(flatten)]
    pub bus: CommonArgs,
    /// Id of the AGV whose tree carries the probes.
    #[arg(long, env = "TRANSHUMUS_HOST")]
    pub host: HostId,
    /// Time scale: recorded gaps (and the random period) are divided by this factor.
    #[arg(long, env = "TRANSHUMUS_GRANIER_SPEED", default_value = "1", value_parser = parse_positive)]
    pub speed: f64,
}

/// Flags of `granier random`.
#[derive(Debug, Args)]
pub struct RandomArgs {
    /// Shared flags.
    #[command(flatten)]
    pub common: Common,
    /// Lowest value the walk may take.
    #[arg(long, env = "TRANSHUMUS_GRANIER_MIN", default_value_t = RANDOM_RANGE[0], allow_negative_numbers = true)]
    pub min: f64,
    /// Highest value the walk may take.
    #[arg(long, env = "TRANSHUMUS_GRANIER_MAX", default_value_t = RANDOM_RANGE[1], allow_negative_numbers = true)]
    pub max: f64,
    /// Seed of the walk (same seed, same walk); by default one is drawn from the clock and logged.
    #[arg(long, env = "TRANSHUMUS_GRANIER_SEED")]
    pub seed: Option<u64>,
}

/// Flags of `granier replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// Shared flags.
    #[command(flatten)]
    pub common: Common,
    /// The logger file to replay (`dd-mm-yy;HH:MM:SS;v1;v2;v3` per line).
    #[arg(long, env = "TRANSHUMUS_GRANIER_LOG")]
    pub log: PathBuf,
    /// Lowest accepted value; lines with a value below are refused and skipped.
    #[arg(long, env = "TRANSHUMUS_GRANIER_MIN", default_value_t = REPLAY_RANGE[0], allow_negative_numbers = true)]
    pub min: f64,
    /// Highest accepted value; lines with a value above are refused and skipped.
    #[arg(long, env = "TRANSHUMUS_GRANIER_MAX", default_value_t = REPLAY_RANGE[1], allow_negative_numbers = true)]
    pub max: f64,
    /// Start over at the first line after the last one, forever (times keep increasing).
    #[arg(long = "loop", env = "TRANSHUMUS_GRANIER_LOOP")]
    pub looping: bool,
    /// Skip the first part of the log, measured in recorded time from its first line (600s, 90m, 36h, 2d).
    #[arg(long, env = "TRANSHUMUS_GRANIER_START_OFFSET", default_value = "0s", value_parser = parse_duration)]
    pub start_offset: Duration,
    /// Push the first sample at once instead of after its recorded lead-in (the gap before it).
    #[arg(long, env = "TRANSHUMUS_GRANIER_FIRST_NOW")]
    pub first_now: bool,
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn flags_are_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn replay_flags_parse() {
        let cli = Cli::try_parse_from([
            "granier",
            "replay",
            "--host",
            "3",
            "--log",
            "x.log",
            "--speed",
            "600",
            "--loop",
            "--start-offset",
            "36h",
            "--first-now",
            "--min",
            "-1",
        ])
        .expect("valid flags");
        let Source::Replay(args) = cli.source else {
            panic!("replay expected")
        };
        assert_eq!(args.common.host, 3);
        assert_eq!(args.common.speed, 600.0);
        assert!(args.looping && args.first_now);
        assert_eq!(args.start_offset, Duration::from_secs(36 * 3_600));
        assert_eq!((args.min, args.max), (-1.0, 50.0));
    }

    #[test]
    fn bad_flags_are_usage_errors() {
        assert!(Cli::try_parse_from(["granier", "random", "--host", "3", "--speed", "0"]).is_err());
        assert!(Cli::try_parse_from([
            "granier",
            "replay",
            "--host",
            "3",
            "--log",
            "x",
            "--start-offset",
            "soon"
        ])
        .is_err());
    }
}
