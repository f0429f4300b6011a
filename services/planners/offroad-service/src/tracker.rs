//! Freshness on one clock: what the latest published states say about each piano, the wind and
//! the visitors, and how old each of them is on this process's own monotonic clock.
//!
//! The rule is is-up's: a timestamp field is fresh while it keeps CHANGING; it is never compared
//! with this machine's wall clock. The first value read proves nothing (it may have been left in
//! the trajectory's state by a tracker that died long ago), nor does a change back to the epoch.

use transhumus_offroad::planner::{PianoObservation, Visitor};
use transhumus_proto::footprint::polygon_clearance;
use transhumus_proto::footprint::Footprint;
use transhumus_proto::geometry::pt;
use transhumus_proto::geometry::Pose;
use transhumus_proto::room::Wind;
use transhumus_proto::site::OffroadSite;
use transhumus_proto::{HostId, Snapshot, Timestamp};
use transhumus_weather_protocol::WindSample;

/// A shock is between two pianos when their outlines are closer than this, metres; farther from
/// every other piano, the piano hit a wall (or a visitor) and no pair is made.
pub const SHOCK_PAIR_DISTANCE_M: f64 = 0.3;

/// The freshness limits, seconds of this process's clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Freshness {
    /// room.wind unchanged for longer: calm wind.
    pub wind_timeout_s: f64,
    /// room.visitors unchanged for longer: nobody.
    pub visitors_timeout_s: f64,
    /// No state at all for longer: the bus is silent, nothing is pushed.
    pub silence_s: f64,
}

impl Default for Freshness {
    fn default() -> Freshness {
        Freshness {
            wind_timeout_s: 5.0,
            visitors_timeout_s: 3.0,
            silence_s: 1.0,
        }
    }
}

/// A value and when it last changed.
#[derive(Debug, Clone)]
struct Changing<T> {
    value: Option<T>,
    changed_at_s: Option<f64>,
}

impl<T> Default for Changing<T> {
    fn default() -> Changing<T> {
        Changing {
            value: None,
            changed_at_s: None,
        }
    }
}

impl<T: PartialEq> Changing<T> {
    /// Takes in `value` read at `now_s`; a change from a previous value counts unless `ignore`.
    fn observe(&mut self, value: T, now_s: f64, ignore: bool) {
        if self.value.as_ref().is_some_and(|old| *old != value) && !ignore {
            self.changed_at_s = Some(now_s);
        }
        self.value = Some(value);
    }

    fn fresh(&self, now_s: f64, limit_s: f64) -> bool {
        self.changed_at_s.is_some_and(|t| now_s - t <= limit_s)
    }
}

#[derive(Debug, Clone)]
struct PianoTrack {
    host: HostId,
    pose: Pose,
    seen: Changing<Timestamp>,
    shocks: Option<i64>,
    shocked: bool,
    stop: bool,
    /// When a state last carried this host (a frame without it, e.g. a malformed one, proves
    /// nothing: the host is absent once no state carried it for the silence limit).
    present_at_s: Option<f64>,
}

/// What the planner reads at one step, built from the latest states.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// One observation per piano, in the site's order (pose time −∞ when never seen changing).
    pub pianos: Vec<PianoObservation>,
    /// The wind (calm when stale).
    pub wind: WindSample,
    /// Whether the wind is fresh.
    pub wind_fresh: bool,
    /// The visitors (none when stale).
    pub visitors: Vec<Visitor>,
    /// Whether the visitors are fresh.
    pub visitors_fresh: bool,
    /// Pairs of pianos that collided since the last frame.
    pub shocks: Vec<(usize, usize)>,
    /// Pianos whose counter rose with no other piano close enough (a wall, a visitor).
    pub lone_shocks: Vec<usize>,
    /// The operator's stop, per piano.
    pub stops: Vec<bool>,
    /// Whether each piano's host is in the published state at all.
    pub present: Vec<bool>,
}

/// The freshness tracker (pure: the time is passed in, seconds of a monotonic clock).
#[derive(Debug, Clone)]
pub struct Tracker {
    freshness: Freshness,
    pianos: Vec<PianoTrack>,
    wind: Changing<Timestamp>,
    wind_value: Option<Wind>,
    visitors: Changing<Timestamp>,
    visitors_value: Vec<Visitor>,
    last_state_s: Option<f64>,
}

