//! Accumulators fed once per step with what happened: distances, speeds, slews, exits, cusps, waits.
//!
//! Pure: every observation carries its own simulated time; nothing here knows about days or files.

use std::f64::consts::PI;

use serde::Serialize;
use transhumus_proto::geometry::{wrap_pi, Point, Polygon};
use transhumus_trajectory::motion::CUSP_ANGLE;

/// What one tree did during one step, as measured on the simulated platform and read from the
/// trajectory's published state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TreeSample {
    /// True centre (the trunk), metres, site frame.
    pub centre: Point,
    /// True heading, radians, unwrapped.
    pub heading: f64,
    /// True position of each wheel, metres, site frame.
    pub wheels: [Point; 3],
    /// Cumulative (unwrapped) turret orientations, radians, platform frame.
    pub orientation: [f64; 3],
    /// Which wheels drive reversed.
    pub reversed: [bool; 3],
    /// Smoothed direction of motion `t` published by the trajectory, radians, platform frame.
    pub direction: f64,
    /// Smoothed angular speed `w` published by the trajectory, [-1, 1].
    pub commanded_w: f64,
    /// `waiting` published by the trajectory: seconds without a reachable goal (0 when moving).
    pub waiting: f64,
    /// Radius of the platform's footprint (the disc of `outline_radius` holding tub and turrets).
    pub footprint_radius: f64,
    /// How far the three wheel vectors are from one rigid twist (`kinematics::twist_residual`):
    /// 0 with one instantaneous centre of rotation.
    pub twist_residual: f64,
    /// Whether the trajectory's motion guard brakes the tree (a `restraint` is published).
    pub braked: bool,
}

/// What the platform's footprint must keep clear of, or only translate over.
#[derive(Debug, Clone, Copy)]
pub struct Keepouts<'a> {
    /// Permanent obstacles: the footprint never reaches one.
    pub obstacles: &'a [&'a Polygon],
    /// Translation-only regions: while the footprint reaches one, no rotation.
    pub translation_only: &'a [&'a Polygon],
}

impl Keepouts<'_> {
    /// No obstacle and no translation-only region.
    pub const NONE: Keepouts<'static> = Keepouts {
        obstacles: &[],
        translation_only: &[],
    };
}

/// Distance from a footprint of `radius` centred at `centre` to `area` (negative when they overlap).
pub fn footprint_gap(area: &Polygon, centre: Point, radius: f64) -> f64 {
    let edge = area.boundary_distance(centre);
    if area.contains(centre) {
        -edge - radius
    } else {
        edge - radius
    }
}

/// The operator alert a dashboard raises on a tree stuck waiting: fires once per wait that reaches
/// `after` seconds (the mesh has no alert of its own yet; this is the rule the batch checks against).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatorAlert {
    /// Seconds of `waiting` before the operators are alerted.
    pub after: f64,
}

impl OperatorAlert {
    /// Whether a tree published with this `waiting` should be on the operators' screen.
    pub fn fires(&self, waiting: f64) -> bool {
        waiting >= self.after
    }
}

/// Deadlock waits of one tree: episodes of `waiting > 0`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Deadlocks {
    /// Number of waits.
    pub count: u64,
    /// Longest wait, seconds.
    pub longest_s: f64,
    /// Time spent waiting, seconds.
    pub total_s: f64,
    /// Operator alerts fired.
    pub alerts: u64,
    /// Waits longer than the alert threshold during which no alert fired (must stay 0).
    pub unalerted: u64,
    /// Goal searches that found no reachable goal ("no reachable goal" states): the one that starts
    /// a wait and one more each time the wait's timer (the site's `wait`) ran out without a goal.
    pub no_goal: u64,
    /// The site's `wait`: seconds between two goal searches of a waiting tree.
    #[serde(skip)]
    look_every: f64,
    #[serde(skip)]
    current: Option<Episode>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Episode {
    length: f64,
    alerted: bool,
}

