//! One tick's decision for one tree, pure: algorithm D-3 (goals, waits) and the safety rules around
//! it (operator stop, back inside first, never close in on another tree, no rotation near a
//! translation-only region). Time is passed in; the only randomness (the `random` strategy) comes
//! from the caller's seeded generator.
//!
//! [`decide`] reads the tree ([`TreeView`]), where it is ([`World`]) and what it carried from the
//! previous tick ([`Pursuit`]), and answers a [`Decision`]; the caller smooths the goal speeds
//! (D.4.3, [`crate::motion::smooth`]) and turns them into turret targets (eq. D-1).

use rand::Rng;
use transhumus_proto::geometry::{pt, Point, Polygon};
use transhumus_proto::site::Site;
use transhumus_proto::{AgvState, GoalState};

use crate::goal::{choose_goal, Memory, Surroundings, ZoneGrid};
use crate::guard::{guard, Brake, Moving};
use crate::motion::{direction_to_goal, speeds_from_probes, Velocity};
use crate::trajectory::Strategy;

/// Margin added to the separation before a tree holds still rather than closing in, metres.
pub const HOLD_MARGIN: f64 = 0.5;

/// Where a tree stands with its goal (algorithm D-3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Goal {
    /// No goal: one is chosen at the next tick (start, goal reached, or given up behind another tree).
    Choosing,
    /// Driving to `goal`, chosen for `kind`.
    Driving {
        /// The goal, metres, site frame.
        goal: Point,
        /// Why it was chosen (published as `state`).
        kind: GoalState,
    },
    /// No goal was reachable: wait in place until `until`, then choose again (D-3, lines 19–22).
    Waiting {
        /// Mission time at which to look again, seconds.
        until: f64,
    },
}

impl Goal {
    /// The goal being driven to, if any.
    pub fn target(self) -> Option<(Point, GoalState)> {
        match self {
            Goal::Driving { goal, kind } => Some((goal, kind)),
            Goal::Choosing | Goal::Waiting { .. } => None,
        }
    }
}

/// What a tree carries from one tick to the next for its decisions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pursuit {
    /// Its goal, or why it has none.
    pub goal: Goal,
    /// D-3's machine state: which map the next goal comes from (1 sun, 2 shade, 0 least visited).
    pub machine_state: u8,
    /// Since when no goal has been reachable (consecutive waits count as one); published as
    /// `waiting`.
    pub waiting_since: Option<f64>,
    /// Since when it has been holding behind another tree.
    pub hold_since: Option<f64>,
}

impl Pursuit {
    /// A tree that has just started: no goal yet, the sun first.
    pub fn start() -> Pursuit {
        Pursuit {
            goal: Goal::Choosing,
            machine_state: 1,
            waiting_since: None,
            hold_since: None,
        }
    }

    /// An operator's destination: drive there now, forgetting waits and holds.
    pub fn operator_destination(self, destination: Point) -> Pursuit {
        Pursuit {
            goal: Goal::Driving {
                goal: destination,
                kind: GoalState::Operator,
            },
            waiting_since: None,
            hold_since: None,
            ..self
        }
    }
}

/// What [`decide`] reads of the tree's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TreeView {
    /// Platform centre, metres, site frame.
    pub position: Point,
    /// Platform heading, radians.
    pub a: f64,
    /// Current linear speed, [0, 1] of the trunk limit.
    pub v: f64,
    /// Current angular speed, [-1, 1].
    pub w: f64,
    /// Current direction of motion, platform frame.
    pub t: f64,
    /// Goal direction of the previous tick (kept while there is no goal).
    pub tg: f64,
    /// Normalised probes s1, s2, s3.
    pub gm: [f64; 3],
    /// Inside its zone.
    pub inside: bool,
    /// Operator stop.
    pub stop: bool,
    /// Trunk velocity the wheels measure, site frame, m/s ([`crate::guard::measured_motion`]).
    pub measured: Point,
}

impl TreeView {
    /// The view of a published state, with the trunk velocity its wheels measure
    /// ([`crate::guard::measured_motion`]).
    pub fn of(state: &AgvState, measured: Point) -> TreeView {
        TreeView {
            measured,
            position: pt(state.x, state.y),
            a: state.a,
            v: state.v,
            w: state.w,
            t: state.t,
            tg: state.tg,
            gm: state.gm,
            inside: state.inside,
            stop: state.stop,
        }
    }
}

