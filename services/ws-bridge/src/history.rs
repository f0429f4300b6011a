//! The bounded recent history a newly opened page draws at once: decimated poses and probe values.
//!
//! Pure: time is passed in (seconds since the Unix epoch, bridge clock). One ring buffer per AGV; a
//! point is kept when the tree moved [`Decimation::min_distance`] since the last kept point (but not more
//! often than [`Decimation::min_interval`]), or when [`Decimation::max_interval`] passed (so the sap-flow
//! chart has points while the tree waits). Points older than the horizon are dropped, and each buffer
//! holds at most [`Decimation::max_points`].
//!
//! Wheel positions are not stored: the page computes them from the pose and the turret layout of the
//! site message, exactly as for live states.

use std::collections::{BTreeMap, VecDeque};

use serde_json::{json, Value};
use transhumus_proto::wire::{AgvState, HostId};

/// How the history is thinned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decimation {
    /// Oldest point kept, seconds before now.
    pub horizon: f64,
    /// Distance moved that earns a new point, metres.
    pub min_distance: f64,
    /// Never two points closer in time than this, seconds.
    pub min_interval: f64,
    /// A point at least this often even when still, seconds.
    pub max_interval: f64,
    /// Hard cap per AGV (memory bound whatever the rates).
    pub max_points: usize,
}

impl Decimation {
    /// The defaults for a horizon of `hours`: 5 cm or 2 s, at most one point per 0.2 s.
    pub fn for_hours(hours: f64) -> Decimation {
        let horizon = hours.max(0.0) * 3600.0;
        Decimation {
            horizon,
            min_distance: 0.05,
            min_interval: 0.2,
            max_interval: 2.0,
            // Enough for the horizon at one point per max_interval, plus headroom for motion.
            max_points: ((horizon / 2.0) as usize).clamp(100, 200_000),
        }
    }
}

/// One kept point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HistoryPoint {
    /// Seconds since the Unix epoch, bridge clock.
    pub t: f64,
    /// Platform centre, metres, site frame.
    pub x: f64,
    /// Platform centre, metres, site frame.
    pub y: f64,
    /// Heading, radians.
    pub a: f64,
    /// Raw Granier probe values.
    pub granier: [f64; 3],
    /// Normalised probe values, [0, 1].
    pub gm: [f64; 3],
}

impl HistoryPoint {
    /// The point of a state at time `t`.
    pub fn of(state: &AgvState, t: f64) -> HistoryPoint {
        HistoryPoint {
            t,
            x: state.x,
            y: state.y,
            a: state.a,
            granier: state.granier,
            gm: state.gm,
        }
    }

    /// Compact JSON: `[t, x, y, a, g1, g2, g3, gm1, gm2, gm3]`, rounded (mm, mrad, ms).
    pub fn to_json(&self) -> Value {
        let r = |v: f64, k: f64| (v * k).round() / k;
        json!([
            r(self.t, 1e3),
            r(self.x, 1e3),
            r(self.y, 1e3),
            r(self.a, 1e3),
            r(self.granier[0], 1e4),
            r(self.granier[1], 1e4),
            r(self.granier[2], 1e4),
            r(self.gm[0], 1e4),
            r(self.gm[1], 1e4),
            r(self.gm[2], 1e4),
        ])
    }
}

/// Ring buffers of recent points, one per AGV.
#[derive(Debug, Clone)]
pub struct History {
    decimation: Decimation,
    agvs: BTreeMap<HostId, VecDeque<HistoryPoint>>,
}

impl History {
    /// An empty history.
    pub fn new(decimation: Decimation) -> History {
        History {
            decimation,
            agvs: BTreeMap::new(),
        }
    }

    /// The thinning rules.
    pub fn decimation(&self) -> Decimation {
        self.decimation
    }

    /// Offers a state seen at `now`; returns whether a point was kept.
    pub fn record(&mut self, state: &AgvState, now: f64) -> bool {
        let d = self.decimation;
        let buffer = self.agvs.entry(state.host).or_default();
        while buffer.front().is_some_and(|p| p.t < now - d.horizon) {
            buffer.pop_front();
        }
        let keep = match buffer.back() {
            None => true,
            Some(last) => {
                let dt = now - last.t;
                let moved = (state.x - last.x).hypot(state.y - last.y);
                dt >= d.max_interval || (dt >= d.min_interval && moved >= d.min_distance)
            }
        };
        if !(keep && state.x.is_finite() && state.y.is_finite()) {
            return false;
        }
        buffer.push_back(HistoryPoint::of(state, now));
        while buffer.len() > d.max_points {
            buffer.pop_front();
        }
        true
    }

