//! The localisation of one tree: tag records and odometry in, a fused pose and its quality out.
//!
//! Pure: time is passed in as seconds on any monotonic clock (the service uses wall time multiplied
//! by `--speed`). Records of the tree that arrive within [`FilterConfig::window`] form one fix
//! ([`crate::fit`]); the fix updates the [`Ekf`] unless the gate refuses it; between fixes the filter
//! runs on the wheels' twist. A run of refused fixes that agree with each other for
//! [`FilterConfig::reinit_after`] seconds means the filter, not the tags, is wrong: it restarts there.

use std::collections::BTreeMap;

use nalgebra::{Matrix3, Vector3};
use transhumus_proto::geometry::Pose;
use transhumus_proto::kinematics::Twist;

use crate::ekf::Ekf;
use crate::fit::{fit_pose, FitError, TagObservation};
use transhumus_ubisense_protocol::config::{AgvTags, FilterConfig};
use transhumus_ubisense_protocol::record::Record;

/// What the tracker says about its tree at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Fused pose, site frame; `None` before the first fix.
    pub pose: Option<Pose>,
    /// Localisation quality in [0, 1]: 1 is a fresh, tight fix; 0 is lost.
    pub quality: f64,
    /// True when the pose should not be trusted (no fix yet, too uncertain, or no fix for too long).
    pub lost: bool,
    /// 1-σ position uncertainty, metres (infinite before the first fix).
    pub sigma: f64,
    /// Seconds since the last accepted fix (infinite before the first).
    pub fix_age: f64,
}

/// Counters for the logs and the bus.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TrackerStats {
    /// Fixes used by the filter.
    pub accepted: u64,
    /// Fixes refused by the gate (impossible motion).
    pub gated: u64,
    /// Tag sets refused by the fit (tags inconsistent with the platform).
    pub inconsistent: u64,
    /// Records of tags this tree does not carry (by configuration).
    pub unknown_tags: u64,
    /// Times the filter restarted on agreeing refused fixes.
    pub reinits: u64,
    /// Records, or fitted poses, outside the site's bounds plus the margin: refused.
    pub out_of_bounds: u64,
}

/// The rectangle a tree can physically be in: the site's zones' bounding box grown by
/// [`FilterConfig::bounds_margin`]. A tag record or a fitted pose outside it is refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Lowest x and y, metres, site frame.
    pub lo: (f64, f64),
    /// Highest x and y, metres, site frame.
    pub hi: (f64, f64),
}

impl Bounds {
    /// Whether `(x, y)` is inside (false for NaN).
    pub fn contains(&self, x: f64, y: f64) -> bool {
        (self.lo.0..=self.hi.0).contains(&x) && (self.lo.1..=self.hi.1).contains(&y)
    }
}

/// What happened to the latest fix, for logs.
#[derive(Debug, Clone, PartialEq)]
pub enum FixOutcome {
    /// The first fix started the filter.
    Initialised(Pose),
    /// Used by the filter.
    Accepted,
    /// Refused by the gate (squared Mahalanobis distance).
    Gated(f64),
    /// Refused by the fit.
    Inconsistent(FitError),
    /// Agreeing refused fixes restarted the filter here.
    Reinitialised(Pose),
    /// The fitted pose lies outside the site's bounds plus the margin.
    OutOfBounds(Pose),
}

/// One tree's localisation.
#[derive(Debug, Clone)]
pub struct Tracker {
    tags: AgvTags,
    filter: FilterConfig,
    ekf: Option<Ekf>,
    /// Time the filter was last brought to.
    time: Option<f64>,
    /// Latest odometry twist and when it arrived.
    odometry: Option<(Twist, f64)>,
    /// The current fix being gathered: per tag, its observation; and when the first record came.
    pending: BTreeMap<String, TagObservation>,
    pending_since: Option<f64>,
    last_accepted: Option<f64>,
    /// First refused fix of the current run of agreeing refused fixes, and when it came.
    refused_anchor: Option<(Pose, f64)>,
    /// Where the tree can be; `None` accepts any finite position.
    bounds: Option<Bounds>,
    stats: TrackerStats,
}