/// Where the tree is: its zone's grid and maps, the site's rules, the other trees.
pub struct World<'a> {
    /// The site (motion constants, translation-only regions).
    pub site: &'a Site,
    /// How goals are chosen.
    pub strategy: Strategy,
    /// The zone's grid of goal cells.
    pub grid: &'a ZoneGrid,
    /// What the tree remembers of its zone.
    pub memory: &'a Memory,
    /// Zone, obstacles and the other trees' paths, for the path checks.
    pub around: Surroundings<'a>,
    /// The trunk's speed limit, m/s (for the braking distance near a translation-only region).
    pub trunk: f64,
    /// Radius of the platform's footprint, metres (the guard's limit to obstacles).
    pub footprint: f64,
    /// The trajectory's period, seconds.
    pub period: f64,
}

/// What one tick decided for one tree.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision {
    /// The operator's stop: every speed and target to zero now; nothing else changes.
    Halt,
    /// Drive with these goal speeds (before the smoothing of D.4.3).
    Drive(Drive),
}

/// The goal speeds of a tick and what the tree carries to the next one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive {
    /// Goal linear speed, angular speed and direction (published as `vg`, `wg`, `tg`).
    pub speeds: Velocity,
    /// The goal side of the tree after this tick.
    pub pursuit: Pursuit,
    /// Inside a translation-only region: the current rotation stops at once, not only the goal.
    pub stop_rotation: bool,
    /// Seconds the tree has been without a reachable goal (published as `waiting`; 0 when moving).
    pub waiting: f64,
    /// This tick began a D-3 wait (no goal was reachable and the tree was not already waiting):
    /// counted in the published `waits`.
    pub wait_started: bool,
    /// The motion guard's brake, if it brakes this tick ([`crate::guard`]): a soft one is already
    /// in `speeds` (goal speed 0); a hard one also sets the current speed to 0 at once.
    pub brake: Option<Brake>,
}

/// One tick of algorithm D-3 and its safety rules for one tree at mission time `now`.
pub fn decide(
    view: &TreeView,
    world: &World<'_>,
    pursuit: Pursuit,
    now: f64,
    rng: &mut impl Rng,
) -> Decision {
    if view.stop {
        return Decision::Halt;
    }
    let motion = &world.site.motion;
    let position = view.position;
    let mut pursuit = pursuit;
    // Back inside first: the nearest valid cell, whatever the strategy (and whatever wait was on).
    if !view.inside {
        if let Some(cell) = nearest_cell(world.grid, position) {
            pursuit.goal = Goal::Driving {
                goal: world.grid.centre(cell),
                kind: GoalState::Unexplored,
            };
        }
    }
    let look_again = match pursuit.goal {
        Goal::Choosing => true,
        Goal::Driving { goal, .. } => (goal - position).norm() < motion.goal_reached,
        Goal::Waiting { until } => now >= until,
    };
    let mut wait_started = false;
    if look_again {
        pursuit.goal = match choose(world, position, &mut pursuit.machine_state, rng) {
            Some((goal, kind)) => {
                pursuit.waiting_since = None;
                Goal::Driving { goal, kind }
            }
            None => {
                wait_started = pursuit.waiting_since.is_none();
                pursuit.waiting_since.get_or_insert(now);
                Goal::Waiting {
                    until: now + motion.wait,
                }
            }
        };
    }
    let (s1_speed, s2_speed) = speeds_from_probes(view.gm);
    let mut speeds = Velocity {
        v: s1_speed,
        w: s2_speed,
        t: view.tg,
    };
    match pursuit.goal {
        Goal::Driving { goal, .. } => speeds.t = direction_to_goal(position, view.a, goal),
        // Lines 19–22: no reachable goal, wait in place, still turning with the probe.
        Goal::Choosing | Goal::Waiting { .. } => speeds.v = 0.0,
    }
    // Never close in on another tree of the zone: hold, and look for another goal after a while.
    let heading = view.a + view.t;
    let closing = world.around.others.iter().any(|&(other, _)| {
        let to_other = other - position;
        to_other.norm() < motion.separation + HOLD_MARGIN
            && to_other.dot(&pt(heading.cos(), heading.sin())) > 0.0
    });
    // Nor let the motion as it is (lagging behind the straight path) carry the trunk or the
    // footprint into a clearance before it could stop: brake, and hold as behind another tree.
    let brake = guard(
        &world.around,
        &Moving {
            position,
            measured: view.measured,
            ordered: pt(heading.cos(), heading.sin()) * (view.v * world.trunk),
            deceleration: motion.ramp_v * world.trunk,
            period: world.period,
            border_margin: motion.border_margin,
        },
        world.footprint,
    );
    if (closing || brake.is_some()) && speeds.v > 0.0 {
        speeds.v = 0.0;
        let since = *pursuit.hold_since.get_or_insert(now);
        if now - since > motion.wait {
            pursuit.goal = Goal::Choosing;
            pursuit.hold_since = None;
        }
    } else {
        pursuit.hold_since = None;
    }
    // No rotation in or near a translation-only region (the MONA tennis court).
    let braking = view.w.abs() / motion.ramp_w * view.v.max(speeds.v) * world.trunk;
    let regions = &world.site.translation_only;
    let near_court = regions.iter().any(|r| {
        r.polygon.contains(position)
            || r.polygon.boundary_distance(position) < world.around.margins.translation + braking
    });
    let on_court = regions.iter().any(|r| r.polygon.contains(position));
    if near_court {
        speeds.w = 0.0;
    }
    Decision::Drive(Drive {
        speeds,
        pursuit,
        stop_rotation: on_court,
        waiting: pursuit.waiting_since.map_or(0.0, |since| now - since),
        wait_started,
        brake,
    })
}

