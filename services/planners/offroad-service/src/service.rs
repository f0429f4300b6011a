//! The service's pure core: published states in, patches out, one planner step per tick.
//! No socket, no clock: `now_s` (seconds of a monotonic clock) and the wall-clock stamp `at` are
//! passed in, so the whole behaviour is unit-tested.

use std::fmt;

use transhumus_offroad::planner::{Planner, PlannerInput, Restraint};
use transhumus_proto::footprint::Ring;
use transhumus_proto::site::OffroadSite;
use transhumus_proto::{HostId, Patch, Snapshot, Timestamp};

use crate::orders::{apply_stops, order_patch};
use crate::tracker::{Freshness, Tracker};
use crate::view::{view_patch, Grid, MAX_VIEW_BYTES};

/// A piano stops its wheels when `orders_at` has not changed for this long, seconds (the wire
/// contract): the planner's period must be shorter.
pub const ORDERS_TIMEOUT_S: f64 = 1.0;

/// How the service runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    /// Seconds between planner steps (the safety layer's horizon).
    pub period_s: f64,
    /// Seconds between two room views.
    pub view_period_s: f64,
    /// Cell size of the heat maps, metres.
    pub field_step_m: f64,
    /// Freshness limits.
    pub freshness: Freshness,
    /// Whether to push the `status` line with the orders.
    pub status: bool,
}

impl Default for Config {
    fn default() -> Config {
        Config {
            period_s: 0.5,
            view_period_s: 1.0,
            field_step_m: 1.0,
            freshness: Freshness::default(),
            status: false,
        }
    }
}

/// Something worth a log line, reported once when it starts and once when it ends.
#[derive(Debug, Clone, PartialEq)]
pub enum Note {
    /// No state from the trajectory: nothing is pushed.
    BusSilent,
    /// States come again.
    BusBack,
    /// The wind reading stopped changing (or never came): calm wind.
    WindStale,
    /// Wind readings come again.
    WindBack,
    /// The visitors stopped changing: none.
    VisitorsStale,
    /// Visitors come again.
    VisitorsBack,
    /// A piano's pose stopped changing (or never came): it is stopped.
    PoseStale(HostId),
    /// A piano's pose changes again.
    PoseBack(HostId),
    /// A piano of the site is not in the published state (the trajectory runs another site?).
    Absent(HostId),
    /// A piano is in the published state again.
    Present(HostId),
    /// Two pianos collided.
    Shock(HostId, HostId),
    /// A piano felt a shock with no other piano close by (a wall, a visitor).
    LoneShock(HostId),
    /// The view was too large to push (bytes).
    ViewTooLarge(usize),
}

impl Note {
    /// Whether the note is a warning (else information).
    pub fn is_warning(&self) -> bool {
        matches!(
            self,
            Note::BusSilent
                | Note::WindStale
                | Note::VisitorsStale
                | Note::PoseStale(_)
                | Note::Absent(_)
                | Note::ViewTooLarge(_)
        )
    }
}

impl fmt::Display for Note {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Note::BusSilent => write!(
                f,
                "no state from the trajectory: pushing nothing (the pianos stop on their own)"
            ),
            Note::BusBack => write!(f, "states from the trajectory again: planning"),
            Note::WindStale => write!(
                f,
                "no fresh wind reading (room.wind.at unchanged): calm wind, speed 0"
            ),
            Note::WindBack => write!(f, "fresh wind readings again"),
            Note::VisitorsStale => write!(
                f,
                "no fresh visitors (room.visitors.at unchanged): planning without visitors"
            ),
            Note::VisitorsBack => write!(f, "fresh visitors again"),
            Note::PoseStale(host) => write!(
                f,
                "piano {host}: no fresh pose (last_seen_agv unchanged): stopped"
            ),
            Note::PoseBack(host) => write!(f, "piano {host}: fresh poses again"),
            Note::Absent(host) => write!(
                f,
                "piano {host} is not in the published state: no order pushed"
            ),
            Note::Present(host) => write!(f, "piano {host} is in the published state again"),
            Note::Shock(a, b) => write!(f, "shock between pianos {a} and {b}: they repel"),
            Note::LoneShock(host) => write!(
                f,
                "piano {host} felt a shock with no piano close by (a wall?)"
            ),
            Note::ViewTooLarge(bytes) => write!(
                f,
                "the room view is {bytes} bytes, more than {MAX_VIEW_BYTES}: not pushed (use a larger --field-step)"
            ),
        }
    }
}

