//! The `sim` binary's command line (clap derive; the doc comments are the `--help` text).

use std::time::Duration;

use clap::Parser;
use transhumus_bus::{parse_positive, CommonArgs};
use transhumus_proto::site::{Site, SiteError};
use transhumus_proto::HostId;

use crate::pianos::{PianoError, PianoWorld};
use crate::service::{Config, Sims};
use crate::simulator::{PoseNoise, SimError, Simulator, TimeScale};
use crate::visitors::{VisitorWalk, DEFAULT_VISITORS};

/// Simulated AGVs and localisation system: executes the trajectory's turret targets the way the AGV
/// software does (stop, back, boost, reversal, slew limits), integrates each platform's pose from its
/// three turrets, and pushes x, y, a, vm, tm, nt, reversed, vc, tc, last_seen_agv, status and errors.
///
/// On an offroad site (one with an `[offroad]` table, such as abattoirs-2014) it also stands in for the
/// pianos' motors and accelerometers and for the ceiling cameras: each piano executes its `wheels`
/// (eq. B-1) while `orders_at` keeps changing, walls and other pianos are solid, contacts count
/// `shocks`, and simulated visitors are pushed as the room's `visitors` ten times a second.
#[derive(Debug, Clone, Parser)]
#[command(name = "sim", version)]
pub struct Args {
    /// Site to simulate: a built-in name (venice-2015, mona-2017, lemon-demo, abattoirs-2014) or the path
    /// of a site file.
    #[arg(long, env = "TRANSHUMUS_SITE", default_value = "venice-2015")]
    pub site: String,
    /// Hosts to simulate, comma-separated: trees (AGVs) and offroad pianos (default: every AGV and every
    /// piano of the site).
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
    /// Offroad sites: number of simulated visitors walking in the room, pushed as the room's
    /// `visitors` (default 4 on offroad sites; 0 pushes none, as when another sim already does).
    #[arg(long, env = "TRANSHUMUS_SIM_VISITORS")]
    pub visitors: Option<usize>,
    /// Offroad sites: largest change of a piano wheel's speed, rad/s² (default: no limit, the wheels
    /// follow their orders at once).
    #[arg(long, value_parser = parse_positive)]
    pub wheel_accel: Option<f64>,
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
    /// The pianos cannot be simulated as asked.
    #[error(transparent)]
    Piano(#[from] PianoError),
    /// `--visitors` on a site without a room.
    #[error("--visitors {0}: site {1} has no [offroad] room to walk in")]
    NoRoom(usize, String),
}

impl Args {
    /// The simulator these flags describe, its pose noise seeded with `seed`.
    pub fn simulator(&self, seed: u64) -> Result<Simulator, SetupError> {
        let site = Site::load(&self.site)?;
        let noise = PoseNoise::new(self.pose_noise, seed)?;
        Ok(Simulator::new(&site, &self.hosts, noise)?)
    }

    /// Everything these flags ask to simulate on their site: the trees (AGVs) among `--hosts`, and on
    /// an offroad site the pianos among `--hosts` and the visitors. `--hosts` empty means every tree
    /// and every piano.
    pub fn setup(&self, seed: u64) -> Result<Sims, SetupError> {
        let site = Site::load(&self.site)?;
        let offroad = site.offroad.clone();
        let pianos = site.piano_hosts();
        if let Some(&host) = self
            .hosts
            .iter()
            .find(|h| site.agv(**h).is_none() && !pianos.contains(h))
        {
            return Err(SimError::UnknownHost {
                host,
                site: site.name.clone(),
                known: site.all_hosts(),
            }
            .into());
        }
        let trees_asked: Vec<HostId> = self
            .hosts
            .iter()
            .copied()
            .filter(|h| site.agv(*h).is_some())
            .collect();
        let pianos_asked: Vec<HostId> = self
            .hosts
            .iter()
            .copied()
            .filter(|h| pianos.contains(h))
            .collect();
        let all = self.hosts.is_empty();
        let trees = if (all && !site.hosts().is_empty()) || !trees_asked.is_empty() {
            let noise = PoseNoise::new(self.pose_noise, seed)?;
            Some(Simulator::new(&site, &trees_asked, noise)?)
        } else {
            None
        };
        let (pianos, visitors) = match &offroad {
            Some(offroad) => {
                let world = if all || !pianos_asked.is_empty() {
                    let world = PianoWorld::new(offroad, &pianos_asked)?;
                    Some(match self.wheel_accel {
                        Some(accel) => world.with_wheel_accel(accel)?,
                        None => world,
                    })
                } else {
                    None
                };
                let count = self.visitors.unwrap_or(DEFAULT_VISITORS);
                let walk = (count > 0).then(|| VisitorWalk::new(offroad, count));
                (world, walk)
            }
            None => match self.visitors {
                Some(count) if count > 0 => return Err(SetupError::NoRoom(count, site.name)),
                _ => (None, None),
            },
        };
        if trees.is_none() && pianos.is_none() && visitors.is_none() {
            return Err(SimError::NoHosts.into());
        }
        Ok(Sims {
            trees,
            pianos,
            visitors,
        })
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

    #[test]
    fn venice_has_trees_only() {
        let sims = parse(&["--hosts", "2,4"])
            .expect("valid flags")
            .setup(3)
            .expect("venice has 2 and 4");
        let trees = sims.trees.expect("trees");
        assert_eq!(trees.hosts().collect::<Vec<_>>(), vec![2, 4]);
        assert!(sims.pianos.is_none() && sims.visitors.is_none());
        let visitors = parse(&["--visitors", "3"]).expect("parses");
        assert!(matches!(visitors.setup(0), Err(SetupError::NoRoom(3, _))));
        assert!(parse(&["--visitors", "0"])
            .expect("parses")
            .setup(0)
            .is_ok());
    }

    #[test]
    fn abattoirs_has_pianos_and_visitors() {
        let sims = parse(&["--site", "abattoirs-2014"])
            .expect("valid flags")
            .setup(0)
            .expect("offroad site");
        assert!(sims.trees.is_none());
        let pianos = sims.pianos.expect("pianos");
        assert_eq!(pianos.hosts().collect::<Vec<_>>(), vec![21, 22, 23]);
        assert_eq!(sims.visitors.expect("visitors").count(), DEFAULT_VISITORS);

        let some = parse(&[
            "--site",
            "abattoirs-2014",
            "--hosts",
            "22",
            "--visitors",
            "0",
            "--wheel-accel",
            "3",
        ])
        .expect("valid flags")
        .setup(0)
        .expect("piano 22");
        assert_eq!(
            some.pianos.expect("pianos").hosts().collect::<Vec<_>>(),
            vec![22]
        );
        assert!(some.visitors.is_none());
        let unknown = parse(&["--site", "abattoirs-2014", "--hosts", "2"]).expect("parses");
        assert!(matches!(
            unknown.setup(0),
            Err(SetupError::Sim(SimError::UnknownHost { host: 2, .. }))
        ));
        for bad in [
            &["--wheel-accel", "0"][..],
            &["--wheel-accel", "inf"],
            &["--visitors", "-1"],
        ] {
            assert!(parse(bad).is_err(), "{bad:?}");
        }
    }
}
