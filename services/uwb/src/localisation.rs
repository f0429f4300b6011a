//! Every tree's [`Tracker`], fed from the feed's records and the bus's odometry, and the patches that
//! report the result. Pure: `now` (seconds) is passed in.

use std::collections::BTreeMap;

use transhumus_proto::kinematics::{body_twist, SpeedLimits, TurretLayout};
use transhumus_proto::site::Site;
use transhumus_proto::{HostId, Patch, Snapshot, Timestamp};

use crate::tracker::{Bounds, Estimate, FixOutcome, Tracker, TrackerStats};
use transhumus_ubisense_protocol::config::UwbConfig;
use transhumus_ubisense_protocol::record::Record;

/// Text of `loc_status` (and the operators' view) while the localisation is lost.
pub const LOST_TEXT: &str = "Localisation lost";

/// Which fields carry the fused pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Output {
    /// `x`, `y`, `a`: uwb is the site's localisation (the real installation).
    Pose,
    /// `loc_x`, `loc_y`, `loc_a` only, and `anomaly` untouched: uwb runs beside another source of
    /// `x, y, a` (the simulator) to be compared with it.
    Shadow,
}

/// One tree's report of a tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// The tree.
    pub host: HostId,
    /// What to push for it.
    pub patch: Patch,
    /// The estimate the patch was made from.
    pub estimate: Estimate,
    /// `Some(lost)` when the lost flag changed at this tick (or was reported for the first time).
    pub lost_changed: Option<bool>,
}

/// What was wrong with a host's odometry in a published state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum OdometryRefusal {
    /// A wheel speed or turret angle is NaN or infinite: the whole reading is refused.
    NotFinite,
    /// A wheel speed beyond the site's wheel limit (mm/s): clamped to it and used.
    Clamped {
        /// The largest |vm| received, mm/s.
        speed: f64,
        /// The site's wheel limit, mm/s.
        limit: f64,
    },
}

impl std::fmt::Display for OdometryRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            OdometryRefusal::NotFinite => write!(f, "vm or tm is not a finite number"),
            OdometryRefusal::Clamped { speed, limit } => {
                write!(
                    f,
                    "wheel speed {speed:e} mm/s clamped to the limit {limit} mm/s"
                )
            }
        }
    }
}

/// Wheel speeds (mm/s) and turret angles (rad) checked against the wheel limit (mm/s): `Err` when a
/// value is not finite, otherwise the speeds clamped to ±`limit` and whether any was.
pub fn checked_odometry(
    vm: [f64; 3],
    tm: [f64; 3],
    limit: f64,
) -> Result<([f64; 3], Option<OdometryRefusal>), OdometryRefusal> {
    if vm.iter().chain(&tm).any(|v| !v.is_finite()) {
        return Err(OdometryRefusal::NotFinite);
    }
    let speed = vm.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let clamped = (speed > limit).then_some(OdometryRefusal::Clamped { speed, limit });
    Ok((vm.map(|v| v.clamp(-limit, limit)), clamped))
}

/// Counters of what was refused for one tree, beside the tracker's.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct OdometryStats {
    /// Readings refused (not finite).
    pub refused: u64,
    /// Readings whose speeds were clamped to the wheel limit.
    pub clamped: u64,
}

#[derive(Debug, Clone)]
struct Tree {
    tracker: Tracker,
    layout: TurretLayout,
    limits: SpeedLimits,
    odometry: OdometryStats,
    last_seen_agv: Option<Timestamp>,
    lost: Option<bool>,
    outcomes: Vec<FixOutcome>,
}

/// The localisation of every configured tree.
#[derive(Debug, Clone)]
pub struct Localisation {
    trees: BTreeMap<HostId, Tree>,
    output: Output,
    /// Records for hosts that are not configured.
    pub foreign_records: u64,
}

impl Localisation {
    /// Trackers for every AGV of `config`, with the turret layout of each for odometry.
    pub fn new(
        config: &UwbConfig,
        layouts: &BTreeMap<HostId, TurretLayout>,
        output: Output,
    ) -> Localisation {
        let trees = config
            .agv
            .iter()
            .map(|agv| {
                let tree = Tree {
                    tracker: Tracker::new(agv.clone(), config.filter.clone()),
                    layout: layouts.get(&agv.host).copied().unwrap_or_default(),
                    limits: SpeedLimits::default(),
                    odometry: OdometryStats::default(),
                    last_seen_agv: None,
                    lost: None,
                    outcomes: Vec::new(),
                };
                (agv.host, tree)
            })
            .collect();
        Localisation {
            trees,
            output,
            foreign_records: 0,
        }
    }

