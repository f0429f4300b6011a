//! The `agv-emulator` command line (clap derive; the doc comments are the `--help` text).

use std::net::SocketAddr;
use std::time::Duration;

use clap::Parser;
use transhumus_bus::CommonArgs;
use transhumus_proto::HostId;

use crate::controller::Fault;

/// AGV controller emulator: a TCP server speaking the AGV controller's ASCII protocol
/// (getSpeedAndPosition, setSpeedAndPosition and setSpeedAndPositionCalibration, stop, getErrors) with
/// the simulator's platform kinematics and a 1 s order watchdog. Faults are injected with --fault at
/// start or on the --control channel (one command per line: fault NAME, clear, clear NAME, slow MS,
/// garble on|off, drop, drop SECONDS, state).
#[derive(Debug, Clone, Parser)]
#[command(name = "agv-emulator", version)]
pub struct Args {
    /// Address the emulated controller listens on (the real one is 192.168.1.10:8001).
    #[arg(
        long,
        env = "TRANSHUMUS_AGV_EMULATOR_LISTEN",
        default_value = "127.0.0.1:8001"
    )]
    pub listen: SocketAddr,
    /// Address of the line-based control channel (fault injection, state); none when absent.
    #[arg(long, env = "TRANSHUMUS_AGV_EMULATOR_CONTROL")]
    pub control: Option<SocketAddr>,
    /// Site: a built-in name (venice-2015, mona-2017, lemon-demo) or the path of a site file.
    #[arg(long, env = "TRANSHUMUS_SITE", default_value = "venice-2015")]
    pub site: String,
    /// The AGV emulated (start pose, turret layout and limits from the site).
    #[arg(long, env = "TRANSHUMUS_HOST")]
    pub host: HostId,
    /// Faults active from the start (repeatable): initialising, kill-switch, joystick, too-many-turns,
    /// bad-arguments, too-high.
    #[arg(long = "fault", value_name = "NAME")]
    pub faults: Vec<Fault>,
    /// The controller initialises for this many seconds after start (refusing orders with +6).
    #[arg(long, default_value = "0")]
    pub init_time: f64,
    /// Delay every reply by this many milliseconds (slow controller).
    #[arg(long, default_value = "0")]
    pub slow_ms: u64,
    /// Simulated seconds per wall second for the kinematics (tests); the watchdog stays on the wall clock.
    #[arg(long, default_value = "1")]
    pub speed: f64,
    /// Test and bring-up aid, off by default: push the true pose (x, y, a) to the bus every 100 ms, as
    /// `sim` or the localisation would. Never on site, where `uwb` publishes the pose.
    #[arg(long)]
    pub pose_to_bus: bool,
    /// With --pose-to-bus: prefix of the pushed pose fields. Empty (default) pushes `x, y, a`;
    /// `truth_` pushes `truth_x, truth_y, truth_a`, the ground truth `ubisense-emulator --truth-prefix
    /// truth_` turns into tag records, so the pose reaches the trajectory only through `uwb`.
    #[arg(long, default_value = "")]
    pub pose_prefix: String,
    /// Bus endpoints (used only with --pose-to-bus) and logging.
    #[command(flatten)]
    pub bus: CommonArgs,
}

impl Args {
    /// The initialisation time, checked.
    pub fn init_time(&self) -> Result<Duration, String> {
        Duration::try_from_secs_f64(self.init_time)
            .map_err(|_| format!("--init-time must be seconds >= 0, got {}", self.init_time))
    }

    /// The kinematics time scale, checked.
    pub fn speed(&self) -> Result<f64, String> {
        (self.speed.is_finite() && self.speed > 0.0)
            .then_some(self.speed)
            .ok_or_else(|| format!("--speed must be > 0, got {}", self.speed))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_parse() {
        let args = Args::try_parse_from([
            "agv-emulator",
            "--host",
            "2",
            "--fault",
            "joystick",
            "--fault",
            "kill-switch",
            "--control",
            "127.0.0.1:9000",
        ])
        .expect("valid");
        assert_eq!(args.faults, vec![Fault::Joystick, Fault::KillSwitch]);
        assert!(!args.pose_to_bus);
        assert!(Args::try_parse_from(["agv-emulator", "--host", "2", "--fault", "fire"]).is_err());
        let bad =
            Args::try_parse_from(["agv-emulator", "--host", "2", "--speed", "0"]).expect("parses");
        assert!(bad.speed().is_err());
    }
}
