//! The `wind` binary's command line (clap derive; the doc comments are the help text).

use std::path::PathBuf;
use std::time::Duration;

use clap::{Args, Parser, Subcommand};
use transhumus_bus::{parse_seconds, CommonArgs};

/// Baud rate of the weather station's microcontroller.
pub const BAUD: u32 = 9600;

/// Wind input of the offroad installation: reads the weather station (anemometer and vane behind a
/// microcontroller on a USB serial line), replays a recorded wind or makes a seeded gusty one, and
/// pushes every reading as the room field `wind` = {"speed_m_s", "direction_deg" (where the wind
/// comes from, clockwise from north), "acceleration_m_s2", "at"}.
///
/// Readings outside [0, 75] m/s or [0, 360]° are refused (logged, never pushed). The latest reading
/// is pushed again, with its own `at`, whenever nothing was pushed for --repeat, so a trajectory
/// that starts late gets it.
#[derive(Debug, Parser)]
#[command(name = "wind", version)]
pub struct Cli {
    /// Where the wind comes from.
    #[command(subcommand)]
    pub command: Command,
}

/// The sources.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// The weather station's serial line: `W <speed_m_s> <direction_deg>\n` lines (e.g. `W 3.4 271`),
    /// timed on reception. Survives garbage, overlong lines, a device that is not there yet and
    /// unplug/replug (reopens with a backoff of 0.2 s doubling up to 2 s).
    Serial(SerialArgs),
    /// Replays a record of `timestamp;speed_m_s;direction_deg` lines (seconds since the start of the
    /// record, increasing; `#` comments), paced by the timestamps divided by --speed.
    Replay(ReplayArgs),
    /// A synthetic gusty wind, deterministic given --seed: one reading per second.
    Gusty(GustyArgs),
    /// Writes a record of the gusty wind in the replay format to stdout (no bus), e.g. to make
    /// a replay file: `wind record --seed 7 --mean 4 --seconds 600 > gusty.txt`.
    Record(RecordArgs),
}

/// Flags every pushing source takes.
#[derive(Debug, Clone, Args)]
pub struct PushArgs {
    /// Push the latest reading again when nothing was pushed for this long (seconds, or 500ms).
    #[arg(long, env = "TRANSHUMUS_WIND_REPEAT", default_value = "1", value_parser = parse_seconds)]
    pub repeat: Duration,
    /// Bus endpoints and logging.
    #[command(flatten)]
    pub bus: CommonArgs,
}

/// `wind serial`.
#[derive(Debug, Clone, Args)]
pub struct SerialArgs {
    /// The serial device of the weather station (a /dev/serial/by-id/ path survives replugging).
    #[arg(long, env = "TRANSHUMUS_WIND_DEVICE", default_value = "/dev/ttyUSB0")]
    pub device: PathBuf,
    /// Baud rate of the line (8N1).
    #[arg(long, env = "TRANSHUMUS_WIND_BAUD", default_value_t = BAUD)]
    pub baud: u32,
    /// Pushing and bus flags.
    #[command(flatten)]
    pub push: PushArgs,
}

/// `wind replay`.
#[derive(Debug, Clone, Args)]
pub struct ReplayArgs {
    /// The record to replay (`timestamp;speed_m_s;direction_deg` per line).
    #[arg(long, env = "TRANSHUMUS_WIND_REPLAY")]
    pub file: PathBuf,
    /// Replay this many times faster than recorded (0.5: twice slower).
    #[arg(
        long,
        env = "TRANSHUMUS_WIND_SPEED",
        default_value_t = 1.0,
        allow_negative_numbers = true
    )]
    pub speed: f64,
    /// Start over after the last reading (one mean interval later) instead of exiting.
    #[arg(long = "loop")]
    pub looping: bool,
    /// Pushing and bus flags.
    #[command(flatten)]
    pub push: PushArgs,
}

/// `wind gusty`.
#[derive(Debug, Clone, Args)]
pub struct GustyArgs {
    /// Seed of the generator: the same seed gives the same wind.
    #[arg(long, env = "TRANSHUMUS_WIND_SEED", default_value_t = 1)]
    pub seed: u64,
    /// Mean wind speed, m/s, in [0, 15] (it drifts slowly; gusts come on top).
    #[arg(
        long,
        env = "TRANSHUMUS_WIND_MEAN",
        default_value_t = 4.0,
        allow_negative_numbers = true
    )]
    pub mean: f64,
    /// Pushing and bus flags.
    #[command(flatten)]
    pub push: PushArgs,
}

/// `wind record`.
#[derive(Debug, Clone, Args)]
pub struct RecordArgs {
    /// Seed of the generator.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Mean wind speed, m/s, in [0, 15].
    #[arg(long, default_value_t = 4.0, allow_negative_numbers = true)]
    pub mean: f64,
    /// Length of the record, seconds.
    #[arg(long, default_value_t = 600.0, allow_negative_numbers = true)]
    pub seconds: f64,
}

/// Highest `--mean` the gusty generator models (its drifting mean is clamped to 15 m/s).
pub const MAX_MEAN_M_S: f64 = 15.0;

/// Checks a `--mean` value.
pub fn check_mean(mean: f64) -> Result<f64, String> {
    if (0.0..=MAX_MEAN_M_S).contains(&mean) {
        Ok(mean)
    } else {
        Err(format!(
            "--mean must be a number of m/s in [0, {MAX_MEAN_M_S}], got {mean}"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn flags_parse() {
        Cli::command().debug_assert();
        let cli = Cli::try_parse_from([
            "wind",
            "serial",
            "--device",
            "/tmp/tty",
            "--pull-port",
            "4000",
            "--repeat",
            "500ms",
        ])
        .expect("valid");
        let Command::Serial(serial) = cli.command else {
            panic!("serial");
        };
        assert_eq!(serial.device, PathBuf::from("/tmp/tty"));
        assert_eq!(serial.baud, 9600);
        assert_eq!(serial.push.bus.pull_port, 4000);
        assert_eq!(serial.push.repeat, Duration::from_millis(500));
        let cli = Cli::try_parse_from(["wind", "replay", "--file", "x", "--speed", "20", "--loop"])
            .expect("valid");
        assert!(matches!(
            cli.command,
            Command::Replay(ReplayArgs {
                speed: 20.0,
                looping: true,
                ..
            })
        ));
        assert!(
            Cli::try_parse_from(["wind", "replay"]).is_err(),
            "--file is required"
        );
        assert!(
            Cli::try_parse_from(["wind"]).is_err(),
            "a source is required"
        );
        assert!(Cli::try_parse_from(["wind", "gusty", "--repeat", "0"]).is_err());
    }

    #[test]
    fn means_are_checked() {
        assert_eq!(check_mean(4.0), Ok(4.0));
        for bad in [-1.0, 16.0, f64::NAN, f64::INFINITY] {
            assert!(check_mean(bad).is_err(), "{bad}");
        }
    }
}
