//! The *offroad* pianos (thesis chapter B) as the live simulator sees them: two driven wheels, a
//! grand-piano outline, solid walls and solid neighbours, a staircase that is a hole in the floor,
//! and an accelerometer that counts shocks.
//!
//! Pure: the wheel orders, the simulated time step and the wall-clock instant go in; poses, statuses
//! and shock counters come out. The service (`crate::service`) reads the bus and the clock.
//!
//! # One step of one piano
//! 1. **Orders.** The piano executes its last `wheels` [left, right] (rad/s) unless it fell, the
//!    operator's `stop` is set, `wheels` is absent, or `orders_at` has not *changed* for
//!    [`ORDERS_TIMEOUT`] of wall-clock time (the planner is gone; one clock, the receiver's). The very
//!    first `orders_at` a piano sees is not trusted until it changes: a value already on the bus when
//!    the simulator starts may be a dead planner's last word.
//! 2. **Wheels.** With a [`PianoWorld::with_wheel_accel`] limit each wheel's speed moves towards its
//!    order at that many rad/s² (sub-steps of [`ACCEL_SUBSTEP_S`], mean wheel speeds per sub-step);
//!    without one (the default) the wheels follow their orders at once.
//! 3. **Motion.** Eq. B-1 ([`DriveGeometry::body_velocity`]) gives v and ω; the pose follows the
//!    exact arc ([`Pose::advanced`]). The motion is cut into equal sub-steps in which no point of the
//!    piano moves more than [`MAX_TRAVEL_M`], so a fast `--speed` cannot tunnel through a wall or a
//!    piano.
//! 4. **Solids.** A sub-step that would bring the outline closer than [`SOLID_GAP_M`] to the room's
//!    walls or to another piano is cut to the largest fraction that keeps that gap (bisection): the
//!    piano stops at the wall. Pianos move one after the other, each against the others' newest
//!    poses, so two outlines never overlap.
//! 5. **The staircase** (every `[[offroad.forbidden]]` area) is *not* solid: an outline that overlaps
//!    it has fallen. The piano stops for good, with `anomaly` and the status `fell into <area>`.
//! 6. **Shocks.** A contact starts when the outline comes within [`CONTACT_GAP_M`] of a wall or of
//!    another piano (both pianos count it), and ends when it is [`CONTACT_RELEASE_M`] away again; each
//!    start adds one to `shocks`, as the accelerometer would.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use transhumus_proto::diff_drive::DriveGeometry;

use transhumus_proto::geometry::Pose;

pub use transhumus_offroad::sim::CONTACT_GAP_M;
use transhumus_proto::diff_drive::WheelSpeeds;
use transhumus_proto::footprint::inside_clearance_near;
use transhumus_proto::footprint::outline_clearance_near;
use transhumus_proto::footprint::polygon_clearance_near;
use transhumus_proto::footprint::Footprint;
use transhumus_proto::footprint::Outline;
use transhumus_proto::footprint::Ring;
use transhumus_proto::site::OffroadSite;
use transhumus_proto::{AgvState, HostId, Patch, Timestamp};

/// A piano whose `orders_at` has not changed for this long (wall clock) stops its wheels.
pub const ORDERS_TIMEOUT: Duration = Duration::from_secs(1);

/// The outline never comes closer than this to a wall or another piano, metres (the solids).
pub const SOLID_GAP_M: f64 = 0.005;

/// A contact ends when the outline is this far again, metres (hysteresis: a piano hovering at
/// [`CONTACT_GAP_M`] does not count a shock per period).
pub const CONTACT_RELEASE_M: f64 = CONTACT_GAP_M + 0.025;

/// No point of a piano moves more than this in one motion sub-step, metres.
pub const MAX_TRAVEL_M: f64 = 0.1;

/// Sub-step while a wheel accelerates, simulated seconds.
pub const ACCEL_SUBSTEP_S: f64 = 0.02;

/// Bisection rounds when a sub-step is cut at a wall (2⁻¹⁶ of the sub-step).
const BISECTION_ROUNDS: u32 = 16;

/// A cut sub-step moving no point more than this is not applied, metres: a piano pressed against a
/// wall stays exactly where it is instead of creeping by micrometres.
const MIN_CUT_MOVE_M: f64 = 1e-4;

/// What the bus says a piano should do: read from its published state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PianoOrders {
    /// The planner's wheel speeds, rad/s (`wheels`), if any.
    pub wheels: Option<WheelSpeeds>,
    /// The operator's stop.
    pub stop: bool,
    /// When the planner computed `wheels`, on its clock (`orders_at`).
    pub orders_at: Option<Timestamp>,
}