impl Default for Deadlocks {
    fn default() -> Self {
        Deadlocks::new(f64::INFINITY)
    }
}

impl Deadlocks {
    /// No wait yet; a waiting tree searches again every `look_every` seconds (the site's `wait`).
    pub fn new(look_every: f64) -> Deadlocks {
        Deadlocks {
            count: 0,
            longest_s: 0.0,
            total_s: 0.0,
            alerts: 0,
            unalerted: 0,
            no_goal: 0,
            look_every,
            current: None,
        }
    }

    /// Takes one step of `dt` seconds ending with this `waiting` value.
    pub fn observe(&mut self, waiting: f64, dt: f64, alert: &OperatorAlert) {
        if waiting > 0.0 {
            let episode = self.current.get_or_insert_with(|| {
                self.count += 1;
                Episode::default()
            });
            episode.length = waiting;
            self.total_s += dt;
            if !episode.alerted && alert.fires(waiting) {
                episode.alerted = true;
                self.alerts += 1;
            }
            self.longest_s = self.longest_s.max(waiting);
        } else {
            self.close(alert);
        }
    }

    /// Ends the current wait, if any (at the end of a run too).
    pub fn close(&mut self, alert: &OperatorAlert) {
        if let Some(episode) = self.current.take() {
            if episode.length > alert.after && !episode.alerted {
                self.unalerted += 1;
            }
            // `waiting` is published from the first failed search on; the tree searched again at each
            // multiple of `look_every` (the last one, ending the wait, found a goal).
            let again = if self.look_every > 0.0 && self.look_every.is_finite() {
                ((episode.length + 1e-9) / self.look_every).floor() as u64
            } else {
                0
            };
            self.no_goal += 1 + again;
        }
    }
}

/// Everything measured on one tree over a run.
#[derive(Debug, Clone, PartialEq)]
pub struct TreeMetrics {
    /// Distance driven by the trunk, metres.
    pub distance: f64,
    /// Distance rolled by each wheel, metres.
    pub wheel_distance: [f64; 3],
    /// Highest trunk speed over one step, m/s.
    pub max_speed: f64,
    /// Highest turret slew over one step, rad/s.
    pub max_slew: f64,
    /// Highest change of the trunk's velocity between two steps, m/s² (a start, a stop, a turn of
    /// the direction of motion; the smoothing ramps and the wheels' traction acceleration limit it).
    pub max_accel: f64,
    /// Largest residual of the wheels' least-squares twist seen at a step's end (0: one ICR).
    pub max_twist_residual: f64,
    /// Times the trunk left its zone.
    pub trunk_exits: u64,
    /// Seconds the trunk spent outside its zone.
    pub trunk_outside_s: f64,
    /// Smallest distance from the trunk to its zone's border, metres (negative: it was outside).
    pub min_border_distance: f64,
    /// Times each wheel left the zone.
    pub wheel_exits: [u64; 3],
    /// Direction reversals of the trunk (a jump of `t` larger than 2π/3: D.4.3 cusps).
    pub cusps: u64,
    /// Wheel reversals (a turret switching to or from driving reversed).
    pub wheel_reversals: u64,
    /// Times the trajectory's motion guard began to brake the tree (its motion would have carried
    /// it into a clearance before it could stop).
    pub guard_brakes: u64,
    /// Seconds the guard braked it.
    pub braked_s: f64,
    /// Deadlock waits.
    pub deadlocks: Deadlocks,
    /// Rotation of the tub while its footprint reached a translation-only region (a wheel could be
    /// on the court), radians.
    pub rotation_translation_only: f64,
    /// Largest |w| published while the footprint reached a translation-only region.
    pub max_w_translation_only: f64,
    /// Seconds the footprint spent reaching translation-only regions.
    pub translation_only_s: f64,
    /// Smallest gap between the footprint and any obstacle, metres (negative: they overlapped;
    /// infinite on a site without obstacles).
    pub min_obstacle_gap: f64,
    last: Option<TreeSample>,
    /// The speed over the last step and that step's length (for `max_accel`).
    last_speed: Option<(Point, f64)>,
    outside: bool,
    wheel_outside: [bool; 3],
}

