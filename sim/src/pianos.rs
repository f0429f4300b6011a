//! The *offroad* pianos (thesis chapter B) as the live simulator sees them: two driven wheels, a
//! grand-piano outline, solid walls and solid neighbours, a staircase that is a hole in the floor,
//! and an accelerometer that counts shocks.
//!
//! Pure: the wheel orders, the simulated time step and the wall-clock instant go in; poses, statuses
//! and shock counters come out. The service (`crate::service`) reads the bus and the clock.
//!
//! # One step
//! The piano executes its last `wheels` [left, right] (rad/s) unless it fell, the operator's `stop`
//! is set, `wheels` is absent, or `orders_at` has not *changed* for [`ORDERS_TIMEOUT`] of
//! wall-clock time (the planner is gone; one clock, the receiver's). The very first `orders_at` a
//! piano sees is not trusted until it changes: a value already on the bus when the simulator starts
//! may be a dead planner's last word. The wheels, the motion, the solid walls and neighbours, the
//! staircase and the shocks are the one piano model of `transhumus-piano-model`
//! ([`PianoBodies`]), the one the planner's offline simulation uses too.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use transhumus_piano_model::{PianoBodies, PianoBody};
pub use transhumus_piano_model::{PianoError, PianoEvent, CONTACT_GAP_M, CONTACT_RELEASE_M};
use transhumus_proto::diff_drive::WheelSpeeds;
use transhumus_proto::footprint::Outline;
use transhumus_proto::geometry::Pose;
use transhumus_proto::site::OffroadSite;
use transhumus_proto::{AgvState, HostId, Patch, Timestamp};

/// A piano whose `orders_at` has not changed for this long (wall clock) stops its wheels.
pub const ORDERS_TIMEOUT: Duration = Duration::from_secs(1);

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

/// Every simulated piano of an offroad site, driven by the bus's orders.
#[derive(Debug, Clone)]
pub struct PianoWorld {
    bodies: PianoBodies,
    /// Per piano, site order.
    status: Vec<PianoStatus>,
    /// Per piano, site order.
    watch: Vec<OrdersWatch>,
    timeout: Duration,
}

impl PianoWorld {
    /// The pianos `hosts` of `site` (all of them when empty) at their start poses, wheels still.
    pub fn new(site: &OffroadSite, hosts: &[HostId]) -> Result<PianoWorld, PianoError> {
        let bodies = PianoBodies::new(site, hosts)?;
        let n = bodies.pianos().len();
        Ok(PianoWorld {
            bodies,
            status: vec![PianoStatus::NoOrders; n],
            watch: vec![
                OrdersWatch {
                    last: None,
                    changed_at: None,
                };
                n
            ],
            timeout: ORDERS_TIMEOUT,
        })
    }

    /// The same world with each wheel's speed changing by at most `rad_s2` rad/s per second.
    pub fn with_wheel_accel(mut self, rad_s2: f64) -> Result<PianoWorld, PianoError> {
        self.bodies = self.bodies.with_wheel_accel(rad_s2)?;
        Ok(self)
    }

    /// The same world with another orders timeout (wall clock).
    pub fn with_orders_timeout(mut self, timeout: Duration) -> PianoWorld {
        self.timeout = timeout;
        self
    }

    /// The simulated pianos' hosts, in site order.
    pub fn hosts(&self) -> impl Iterator<Item = HostId> + '_ {
        self.bodies.pianos().iter().map(|p| p.host)
    }

    /// The pianos' true poses, in site order.
    pub fn poses(&self) -> Vec<(HostId, Pose)> {
        self.bodies
            .pianos()
            .iter()
            .map(|p| (p.host, p.pose))
            .collect()
    }

    /// Puts a piano somewhere else (tests, and a batch run's own start); wheels still.
    pub fn place(&mut self, host: HostId, pose: Pose) {
        self.bodies.place(host, pose);
    }

    /// The outline of a piano at `pose`, site frame.
    pub fn outline(&self, pose: &Pose) -> Outline {
        self.bodies.outline(pose)
    }

    /// How far the outline at `pose` stays inside the room, metres (0 when it is not inside).
    pub fn wall_clearance(&self, pose: &Pose) -> f64 {
        self.bodies.wall_clearance(pose)
    }

    /// What every piano reports now, in site order.
    pub fn readings(&self) -> Vec<PianoReading> {
        self.bodies
            .pianos()
            .iter()
            .zip(&self.status)
            .map(|(p, status): (&PianoBody, &PianoStatus)| PianoReading {
                host: p.host,
                name: p.name.clone(),
                pose: p.pose,
                status: status.clone(),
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
        let mut targets = Vec::with_capacity(self.status.len());
        for (index, piano) in self.bodies.pianos().iter().enumerate() {
            let order = orders.get(&piano.host).copied().unwrap_or_default();
            self.watch[index].observe(order.orders_at, now);
            let (status, target) = if let Some(area) = &piano.fell_into {
                (PianoStatus::Fell(area.clone()), None)
            } else if order.stop {
                (PianoStatus::Stopped, None)
            } else if !self.watch[index].fresh(now, self.timeout) {
                (PianoStatus::NoOrders, None)
            } else {
                match order.wheels {
                    Some(w) if w.left.is_finite() && w.right.is_finite() => {
                        (PianoStatus::Running, Some(w))
                    }
                    _ => (PianoStatus::NoOrders, None),
                }
            };
            self.status[index] = status;
            targets.push(target.unwrap_or_default());
        }
        let events = self.bodies.step(&targets, dt);
        for event in &events {
            if let PianoEvent::Fell { host, area } = event {
                let index = self.bodies.pianos().iter().position(|p| p.host == *host);
                if let Some(index) = index {
                    self.status[index] = PianoStatus::Fell(area.clone());
                }
            }
        }
        events
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};
    use transhumus_piano_model::{MAX_TRAVEL_M, SOLID_GAP_M};
    use transhumus_proto::footprint::outline_clearance_near;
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