/// What one tick asks to push.
#[derive(Debug, Clone, Default)]
pub struct Tick {
    /// One patch per piano present in the published state.
    pub pianos: Vec<(HostId, Patch)>,
    /// The room patch carrying the view, when one is due.
    pub view: Option<Patch>,
    /// Log lines.
    pub notes: Vec<Note>,
}

/// Reports `value` once per change.
#[derive(Debug, Clone, Default)]
struct Latch(Option<bool>);

impl Latch {
    fn changed(&mut self, value: bool) -> bool {
        self.0.replace(value) != Some(value)
    }
}

/// The planner with its freshness tracker and view schedule.
#[derive(Debug, Clone)]
pub struct Service {
    planner: Planner,
    tracker: Tracker,
    config: Config,
    grid: Grid,
    room: Ring,
    next_view_s: Option<f64>,
    silent: Latch,
    wind: Latch,
    visitors: Latch,
    poses: Vec<Latch>,
    present: Vec<Latch>,
}

impl Service {
    /// A service for `site`; `Err` when the heat-map grid would be too large.
    pub fn new(site: OffroadSite, config: Config) -> Result<Service, String> {
        if !(config.period_s > 0.0 && config.period_s < ORDERS_TIMEOUT_S) {
            return Err(format!(
                "a planner period of {} s is too long: a piano stops when orders_at has not changed for {ORDERS_TIMEOUT_S} s (use --period below 1 s)",
                config.period_s
            ));
        }
        let room = Ring::from(&site.room);
        let grid = Grid::over(&room, config.field_step_m)?;
        let n = site.pianos.len();
        Ok(Service {
            tracker: Tracker::new(&site, config.freshness),
            planner: Planner::new(site),
            config,
            grid,
            room,
            next_view_s: None,
            silent: Latch::default(),
            wind: Latch::default(),
            visitors: Latch::default(),
            poses: vec![Latch::default(); n],
            present: vec![Latch::default(); n],
        })
    }

    /// The planner.
    pub fn planner(&self) -> &Planner {
        &self.planner
    }

    /// The pianos' hosts, in the site's order.
    pub fn hosts(&self) -> Vec<HostId> {
        self.planner.site().pianos.iter().map(|p| p.host).collect()
    }

    /// Takes in a published state received at `now_s`.
    pub fn observe(&mut self, snapshot: &Snapshot, now_s: f64) {
        self.tracker.observe(snapshot, now_s);
    }