impl Tracker {
    /// A tracker for the tree carrying `tags`, not yet localised.
    pub fn new(tags: AgvTags, filter: FilterConfig) -> Tracker {
        Tracker {
            tags,
            filter,
            ekf: None,
            time: None,
            odometry: None,
            pending: BTreeMap::new(),
            pending_since: None,
            last_accepted: None,
            refused_anchor: None,
            bounds: None,
            stats: TrackerStats::default(),
        }
    }

    /// The same tracker refusing records and fixes outside `bounds`.
    pub fn with_bounds(mut self, bounds: Bounds) -> Tracker {
        self.bounds = Some(bounds);
        self
    }

    /// Counters so far.
    pub fn stats(&self) -> TrackerStats {
        self.stats
    }

    /// Takes one record of this tree seen at `now`. Returns false for a tag the tree does not carry
    /// (unless its layout takes lone tags: then it stands at the centre) or a position outside the
    /// bounds (both counted).
    pub fn observe(&mut self, record: &Record, now: f64) -> bool {
        let position = match self.tags.tags.iter().find(|t| t.name == record.tag) {
            Some(tag) => tag.position,
            None if self.tags.lone_tags => [0.0, 0.0],
            None => {
                self.stats.unknown_tags += 1;
                return false;
            }
        };
        if !self.inside(record.x, record.y) || !record.a.is_finite() {
            self.stats.out_of_bounds += 1;
            return false;
        }
        self.pending.insert(
            record.tag.clone(),
            TagObservation {
                platform: (position[0], position[1]),
                site: (record.x, record.y),
                heading: record.a - self.tags.angle_correction,
            },
        );
        self.pending_since.get_or_insert(now);
        true
    }

    /// Takes the wheels' twist (platform frame, m/s and rad/s) measured at `now`.
    pub fn odometry(&mut self, twist: Twist, now: f64) {
        self.odometry = Some((twist, now));
    }

    /// Brings the filter to `now`: predicts on odometry, and fuses the gathered fix when it is
    /// complete (every tag seen, or the window elapsed). Returns what happened to a fix, if one was
    /// fused, and the estimate.
    pub fn step(&mut self, now: f64) -> (Option<FixOutcome>, Estimate) {
        self.predict(now);
        let due = self.pending_since.is_some_and(|t| {
            now - t >= self.filter.window || self.pending.len() == self.tags.tags.len()
        });
        let outcome = if due { Some(self.fuse(now)) } else { None };
        (outcome, self.estimate(now))
    }

    fn predict(&mut self, now: f64) {
        let last = self.time.replace(now);
        let (Some(ekf), Some(last)) = (self.ekf.as_mut(), last) else {
            return;
        };
        let dt = now - last;
        if dt <= 0.0 {
            return;
        }
        let fresh = self
            .odometry
            .filter(|(_, t)| now - t <= self.filter.odometry_timeout);
        match fresh {
            Some((twist, _)) => {
                let [q_xy, q_a] = self.filter.odometry_noise;
                ekf.predict(&twist, dt, (q_xy, q_a));
            }
            None => {
                let [q_xy, q_a] = self.filter.blind_noise;
                ekf.predict(&Twist::default(), dt, (q_xy, q_a));
            }
        }
    }