impl TreeMetrics {
    /// Nothing measured yet; waits counted as single searches (see [`TreeMetrics::with_wait`]).
    pub fn new() -> TreeMetrics {
        TreeMetrics::with_wait(f64::INFINITY)
    }

    /// Nothing measured yet, for a site whose waiting trees search again every `wait` seconds.
    pub fn with_wait(wait: f64) -> TreeMetrics {
        TreeMetrics {
            distance: 0.0,
            wheel_distance: [0.0; 3],
            max_speed: 0.0,
            max_slew: 0.0,
            max_accel: 0.0,
            max_twist_residual: 0.0,
            trunk_exits: 0,
            trunk_outside_s: 0.0,
            min_border_distance: f64::INFINITY,
            wheel_exits: [0; 3],
            cusps: 0,
            wheel_reversals: 0,
            guard_brakes: 0,
            braked_s: 0.0,
            deadlocks: Deadlocks::new(wait),
            rotation_translation_only: 0.0,
            max_w_translation_only: 0.0,
            translation_only_s: 0.0,
            min_obstacle_gap: f64::INFINITY,
            last: None,
            last_speed: None,
            outside: false,
            wheel_outside: [false; 3],
        }
    }

    /// Takes the state at the end of a step of `dt` seconds.
    pub fn observe(
        &mut self,
        sample: &TreeSample,
        dt: f64,
        zone: &Polygon,
        keepouts: &Keepouts<'_>,
        alert: &OperatorAlert,
    ) {
        let radius = sample.footprint_radius;
        self.max_twist_residual = self.max_twist_residual.max(sample.twist_residual);
        let on_court = keepouts
            .translation_only
            .iter()
            .any(|r| footprint_gap(r, sample.centre, radius) < 0.0);
        for obstacle in keepouts.obstacles {
            self.min_obstacle_gap =
                self.min_obstacle_gap
                    .min(footprint_gap(obstacle, sample.centre, radius));
        }
        if let Some(last) = self.last {
            let moved = (sample.centre - last.centre).norm();
            self.distance += moved;
            if dt > 0.0 {
                self.max_speed = self.max_speed.max(moved / dt);
                // The velocity over this step against the one over the last, between the steps'
                // middles.
                let velocity = (sample.centre - last.centre) / dt;
                if let Some((before, last_dt)) = self.last_speed {
                    let accel = (velocity - before).norm() / (0.5 * (dt + last_dt));
                    self.max_accel = self.max_accel.max(accel);
                }
                self.last_speed = Some((velocity, dt));
            }
            for i in 0..3 {
                self.wheel_distance[i] += (sample.wheels[i] - last.wheels[i]).norm();
                if dt > 0.0 {
                    let slew = (sample.orientation[i] - last.orientation[i]).abs() / dt;
                    self.max_slew = self.max_slew.max(slew);
                }
                if sample.reversed[i] != last.reversed[i] {
                    self.wheel_reversals += 1;
                }
            }
            if wrap_pi(sample.direction - last.direction).abs() > CUSP_ANGLE.min(PI) {
                self.cusps += 1;
            }
            if on_court {
                self.rotation_translation_only += (sample.heading - last.heading).abs();
                self.translation_only_s += dt;
            }
        }
        if on_court {
            self.max_w_translation_only = self.max_w_translation_only.max(sample.commanded_w.abs());
        }
        let outside = !zone.contains(sample.centre);
        self.min_border_distance = self
            .min_border_distance
            .min(zone.signed_distance(sample.centre));
        if outside {
            self.trunk_outside_s += dt;
            if !self.outside {
                self.trunk_exits += 1;
            }
        }
        self.outside = outside;
        if sample.braked {
            self.braked_s += dt;
            if !self.last.is_some_and(|l| l.braked) {
                self.guard_brakes += 1;
            }
        }
        for i in 0..3 {
            let out = !zone.contains(sample.wheels[i]);
            if out && !self.wheel_outside[i] {
                self.wheel_exits[i] += 1;
            }
            self.wheel_outside[i] = out;
        }
        self.deadlocks.observe(sample.waiting, dt, alert);
        self.last = Some(*sample);
    }
}