impl Tracker {
    /// Tracks the pianos of `site` (poses start at the site's start poses until read).
    pub fn new(site: &OffroadSite, freshness: Freshness) -> Tracker {
        Tracker {
            freshness,
            pianos: site
                .pianos
                .iter()
                .map(|p| PianoTrack {
                    host: p.host,
                    pose: p.start_pose(),
                    seen: Changing::default(),
                    shocks: None,
                    shocked: false,
                    stop: false,
                    present_at_s: None,
                })
                .collect(),
            wind: Changing::default(),
            wind_value: None,
            visitors: Changing::default(),
            visitors_value: Vec::new(),
            last_state_s: None,
        }
    }

    /// Takes in one published state received at `now_s`.
    pub fn observe(&mut self, snapshot: &Snapshot, now_s: f64) {
        self.last_state_s = Some(now_s);
        for track in &mut self.pianos {
            let Some(state) = snapshot.agvs.get(&track.host) else {
                continue;
            };
            track.present_at_s = Some(now_s);
            track.pose = Pose::new(state.x, state.y, state.a);
            let stamp = state.last_seen_agv;
            track.seen.observe(stamp, now_s, stamp == Timestamp::EPOCH);
            track.stop = state.stop;
            match (track.shocks, state.shocks) {
                (Some(old), Some(new)) if new > old => track.shocked = true,
                _ => {}
            }
            // A counter that went down (a restarted piano) or appeared is a new baseline.
            track.shocks = state.shocks;
        }
        if let Some(wind) = snapshot.room.wind {
            self.wind.observe(wind.at, now_s, false);
            self.wind_value = Some(wind);
        }
        if let Some(visitors) = &snapshot.room.visitors {
            self.visitors.observe(visitors.at, now_s, false);
            self.visitors_value = visitors
                .points
                .iter()
                .map(|v| Visitor {
                    id: v.id,
                    position: pt(v.x, v.y),
                })
                .collect();
        }
    }

    /// True when no state came for longer than the silence limit (or none ever came).
    pub fn bus_silent(&self, now_s: f64) -> bool {
        self.last_state_s
            .is_none_or(|t| now_s - t > self.freshness.silence_s)
    }

    /// The planner's view of now; consumes the shocks seen since the last frame.
    pub fn frame(&mut self, now_s: f64, footprint: &Footprint) -> Frame {
        let pianos: Vec<PianoObservation> = self
            .pianos
            .iter()
            .map(|t| PianoObservation {
                pose: t.pose,
                pose_at_s: t.seen.changed_at_s.unwrap_or(f64::NEG_INFINITY),
            })
            .collect();
        let shocked: Vec<usize> = (0..self.pianos.len())
            .filter(|&i| std::mem::take(&mut self.pianos[i].shocked))
            .collect();
        let poses: Vec<Pose> = pianos.iter().map(|o| o.pose).collect();
        let (shocks, lone_shocks) = pair_shocks(&shocked, &poses, footprint);
        let wind_fresh =
            self.wind_value.is_some() && self.wind.fresh(now_s, self.freshness.wind_timeout_s);
        let wind = match (wind_fresh, self.wind_value) {
            (true, Some(w)) => WindSample {
                speed: w.speed_m_s,
                direction: w.direction_deg,
                acceleration: w.acceleration_m_s2,
            },
            _ => WindSample::default(),
        };
        let visitors_fresh = self
            .visitors
            .fresh(now_s, self.freshness.visitors_timeout_s);
        Frame {
            pianos,
            wind,
            wind_fresh,
            visitors: if visitors_fresh {
                self.visitors_value.clone()
            } else {
                Vec::new()
            },
            visitors_fresh,
            shocks,
            lone_shocks,
            stops: self.pianos.iter().map(|t| t.stop).collect(),
            present: self
                .pianos
                .iter()
                .map(|t| {
                    t.present_at_s
                        .is_some_and(|at| now_s - at <= self.freshness.silence_s)
                })
                .collect(),
        }
    }
}