impl PianoOrders {
    /// No orders at all.
    pub fn none() -> PianoOrders {
        PianoOrders::default()
    }

    /// The orders found in a piano's published state.
    pub fn from_state(state: &AgvState) -> PianoOrders {
        PianoOrders {
            wheels: state
                .wheels
                .map(|[left, right]| WheelSpeeds { left, right }),
            stop: state.stop,
            orders_at: state.orders_at,
        }
    }
}

/// What a piano is doing, as reported in `status`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PianoStatus {
    /// Executing fresh wheel orders.
    Running,
    /// The operator's `stop` is set.
    Stopped,
    /// No `wheels`, or `orders_at` stale: the wheels are stopped.
    NoOrders,
    /// The piano fell into this forbidden area; it stays there.
    Fell(String),
}

impl PianoStatus {
    /// The `status` text: `Running`, `Stopped`, `No orders` or `fell into <area>`.
    pub fn text(&self) -> String {
        match self {
            PianoStatus::Running => "Running".to_owned(),
            PianoStatus::Stopped => "Stopped".to_owned(),
            PianoStatus::NoOrders => "No orders".to_owned(),
            PianoStatus::Fell(area) => format!("fell into {area}"),
        }
    }
}

/// Something that happened during a step, for the log.
#[derive(Debug, Clone, PartialEq)]
pub enum PianoEvent {
    /// A piano's outline came within [`CONTACT_GAP_M`] of a wall.
    WallShock {
        /// The piano.
        host: HostId,
    },
    /// Two pianos came within [`CONTACT_GAP_M`] of each other.
    PianoShock {
        /// One piano.
        a: HostId,
        /// The other.
        b: HostId,
    },
    /// A piano's outline entered a forbidden area (must never happen).
    Fell {
        /// The piano.
        host: HostId,
        /// The area's name.
        area: String,
    },
}

/// What one piano reports after a step.
#[derive(Debug, Clone, PartialEq)]
pub struct PianoReading {
    /// Its host id.
    pub host: HostId,
    /// Its site name.
    pub name: String,
    /// Pose of O, site frame (heading in (−π, π]).
    pub pose: Pose,
    /// The status line.
    pub status: PianoStatus,
    /// Shocks felt since start.
    pub shocks: u32,
    /// The wheels' actual speeds, rad/s.
    pub wheels: WheelSpeeds,
}

impl PianoReading {
    /// The patch pushed for this piano, stamped `now` (`last_seen_agv`, the reporter's clock):
    /// `x`, `y`, `a`, `last_seen_agv`, `status`, `errors`, `shocks`, and `anomaly: true` once it
    /// fell (`errors` then names the area, else `-` as the simulated trees say).
    pub fn to_patch(&self, now: Timestamp) -> Patch {
        let mut patch = Patch::new()
            .x(self.pose.x)
            .y(self.pose.y)
            .a(self.pose.heading)
            .last_seen_agv(now)
            .status(self.status.text())
            .errors("-".to_owned())
            .shocks(i64::from(self.shocks));
        if matches!(self.status, PianoStatus::Fell(_)) {
            patch = patch.anomaly(true);
            patch = patch.errors(self.status.text());
        }
        patch
    }
}

/// When a piano's `orders_at` last changed (wall clock).
#[derive(Debug, Clone, Copy, PartialEq)]
struct OrdersWatch {
    /// The last value seen; `None` before the first observation.
    last: Option<Option<Timestamp>>,
    /// When it last changed to a value.
    changed_at: Option<Instant>,
}

impl OrdersWatch {
    fn observe(&mut self, at: Option<Timestamp>, now: Instant) {
        if let Some(previous) = self.last {
            if previous != at {
                self.changed_at = at.map(|_| now);
            }
        }
        self.last = Some(at);
    }

    fn fresh(&self, now: Instant, timeout: Duration) -> bool {
        self.changed_at
            .is_some_and(|changed| now.saturating_duration_since(changed) <= timeout)
    }
}

#[derive(Debug, Clone)]
struct SimPiano {
    host: HostId,
    name: String,
    pose: Pose,
    wheels: WheelSpeeds,
    shocks: u32,
    wall_contact: bool,
    status: PianoStatus,
    watch: OrdersWatch,
}

/// Every simulated piano of an offroad site.
#[derive(Debug, Clone)]
pub struct PianoWorld {
    drive: DriveGeometry,
    footprint: Footprint,
    room: Ring,
    forbidden: Vec<(String, Ring)>,
    pianos: Vec<SimPiano>,
    /// `pair_contact[a][b]` for a < b: the two are in contact.
    pair_contact: Vec<Vec<bool>>,
    timeout: Duration,
    wheel_accel: Option<f64>,
}

