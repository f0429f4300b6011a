//! The `sim` binary's command line (clap derive; the doc comments are the `--help` text).

use std::time::Duration;

use clap::Parser;
use transhumus_bus::CommonArgs;
use transhumus_proto::site::{Site, SiteError};
use transhumus_proto::HostId;

use crate::service::Config;
use crate::simulator::{PoseNoise, SimError, Simulator, TimeScale};

/// Simulated AGVs and localisation system: executes the trajectory's turret targets the way the AGV
/// software does (stop, back, boost, reversal, slew limits), integrates each platform's pose from its
/// three turrets, and pushes x, y, a, vm, tm, nt, reversed, vc, tc, last_seen_agv, status and errors.
#[derive(Debug, Clone, Parser)]
#[command(name = "sim", version)]
pub struct Args {
    /// Site to simulate: a built-in name (venice-2015, mona-2017, lemon-demo) or the path of a site file.
    #[arg(long, env = "TRANSHUMUS_SITE", default_value = "venice-2015")]
    pub site: String,
    /// Hosts to simulate, comma-separated (default: every AGV of the site).
    #[arg(long, value_delimiter = ',')]
    pub hosts: Vec<HostId>,
    /// Simulated seconds per wall second (> 0) for every motion; the order watchdog stays on the wall clock.
    #[arg(long, env = "TRANSHUMUS_SPEED", default_value = "1")]
    pub speed: TimeScale,
    /// Wall-clock seconds between two steps and two pushes.
    #[arg(long, default_value = "0.1", value_parser = parse_period)]
    pub period: Duration,
    /// Seed of the pose noise generator (default: random, logged at start so the run can be replayed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Standard deviation of the noise added to the reported x and y, metres.
    #[arg(long, default_value = "0", value_parser = parse_noise)]
    pub pose_noise: f64,
    /// Bus endpoints and logging.
    #[command(flatten)]
    pub bus: CommonArgs,
}

/// Why the flags do not describe a runnable simulation.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// The site cannot be loaded.
    #[error(transparent)]
    Site(#[from] SiteError),
    /// The hosts or the noise are not usable with this site.
    #[error(transparent)]
    Sim(#[from] SimError),
}

impl Args {
    /// The simulator these flags describe, its pose noise seeded with `seed`.
    pub fn simulator(&self, seed: u64) -> Result<Simulator, SetupError> {
        let site = Site::load(&self.site)?;
        let noise = PoseNoise::new(self.pose_noise, seed)?;
        Ok(Simulator::new(&site, &self.hosts, noise)?)
    }

    /// The service loop's configuration.
    pub fn config(&self) -> Config {
        Config {
            period: self.period,
            speed: self.speed,
        }
    }
}

/// Parses `--period`: a positive number of seconds.
pub fn parse_period(text: &str) -> Result<Duration, String> {
    let seconds: f64 = text
        .trim()
        .parse()
        .map_err(|e| format!("not a number of seconds: {e}"))?;
    Duration::try_from_secs_f64(seconds)
        .ok()
        .filter(|d| !d.is_zero())
        .ok_or_else(|| format!("period must be a positive number of seconds, got {text}"))
}

/// Parses `--pose-noise`: a finite, non-negative number of metres.
pub fn parse_noise(text: &str) -> Result<f64, String> {
    text.trim()
        .parse::<f64>()
        .ok()
        .filter(|m| m.is_finite() && *m >= 0.0)
        .ok_or_else(|| format!("pose noise must be a number of metres >= 0, got {text}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &[&str]) -> Result<Args, clap::Error> {
        Args::try_parse_from(std::iter::once("sim").chain(args.iter().copied()))
    }

    #[test]
    fn flags_parse_and_build_the_simulator() {
        let args = parse(&[
            "--hosts", "2,4", "--speed", "50", "--period", "0.05", "--seed", "3",
        ])
        .expect("valid flags");
        assert_eq!(args.hosts, vec![2, 4]);
        assert_eq!(args.config().speed.factor(), 50.0);
        assert_eq!(args.config().period, Duration::from_millis(50));
        let sim = args.simulator(3).expect("venice has 2 and 4");
        assert_eq!(sim.hosts().collect::<Vec<_>>(), vec![2, 4]);
    }

    #[test]
    fn bad_flags_are_refused() {
        for bad in [
            &["--speed", "0"][..],
            &["--speed", "-1"],
            &["--period", "0"],
            &["--period", "soon"],
            &["--hosts", "two"],
            &["--pose-noise=-0.1"],
            &["--pose-noise", "NaN"],
        ] {
            assert!(parse(bad).is_err(), "{bad:?}");
        }
        let unknown = parse(&["--hosts", "9"]).expect("parses");
        assert!(matches!(
            unknown.simulator(0),
            Err(SetupError::Sim(SimError::UnknownHost { .. }))
        ));
        let nowhere = parse(&["--site", "/no/such/site.toml"]).expect("parses");
        assert!(matches!(nowhere.simulator(0), Err(SetupError::Site(_))));
    }
}