    fn fuse(&mut self, now: f64) -> FixOutcome {
        let tags: Vec<TagObservation> = std::mem::take(&mut self.pending).into_values().collect();
        self.pending_since = None;
        let fit = match fit_pose(&tags, self.filter.max_rms) {
            Ok(fit) => fit,
            Err(e) => {
                self.stats.inconsistent += 1;
                return FixOutcome::Inconsistent(e);
            }
        };
        if !self.inside(fit.pose.x, fit.pose.y) || !fit.pose.heading.is_finite() {
            self.stats.out_of_bounds += 1;
            return FixOutcome::OutOfBounds(fit.pose);
        }
        let f = &self.filter;
        let var_xy = (f.tag_sigma.powi(2) + fit.rms.powi(2)) / fit.used as f64;
        let var_a = if fit.used >= 2 && fit.spread > 1e-6 {
            (f.tag_sigma.powi(2) + fit.rms.powi(2)) / fit.spread
        } else {
            f.heading_sigma.powi(2)
        };
        let r = Matrix3::from_diagonal(&Vector3::new(var_xy, var_xy, var_a));
        let Some(ekf) = self.ekf.as_mut() else {
            self.ekf = Some(Ekf::new(fit.pose, r));
            self.last_accepted = Some(now);
            self.stats.accepted += 1;
            return FixOutcome::Initialised(fit.pose);
        };
        match ekf.update(&fit.pose, &r, f.gate) {
            Ok(_) => {
                self.last_accepted = Some(now);
                self.refused_anchor = None;
                self.stats.accepted += 1;
                FixOutcome::Accepted
            }
            Err(gated) => {
                self.stats.gated += 1;
                let anchor = match self.refused_anchor {
                    Some((pose, since))
                        if (pose.x - fit.pose.x).hypot(pose.y - fit.pose.y) <= f.reinit_spread =>
                    {
                        (pose, since)
                    }
                    _ => (fit.pose, now),
                };
                self.refused_anchor = Some(anchor);
                if now - anchor.1 >= f.reinit_after {
                    *ekf = Ekf::new(fit.pose, r);
                    self.last_accepted = Some(now);
                    self.refused_anchor = None;
                    self.stats.reinits += 1;
                    return FixOutcome::Reinitialised(fit.pose);
                }
                FixOutcome::Gated(gated.d2)
            }
        }
    }

    fn inside(&self, x: f64, y: f64) -> bool {
        match &self.bounds {
            Some(b) => b.contains(x, y),
            None => x.is_finite() && y.is_finite(),
        }
    }

