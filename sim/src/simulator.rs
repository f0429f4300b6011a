//! Every simulated platform of a site, stepped together, and what they report.
//!
//! Pure: commands and the simulated time step go in, readings come out; the only state besides the
//! platforms is a seeded random generator for the localisation noise, so a run is reproducible.

use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use transhumus_proto::geometry::wrap_pi;
use transhumus_proto::geometry::Pose;
use transhumus_proto::site::{Motion, Site};
use transhumus_proto::wire::{Field, WireValue};
use transhumus_proto::{HostId, Patch, Timestamp};

use crate::platform::{AgvCommand, AgvStatus, Platform};

/// Why a simulator cannot be built as asked.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// A requested host is not an AGV of the site.
    #[error("host {host} is not an AGV of site {site} (its AGVs are {known:?})")]
    UnknownHost {
        /// The host asked for.
        host: HostId,
        /// The site's name.
        site: String,
        /// The site's hosts.
        known: Vec<HostId>,
    },
    /// The list of hosts to simulate is empty.
    #[error("no host to simulate")]
    NoHosts,
    /// The pose noise is not a finite, non-negative number of metres.
    #[error("pose noise must be a finite number of metres >= 0, got {0}")]
    BadNoise(f64),
    /// The time scale is not a finite number > 0.
    #[error("speed must be a finite number > 0, got `{0}`")]
    BadSpeed(String),
}

/// How many simulated seconds pass per wall-clock second (`--speed`): a finite number > 0.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
pub struct TimeScale(f64);

impl TimeScale {
    /// Real time.
    pub const REAL_TIME: TimeScale = TimeScale(1.0);

    /// A time scale; `None` unless `factor` is finite and > 0.
    pub fn new(factor: f64) -> Option<TimeScale> {
        (factor.is_finite() && factor > 0.0).then_some(TimeScale(factor))
    }

    /// The factor.
    pub fn factor(self) -> f64 {
        self.0
    }
}

impl FromStr for TimeScale {
    type Err = SimError;
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        text.trim()
            .parse::<f64>()
            .ok()
            .and_then(TimeScale::new)
            .ok_or_else(|| SimError::BadSpeed(text.to_owned()))
    }
}

impl fmt::Display for TimeScale {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// Gaussian noise added to the reported position, as a stand-in for the localisation system's error.
#[derive(Debug, Clone)]
pub struct PoseNoise {
    /// Standard deviation on x and on y, metres (0: exact pose).
    sigma: f64,
    rng: ChaCha8Rng,
}

impl PoseNoise {
    /// Noise of standard deviation `sigma` metres on each axis, drawn from a generator seeded by `seed`.
    pub fn new(sigma: f64, seed: u64) -> Result<PoseNoise, SimError> {
        if !(sigma.is_finite() && sigma >= 0.0) {
            return Err(SimError::BadNoise(sigma));
        }
        Ok(PoseNoise {
            sigma,
            rng: ChaCha8Rng::seed_from_u64(seed),
        })
    }

    /// No noise: the true pose is reported.
    pub fn none() -> PoseNoise {
        PoseNoise {
            sigma: 0.0,
            rng: ChaCha8Rng::seed_from_u64(0),
        }
    }

    /// Standard deviation on each axis, metres.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// One standard normal draw (Box–Muller; `1 - u` keeps the logarithm finite).
    fn normal(&mut self) -> f64 {
        let u1: f64 = 1.0 - self.rng.gen::<f64>();
        let u2: f64 = self.rng.gen::<f64>();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    fn perturb(&mut self, pose: Pose) -> Pose {
        if self.sigma == 0.0 {
            return pose;
        }
        let dx = self.sigma * self.normal();
        let dy = self.sigma * self.normal();
        Pose {
            x: pose.x + dx,
            y: pose.y + dy,
            heading: pose.heading,
        }
    }
}

/// What one platform reports after a step: what the AGV and the localisation system would push.
#[derive(Debug, Clone, PartialEq)]
pub struct Reading {
    /// The AGV.
    pub host: HostId,
    /// Localised pose, site frame: metres, metres, heading in radians wrapped to [-π, π); noisy when
    /// the simulator has pose noise.
    pub pose: Pose,
    /// Measured traction speed of each wheel (`vm`), mm/s, negative when rolling backwards.
    pub vm: [f64; 3],
    /// Measured orientation of each turret (`tm`), radians, platform frame, [0, 2π).
    pub tm: [f64; 3],
    /// Whole turns of each turret since power-on (`nt`).
    pub nt: [i64; 3],
    /// Which wheels drive reversed.
    pub reversed: [bool; 3],
    /// Traction speed ordered to each wheel (`vc`), mm/s.
    pub vc: [f64; 3],
    /// Orientation ordered to each turret (`tc`), radians, [0, 2π).
    pub tc: [f64; 3],
    /// The status line.
    pub status: AgvStatus,
}

impl Reading {
    /// The patch pushed for this reading, stamped `now` (`last_seen_agv`, the reporter's clock).
    pub fn to_patch(&self, now: Timestamp) -> Patch {
        self.to_patch_stamped(&now.to_wire())
    }

