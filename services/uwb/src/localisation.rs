//! Every tree's [`Tracker`], fed from the feed's records and the bus's odometry, and the patches that
//! report the result. Pure: `now` (seconds) is passed in.

use std::collections::BTreeMap;

use transhumus_proto::kinematics::{body_twist, TurretLayout};
use transhumus_proto::{HostId, Patch, Snapshot, Timestamp};

use crate::config::UwbConfig;
use crate::record::Record;
use crate::tracker::{Estimate, FixOutcome, Tracker, TrackerStats};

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

#[derive(Debug, Clone)]
struct Tree {
    tracker: Tracker,
    layout: TurretLayout,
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
    /// when its `last_seen_agv` changed (so a dead AGV driver's last speeds are not integrated forever).
    pub fn snapshot(&mut self, snapshot: &Snapshot, now: f64) {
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
            tree.tracker
                .odometry(body_twist(state.vm, state.tm, &tree.layout), now);
        }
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
                Report {
                    host: *host,
                    patch: patch(&estimate, &tree.tracker.stats(), output, lost_changed),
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

/// The patch reporting `estimate`.
///
/// Always: `loc_quality`, `loc_lost`, `loc_status`, `loc_accepted`, `loc_rejected`, and `loc_sigma` /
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
        .with("loc_quality", estimate.quality)
        .with("loc_lost", estimate.lost)
        .with(
            "loc_status",
            if estimate.lost {
                LOST_TEXT.to_owned()
            } else {
                "Localisation OK".to_owned()
            },
        )
        .with("loc_accepted", stats.accepted as i64)
        .with("loc_rejected", (stats.gated + stats.inconsistent) as i64);
    if estimate.sigma.is_finite() {
        patch.set("loc_sigma", estimate.sigma);
    }
    if estimate.fix_age.is_finite() {
        patch.set("loc_fix_age", estimate.fix_age);
    }
    if let Some(pose) = estimate.pose {
        let names = match output {
            Output::Pose => ["x", "y", "a"],
            Output::Shadow => ["loc_x", "loc_y", "loc_a"],
        };
        patch.set(names[0], pose.x);
        patch.set(names[1], pose.y);
        patch.set(names[2], pose.a);
    }
    if let (Output::Pose, Some(lost)) = (output, lost_changed) {
        patch.set("anomaly", lost);
    }
    patch
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::encode_record;
    use crate::record::RecordParser;
    use transhumus_proto::AgvState;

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