/// The candidate cell nearest to `position`.
fn nearest_cell(grid: &ZoneGrid, position: Point) -> Option<usize> {
    (0..grid.len())
        .filter(|&c| grid.candidate[c])
        .min_by(|&a, &b| {
            (grid.centre(a) - position)
                .norm()
                .total_cmp(&(grid.centre(b) - position).norm())
        })
}

/// The next goal by the world's strategy, `None` when none is reachable.
fn choose(
    world: &World<'_>,
    position: Point,
    machine_state: &mut u8,
    rng: &mut impl Rng,
) -> Option<(Point, GoalState)> {
    let motion = &world.site.motion;
    match world.strategy {
        Strategy::Sapflow => {
            let (chosen, next) = choose_goal(
                world.memory,
                world.grid,
                &world.around,
                position,
                *machine_state,
                motion.goal_tries,
                motion.goal_reached,
            );
            *machine_state = next;
            chosen.map(|c| (c.goal, c.kind))
        }
        Strategy::Random => {
            let cells: Vec<usize> = (0..world.grid.len())
                .filter(|&c| world.grid.candidate[c])
                .collect();
            (0..motion.goal_tries).find_map(|_| {
                if cells.is_empty() {
                    return None;
                }
                let goal = world.grid.centre(cells[rng.gen_range(0..cells.len())]);
                world
                    .around
                    .path_clear(position, goal)
                    .then_some((goal, GoalState::Random))
            })
        }
        Strategy::Destination => None,
    }
}