    /// [`Reading::to_patch`] with the stamp already in its wire form (`Timestamp::to_wire`): a
    /// caller reporting several platforms at one instant formats the time once.
    pub fn to_patch_stamped(&self, last_seen_agv: &serde_json::Value) -> Patch {
        Patch::from(self.report().as_slice()).with_json("last_seen_agv", last_seen_agv.clone())
    }

    /// Every field the platform reports, but the stamp (`last_seen_agv`), as typed fields.
    pub fn report(&self) -> Vec<Field> {
        vec![
            Field::x(self.pose.x),
            Field::y(self.pose.y),
            Field::a(self.pose.heading),
            Field::vm(self.vm),
            Field::tm(self.tm),
            Field::nt(self.nt),
            Field::reversed(self.reversed),
            Field::vc(self.vc),
            Field::tc(self.tc),
            Field::status(self.status.as_str().to_owned()),
            Field::errors("-".to_owned()),
        ]
    }

    /// The fields of [`Reading::report`] that differ (bit for bit) from `previous`, the reading of
    /// the same platform last merged; every field when there is none.
    ///
    /// Merged into a state that holds `previous`'s fields (nothing but these readings writes
    /// them), they leave the state exactly as the whole report would: a caller that needs no
    /// record of the patches (the batch without `--record`) merges less.
    pub fn report_since(&self, previous: Option<&Reading>) -> Vec<Field> {
        let Some(p) = previous else {
            return self.report();
        };
        let mut fields = Vec::with_capacity(10);
        if !same(self.pose.x, p.pose.x) {
            fields.push(Field::x(self.pose.x));
        }
        if !same(self.pose.y, p.pose.y) {
            fields.push(Field::y(self.pose.y));
        }
        if !same(self.pose.heading, p.pose.heading) {
            fields.push(Field::a(self.pose.heading));
        }
        if !same3(&self.vm, &p.vm) {
            fields.push(Field::vm(self.vm));
        }
        if !same3(&self.tm, &p.tm) {
            fields.push(Field::tm(self.tm));
        }
        if self.nt != p.nt {
            fields.push(Field::nt(self.nt));
        }
        if self.reversed != p.reversed {
            fields.push(Field::reversed(self.reversed));
        }
        if !same3(&self.vc, &p.vc) {
            fields.push(Field::vc(self.vc));
        }
        if !same3(&self.tc, &p.tc) {
            fields.push(Field::tc(self.tc));
        }
        if self.status != p.status {
            fields.push(Field::status(self.status.as_str().to_owned()));
        }
        fields
    }

    /// [`Reading::report_since`] as the patch a module would push, stamped `last_seen_agv`.
    pub fn to_patch_since(
        &self,
        previous: Option<&Reading>,
        last_seen_agv: &serde_json::Value,
    ) -> Patch {
        Patch::from(self.report_since(previous).as_slice())
            .with_json("last_seen_agv", last_seen_agv.clone())
    }
}

/// Whether two numbers are the same bit for bit.
fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits()
}

/// Whether two triples are the same bit for bit.
fn same3(a: &[f64; 3], b: &[f64; 3]) -> bool {
    a.iter().zip(b).all(|(x, y)| same(*x, *y))
}

/// All simulated platforms of one site, keyed by host.
#[derive(Debug, Clone)]
pub struct Simulator {
    motion: Motion,
    platforms: BTreeMap<HostId, Platform>,
    noise: PoseNoise,
}

impl Simulator {
    /// Platforms for `hosts` (all of the site's AGVs when empty) at their start poses.
    pub fn new(site: &Site, hosts: &[HostId], noise: PoseNoise) -> Result<Simulator, SimError> {
        let wanted = if hosts.is_empty() {
            site.hosts()
        } else {
            hosts.to_vec()
        };
        let mut platforms = BTreeMap::new();
        for host in wanted {
            let config = site.agv(host).ok_or_else(|| SimError::UnknownHost {
                host,
                site: site.name.clone(),
                known: site.hosts(),
            })?;
            platforms.insert(host, Platform::new(config));
        }
        if platforms.is_empty() {
            return Err(SimError::NoHosts);
        }
        Ok(Simulator {
            motion: site.motion.clone(),
            platforms,
            noise,
        })
    }