    /// The estimate at `now` (after [`Tracker::step`] brought the filter there).
    pub fn estimate(&self, now: f64) -> Estimate {
        let Some(ekf) = &self.ekf else {
            return Estimate {
                pose: None,
                quality: 0.0,
                lost: true,
                sigma: f64::INFINITY,
                fix_age: f64::INFINITY,
            };
        };
        let sigma = ekf.position_sigma();
        let fix_age = self
            .last_accepted
            .map_or(f64::INFINITY, |t| (now - t).max(0.0));
        let f = &self.filter;
        let quality = (1.0 - sigma / f.lost_sigma)
            .min(1.0 - fix_age / f.lost_after)
            .clamp(0.0, 1.0);
        Estimate {
            pose: Some(ekf.pose),
            quality,
            lost: sigma >= f.lost_sigma || fix_age >= f.lost_after,
            sigma,
            fix_age,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_ubisense_protocol::config::UwbConfig;

    fn tracker() -> Tracker {
        let config = UwbConfig::default_for(&[2]).expect("valid");
        Tracker::new(config.agv[0].clone(), config.filter)
    }

    /// The default layout of host 2 without lone tags (as a configuration file gives by default).
    fn strict_tracker() -> Tracker {
        let config = UwbConfig::default_for(&[2]).expect("valid");
        let mut tags = config.agv[0].clone();
        tags.lone_tags = false;
        Tracker::new(tags, config.filter)
    }

    /// The records the three default tags of host 2 give at `pose`, shifted by `offset`.
    fn records(tracker: &Tracker, pose: Pose, offset: (f64, f64)) -> Vec<Record> {
        tracker
            .tags
            .tags
            .iter()
            .map(|t| {
                let (s, c) = pose.heading.sin_cos();
                let [px, py] = t.position;
                Record {
                    tag: t.name.clone(),
                    host: 2,
                    x: pose.x + c * px - s * py + offset.0,
                    y: pose.y + s * px + c * py + offset.1,
                    a: pose.heading,
                    day: "d".into(),
                    hour: "h".into(),
                }
            })
            .collect()
    }

    /// Drives a tree along x at 16.5 mm/s for `seconds` at 10 Hz with odometry; `glitch(t)` shifts the
    /// tags (a NaN offset drops them). Returns the largest error of the fused pose and the tracker.
    fn drive(seconds: f64, glitch: impl Fn(f64) -> Option<(f64, f64)>) -> (f64, Tracker) {
        let mut tr = tracker();
        let v = 0.0165;
        let mut worst: f64 = 0.0;
        for k in 0..(seconds * 10.0) as usize {
            let t = k as f64 / 10.0;
            let truth = Pose {
                x: 10.0 + v * t,
                y: 5.0,
                heading: 0.3,
            };
            tr.odometry(
                Twist {
                    vx: v * 0.3f64.cos(),
                    vy: -v * 0.3f64.sin(),
                    w: 0.0,
                },
                t,
            );
            // A NaN offset is a dropout: no record at all.
            let offset = glitch(t).unwrap_or((0.0, 0.0));
            if !offset.0.is_nan() {
                for r in records(&tr, truth, offset) {
                    tr.observe(&r, t);
                }
            }
            let (_, est) = tr.step(t);
            if let Some(p) = est.pose {
                if t > 1.0 {
                    worst = worst.max((p.x - truth.x).hypot(p.y - truth.y));
                }
            }
        }
        (worst, tr)
    }

    #[test]
    fn the_first_fix_localises_and_quality_is_high() {
        let mut tr = tracker();
        assert!(tr.step(0.0).1.lost);
        let pose = Pose {
            x: 3.0,
            y: 4.0,
            heading: 1.0,
        };
        for r in records(&tr, pose, (0.0, 0.0)) {
            tr.observe(&r, 0.0);
        }
        let (outcome, est) = tr.step(0.0);
        assert!(matches!(outcome, Some(FixOutcome::Initialised(_))));
        assert!(!est.lost && est.quality > 0.8, "{est:?}");
        let p = est.pose.expect("pose");
        assert!((p.x - 3.0).abs() < 1e-9 && (p.heading - 1.0).abs() < 1e-9);
    }

    #[test]
    fn a_five_metre_glitch_for_two_seconds_barely_moves_the_pose() {
        let (worst, tr) = drive(30.0, |t| (10.0..12.0).contains(&t).then_some((5.0, 0.0)));
        assert!(worst < 0.05, "worst error {worst} m");
        assert!(tr.stats().gated >= 15, "{:?}", tr.stats());
        assert_eq!(tr.stats().reinits, 0);
    }

    #[test]
    fn an_outage_is_bridged_by_odometry_then_flagged_lost() {
        // No records from 10 s on: odometry carries the pose; after lost_after it is flagged.
        let (worst, tr) = drive(14.0, |t| (t >= 10.0).then_some((f64::NAN, f64::NAN)));
        assert!(worst < 0.05, "worst error {worst} m");
        let est = tr.estimate(14.0);
        assert!(!est.lost && est.quality > 0.0, "{est:?}");
        let (_, tr) = drive(17.0, |t| (t >= 10.0).then_some((f64::NAN, f64::NAN)));
        assert!(tr.estimate(17.0).lost);
    }

    #[test]
    fn agreeing_refused_fixes_restart_the_filter() {
        // The tree was carried 5 m away by hand: after reinit_after the filter follows the tags.
        let (_, tr) = drive(40.0, |t| (t >= 10.0).then_some((5.0, 0.0)));
        assert_eq!(tr.stats().reinits, 1);
        let est = tr.estimate(40.0);
        let p = est.pose.expect("pose");
        assert!((p.x - (10.0 + 0.0165 * 39.9 + 5.0)).abs() < 0.1, "{p:?}");
        assert!(!est.lost);
    }

    #[test]
    fn records_and_fixes_outside_the_bounds_are_refused_and_counted() {
        let bounds = Bounds {
            lo: (-2.0, -2.0),
            hi: (26.0, 17.0),
        };
        let mut tr = tracker().with_bounds(bounds);
        // Every tag 1e308 away, or at NaN: nothing is pending, nothing localises.
        for offset in [(1e308, 0.0), (0.0, f64::NAN), (-1e6, 3.0)] {
            for r in records(&tr, Pose::default(), offset) {
                assert!(!tr.observe(&r, 0.0));
            }
        }
        assert_eq!(tr.stats().out_of_bounds, 9);
        assert!(tr.step(1.0).1.pose.is_none());
        // Tags inside whose fit lands outside (a tree centred 1 m past the edge, tags within it).
        let edge = Pose {
            x: 26.3,
            y: 5.0,
            heading: 0.0,
        };
        let inside: Vec<Record> = records(&tr, edge, (0.0, 0.0))
            .into_iter()
            .filter(|r| bounds.contains(r.x, r.y))
            .collect();
        assert_eq!(inside.len(), 2, "two tags lie inside");
        for r in &inside {
            assert!(tr.observe(r, 2.0));
        }
        let (outcome, est) = tr.step(3.0);
        assert!(
            matches!(outcome, Some(FixOutcome::OutOfBounds(_))),
            "{outcome:?}"
        );
        assert!(est.pose.is_none());
        assert_eq!(tr.stats().out_of_bounds, 10);
        // A real fix inside is taken.
        for r in records(
            &tr,
            Pose {
                x: 5.0,
                y: 5.0,
                heading: 0.0,
            },
            (0.0, 0.0),
        ) {
            assert!(tr.observe(&r, 4.0));
        }
        assert!(matches!(tr.step(4.0).0, Some(FixOutcome::Initialised(_))));
    }

    #[test]
    fn the_original_lone_tag_per_tree_localises_with_its_own_heading() {
        // The 2015 set-up: one tag per tree, `tag1` on host 2, its pose the tree's.
        let mut tr = tracker();
        let pose = Pose {
            x: 4.0,
            y: -3.0,
            heading: 0.7,
        };
        let lone = Record {
            tag: "tag1".into(),
            host: 2,
            x: pose.x,
            y: pose.y,
            a: pose.heading,
            day: "d".into(),
            hour: "h".into(),
        };
        assert!(tr.observe(&lone, 0.0), "accepted by the default layout");
        // A lone tag never completes a three-tag fix: it is fused when the window elapses.
        let (outcome, estimate) = tr.step(1.0);
        assert!(
            matches!(outcome, Some(FixOutcome::Initialised(_))),
            "{outcome:?}"
        );
        let fused = estimate.pose.expect("localised");
        assert!((fused.x - pose.x).abs() < 1e-6 && (fused.y - pose.y).abs() < 1e-6);
        assert!(
            (fused.heading - pose.heading).abs() < 1e-6,
            "heading from the record"
        );
        // A layout from a file takes only its own tags unless it says otherwise.
        let mut strict = UwbConfig::default_for(&[2]).expect("valid").agv[0].clone();
        strict.lone_tags = false;
        let mut tr = Tracker::new(strict, UwbConfig::default_for(&[2]).expect("valid").filter);
        assert!(!tr.observe(&lone, 0.0));
        assert_eq!(tr.stats().unknown_tags, 1);
    }

    #[test]
    fn unknown_tags_are_counted_not_used() {
        let mut tr = strict_tracker();
        let mut r = records(&tr, Pose::default(), (0.0, 0.0)).remove(0);
        r.tag = "other-1".into();
        assert!(!tr.observe(&r, 0.0));
        assert_eq!(tr.stats().unknown_tags, 1);
        assert!(tr.step(1.0).1.lost);
    }
}