    /// Trackers for every AGV of `config` on `site`: each tree's turret layout and wheel limit, and
    /// the site's bounds (its zones' bounding box grown by `filter.bounds_margin`) outside which
    /// records and fixes are refused.
    pub fn for_site(config: &UwbConfig, site: &Site, output: Output) -> Localisation {
        let layouts = site.agvs.iter().map(|a| (a.host, a.turrets)).collect();
        let mut localisation = Localisation::new(config, &layouts, output);
        let bounds = site_bounds(site, config.filter.bounds_margin);
        for (host, tree) in &mut localisation.trees {
            if let Some(agv) = site.agv(*host) {
                tree.limits = agv.limits;
            }
            if let Some(bounds) = bounds {
                tree.tracker = tree.tracker.clone().with_bounds(bounds);
            }
        }
        localisation
    }

    /// The configured hosts.
    pub fn hosts(&self) -> impl Iterator<Item = HostId> + '_ {
        self.trees.keys().copied()
    }

    /// Takes a record of the feed seen at `now`; false when its host or tag is not configured.
    pub fn record(&mut self, record: &Record, now: f64) -> bool {
        match self.trees.get_mut(&record.host) {
            Some(tree) => tree.tracker.observe(record, now),
            None => {
                self.foreign_records += 1;
                false
            }
        }
    }

    /// Takes the odometry of a published state received at `now`: a host's `vm`/`tm` are used only
    /// when its `last_seen_agv` changed (so a dead AGV driver's last speeds are not integrated forever),
    /// never when a value is not finite, and with the wheel speeds clamped to the site's limit.
    /// Returns what was refused or clamped, per host (counted in [`Localisation::odometry_stats`]).
    pub fn snapshot(&mut self, snapshot: &Snapshot, now: f64) -> Vec<(HostId, OdometryRefusal)> {
        let mut refusals = Vec::new();
        for (host, tree) in &mut self.trees {
            let Some(state) = snapshot.agvs.get(host) else {
                continue;
            };
            if state.last_seen_agv == Timestamp::EPOCH
                || tree.last_seen_agv == Some(state.last_seen_agv)
            {
                continue;
            }
            tree.last_seen_agv = Some(state.last_seen_agv);
            let vm = match checked_odometry(state.vm, state.tm, tree.limits.wheel) {
                Ok((vm, clamped)) => {
                    if let Some(c) = clamped {
                        tree.odometry.clamped += 1;
                        refusals.push((*host, c));
                    }
                    vm
                }
                Err(refused) => {
                    tree.odometry.refused += 1;
                    refusals.push((*host, refused));
                    continue;
                }
            };
            tree.tracker
                .odometry(body_twist(vm, state.tm, &tree.layout), now);
        }
        refusals
    }

    /// Odometry counters of `host`.
    pub fn odometry_stats(&self, host: HostId) -> Option<OdometryStats> {
        self.trees.get(&host).map(|t| t.odometry)
    }

    /// Steps every tracker to `now` and returns one report per tree.
    pub fn tick(&mut self, now: f64) -> Vec<Report> {
        let output = self.output;
        self.trees
            .iter_mut()
            .map(|(host, tree)| {
                let (outcome, estimate) = tree.tracker.step(now);
                tree.outcomes.extend(outcome);
                let lost_changed = (tree.lost != Some(estimate.lost)).then_some(estimate.lost);
                tree.lost = Some(estimate.lost);
                let mut patch = patch(&estimate, &tree.tracker.stats(), output, lost_changed);
                patch.set_field("loc_odometry_refused", tree.odometry.refused as i64);
                patch.set_field("loc_odometry_clamped", tree.odometry.clamped as i64);
                Report {
                    host: *host,
                    patch,
                    estimate,
                    lost_changed,
                }
            })
            .collect()
    }

    /// Takes what happened to the fixes of `host` since the last call (for logs).
    pub fn take_outcomes(&mut self, host: HostId) -> Vec<FixOutcome> {
        self.trees
            .get_mut(&host)
            .map(|t| std::mem::take(&mut t.outcomes))
            .unwrap_or_default()
    }

    /// Counters of `host`'s tracker.
    pub fn stats(&self, host: HostId) -> Option<TrackerStats> {
        self.trees.get(&host).map(|t| t.tracker.stats())
    }
}