    /// The simulated hosts, in increasing order.
    pub fn hosts(&self) -> impl Iterator<Item = HostId> + '_ {
        self.platforms.keys().copied()
    }

    /// One platform's true state.
    pub fn platform(&self, host: HostId) -> Option<&Platform> {
        self.platforms.get(&host)
    }

    /// Every platform's true state, by host.
    pub fn platforms(&self) -> &BTreeMap<HostId, Platform> {
        &self.platforms
    }

    /// The site's motion constants the platforms obey.
    pub fn motion(&self) -> &Motion {
        &self.motion
    }

    /// Runs every platform for `dt` simulated seconds; a host missing from `commands` gets
    /// [`AgvCommand::none`] (its watchdog holds the wheels). Commands for other hosts are ignored.
    pub fn step(&mut self, commands: &BTreeMap<HostId, AgvCommand>, dt: f64) {
        let idle = AgvCommand::none();
        for (host, platform) in &mut self.platforms {
            let command = commands.get(host).unwrap_or(&idle);
            platform.advance(command, &self.motion, dt);
        }
    }

    /// What every platform reports now, in host order; draws the pose noise.
    pub fn readings(&mut self) -> Vec<Reading> {
        let mut out = Vec::with_capacity(self.platforms.len());
        for platform in self.platforms.values() {
            let true_pose = Pose {
                heading: wrap_pi(platform.pose.heading),
                ..platform.pose
            };
            out.push(Reading {
                host: platform.host,
                pose: self.noise.perturb(true_pose),
                vm: platform.speed,
                tm: platform.measured_orientation(),
                nt: platform.turns(),
                reversed: platform.reversed,
                vc: platform.ordered.speed,
                tc: platform.ordered.orientation,
                status: platform.status,
            });
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::geometry::pt;
    use transhumus_proto::kinematics::turret_targets;
    use transhumus_proto::AgvState;

    fn venice() -> Site {
        Site::load("venice-2015").expect("built-in site")
    }

    fn translation(sim: &Simulator, host: HostId) -> AgvCommand {
        let p = sim.platform(host).expect("simulated host");
        let t = turret_targets(1.0, 0.0, 0.0, &p.layout, &p.limits, [0.0; 3]);
        let mut state = AgvState::new(host);
        state.vt = t.speed;
        state.tt = t.orientation;
        AgvCommand::from_state(&state, false)
    }

    #[test]
    fn every_agv_starts_at_its_site_pose_inside_its_zone() {
        let site = venice();
        let mut sim = Simulator::new(&site, &[], PoseNoise::none()).expect("sim");
        assert_eq!(sim.hosts().collect::<Vec<_>>(), vec![2, 3, 4]);
        for reading in sim.readings() {
            let config = site.agv(reading.host).expect("site host");
            assert_eq!(reading.pose, config.start_pose());
            assert!(site
                .zone_of(config)
                .polygon
                .contains(pt(reading.pose.x, reading.pose.y)));
            assert_eq!(reading.status, AgvStatus::WaitingForOrders);
        }
    }

    #[test]
    fn hosts_subset_and_unknown_hosts() {
        let site = venice();
        let sim = Simulator::new(&site, &[3], PoseNoise::none()).expect("sim");
        assert_eq!(sim.hosts().collect::<Vec<_>>(), vec![3]);
        let err = Simulator::new(&site, &[2, 7], PoseNoise::none()).expect_err("7 unknown");
        assert!(err.to_string().contains("host 7"), "{err}");
    }

    #[test]
    fn hosts_without_command_stay_put() {
        let site = venice();
        let mut sim = Simulator::new(&site, &[2, 3], PoseNoise::none()).expect("sim");
        let commands = BTreeMap::from([(2, translation(&sim, 2))]);
        for _ in 0..100 {
            sim.step(&commands, 1.0);
        }
        let readings = sim.readings();
        assert!(readings[0].pose.x > 5.0 + 1.0, "{:?}", readings[0].pose);
        assert_eq!(readings[0].status, AgvStatus::Running);
        assert_eq!(readings[1].pose, site.agv(3).expect("3").start_pose());
        assert_eq!(readings[1].status, AgvStatus::WaitingForOrders);
    }

    #[test]
    fn seeded_noise_is_reproducible() {
        let site = venice();
        let run = |seed| {
            let mut sim =
                Simulator::new(&site, &[], PoseNoise::new(0.1, seed).expect("noise")).expect("sim");
            let commands = BTreeMap::from([(2, translation(&sim, 2))]);
            let mut poses = Vec::new();
            for _ in 0..50 {
                sim.step(&commands, 0.5);
                poses.extend(sim.readings().into_iter().map(|r| r.pose));
            }
            poses
        };
        let a = run(42);
        assert_eq!(a, run(42));
        assert_ne!(a, run(43));
        // The noise has about the requested size around the true start pose of host 4 (never moved).
        let errors: Vec<f64> = a.iter().skip(2).step_by(3).map(|p| p.x + 16.0).collect();
        let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
        assert!((0.05..0.2).contains(&rms), "rms {rms}");
        assert!(PoseNoise::new(-1.0, 0).is_err());
        assert!(PoseNoise::new(f64::NAN, 0).is_err());
    }

    #[test]
    fn patch_carries_every_reported_field() {
        let site = venice();
        let mut sim = Simulator::new(&site, &[4], PoseNoise::none()).expect("sim");
        let reading = sim.readings().remove(0);
        let patch = reading.to_patch(Timestamp::EPOCH);
        let typed = Patch::new().last_seen_agv(Timestamp::EPOCH);
        assert_eq!(patch.0["last_seen_agv"], typed.0["last_seen_agv"]);
        let mut state = AgvState::new(4);
        state.apply(&patch.0).expect("the sim's own patch is valid");
        assert_eq!((state.x, state.y), (-16.0, 5.0));
        assert_eq!(state.status, "Waiting for orders");
        assert_eq!(state.errors, "-");
        for field in [
            "x",
            "y",
            "a",
            "vm",
            "tm",
            "nt",
            "reversed",
            "vc",
            "tc",
            "last_seen_agv",
        ] {
            assert!(patch.0.contains_key(field), "{field}");
        }
    }

    #[test]
    fn a_patch_since_the_previous_reading_leaves_the_state_of_the_full_patch() {
        let site = venice();
        let mut sim = Simulator::new(&site, &[2], PoseNoise::none()).expect("sim");
        let commands = BTreeMap::from([(2, translation(&sim, 2))]);
        let (mut full, mut since) = (AgvState::new(2), AgvState::new(2));
        let mut previous: Option<Reading> = None;
        for k in 0..120 {
            if k != 60 {
                sim.step(&commands, 1.0);
            }
            let reading = sim.readings().remove(0);
            let stamp = Timestamp::EPOCH.to_wire();
            full.apply(&reading.to_patch_stamped(&stamp).0)
                .expect("full patch");
            let patch = reading.to_patch_since(previous.as_ref(), &stamp);
            if previous.is_none() {
                assert_eq!(patch, reading.to_patch_stamped(&stamp));
            }
            since.apply(&patch.0).expect("patch since");
            assert_eq!(full, since, "step {k}");
            if k == 61 {
                // A step after a pause: the pose moved again, but `errors` did not change.
                let all = reading.to_patch_stamped(&stamp).0.len();
                assert!(patch.0.len() < all, "{:?}", patch.0.keys());
                assert!(patch.0.contains_key("x") && patch.0.contains_key("last_seen_agv"));
            }
            if k == 60 {
                // Nothing moved: only the stamp.
                assert_eq!(patch.0.keys().collect::<Vec<_>>(), ["last_seen_agv"]);
            }
            previous = Some(reading);
        }
    }

    #[test]
    fn time_scale_parses_positive_numbers_only() {
        assert_eq!("100".parse::<TimeScale>().map(TimeScale::factor), Ok(100.0));
        assert_eq!(" 0.5".parse::<TimeScale>().map(TimeScale::factor), Ok(0.5));
        for bad in ["0", "-2", "inf", "NaN", "fast", ""] {
            assert!(bad.parse::<TimeScale>().is_err(), "{bad}");
        }
    }
}