impl Default for TreeMetrics {
    fn default() -> Self {
        TreeMetrics::new()
    }
}

/// Cells of one zone's grid visited by any of its trees, reset every day.
#[derive(Debug, Clone, PartialEq)]
pub struct DailyCoverage {
    today: Vec<bool>,
    candidates: Vec<bool>,
    /// Fraction of the candidate cells visited on each finished day.
    pub per_day: Vec<f64>,
}

impl DailyCoverage {
    /// Coverage over a grid whose goal cells are `candidates`.
    pub fn new(candidates: Vec<bool>) -> DailyCoverage {
        DailyCoverage {
            today: vec![false; candidates.len()],
            candidates,
            per_day: Vec::new(),
        }
    }

    /// Marks a cell visited today.
    pub fn visit(&mut self, cell: usize) {
        if let Some(v) = self.today.get_mut(cell) {
            *v = true;
        }
    }

    /// Fraction of the candidate cells visited so far today.
    pub fn fraction_today(&self) -> f64 {
        let total = self.candidates.iter().filter(|c| **c).count();
        if total == 0 {
            return 0.0;
        }
        let seen = self
            .today
            .iter()
            .zip(&self.candidates)
            .filter(|(v, c)| **v && **c)
            .count();
        seen as f64 / total as f64
    }

    /// Closes the day: records its fraction and starts a new one.
    pub fn end_day(&mut self) {
        self.per_day.push(self.fraction_today());
        self.today.iter_mut().for_each(|v| *v = false);
    }
}

/// The closest two trees of one zone came.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Closest {
    /// The two hosts.
    pub pair: (u32, u32),
    /// Minimum centre-to-centre distance, metres.
    pub distance: f64,
}

impl Closest {
    /// A pair never observed yet.
    pub fn new(pair: (u32, u32)) -> Closest {
        Closest {
            pair,
            distance: f64::INFINITY,
        }
    }