/// The bounding box of the site's zones grown by `margin` metres; `None` for a site without zones.
pub fn site_bounds(site: &Site, margin: f64) -> Option<Bounds> {
    let mut boxes = site.zones.iter().map(|z| z.polygon.bounds());
    let (lo, hi) = boxes.next()?;
    let (mut lo, mut hi) = ((lo.x, lo.y), (hi.x, hi.y));
    for (l, h) in boxes {
        lo = (lo.0.min(l.x), lo.1.min(l.y));
        hi = (hi.0.max(h.x), hi.1.max(h.y));
    }
    Some(Bounds {
        lo: (lo.0 - margin, lo.1 - margin),
        hi: (hi.0 + margin, hi.1 + margin),
    })
}

/// The patch reporting `estimate`.
///
/// Always: `loc_quality`, `loc_lost`, `loc_status`, `loc_accepted`, `loc_rejected`,
/// `loc_out_of_bounds` (records and fixes refused as outside the site), and `loc_sigma` /
/// `loc_fix_age` once localised. The pose goes to `x, y, a` ([`Output::Pose`]) or `loc_x, loc_y, loc_a`
/// ([`Output::Shadow`]) once there is one. With [`Output::Pose`], `anomaly` is set when the
/// localisation becomes lost and cleared when it recovers (only on those changes, since other modules
/// write it too).
pub fn patch(
    estimate: &Estimate,
    stats: &TrackerStats,
    output: Output,
    lost_changed: Option<bool>,
) -> Patch {
    let mut patch = Patch::new()
        .with_field("loc_quality", estimate.quality)
        .with_field("loc_lost", estimate.lost)
        .with_field(
            "loc_status",
            if estimate.lost {
                LOST_TEXT.to_owned()
            } else {
                "Localisation OK".to_owned()
            },
        )
        .with_field("loc_accepted", stats.accepted as i64)
        .with_field("loc_rejected", (stats.gated + stats.inconsistent) as i64)
        .with_field("loc_out_of_bounds", stats.out_of_bounds as i64);
    if estimate.sigma.is_finite() {
        patch.set_field("loc_sigma", estimate.sigma);
    }
    if estimate.fix_age.is_finite() {
        patch.set_field("loc_fix_age", estimate.fix_age);
    }
    if let Some(pose) = estimate.pose {
        let names = match output {
            Output::Pose => ["x", "y", "a"],
            Output::Shadow => ["loc_x", "loc_y", "loc_a"],
        };
        patch.set_field(names[0], pose.x);
        patch.set_field(names[1], pose.y);
        patch.set_field(names[2], pose.heading);
    }
    if let (Output::Pose, Some(lost)) = (output, lost_changed) {
        patch = patch.anomaly(lost);
    }
    patch
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::AgvState;
    use transhumus_ubisense_protocol::record::encode_record;
    use transhumus_ubisense_protocol::record::RecordParser;

    fn localisation(output: Output) -> Localisation {
        let config = UwbConfig::default_for(&[2, 3]).expect("valid");
        Localisation::new(&config, &BTreeMap::new(), output)
    }

    #[test]
    fn records_become_a_pose_patch_and_lost_flips_anomaly() {
        let mut loc = localisation(Output::Pose);
        let first = loc.tick(0.0);
        assert_eq!(first.len(), 2);
        assert_eq!(first[0].lost_changed, Some(true));
        assert_eq!(first[0].patch.0["anomaly"], true);
        assert!(!first[0].patch.0.contains_key("x"));
        let mut parser = RecordParser::new();
        let bytes: Vec<u8> = [
            ("tag1-1", 1.9, 2.0),
            ("tag2-1", 0.55, 2.779),
            ("tag3-1", 0.55, 1.221),
        ]
        .iter()
        .flat_map(|(t, x, y)| encode_record(t, *x, *y, 0.0, "d", "h"))
        .collect();
        for r in parser.push(&bytes) {
            assert!(loc.record(&r, 0.1));
        }
        let reports = loc.tick(0.1);
        let r2 = &reports[0];
        assert_eq!(r2.lost_changed, Some(false));
        assert_eq!(r2.patch.0["anomaly"], false);
        assert!((r2.patch.0["x"].as_f64().unwrap_or(0.0) - 1.0).abs() < 0.01);
        assert_eq!(r2.patch.0["loc_lost"], false);
        // Host 3 saw nothing: still lost, no change reported.
        assert_eq!(reports[1].lost_changed, None);
        assert!(!reports[1].patch.0.contains_key("anomaly"));
        assert!(matches!(
            loc.take_outcomes(2)[..],
            [FixOutcome::Initialised(_)]
        ));
    }

    #[test]
    fn shadow_mode_writes_its_own_fields_only() {
        let mut loc = localisation(Output::Shadow);
        let reports = loc.tick(0.0);
        assert!(!reports[0].patch.0.contains_key("anomaly"));
        let r = Record {
            tag: "tag1-1".into(),
            host: 2,
            x: 1.0,
            y: 1.0,
            a: 0.0,
            day: String::new(),
            hour: String::new(),
        };
        loc.record(&r, 0.0);
        let reports = loc.tick(1.0);
        assert!(reports[0].patch.0.contains_key("loc_x"));
        assert!(!reports[0].patch.0.contains_key("x"));
    }

    #[test]
    fn absurd_odometry_is_refused_or_clamped_and_counted() {
        let site = Site::load("venice-2015").expect("site");
        let config = UwbConfig::default_for(&[2]).expect("valid");
        let mut loc = Localisation::for_site(&config, &site, Output::Pose);
        let limit = site.agv(2).expect("host 2").limits.wheel;
        let mut send = |vm: [f64; 3], tm: [f64; 3], at: i64| {
            let mut state = AgvState::new(2);
            state.vm = vm;
            state.tm = tm;
            state.last_seen_agv =
                Timestamp::parse(&format!("2026-01-01 00:00:{at:02}")).expect("timestamp");
            let snapshot = Snapshot {
                agvs: BTreeMap::from([(2, state)]),
                ..Snapshot::default()
            };
            loc.snapshot(&snapshot, at as f64)
        };
        assert_eq!(
            send([1.7e308, 0.0, -1.7e308], [0.0; 3], 1),
            vec![(
                2,
                OdometryRefusal::Clamped {
                    speed: 1.7e308,
                    limit
                }
            )]
        );
        assert_eq!(
            send([f64::NAN, 0.0, 0.0], [0.0; 3], 2),
            vec![(2, OdometryRefusal::NotFinite)]
        );
        assert_eq!(
            send([1.0; 3], [f64::INFINITY, 0.0, 0.0], 3),
            vec![(2, OdometryRefusal::NotFinite)]
        );
        assert!(send([limit; 3], [0.5; 3], 4).is_empty());
        assert_eq!(
            loc.odometry_stats(2),
            Some(OdometryStats {
                refused: 2,
                clamped: 1
            })
        );
        let report = &loc.tick(5.0)[0];
        assert_eq!(report.patch.0["loc_odometry_refused"], 2);
        assert_eq!(report.patch.0["loc_odometry_clamped"], 1);
        assert_eq!(report.patch.0["loc_out_of_bounds"], 0);
        let (vm, _) = checked_odometry([-1e308, 5.0, 0.0], [0.0; 3], 33.3).expect("finite");
        assert_eq!(vm, [-33.3, 5.0, 0.0]);
    }

    #[test]
    fn the_site_bounds_cover_every_zone_plus_the_margin() {
        let site = Site::load("venice-2015").expect("site");
        let b = site_bounds(&site, 2.0).expect("zones");
        assert_eq!(b.lo, (-22.0, -2.0));
        assert_eq!(b.hi, (26.0, 17.0));
        assert!(b.contains(12.0, 9.0) && !b.contains(30.0, 5.0) && !b.contains(f64::NAN, 0.0));
    }

    #[test]
    fn odometry_is_taken_only_when_the_agv_reported_again() {
        let mut loc = localisation(Output::Pose);
        let mut state = AgvState::new(2);
        state.vm = [10.0; 3];
        state.last_seen_agv = Timestamp::now_local();
        let snapshot = Snapshot {
            trajectory: "t".into(),
            agvs: BTreeMap::from([(2, state)]),
            ..Snapshot::default()
        };
        loc.snapshot(&snapshot, 0.0);
        let seen = loc.trees[&2].last_seen_agv;
        assert!(seen.is_some());
        let foreign = Record {
            tag: "tag1-8".into(),
            host: 9,
            x: 0.0,
            y: 0.0,
            a: 0.0,
            day: String::new(),
            hour: String::new(),
        };
        assert!(!loc.record(&foreign, 0.0));
        assert_eq!(loc.foreign_records, 1);
    }
}