/// The obstacles of a site as the polygons [`Surroundings`] reads.
pub fn obstacle_polygons(site: &Site) -> Vec<&Polygon> {
    site.obstacles.iter().map(|o| &o.polygon).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::direction_to_goal;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A 20 m square zone, a 1 m grid, a translation-only square in one corner.
    const SQUARE: &str = r#"
name = "square"
grid = 1.0
probe_range = [0.0, 50.0]

[motion]
goal_reached = 1.0
border_margin = 1.0
separation = 5.0
goal_tries = 10
wait = 10.0

[[zones]]
name = "square"
polygon = [[0.0, 0.0], [20.0, 0.0], [20.0, 20.0], [0.0, 20.0]]

[[agvs]]
host = 2
name = "tree"
zone = "square"
start = [5.0, 5.0, 0.0]

[[translation_only]]
name = "court"
polygon = [[14.0, 14.0], [20.0, 14.0], [20.0, 20.0], [14.0, 20.0]]
"#;

    struct Fixture {
        site: Site,
        grid: ZoneGrid,
        memory: Memory,
    }

    fn fixture() -> Fixture {
        let site = Site::from_toml(SQUARE, "square.toml").expect("site");
        let zone = site.zones[0].polygon.clone();
        let grid = ZoneGrid::new(&zone, &[], site.grid, site.agvs[0].margins(&site.motion));
        let memory = Memory::new(&grid);
        Fixture { site, grid, memory }
    }

    fn view(x: f64, y: f64) -> TreeView {
        TreeView {
            position: pt(x, y),
            a: 0.0,
            v: 0.0,
            w: 0.0,
            t: 0.0,
            tg: 0.25,
            gm: [0.8, 0.9, 0.5],
            inside: true,
            stop: false,
            measured: pt(0.0, 0.0),
        }
    }

    fn run(
        fx: &Fixture,
        strategy: Strategy,
        others: &[(Point, Point)],
        view: &TreeView,
        pursuit: Pursuit,
        now: f64,
    ) -> Decision {
        let zone = &fx.site.zones[0].polygon;
        let world = World {
            site: &fx.site,
            strategy,
            grid: &fx.grid,
            memory: &fx.memory,
            around: Surroundings {
                zone,
                obstacles: &[],
                others,
                margins: fx.site.agvs[0].margins(&fx.site.motion),
                separation: fx.site.motion.separation,
            },
            trunk: 0.99 / 60.0,
            footprint: fx.site.agvs[0].footprint_radius(),
            period: 1.0,
        };
        decide(
            view,
            &world,
            pursuit,
            now,
            &mut ChaCha8Rng::seed_from_u64(7),
        )
    }

    fn drive(decision: Decision) -> Drive {
        match decision {
            Decision::Drive(drive) => drive,
            Decision::Halt => panic!("expected a drive, got a halt"),
        }
    }

    fn driving(goal: Point) -> Pursuit {
        Pursuit {
            goal: Goal::Driving {
                goal,
                kind: GoalState::Sun,
            },
            ..Pursuit::start()
        }
    }

    #[test]
    fn the_operator_stop_halts_whatever_the_goal() {
        let fx = fixture();
        let mut stopped = view(5.0, 5.0);
        stopped.stop = true;
        let decision = run(
            &fx,
            Strategy::Sapflow,
            &[],
            &stopped,
            driving(pt(9.0, 9.0)),
            0.0,
        );
        assert_eq!(decision, Decision::Halt);
    }

    #[test]
    fn a_tree_without_goal_chooses_one_and_heads_for_it_at_the_probe_speeds() {
        let fx = fixture();
        let here = view(5.0, 5.0);
        let d = drive(run(
            &fx,
            Strategy::Sapflow,
            &[],
            &here,
            Pursuit::start(),
            0.0,
        ));
        let Goal::Driving { goal, kind } = d.pursuit.goal else {
            panic!("a goal in an empty square: {:?}", d.pursuit.goal);
        };
        // No sap flow recorded yet: the least visited cell (eq. D-3's fallback).
        assert_eq!(kind, GoalState::Unexplored);
        assert!(fx.site.zones[0].polygon.contains(goal));
        // Eq. D-2 from gm, eq. D-3 towards the goal.
        assert_eq!(d.speeds.v, 0.8);
        assert!((d.speeds.w - 0.8).abs() < 1e-12);
        assert_eq!(d.speeds.t, direction_to_goal(here.position, here.a, goal));
        assert_eq!(d.waiting, 0.0);
    }

    #[test]
    fn a_reached_goal_gives_way_to_a_new_one() {
        let fx = fixture();
        let at = pt(5.0, 5.0);
        let d = drive(run(
            &fx,
            Strategy::Sapflow,
            &[],
            &view(5.3, 5.0),
            driving(at),
            1.0,
        ));
        let (goal, _) = d.pursuit.goal.target().expect("a new goal");
        assert!(
            (goal - at).norm() >= fx.site.motion.goal_reached,
            "{goal:?}"
        );
        // Not reached yet: the goal is kept.
        let far = pt(15.0, 5.0);
        let d = drive(run(
            &fx,
            Strategy::Sapflow,
            &[],
            &view(5.0, 5.0),
            driving(far),
            1.0,
        ));
        assert_eq!(d.pursuit.goal.target().map(|(g, _)| g), Some(far));
    }

    #[test]
    fn outside_its_zone_a_tree_heads_back_to_the_nearest_cell_even_while_waiting() {
        let fx = fixture();
        let mut outside = view(-2.0, 5.2);
        outside.inside = false;
        let waiting = Pursuit {
            goal: Goal::Waiting { until: 100.0 },
            waiting_since: Some(0.0),
            ..Pursuit::start()
        };
        let d = drive(run(&fx, Strategy::Destination, &[], &outside, waiting, 5.0));
        let Goal::Driving { goal, kind } = d.pursuit.goal else {
            panic!("back inside first: {:?}", d.pursuit.goal);
        };
        assert_eq!(kind, GoalState::Unexplored);
        assert!(
            goal.x < 3.0 && (goal.y - 5.0).abs() < 1.0,
            "nearest cell: {goal:?}"
        );
        assert!(d.speeds.v > 0.0, "it drives, it does not wait outside");
    }

    #[test]
    fn with_no_reachable_goal_it_waits_in_place_turning_with_the_probe_then_looks_again() {
        let fx = fixture();
        let here = view(5.0, 5.0);
        // `destination` chooses nothing by itself: lines 19–22 of D-3.
        let d = drive(run(
            &fx,
            Strategy::Destination,
            &[],
            &here,
            Pursuit::start(),
            2.0,
        ));
        assert_eq!(d.pursuit.goal, Goal::Waiting { until: 12.0 });
        assert_eq!(d.speeds.v, 0.0);
        assert!((d.speeds.w - 0.8).abs() < 1e-12, "still turning with s2");
        assert_eq!(d.speeds.t, here.tg, "direction kept");
        assert_eq!(d.waiting, 0.0);
        assert!(d.wait_started, "one wait begins (counted in `waits`)");
        // Still waiting 5 s later: the wait counts on.
        let later = drive(run(&fx, Strategy::Destination, &[], &here, d.pursuit, 7.0));
        assert_eq!(later.pursuit.goal, Goal::Waiting { until: 12.0 });
        assert_eq!(later.waiting, 5.0);
        assert!(!later.wait_started);
        // Past the wait it looks again; a second failed look keeps counting from the first.
        let again = drive(run(
            &fx,
            Strategy::Destination,
            &[],
            &here,
            later.pursuit,
            12.5,
        ));
        assert_eq!(again.pursuit.goal, Goal::Waiting { until: 22.5 });
        assert_eq!(again.waiting, 10.5);
        assert!(!again.wait_started, "the same wait, not a new one");
        // With goals reachable again (the sap-flow strategy) it drives and the wait ends.
        let moving = drive(run(&fx, Strategy::Sapflow, &[], &here, again.pursuit, 23.0));
        assert!(moving.pursuit.goal.target().is_some());
        assert_eq!(moving.waiting, 0.0);
        assert_eq!(moving.pursuit.waiting_since, None);
        assert!(!moving.wait_started);
    }

    #[test]
    fn it_holds_behind_a_tree_ahead_and_gives_its_goal_up_after_the_wait() {
        let fx = fixture();
        let here = view(5.0, 5.0);
        let ahead = [(pt(9.0, 5.0), pt(9.0, 5.0))];
        let goal = pt(15.0, 5.0);
        let d = drive(run(
            &fx,
            Strategy::Sapflow,
            &ahead,
            &here,
            driving(goal),
            1.0,
        ));
        assert_eq!(d.speeds.v, 0.0, "no closing in");
        assert_eq!(d.pursuit.hold_since, Some(1.0));
        assert_eq!(d.pursuit.goal.target().map(|(g, _)| g), Some(goal));
        let still = drive(run(&fx, Strategy::Sapflow, &ahead, &here, d.pursuit, 10.0));
        assert_eq!(still.pursuit.goal.target().map(|(g, _)| g), Some(goal));
        let given_up = drive(run(
            &fx,
            Strategy::Sapflow,
            &ahead,
            &here,
            still.pursuit,
            11.5,
        ));
        assert_eq!(given_up.pursuit.goal, Goal::Choosing);
        assert_eq!(given_up.pursuit.hold_since, None);
        // A tree behind it does not hold it.
        let behind = [(pt(1.5, 5.0), pt(1.5, 5.0))];
        let free = drive(run(
            &fx,
            Strategy::Sapflow,
            &behind,
            &here,
            driving(goal),
            1.0,
        ));
        assert_eq!(free.speeds.v, 0.8);
        assert_eq!(free.pursuit.hold_since, None);
    }

    #[test]
    fn the_guard_brakes_a_tree_whose_wheels_carry_it_to_the_border() {
        use crate::guard::Restraint;
        let fx = fixture();
        // Driving along the southern border to a goal east of it, 0.8 m in; the wheels still carry
        // the trunk south-east (the turrets lag behind a turn).
        let goal = pt(15.0, 0.8);
        let full = 0.99 / 60.0;
        let mut here = view(5.0, 0.8);
        here.v = 1.0;
        here.measured = pt(full * 0.6, -full * 0.8);
        let d = drive(run(&fx, Strategy::Sapflow, &[], &here, driving(goal), 1.0));
        assert_eq!(d.brake, Some(Brake::Soft(Restraint::Border)));
        assert_eq!(d.speeds.v, 0.0, "goal speed to zero");
        assert_eq!(d.pursuit.hold_since, Some(1.0), "held as behind a tree");
        // Closer, it would stop outside the zone: at once.
        here.position = pt(5.0, 0.3);
        let d = drive(run(&fx, Strategy::Sapflow, &[], &here, driving(goal), 1.0));
        assert_eq!(d.brake, Some(Brake::Hard(Restraint::Border)));
        // Once the wheels follow the order along the border, it drives on.
        here.measured = pt(full, 0.0);
        let d = drive(run(&fx, Strategy::Sapflow, &[], &here, driving(goal), 2.0));
        assert_eq!(d.brake, None);
        assert_eq!(d.speeds.v, 0.8);
    }

    #[test]
    fn no_rotation_on_or_near_a_translation_only_region() {
        let fx = fixture();
        let goal = pt(16.0, 16.5);
        let on = drive(run(
            &fx,
            Strategy::Sapflow,
            &[],
            &view(16.0, 16.0),
            driving(goal),
            1.0,
        ));
        assert_eq!(on.speeds.w, 0.0);
        assert!(
            on.stop_rotation,
            "the current rotation stops at once on the court"
        );
        let near = drive(run(
            &fx,
            Strategy::Sapflow,
            &[],
            &view(13.5, 13.5),
            driving(goal),
            1.0,
        ));
        assert_eq!(near.speeds.w, 0.0, "within the translation margin");
        assert!(!near.stop_rotation);
        // The trunk 2.3 m from the court: past the 1 m margin, but a wheel (1.18 m out, in a tub
        // of 1.5 m) would reach within 1 m of it while turning — the footprint's margin applies.
        let wheels_near = drive(run(
            &fx,
            Strategy::Sapflow,
            &[],
            &view(11.7, 16.0),
            driving(goal),
            1.0,
        ));
        assert_eq!(wheels_near.speeds.w, 0.0, "the footprint keeps its margin");
        let far = drive(run(
            &fx,
            Strategy::Sapflow,
            &[],
            &view(5.0, 5.0),
            driving(goal),
            1.0,
        ));
        assert!(far.speeds.w != 0.0);
    }

    #[test]
    fn an_operator_destination_replaces_the_goal_and_forgets_waits_and_holds() {
        let busy = Pursuit {
            goal: Goal::Waiting { until: 50.0 },
            machine_state: 2,
            waiting_since: Some(3.0),
            hold_since: Some(4.0),
        };
        let sent = busy.operator_destination(pt(7.0, 8.0));
        assert_eq!(
            sent.goal,
            Goal::Driving {
                goal: pt(7.0, 8.0),
                kind: GoalState::Operator
            }
        );
        assert_eq!((sent.waiting_since, sent.hold_since), (None, None));
        assert_eq!(sent.machine_state, 2, "D-3 resumes where it was afterwards");
    }
}