    /// The kept points of one AGV, oldest first.
    pub fn points(&self, host: HostId) -> impl Iterator<Item = &HistoryPoint> + '_ {
        self.agvs.get(&host).into_iter().flatten()
    }

    /// Number of kept points of one AGV.
    pub fn len(&self, host: HostId) -> usize {
        self.agvs.get(&host).map_or(0, VecDeque::len)
    }

    /// Whether no point is kept at all.
    pub fn is_empty(&self) -> bool {
        self.agvs.values().all(VecDeque::is_empty)
    }

    /// The `{"type":"history"}` message sent on connect.
    pub fn message(&self) -> Value {
        let agvs: serde_json::Map<String, Value> = self
            .agvs
            .iter()
            .map(|(host, points)| {
                (
                    host.to_string(),
                    Value::Array(points.iter().map(HistoryPoint::to_json).collect()),
                )
            })
            .collect();
        json!({
            "type": "history",
            "hours": self.decimation.horizon / 3600.0,
            "columns": ["t", "x", "y", "a", "granier1", "granier2", "granier3", "gm1", "gm2", "gm3"],
            "agvs": agvs,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(host: HostId, x: f64, y: f64) -> AgvState {
        let mut s = AgvState::new(host);
        s.x = x;
        s.y = y;
        s
    }

    #[test]
    fn keeps_points_on_motion_or_time_only() {
        let mut h = History::new(Decimation::for_hours(4.0));
        assert!(h.record(&at(2, 0.0, 0.0), 100.0));
        // Too soon and not far: dropped.
        assert!(!h.record(&at(2, 0.01, 0.0), 100.5));
        // Far enough but within the minimum interval: dropped.
        assert!(!h.record(&at(2, 1.0, 0.0), 100.1));
        // Far enough and late enough: kept.
        assert!(h.record(&at(2, 0.06, 0.0), 100.5));
        // Still, but max_interval passed: kept.
        assert!(h.record(&at(2, 0.06, 0.0), 102.5));
        assert_eq!(h.len(2), 3);
        assert_eq!(h.len(3), 0);
    }

    #[test]
    fn drops_points_beyond_the_horizon_and_the_cap() {
        let mut d = Decimation::for_hours(1.0);
        d.max_points = 1000;
        let mut h = History::new(d);
        // Five simulated hours, one point per 2 s.
        let mut t = 0.0;
        while t < 5.0 * 3600.0 {
            h.record(&at(4, t / 100.0, 0.0), t);
            t += 2.0;
        }
        assert!(h.len(4) <= 1000);
        let oldest = h.points(4).next().expect("points").t;
        assert!(oldest >= t - 2.0 - 3600.0, "oldest {oldest}");
        let mut d = Decimation::for_hours(1.0);
        d.max_points = 10;
        let mut h = History::new(d);
        for k in 0..100 {
            h.record(&at(3, f64::from(k), 0.0), f64::from(k) * 3.0);
        }
        assert_eq!(h.len(3), 10);
        assert_eq!(h.points(3).next().expect("first").x, 90.0);
    }

    #[test]
    fn message_is_compact_and_rounded() {
        let mut h = History::new(Decimation::for_hours(4.0));
        let mut s = at(2, 1.23456, -2.0);
        s.granier = [5.0, 6.0, 7.0];
        h.record(&s, 1000.0);
        let m = h.message();
        assert_eq!(m["type"], "history");
        assert_eq!(m["hours"], 4.0);
        let p = &m["agvs"]["2"][0];
        assert_eq!(p[0], 1000.0);
        assert_eq!(p[1], 1.235);
        assert_eq!(p[4], 5.0);
        assert_eq!(p[7], 0.5);
        assert!(!h.is_empty());
    }

    #[test]
    fn non_finite_poses_are_not_kept() {
        let mut h = History::new(Decimation::for_hours(4.0));
        assert!(!h.record(&at(2, f64::NAN, 0.0), 0.0));
        assert!(h.is_empty());
    }
}