/// Why a piano world cannot be built as asked.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PianoError {
    /// A requested host is not a piano of the site.
    #[error("host {host} is not a piano of site {site} (its pianos are {known:?})")]
    UnknownPiano {
        /// The host asked for.
        host: HostId,
        /// The site.
        site: String,
        /// Its pianos.
        known: Vec<HostId>,
    },
    /// The acceleration limit is not a finite number > 0.
    #[error("wheel acceleration must be a finite number of rad/s² > 0, got {0}")]
    BadAccel(f64),
}

fn approach(from: f64, to: f64, max_change: f64) -> f64 {
    from + (to - from).clamp(-max_change, max_change)
}

impl PianoWorld {
    /// The pianos `hosts` of `site` (all of them when empty) at their start poses, wheels still.
    pub fn new(site: &OffroadSite, hosts: &[HostId]) -> Result<PianoWorld, PianoError> {
        let known: Vec<HostId> = site.pianos.iter().map(|p| p.host).collect();
        if let Some(&host) = hosts.iter().find(|h| !known.contains(h)) {
            return Err(PianoError::UnknownPiano {
                host,
                site: site.name.clone(),
                known,
            });
        }
        let pianos: Vec<SimPiano> = site
            .pianos
            .iter()
            .filter(|p| hosts.is_empty() || hosts.contains(&p.host))
            .map(|p| SimPiano {
                host: p.host,
                name: p.name.clone(),
                pose: p.start_pose(),
                wheels: WheelSpeeds::default(),
                shocks: 0,
                wall_contact: false,
                status: PianoStatus::NoOrders,
                watch: OrdersWatch {
                    last: None,
                    changed_at: None,
                },
            })
            .collect();
        let n = pianos.len();
        Ok(PianoWorld {
            drive: site.drive,
            footprint: site.footprint(),
            room: Ring::from(&site.room),
            forbidden: site
                .forbidden
                .iter()
                .map(|a| (a.name.clone(), Ring::from(&a.outline)))
                .collect(),
            pianos,
            pair_contact: vec![vec![false; n]; n],
            timeout: ORDERS_TIMEOUT,
            wheel_accel: None,
        })
    }

    /// The same world with each wheel's speed changing by at most `rad_s2` rad/s per second.
    pub fn with_wheel_accel(mut self, rad_s2: f64) -> Result<PianoWorld, PianoError> {
        if !(rad_s2.is_finite() && rad_s2 > 0.0) {
            return Err(PianoError::BadAccel(rad_s2));
        }
        self.wheel_accel = Some(rad_s2);
        Ok(self)
    }

    /// The same world with another orders timeout (wall clock).
    pub fn with_orders_timeout(mut self, timeout: Duration) -> PianoWorld {
        self.timeout = timeout;
        self
    }