    /// One planner step at `now_s`, orders stamped `at`. Pushes nothing while the bus is silent.
    pub fn tick(&mut self, now_s: f64, at: Timestamp) -> Tick {
        let mut tick = Tick::default();
        let silent = self.tracker.bus_silent(now_s);
        if self.silent.changed(silent) {
            // A bus that talks from the start is the normal case: only a return is reported.
            if silent {
                tick.notes.push(Note::BusSilent);
            } else if self.next_view_s.is_some() {
                tick.notes.push(Note::BusBack);
            }
        }
        if silent {
            return tick;
        }
        let frame = self.tracker.frame(now_s, self.planner.footprint());
        let hosts = self.hosts();
        if self.wind.changed(frame.wind_fresh) {
            tick.notes.push(if frame.wind_fresh {
                Note::WindBack
            } else {
                Note::WindStale
            });
        }
        if self.visitors.changed(frame.visitors_fresh) {
            // Visitors are optional (no tracker on some days): report their loss, not their absence.
            if frame.visitors_fresh {
                tick.notes.push(Note::VisitorsBack);
            } else if self.next_view_s.is_some() {
                tick.notes.push(Note::VisitorsStale);
            }
        }
        for &(a, b) in &frame.shocks {
            tick.notes.push(Note::Shock(hosts[a], hosts[b]));
        }
        for &i in &frame.lone_shocks {
            tick.notes.push(Note::LoneShock(hosts[i]));
        }
        let input = PlannerInput {
            now_s,
            wind: frame.wind,
            pianos: &frame.pianos,
            visitors: &frame.visitors,
            shocks: &frame.shocks,
            operator_stop: !frame.stops.is_empty() && frame.stops.iter().all(|s| *s),
            period_s: self.config.period_s,
        };
        let mut orders = self.planner.step(&input);
        apply_stops(&mut orders, &frame.stops);
        for (index, order) in orders.iter().enumerate() {
            let host = hosts[index];
            let present = frame.present[index];
            if self.present[index].changed(present) {
                tick.notes.push(if present {
                    Note::Present(host)
                } else {
                    Note::Absent(host)
                });
            }
            if !present {
                continue;
            }
            let stale = order.restraint == Restraint::StalePose;
            // A stopped piano hides its pose's freshness: only judge the others.
            if order.restraint != Restraint::OperatorStop && self.poses[index].changed(stale) {
                tick.notes.push(if stale {
                    Note::PoseStale(host)
                } else {
                    Note::PoseBack(host)
                });
            }
            tick.pianos
                .push((host, order_patch(order, at, self.config.status)));
        }
        if self.next_view_s.is_none_or(|t| now_s >= t) {
            self.next_view_s = Some(now_s + self.config.view_period_s);
            tick.view = Some(view_patch(
                &self.planner,
                &input,
                &self.grid,
                &self.room,
                at,
            ));
        }
        tick
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::diff_drive::BodyVelocity;
    use transhumus_proto::geometry::Pose;
    use transhumus_proto::room::Wind;
    use transhumus_proto::AgvState;

    const AT: &str = "2026-01-01 12:00:00";

    fn stamp(seconds: f64) -> Timestamp {
        Timestamp::parse(&format!(
            "2014-06-01 10:{:02}:{:09.6}",
            (seconds / 60.0) as u32,
            seconds % 60.0
        ))
        .expect("a timestamp")
    }

    /// The cameras and the wind at `t`: every piano at its pose, seen at `seen[i]`.
    fn state(
        site: &OffroadSite,
        poses: &[Pose],
        seen: &[f64],
        stops: &[bool],
        wind_at: f64,
    ) -> Snapshot {
        let mut s = Snapshot::default();
        for (i, piano) in site.pianos.iter().enumerate() {
            let mut st = AgvState::new(piano.host);
            (st.x, st.y, st.a) = (poses[i].x, poses[i].y, poses[i].heading);
            st.last_seen_agv = stamp(seen[i]);
            st.stop = stops[i];
            st.shocks = Some(0);
            s.agvs.insert(piano.host, st);
        }
        s.room.wind = Some(Wind {
            speed_m_s: 5.0,
            direction_deg: 0.0,
            acceleration_m_s2: 0.0,
            at: stamp(wind_at),
        });
        s
    }

    fn at() -> Timestamp {
        Timestamp::parse(AT).expect("literal")
    }

    fn order(tick: &Tick, host: HostId) -> (BodyVelocity, String) {
        let patch = &tick
            .pianos
            .iter()
            .find(|(h, _)| *h == host)
            .expect("host")
            .1;
        let drive = patch.0["drive"].as_array().expect("drive");
        (
            BodyVelocity::new(drive[0].as_f64().expect("v"), drive[1].as_f64().expect("ω")),
            patch.0["restraint"].as_str().expect("restraint").to_owned(),
        )
    }

    /// Runs the service with live cameras for `steps` ticks of 0.5 s starting at `t0`, the poses
    /// following the orders (a perfect piano), `seen_until[i]`: when piano i's camera stops.
    fn drive(
        service: &mut Service,
        poses: &mut [Pose],
        t0: f64,
        steps: usize,
        seen_until: &[f64],
        stops: &[bool],
    ) -> Vec<Tick> {
        let site = service.planner().site().clone();
        let mut ticks = Vec::new();
        for k in 0..steps {
            let now = t0 + 0.5 * k as f64;
            let seen: Vec<f64> = seen_until.iter().map(|u| now.min(*u)).collect();
            service.observe(&state(&site, poses, &seen, stops, now), now);
            let tick = service.tick(now, at());
            for (i, piano) in site.pianos.iter().enumerate() {
                if let Some((_, patch)) = tick.pianos.iter().find(|(h, _)| *h == piano.host) {
                    let d = patch.0["drive"].as_array().expect("drive");
                    let body =
                        BodyVelocity::new(d[0].as_f64().expect("v"), d[1].as_f64().expect("ω"));
                    poses[i] = poses[i].advanced(body, 0.5);
                }
            }
            ticks.push(tick);
        }
        ticks
    }

    #[test]
    fn live_cameras_give_bounded_orders_and_views() {
        let site = OffroadSite::abattoirs_2014();
        let mut service = Service::new(site.clone(), Config::default()).expect("service");
        let mut poses: Vec<Pose> = site.pianos.iter().map(|p| p.start_pose()).collect();
        let ticks = drive(&mut service, &mut poses, 0.0, 20, &[1e9; 3], &[false; 3]);
        let tip = service.planner().footprint().tail_tip_distance();
        // The first tick only has first values: every pose and the wind are unproven.
        assert!(
            ticks[0].notes.contains(&Note::WindStale),
            "{:?}",
            ticks[0].notes
        );
        assert!(ticks[0].notes.contains(&Note::PoseStale(21)));
        assert_eq!(order(&ticks[0], 21).1, "stale_pose");
        assert!(ticks[1].notes.contains(&Note::WindBack));
        let mut moved = 0;
        for tick in &ticks[1..] {
            assert_eq!(tick.pianos.len(), 3);
            for host in [21, 22, 23] {
                let (body, restraint) = order(tick, host);
                assert!(body.point_speed_bound(tip) <= 0.35 + 1e-9, "{body:?}");
                assert_ne!(restraint, "stale_pose");
                moved += usize::from(body != BodyVelocity::ZERO);
            }
        }
        assert!(moved > 30, "the wind moves them ({moved})");
        let views = ticks.iter().filter(|t| t.view.is_some()).count();
        assert_eq!(views, 10, "one view a second");
        assert!(poses
            .iter()
            .zip(&site.pianos)
            .any(|(p, s)| (p.origin() - s.start_pose().origin()).norm() > 0.1));
    }

    #[test]
    fn a_frozen_camera_stops_its_piano_and_a_stop_only_the_stopped_one() {
        let site = OffroadSite::abattoirs_2014();
        let mut service = Service::new(site.clone(), Config::default()).expect("service");
        let mut poses: Vec<Pose> = site.pianos.iter().map(|p| p.start_pose()).collect();
        // Piano 23's camera freezes at 2 s; pose_max_age_s = 1 s.
        let ticks = drive(
            &mut service,
            &mut poses,
            0.0,
            10,
            &[1e9, 1e9, 2.0],
            &[false; 3],
        );
        for (k, tick) in ticks.iter().enumerate().skip(1) {
            let now = 0.5 * k as f64;
            let (body, restraint) = order(tick, 23);
            if now > 3.0 {
                assert_eq!(
                    (body, restraint.as_str()),
                    (BodyVelocity::ZERO, "stale_pose"),
                    "at {now}"
                );
            } else {
                assert_ne!(restraint, "stale_pose", "at {now}");
            }
        }
        assert!(
            ticks[7].notes.contains(&Note::PoseStale(23)),
            "{:?}",
            ticks[7].notes
        );
        // Piano 21 stopped by the operator; the others keep their orders.
        let ticks = drive(
            &mut service,
            &mut poses,
            5.0,
            6,
            &[1e9; 3],
            &[true, false, false],
        );
        for tick in &ticks {
            let (body, restraint) = order(tick, 21);
            assert_eq!(
                (body, restraint.as_str()),
                (BodyVelocity::ZERO, "operator_stop")
            );
            for host in [22, 23] {
                assert_ne!(order(tick, host).1, "operator_stop");
            }
        }
        assert!(ticks.iter().any(|t| [22, 23]
            .iter()
            .any(|h| order(t, *h).0 != BodyVelocity::ZERO)));
        // Everybody stopped: the planner's global stop.
        let ticks = drive(&mut service, &mut poses, 8.0, 2, &[1e9; 3], &[true; 3]);
        for host in [21, 22, 23] {
            assert_eq!(order(&ticks[1], host).1, "operator_stop");
        }
    }

    #[test]
    fn the_finest_view_fits_in_a_bus_message() {
        let site = OffroadSite::abattoirs_2014();
        for (step, most) in [(1.0, 16_000), (0.25, MAX_VIEW_BYTES)] {
            let config = Config {
                field_step_m: step,
                ..Config::default()
            };
            let mut service = Service::new(site.clone(), config).expect("service");
            let mut poses: Vec<Pose> = site.pianos.iter().map(|p| p.start_pose()).collect();
            let ticks = drive(&mut service, &mut poses, 0.0, 2, &[1e9; 3], &[false; 3]);
            let view = ticks[0].view.as_ref().expect("a view at the first tick");
            let bytes = serde_json::to_vec(&view.0).expect("json").len();
            assert!(bytes <= most, "step {step}: {bytes} bytes");
        }
    }

    #[test]
    fn a_silent_bus_pushes_nothing() {
        let site = OffroadSite::abattoirs_2014();
        let mut service = Service::new(site.clone(), Config::default()).expect("service");
        let tick = service.tick(0.0, at());
        assert!(tick.pianos.is_empty() && tick.view.is_none());
        assert_eq!(tick.notes, vec![Note::BusSilent]);
        let mut poses: Vec<Pose> = site.pianos.iter().map(|p| p.start_pose()).collect();
        drive(&mut service, &mut poses, 1.0, 4, &[1e9; 3], &[false; 3]);
        // Last state at 2.5 s: still planning at 3.5 s, silent after.
        assert_eq!(service.tick(3.5, at()).pianos.len(), 3);
        let tick = service.tick(3.6, at());
        assert!(tick.pianos.is_empty() && tick.view.is_none());
        assert_eq!(tick.notes, vec![Note::BusSilent]);
        assert!(service.tick(4.0, at()).notes.is_empty(), "said once");
        let ticks = drive(&mut service, &mut poses, 10.0, 1, &[1e9; 3], &[false; 3]);
        assert!(ticks[0].notes.contains(&Note::BusBack));
        assert_eq!(ticks[0].pianos.len(), 3);
    }

    #[test]
    fn a_too_fine_grid_or_a_too_slow_period_is_refused() {
        let config = Config {
            field_step_m: 0.001,
            ..Config::default()
        };
        let error = Service::new(OffroadSite::abattoirs_2014(), config).expect_err("too fine");
        assert!(error.contains("--field-step"), "{error}");
        let slow = Config {
            period_s: 1.0,
            ..Config::default()
        };
        let error = Service::new(OffroadSite::abattoirs_2014(), slow).expect_err("too slow");
        assert!(error.contains("--period"), "{error}");
    }
}