    /// Takes the two centres at the end of a step.
    pub fn observe(&mut self, a: Point, b: Point) {
        self.distance = self.distance.min((a - b).norm());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::geometry::pt;

    fn square() -> Polygon {
        Polygon::new(vec![
            pt(0.0, 0.0),
            pt(10.0, 0.0),
            pt(10.0, 10.0),
            pt(0.0, 10.0),
        ])
        .expect("square")
    }

    fn at(x: f64, y: f64) -> TreeSample {
        TreeSample {
            centre: pt(x, y),
            heading: 0.0,
            wheels: [pt(x + 1.0, y), pt(x, y + 1.0), pt(x - 1.0, y)],
            orientation: [0.0; 3],
            reversed: [false; 3],
            direction: 0.0,
            commanded_w: 0.0,
            waiting: 0.0,
            footprint_radius: 1.5,
            twist_residual: 0.0,
            braked: false,
        }
    }

    #[test]
    fn guard_brakes_are_counted_once_each_with_their_time() {
        let zone = square();
        let mut m = TreeMetrics::new();
        for (k, braked) in [false, true, true, false, true, false]
            .into_iter()
            .enumerate()
        {
            let mut s = at(1.0 + k as f64 * 0.01, 5.0);
            s.braked = braked;
            m.observe(&s, 2.0, &zone, &Keepouts::NONE, &ALERT);
        }
        assert_eq!(m.guard_brakes, 2);
        assert_eq!(m.braked_s, 6.0);
    }

    const ALERT: OperatorAlert = OperatorAlert { after: 100.0 };

    #[test]
    fn acceleration_is_the_change_of_velocity_between_step_middles() {
        let zone = square();
        let mut m = TreeMetrics::new();
        m.observe(&at(1.0, 5.0), 1.0, &zone, &Keepouts::NONE, &ALERT);
        // 0.01 m/s for 1 s, then 0.03 m/s for 3 s (0.09 m): 0.02 m/s more over 2 s.
        m.observe(&at(1.01, 5.0), 1.0, &zone, &Keepouts::NONE, &ALERT);
        assert_eq!(m.max_accel, 0.0, "one velocity, no change yet");
        m.observe(&at(1.10, 5.0), 3.0, &zone, &Keepouts::NONE, &ALERT);
        assert!((m.max_accel - 0.01).abs() < 1e-9, "{}", m.max_accel);
        // A quarter turn at 0.03 m/s: the change of velocity, not of speed.
        m.observe(&at(1.10, 5.09), 3.0, &zone, &Keepouts::NONE, &ALERT);
        let turn = (2.0f64 * 0.03 * 0.03).sqrt() / 3.0;
        assert!((m.max_accel - turn).abs() < 1e-9, "{}", m.max_accel);
    }

    #[test]
    fn distance_speed_exits_and_cusps() {
        let zone = square();
        let mut m = TreeMetrics::new();
        m.observe(&at(8.0, 5.0), 1.0, &zone, &Keepouts::NONE, &ALERT);
        m.observe(&at(8.5, 5.0), 1.0, &zone, &Keepouts::NONE, &ALERT);
        let mut s = at(9.5, 5.0);
        s.direction = PI;
        s.orientation = [0.1, 0.0, -0.2];
        s.reversed = [true, false, false];
        s.twist_residual = 0.02;
        m.observe(&s, 2.0, &zone, &Keepouts::NONE, &ALERT);
        assert!((m.distance - 1.5).abs() < 1e-12);
        assert!((m.max_speed - 0.5).abs() < 1e-12);
        assert!((m.max_slew - 0.1).abs() < 1e-12);
        assert_eq!(m.cusps, 1);
        assert_eq!(m.wheel_reversals, 1);
        assert_eq!(m.max_twist_residual, 0.02);
        // Wheel 0 (x + 1) left at x = 9.5; the trunk did not.
        assert_eq!(m.wheel_exits, [1, 0, 0]);
        assert_eq!(m.trunk_exits, 0);
        assert!(
            (m.min_border_distance - 0.5).abs() < 1e-12,
            "closest at x = 9.5"
        );
        m.observe(&at(10.5, 5.0), 1.0, &zone, &Keepouts::NONE, &ALERT);
        m.observe(&at(10.6, 5.0), 1.0, &zone, &Keepouts::NONE, &ALERT);
        m.observe(&at(9.0, 5.0), 1.0, &zone, &Keepouts::NONE, &ALERT);
        m.observe(&at(10.5, 5.0), 1.0, &zone, &Keepouts::NONE, &ALERT);
        assert_eq!(m.trunk_exits, 2, "each crossing counted once");
        assert_eq!(m.trunk_outside_s, 3.0);
        assert_eq!(m.wheel_exits[0], 1, "wheel 0 never came back in");
        assert!(
            (m.min_border_distance + 0.6).abs() < 1e-12,
            "0.6 m out at worst"
        );
    }

    #[test]
    fn deadlocks_and_the_operator_alert() {
        let mut d = Deadlocks::default();
        for waiting in [0.0, 1.0, 2.0, 3.0, 0.0] {
            d.observe(waiting, 1.0, &ALERT);
        }
        assert_eq!(
            (d.count, d.longest_s, d.total_s, d.alerts),
            (1, 3.0, 3.0, 0)
        );
        for step in 1..=150 {
            d.observe(step as f64, 1.0, &ALERT);
        }
        d.close(&ALERT);
        assert_eq!(
            (d.count, d.longest_s, d.alerts, d.unalerted),
            (2, 150.0, 1, 0)
        );
        // Without a search period, a wait is one failed search.
        assert_eq!(d.no_goal, 2);
        // Every 10 s: a wait of 35 s is the first failed search and three more (at 10, 20, 30 s).
        let mut every = Deadlocks::new(10.0);
        for waiting in [1.0, 2.0, 35.0, 0.0, 9.0, 0.0] {
            every.observe(waiting, 1.0, &ALERT);
        }
        assert_eq!((every.count, every.no_goal), (2, 4 + 1));
        // An alert that never fires leaves the long wait unalerted.
        let never = OperatorAlert {
            after: f64::INFINITY,
        };
        let mut quiet = Deadlocks::default();
        quiet.observe(500.0, 1.0, &never);
        quiet.close(&OperatorAlert { after: 100.0 });
        assert_eq!(quiet.unalerted, 1);
    }

    #[test]
    fn the_footprint_gap_to_obstacles() {
        let zone = square();
        let plinth = Polygon::new(vec![pt(4.0, 4.0), pt(6.0, 4.0), pt(6.0, 6.0), pt(4.0, 6.0)])
            .expect("plinth");
        let obstacles = [&plinth];
        let keepouts = Keepouts {
            obstacles: &obstacles,
            translation_only: &[],
        };
        let mut m = TreeMetrics::new();
        assert_eq!(m.min_obstacle_gap, f64::INFINITY);
        m.observe(&at(9.0, 5.0), 1.0, &zone, &keepouts, &ALERT);
        assert!(
            (m.min_obstacle_gap - 1.5).abs() < 1e-12,
            "3 m from the plinth, 1.5 m disc"
        );
        // The trunk 1 m from the plinth: the disc overlaps it by 0.5 m.
        m.observe(&at(7.0, 5.0), 1.0, &zone, &keepouts, &ALERT);
        assert!((m.min_obstacle_gap + 0.5).abs() < 1e-12);
        assert!(footprint_gap(&plinth, pt(5.0, 5.0), 1.5) < -1.5, "inside");
    }

    #[test]
    fn rotation_in_translation_only_regions() {
        let zone = square();
        let court = Polygon::new(vec![pt(0.0, 0.0), pt(5.0, 0.0), pt(5.0, 5.0), pt(0.0, 5.0)])
            .expect("court");
        let courts = [&court];
        let keepouts = Keepouts {
            obstacles: &[],
            translation_only: &courts,
        };
        let mut m = TreeMetrics::new();
        let mut s = at(2.0, 2.0);
        m.observe(&s, 1.0, &zone, &keepouts, &ALERT);
        s.heading = 0.01;
        s.commanded_w = -0.2;
        m.observe(&s, 1.0, &zone, &keepouts, &ALERT);
        // The trunk off the court but a wheel still over it (footprint 1.5 m): it counts.
        s.centre = pt(6.0, 2.0);
        s.heading = 0.03;
        m.observe(&s, 1.0, &zone, &keepouts, &ALERT);
        s.centre = pt(7.0, 7.0);
        s.heading = 1.0;
        m.observe(&s, 1.0, &zone, &keepouts, &ALERT);
        assert!((m.rotation_translation_only - 0.03).abs() < 1e-12);
        assert_eq!(m.max_w_translation_only, 0.2);
        assert_eq!(m.translation_only_s, 2.0);
    }

    #[test]
    fn coverage_per_day_and_closest_pair() {
        let mut c = DailyCoverage::new(vec![true, true, false, true]);
        c.visit(0);
        c.visit(2);
        c.visit(99);
        assert!((c.fraction_today() - 1.0 / 3.0).abs() < 1e-12);
        c.end_day();
        c.visit(1);
        c.visit(3);
        c.visit(0);
        c.end_day();
        assert_eq!(c.per_day.len(), 2);
        assert!((c.per_day[1] - 1.0).abs() < 1e-12);
        let mut closest = Closest::new((2, 3));
        closest.observe(pt(0.0, 0.0), pt(3.0, 4.0));
        closest.observe(pt(0.0, 0.0), pt(6.0, 8.0));
        assert_eq!(closest.distance, 5.0);
    }
}