    /// The simulated pianos' hosts, in site order.
    pub fn hosts(&self) -> impl Iterator<Item = HostId> + '_ {
        self.pianos.iter().map(|p| p.host)
    }

    /// The pianos' true poses, in site order.
    pub fn poses(&self) -> Vec<(HostId, Pose)> {
        self.pianos.iter().map(|p| (p.host, p.pose)).collect()
    }

    /// Puts a piano somewhere else (tests, and a batch run's own start); wheels still.
    pub fn place(&mut self, host: HostId, pose: Pose) {
        if let Some(piano) = self.pianos.iter_mut().find(|p| p.host == host) {
            piano.pose = pose;
            piano.wheels = WheelSpeeds::default();
        }
    }

    /// The outline of a piano at `pose`, site frame.
    pub fn outline(&self, pose: &Pose) -> Outline {
        self.footprint.outline(pose)
    }

    /// How far the outline at `pose` stays inside the room, metres (0 when it is not inside).
    pub fn wall_clearance(&self, pose: &Pose) -> f64 {
        inside_clearance_near(&self.room, &self.outline(pose), f64::INFINITY)
    }

    /// What every piano reports now, in site order.
    pub fn readings(&self) -> Vec<PianoReading> {
        self.pianos
            .iter()
            .map(|p| PianoReading {
                host: p.host,
                name: p.name.clone(),
                pose: p.pose,
                status: p.status.clone(),
                shocks: p.shocks,
                wheels: p.wheels,
            })
            .collect()
    }

    /// Runs every piano for `dt` simulated seconds on `orders` received by wall-clock `now`; a piano
    /// missing from `orders` has none. Returns the shocks and falls that happened.
    pub fn step(
        &mut self,
        dt: f64,
        orders: &BTreeMap<HostId, PianoOrders>,
        now: Instant,
    ) -> Vec<PianoEvent> {
        let mut events = Vec::new();
        let dt = if dt.is_finite() { dt.max(0.0) } else { 0.0 };
        for index in 0..self.pianos.len() {
            let piano = &mut self.pianos[index];
            let order = orders.get(&piano.host).copied().unwrap_or_default();
            piano.watch.observe(order.orders_at, now);
            if matches!(piano.status, PianoStatus::Fell(_)) {
                piano.wheels = WheelSpeeds::default();
                continue;
            }
            let (status, target) = if order.stop {
                (PianoStatus::Stopped, None)
            } else if !piano.watch.fresh(now, self.timeout) {
                (PianoStatus::NoOrders, None)
            } else {
                match order.wheels {
                    Some(w) if w.left.is_finite() && w.right.is_finite() => {
                        (PianoStatus::Running, Some(w))
                    }
                    _ => (PianoStatus::NoOrders, None),
                }
            };
            piano.status = status;
            let target = target.unwrap_or_default();
            if let Some(area) = self.drive_piano(index, target, dt) {
                let piano = &mut self.pianos[index];
                piano.status = PianoStatus::Fell(area.clone());
                piano.wheels = WheelSpeeds::default();
                events.push(PianoEvent::Fell {
                    host: piano.host,
                    area,
                });
            }
        }
        self.count_contacts(&mut events);
        events
    }

    /// Moves piano `index` towards `target` wheels for `dt`; the forbidden area it fell into, if any.
    fn drive_piano(&mut self, index: usize, target: WheelSpeeds, dt: f64) -> Option<String> {
        let tip = self.footprint.tail_tip_distance();
        let mut remaining = dt;
        while remaining > 1e-12 {
            let wheels = self.pianos[index].wheels;
            let ramping = self.wheel_accel.is_some() && wheels != target;
            let fastest = self
                .drive
                .body_velocity(wheels)
                .point_speed_bound(tip)
                .max(self.drive.body_velocity(target).point_speed_bound(tip));
            let mut longest = if ramping {
                ACCEL_SUBSTEP_S
            } else {
                f64::INFINITY
            };
            if fastest > 0.0 {
                longest = longest.min(MAX_TRAVEL_M / fastest);
            }
            // Equal sub-steps: no sliver of a sub-step left at the end to creep into a wall's slack.
            let h = remaining / (remaining / longest).ceil().max(1.0);
            let (next, mean) = match self.wheel_accel {
                Some(accel) if ramping => {
                    let next = WheelSpeeds {
                        left: approach(wheels.left, target.left, accel * h),
                        right: approach(wheels.right, target.right, accel * h),
                    };
                    let mean = WheelSpeeds {
                        left: (wheels.left + next.left) / 2.0,
                        right: (wheels.right + next.right) / 2.0,
                    };
                    (next, mean)
                }
                _ => (target, target),
            };
            self.pianos[index].wheels = next;
            remaining -= h;
            let body = self.drive.body_velocity(mean);
            if body.linear == 0.0 && body.angular == 0.0 {
                continue;
            }
            let from = self.pianos[index].pose;
            let travel = body.point_speed_bound(tip) * h;
            let to = self.solid_move(index, &from, travel, |f| from.advanced(body, f * h));
            self.pianos[index].pose = to;
            let outline = self.footprint.outline(&to);
            if let Some((name, _)) = self
                .forbidden
                .iter()
                .find(|(_, area)| polygon_clearance_near(&outline, area, SOLID_GAP_M) <= 0.0)
            {
                return Some(name.clone());
            }
        }
        None
    }

    /// The smallest clearance of the outline at `pose` to the walls and the other pianos, where
    /// values at or above `exact_below` may be replaced by a lower bound still ≥ `exact_below`.
    fn margin(&self, index: usize, pose: &Pose, exact_below: f64) -> f64 {
        let outline = self.footprint.outline(pose);
        let mut margin = inside_clearance_near(&self.room, &outline, exact_below);
        for (other, piano) in self.pianos.iter().enumerate() {
            if other != index && margin > 0.0 {
                let theirs = self.footprint.outline(&piano.pose);
                margin = margin.min(outline_clearance_near(&outline, &theirs, exact_below));
            }
        }
        margin
    }

    /// The pose `at(f)` for the largest fraction f ∈ [0, 1] that keeps [`SOLID_GAP_M`] (all of the
    /// motion when it is clear; none when the cut motion would move no point more than
    /// [`MIN_CUT_MOVE_M`], `travel` being the most any point moves in all of it). A piano already
    /// closer than that (placed there) may move as long as it does not get closer still.
    fn solid_move(&self, index: usize, from: &Pose, travel: f64, at: impl Fn(f64) -> Pose) -> Pose {
        let full = at(1.0);
        let start = self.margin(index, from, SOLID_GAP_M);
        if start < SOLID_GAP_M {
            let exact = self.margin(index, from, f64::INFINITY);
            return if self.margin(index, &full, f64::INFINITY) >= exact {
                full
            } else {
                *from
            };
        }
        if self.margin(index, &full, SOLID_GAP_M) >= SOLID_GAP_M {
            return full;
        }
        let (mut clear, mut blocked) = (0.0, 1.0);
        for _ in 0..BISECTION_ROUNDS {
            let middle = (clear + blocked) / 2.0;
            if self.margin(index, &at(middle), SOLID_GAP_M) >= SOLID_GAP_M {
                clear = middle;
            } else {
                blocked = middle;
            }
        }
        if clear * travel < MIN_CUT_MOVE_M {
            *from
        } else {
            at(clear)
        }
    }

    /// Starts and ends of contacts after a step: each start is one shock.
    fn count_contacts(&mut self, events: &mut Vec<PianoEvent>) {
        let outlines: Vec<Outline> = self
            .pianos
            .iter()
            .map(|p| self.footprint.outline(&p.pose))
            .collect();
        for (piano, outline) in self.pianos.iter_mut().zip(&outlines) {
            let walls = inside_clearance_near(&self.room, outline, CONTACT_RELEASE_M);
            if !piano.wall_contact && walls < CONTACT_GAP_M {
                piano.wall_contact = true;
                piano.shocks += 1;
                events.push(PianoEvent::WallShock { host: piano.host });
            } else if piano.wall_contact && walls >= CONTACT_RELEASE_M {
                piano.wall_contact = false;
            }
        }
        for a in 0..outlines.len() {
            for b in (a + 1)..outlines.len() {
                let gap = outline_clearance_near(&outlines[a], &outlines[b], CONTACT_RELEASE_M);
                let touching = self.pair_contact[a][b];
                if !touching && gap < CONTACT_GAP_M {
                    self.pair_contact[a][b] = true;
                    self.pianos[a].shocks += 1;
                    self.pianos[b].shocks += 1;
                    events.push(PianoEvent::PianoShock {
                        a: self.pianos[a].host,
                        b: self.pianos[b].host,
                    });
                } else if touching && gap >= CONTACT_RELEASE_M {
                    self.pair_contact[a][b] = false;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};
    use transhumus_proto::site::Site as ProtoSite;

    fn site() -> OffroadSite {
        OffroadSite::from_site(&ProtoSite::load("abattoirs-2014").expect("built in"))
            .expect("offroad site")
    }

    /// Drives a world like a live planner: a fresh `orders_at` every step of `dt` (wall = simulated
    /// time here), after one step without orders so the first value is trusted.
    struct Planner {
        world: PianoWorld,
        now: Instant,
        orders: u32,
        events: Vec<PianoEvent>,
    }

    impl Planner {
        fn new(world: PianoWorld) -> Planner {
            let now = Instant::now();
            let mut planner = Planner {
                world,
                now,
                orders: 0,
                events: Vec::new(),
            };
            planner.world.step(0.0, &BTreeMap::new(), now);
            planner
        }

        fn tick(&mut self, dt: f64, orders: &[(HostId, PianoOrders)]) {
            self.now += Duration::from_secs_f64(dt);
            let events = self
                .world
                .step(dt, &orders.iter().copied().collect(), self.now);
            self.events.extend(events);
        }

        /// Fresh orders with these wheels and a new `orders_at`.
        fn order(&mut self, wheels: [f64; 2]) -> PianoOrders {
            self.orders += 1;
            let at = format!("2014-06-01 10:00:00.{:06}", self.orders);
            PianoOrders {
                wheels: Some(WheelSpeeds {
                    left: wheels[0],
                    right: wheels[1],
                }),
                stop: false,
                orders_at: Some(Timestamp::parse(&at).expect("timestamp")),
            }
        }

        fn drive(&mut self, host: HostId, wheels: [f64; 2], seconds: f64, dt: f64) {
            let steps = (seconds / dt).round() as usize;
            for _ in 0..steps {
                let order = self.order(wheels);
                self.tick(dt, &[(host, order)]);
            }
        }

        fn pose(&self, host: HostId) -> Pose {
            self.world
                .poses()
                .into_iter()
                .find(|(h, _)| *h == host)
                .expect("simulated")
                .1
        }

        fn reading(&self, host: HostId) -> PianoReading {
            self.world
                .readings()
                .into_iter()
                .find(|r| r.host == host)
                .expect("simulated")
        }
    }

    fn one_piano(host: HostId) -> Planner {
        Planner::new(PianoWorld::new(&site(), &[host]).expect("a piano of the site"))
    }

    #[test]
    fn starts_at_the_site_start_poses_with_no_orders() {
        let world = PianoWorld::new(&site(), &[]).expect("all pianos");
        assert_eq!(world.hosts().collect::<Vec<_>>(), vec![21, 22, 23]);
        let poses = world.poses();
        assert_eq!(poses[0].1, Pose::new(5.0, 4.0, 0.0));
        assert_eq!(poses[1].1, Pose::new(15.0, 8.0, FRAC_PI_2));
        assert!(world
            .readings()
            .iter()
            .all(|r| r.status == PianoStatus::NoOrders && r.shocks == 0));
        assert!(matches!(
            PianoWorld::new(&site(), &[2]),
            Err(PianoError::UnknownPiano { host: 2, .. })
        ));
        assert!(world.clone().with_wheel_accel(0.0).is_err());
    }

    #[test]
    fn equal_wheels_go_straight_as_eq_b1_says() {
        // r = 0.1, l = 1.5, ω_l = ω_r = 1 rad/s: v = 0.1·(1 + 1)/2 = 0.1 m/s, ω = 0. From (5, 4)
        // heading 0, 10 s: (6, 4), still heading 0.
        let mut p = one_piano(21);
        p.drive(21, [1.0, 1.0], 10.0, 0.1);
        let pose = p.pose(21);
        assert!((pose.x - 6.0).abs() < 1e-9, "{pose:?}");
        assert!((pose.y - 4.0).abs() < 1e-9 && pose.heading.abs() < 1e-12);
        assert_eq!(p.reading(21).status, PianoStatus::Running);
        assert_eq!(p.reading(21).shocks, 0);
        // Backwards along a heading of π/2 (piano 22 at (15, 8)): 2 s at −0.1 m/s → (15, 7.8).
        let mut q = one_piano(22);
        q.drive(22, [-1.0, -1.0], 2.0, 0.1);
        let pose = q.pose(22);
        assert!((pose.x - 15.0).abs() < 1e-9 && (pose.y - 7.8).abs() < 1e-9);
    }

    #[test]
    fn unequal_wheels_follow_the_arc_of_eq_b1() {
        // ω_l = 1, ω_r = 2: v = 0.1·3/2 = 0.15 m/s, ω = 0.1·1/1.5 = 1/15 rad/s, radius v/ω = 2.25 m.
        // After π/ω·(1/2) = 7.5π s the piano has turned a quarter: from (5, 4) heading 0 the arc's
        // centre is (5, 6.25), so O is at (7.25, 6.25) heading π/2.
        let seconds = 7.5 * PI;
        let mut p = one_piano(21);
        let dt = seconds / 200.0;
        p.drive(21, [1.0, 2.0], seconds, dt);
        let pose = p.pose(21);
        assert!(
            (pose.x - 7.25).abs() < 1e-9 && (pose.y - 6.25).abs() < 1e-9,
            "{pose:?}"
        );
        assert!((pose.heading - FRAC_PI_2).abs() < 1e-9);
        // One long step gives the same pose as many short ones (exact arcs, sub-steps included).
        let mut q = one_piano(21);
        q.drive(21, [1.0, 2.0], seconds, seconds);
        let long = q.pose(21);
        assert!((long.x - pose.x).abs() < 1e-9 && (long.y - pose.y).abs() < 1e-9);
        // Turning on the spot: ω_l = −ω_r = −1.5: v = 0, ω = 0.1·3/1.5 = 0.2 rad/s.
        let mut r = one_piano(22);
        r.drive(22, [-1.5, 1.5], 5.0, 0.1);
        let pose = r.pose(22);
        assert!((pose.x - 15.0).abs() < 1e-9 && (pose.y - 8.0).abs() < 1e-9);
        assert!((pose.heading - (FRAC_PI_2 + 1.0)).abs() < 1e-9);
    }

    #[test]
    fn driving_into_a_wall_stops_at_the_wall_with_one_shock() {
        // Piano 21 backs towards the west wall (x = 0): its keyboard side is at x = O − 0.25.
        let mut p = one_piano(21);
        p.drive(21, [-3.0, -3.0], 30.0, 0.1);
        let pose = p.pose(21);
        let keyboard = pose.x - 0.25;
        assert!(
            (SOLID_GAP_M - 1e-6..SOLID_GAP_M + 0.001).contains(&keyboard),
            "stopped {keyboard} m from the wall"
        );
        assert!(p.world.wall_clearance(&pose) > 0.0, "still inside the room");
        assert_eq!(p.reading(21).shocks, 1, "{:?}", p.events);
        assert_eq!(p.events, vec![PianoEvent::WallShock { host: 21 }]);
        // Pushing on does not move it nor count again; backing off and returning is a new shock.
        p.drive(21, [-3.0, -3.0], 5.0, 0.5);
        assert_eq!(p.pose(21), pose);
        // Not even by micrometres when the live steps jitter (a sliver of a sub-step used to creep).
        // (At 4 rad/s, v = 0.4 m/s: sub-steps of 0.25 s, and 0.5 s + a little left a sliver.)
        for jitter in [1.3e-6, -2e-5, 7e-7, 4e-4, -1e-9, 3e-6] {
            let order = p.order([-4.0, -4.0]);
            p.tick(0.5 + jitter, &[(21, order)]);
            assert_eq!(p.pose(21), pose, "dt 0.5 + {jitter}");
        }
        assert_eq!(p.reading(21).shocks, 1);
        p.drive(21, [3.0, 3.0], 2.0, 0.1);
        p.drive(21, [-3.0, -3.0], 3.0, 0.1);
        assert_eq!(p.reading(21).shocks, 2);
        // A long step at a high --speed does not tunnel through the south wall either: turn on the
        // spot to face south (ω = −0.2 rad/s for 2.5π s), then 4 rad/s forward in steps of 50 s.
        let mut q = one_piano(21);
        q.drive(21, [1.5, -1.5], 2.5 * PI, 2.5 * PI);
        assert!((q.pose(21).heading + FRAC_PI_2).abs() < 1e-9);
        q.drive(21, [4.0, 4.0], 100.0, 50.0);
        let pose = q.pose(21);
        let clearance = q.world.wall_clearance(&pose);
        assert!(
            (SOLID_GAP_M - 1e-6..SOLID_GAP_M + 0.001).contains(&clearance),
            "{pose:?} {clearance}"
        );
        assert_eq!(q.reading(21).shocks, 1, "{:?}", q.events);
    }

    #[test]
    fn two_pianos_driven_into_each_other_never_overlap_and_both_feel_it() {
        let mut world = PianoWorld::new(&site(), &[21, 23]).expect("pianos");
        // Face to face on y = 5: 21 heading east at x = 10, 23 heading west at x = 16 (tails 2.08 m
        // ahead of each O: 1.84 m apart).
        world.place(21, Pose::new(10.0, 5.0, 0.0));
        world.place(23, Pose::new(16.0, 5.0, PI));
        let mut p = Planner::new(world);
        let mut min_gap = f64::INFINITY;
        for _ in 0..200 {
            let a = p.order([2.0, 2.0]);
            let b = p.order([2.0, 2.2]);
            p.tick(0.1, &[(21, a), (23, b)]);
            let (pa, pb) = (p.pose(21), p.pose(23));
            let gap =
                outline_clearance_near(&p.world.outline(&pa), &p.world.outline(&pb), f64::INFINITY);
            min_gap = min_gap.min(gap);
        }
        assert!(min_gap >= SOLID_GAP_M - 1e-9, "closest {min_gap}");
        assert!(min_gap < CONTACT_GAP_M, "they did touch: {min_gap}");
        assert_eq!(p.reading(21).shocks, 1);
        assert_eq!(p.reading(23).shocks, 1);
        assert!(p.events.contains(&PianoEvent::PianoShock { a: 21, b: 23 }));
    }

    #[test]
    fn stale_orders_stop_the_wheels() {
        let mut p = one_piano(21);
        p.drive(21, [1.0, 1.0], 1.0, 0.1);
        let moving = p.pose(21);
        // The planner goes: the same orders_at for 1 s keeps going, then the piano stops.
        let frozen = p.order([1.0, 1.0]);
        for _ in 0..10 {
            p.tick(0.1, &[(21, frozen)]);
        }
        let after_one_second = p.pose(21);
        assert!((after_one_second.x - moving.x - 0.1).abs() < 1e-9);
        assert_eq!(p.reading(21).status, PianoStatus::Running);
        for _ in 0..10 {
            p.tick(0.1, &[(21, frozen)]);
        }
        let stopped = p.pose(21);
        assert!(stopped.x - after_one_second.x < 0.0101, "{stopped:?}");
        assert_eq!(p.reading(21).status, PianoStatus::NoOrders);
        for _ in 0..10 {
            p.tick(0.1, &[(21, frozen)]);
        }
        assert_eq!(p.pose(21), stopped);
        // Fresh orders again: it moves.
        p.drive(21, [1.0, 1.0], 1.0, 0.1);
        assert!(p.pose(21).x > stopped.x + 0.09);
        // Wheels absent with fresh orders_at: no orders.
        let mut none = p.order([0.0, 0.0]);
        none.wheels = None;
        p.tick(0.1, &[(21, none)]);
        assert_eq!(p.reading(21).status, PianoStatus::NoOrders);
        // The first orders_at ever seen is not trusted until it changes.
        let mut q = one_piano(22);
        let old = q.order([1.0, 1.0]);
        let mut fresh = PianoWorld::new(&site(), &[22]).expect("piano");
        let start = fresh.poses()[0].1;
        let now = Instant::now();
        fresh.step(0.5, &BTreeMap::from([(22, old)]), now);
        assert_eq!(fresh.poses()[0].1, start);
        let new = q.order([1.0, 1.0]);
        fresh.step(0.5, &BTreeMap::from([(22, new)]), now);
        assert!(fresh.poses()[0].1 != start);
    }

    #[test]
    fn the_stop_flag_stops() {
        let mut p = one_piano(21);
        p.drive(21, [1.0, 1.0], 1.0, 0.1);
        let before = p.pose(21);
        for _ in 0..10 {
            let mut order = p.order([1.0, 1.0]);
            order.stop = true;
            p.tick(0.1, &[(21, order)]);
        }
        assert_eq!(p.pose(21), before);
        let reading = p.reading(21);
        assert_eq!(reading.status, PianoStatus::Stopped);
        assert_eq!(reading.wheels, WheelSpeeds::default());
        assert_eq!(reading.to_patch(Timestamp::EPOCH).0["status"], "Stopped");
    }

    #[test]
    fn the_staircase_is_a_hole_not_a_wall() {
        // Piano 21 placed heading north just south of the staircase (y = 12, x ∈ [23, 30]).
        let mut world = PianoWorld::new(&site(), &[21]).expect("piano");
        world.place(21, Pose::new(26.0, 9.0, FRAC_PI_2));
        let mut p = Planner::new(world);
        p.drive(21, [2.0, 2.0], 10.0, 0.1);
        let reading = p.reading(21);
        assert_eq!(reading.status, PianoStatus::Fell("staircase".into()));
        assert_eq!(reading.status.text(), "fell into staircase");
        let patch = reading.to_patch(Timestamp::EPOCH);
        assert_eq!(patch.0["anomaly"], true);
        assert_eq!(patch.0["status"], "fell into staircase");
        // Its tail (2.08 m ahead of O) crossed y = 12 when O passed 12 − 2.08 (within one sub-step).
        assert!(
            (reading.pose.y + 2.08 - 12.0).abs() < MAX_TRAVEL_M + 1e-9,
            "{:?}",
            reading.pose
        );
        let events: Vec<_> = p
            .events
            .iter()
            .filter(|e| matches!(e, PianoEvent::Fell { .. }))
            .collect();
        assert_eq!(events.len(), 1);
        // It never moves again, whatever it is told.
        let fallen = reading.pose;
        p.drive(21, [-2.0, -2.0], 5.0, 0.1);
        assert_eq!(p.pose(21), fallen);
    }

    #[test]
    fn the_wheel_acceleration_limit_ramps_the_speed() {
        // 2 rad/s² from still to 1 rad/s takes 0.5 s and covers 0.1·0.5/2 = 0.025 m, then 0.1 m/s.
        let mut p = Planner::new(
            PianoWorld::new(&site(), &[21])
                .expect("piano")
                .with_wheel_accel(2.0)
                .expect("valid"),
        );
        p.drive(21, [1.0, 1.0], 0.25, 0.05);
        assert!((p.reading(21).wheels.left - 0.5).abs() < 1e-9);
        p.drive(21, [1.0, 1.0], 1.75, 0.05);
        let pose = p.pose(21);
        assert!((pose.x - (5.0 + 0.025 + 0.15)).abs() < 1e-9, "{pose:?}");
    }
}