/// Pairs each shocked piano with the nearest other piano when their outlines are closer than
/// [`SHOCK_PAIR_DISTANCE_M`]; returns the pairs (each once, smaller index first) and the pianos
/// left alone (they hit a wall).
pub fn pair_shocks(
    shocked: &[usize],
    poses: &[Pose],
    footprint: &Footprint,
) -> (Vec<(usize, usize)>, Vec<usize>) {
    let outlines: Vec<_> = poses.iter().map(|p| footprint.outline(p).ring).collect();
    let mut pairs = Vec::new();
    let mut alone = Vec::new();
    for &i in shocked {
        let nearest = (0..poses.len())
            .filter(|&j| j != i)
            .map(|j| (j, polygon_clearance(&outlines[i], &outlines[j])))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match nearest {
            Some((j, gap)) if gap < SHOCK_PAIR_DISTANCE_M => {
                let pair = (i.min(j), i.max(j));
                if !pairs.contains(&pair) {
                    pairs.push(pair);
                }
            }
            _ => alone.push(i),
        }
    }
    (pairs, alone)
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::room::{VisitorPoint, Visitors};
    use transhumus_proto::AgvState;

    /// 2014-06-01 10:00 plus `seconds` (< 60) on the tracker's (or sim's) clock.
    fn stamp(seconds: f64) -> Timestamp {
        Timestamp::parse(&format!("2014-06-01 10:00:{seconds:09.6}")).expect("a timestamp")
    }

    /// A state where every piano of abattoirs-2014 is at its start pose, seen at `seen`.
    fn snapshot(seen: [f64; 3], shocks: [i64; 3], stops: [bool; 3]) -> Snapshot {
        let site = OffroadSite::abattoirs_2014();
        let mut s = Snapshot::default();
        for (i, piano) in site.pianos.iter().enumerate() {
            let mut state = AgvState::new(piano.host);
            let pose = piano.start_pose();
            (state.x, state.y, state.a) = (pose.x, pose.y, pose.heading);
            state.last_seen_agv = stamp(seen[i]);
            state.shocks = Some(shocks[i]);
            state.stop = stops[i];
            s.agvs.insert(piano.host, state);
        }
        s
    }

    fn wind(at: f64, speed: f64) -> Wind {
        Wind {
            speed_m_s: speed,
            direction_deg: 90.0,
            acceleration_m_s2: 0.5,
            at: stamp(at),
        }
    }

    #[test]
    fn pose_time_is_when_last_seen_changed_on_our_clock() {
        let site = OffroadSite::abattoirs_2014();
        let footprint = Footprint::grand_piano();
        let mut tracker = Tracker::new(&site, Freshness::default());
        assert!(tracker.bus_silent(0.0));
        // Their clocks are in 2014; ours starts at 100 s: only changes count.
        tracker.observe(&snapshot([0.0, 0.0, 0.0], [0; 3], [false; 3]), 100.0);
        let frame = tracker.frame(100.0, &footprint);
        assert!(frame
            .pianos
            .iter()
            .all(|o| o.pose_at_s == f64::NEG_INFINITY));
        assert_eq!(frame.present, vec![true; 3]);
        tracker.observe(&snapshot([0.1, 0.1, 0.0], [0; 3], [false; 3]), 100.1);
        tracker.observe(&snapshot([0.2, 0.1, 0.0], [0; 3], [false; 3]), 100.2);
        let frame = tracker.frame(100.3, &footprint);
        let at: Vec<f64> = frame.pianos.iter().map(|o| o.pose_at_s).collect();
        assert_eq!(at, vec![100.2, 100.1, f64::NEG_INFINITY]);
        assert_eq!(frame.pianos[1].pose, site.pianos[1].start_pose());
        assert!(!tracker.bus_silent(101.2));
        assert!(tracker.bus_silent(101.3));
    }

    #[test]
    fn a_change_back_to_the_epoch_is_no_sign_of_life() {
        let site = OffroadSite::abattoirs_2014();
        let mut tracker = Tracker::new(&site, Freshness::default());
        tracker.observe(&snapshot([0.0; 3], [0; 3], [false; 3]), 1.0);
        let mut reset = snapshot([0.0; 3], [0; 3], [false; 3]);
        for state in reset.agvs.values_mut() {
            state.last_seen_agv = Timestamp::EPOCH;
        }
        tracker.observe(&reset, 2.0);
        let frame = tracker.frame(2.0, &Footprint::grand_piano());
        assert!(frame
            .pianos
            .iter()
            .all(|o| o.pose_at_s == f64::NEG_INFINITY));
    }

    #[test]
    fn stale_wind_is_calm_and_stale_visitors_are_gone() {
        let site = OffroadSite::abattoirs_2014();
        let footprint = Footprint::grand_piano();
        let mut tracker = Tracker::new(&site, Freshness::default());
        let mut s = snapshot([0.0; 3], [0; 3], [false; 3]);
        let visitors = |at: f64| Visitors {
            at: stamp(at),
            points: vec![VisitorPoint {
                id: 7,
                x: 10.0,
                y: 5.0,
            }],
        };
        s.room.wind = Some(wind(0.0, 4.0));
        s.room.visitors = Some(visitors(0.0));
        tracker.observe(&s, 0.0);
        let frame = tracker.frame(0.0, &footprint);
        assert!(!frame.wind_fresh, "a first reading proves nothing");
        assert_eq!(frame.wind, WindSample::default());
        assert!(frame.visitors.is_empty());
        s.room.wind = Some(wind(1.0, 4.0));
        s.room.visitors = Some(visitors(1.0));
        tracker.observe(&s, 1.0);
        let frame = tracker.frame(1.0, &footprint);
        assert!(frame.wind_fresh);
        assert_eq!(
            frame.wind,
            WindSample {
                speed: 4.0,
                direction: 90.0,
                acceleration: 0.5
            }
        );
        assert_eq!(frame.visitors.len(), 1);
        assert_eq!(frame.visitors[0].position, pt(10.0, 5.0));
        // The same readings keep coming (the wind service and the tracker died): 5 s and 3 s.
        for now in [2.0, 3.0, 3.9, 4.1, 6.0, 6.1] {
            tracker.observe(&s, now);
            let frame = tracker.frame(now, &footprint);
            assert_eq!(frame.wind_fresh, now <= 6.0, "wind at {now}");
            assert_eq!(frame.wind.speed, if now <= 6.0 { 4.0 } else { 0.0 });
            assert_eq!(frame.visitors_fresh, now <= 4.0, "visitors at {now}");
            assert_eq!(frame.visitors.is_empty(), now > 4.0);
        }
    }

    #[test]
    fn shocks_are_counted_from_increases_and_paired_with_a_close_piano() {
        let site = OffroadSite::abattoirs_2014();
        let footprint = Footprint::grand_piano();
        let mut tracker = Tracker::new(&site, Freshness::default());
        let mut s = snapshot([0.0; 3], [5, 0, 2], [false, true, false]);
        tracker.observe(&s, 0.0);
        let frame = tracker.frame(0.0, &footprint);
        assert!(
            frame.shocks.is_empty() && frame.lone_shocks.is_empty(),
            "a baseline"
        );
        assert_eq!(frame.stops, vec![false, true, false]);
        // Piano 0 is pushed against piano 1: O of 1 at 0.1 m beyond 0's bass side.
        let (x0, y0) = (10.0, 6.0);
        for (host, (x, y, a)) in [
            (21, (x0, y0, 0.0)),
            (
                22,
                (x0, y0 + 0.75 + 0.1 + 0.25, -std::f64::consts::FRAC_PI_2),
            ),
        ] {
            let state = s.agvs.get_mut(&host).expect("piano");
            (state.x, state.y, state.a) = (x, y, a);
        }
        s.agvs.get_mut(&21).expect("21").shocks = Some(6);
        s.agvs.get_mut(&22).expect("22").shocks = Some(1);
        s.agvs.get_mut(&23).expect("23").shocks = Some(3);
        tracker.observe(&s, 0.5);
        let frame = tracker.frame(0.5, &footprint);
        assert_eq!(frame.shocks, vec![(0, 1)], "both felt it: one pair");
        assert_eq!(frame.lone_shocks, vec![2], "23 hit a wall");
        assert!(tracker.frame(0.6, &footprint).shocks.is_empty(), "consumed");
        // A counter going down is a restarted piano: a new baseline, no shock.
        s.agvs.get_mut(&21).expect("21").shocks = Some(0);
        tracker.observe(&s, 1.0);
        assert!(tracker.frame(1.0, &footprint).shocks.is_empty());
    }

    #[test]
    fn a_missing_host_is_not_present() {
        let site = OffroadSite::abattoirs_2014();
        let mut tracker = Tracker::new(&site, Freshness::default());
        let mut s = snapshot([0.0; 3], [0; 3], [false; 3]);
        let full = s.clone();
        s.agvs.remove(&23);
        tracker.observe(&s, 0.0);
        let frame = tracker.frame(0.0, &Footprint::grand_piano());
        assert_eq!(frame.present, vec![true, true, false]);
        assert_eq!(frame.pianos[2].pose, site.pianos[2].start_pose());
        // Once seen, one frame without it (a malformed one) proves nothing; a second of them does.
        tracker.observe(&full, 0.1);
        tracker.observe(&s, 0.5);
        assert_eq!(
            tracker.frame(0.5, &Footprint::grand_piano()).present,
            vec![true; 3]
        );
        tracker.observe(&s, 1.2);
        assert_eq!(
            tracker.frame(1.2, &Footprint::grand_piano()).present,
            vec![true, true, false]
        );
    }
}
