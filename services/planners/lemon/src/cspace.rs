//! Links for a car-like body where the hybrid A* gives up: a route through the body's
//! configuration space, then driven by Reeds–Shepp curves.
//!
//! Why: with the scrubber, failed hybrid A* searches were 89 % of the search time on floor 5
//! (133 of 231 searches, 6.1 s of 6.9 s), every one of them running to its expansion bound. A
//! flood of the body's free configurations (pixel centres, 32 headings of half a turn, the body
//! shrunk by half a pixel) found both ends of every one of them connected to the start: a lane
//! that ends beside a wall in a corridor the body can barely turn in, a 0.8 m door that the
//! 0.7 m body must take square. A car that drives forwards and backwards can follow any path of
//! free configurations (it is small-time locally controllable, the argument of Laumond's
//! planner), so such links exist; the lattice of arcs of the turning radius is what does not
//! find them.
//!
//! How: an A* over continuous poses on a lattice of cells of two pixels and [`HEADINGS`]
//! headings. A pose moves by straight steps forwards and backwards, by arcs of the turning
//! radius forwards and backwards (the hybrid A*'s motions), and by the two manoeuvres a car needs
//! where it cannot turn: the shortest Reeds–Shepp curves that shift the body sideways by a step
//! ([`LATERAL_COST`] times the step's cost) and that turn it on the spot by one heading
//! ([`TURN_COST`]). The poses keep the plan's 2 mm off the walls ([`Bitmap::footprint_free`]: a
//! lane that ends beside a wall has no more), the arcs and manoeuvres [`PIECE_MARGIN`]. The search
//! is guided by the distance to the goal over the pixels where the body is free at some heading
//! (it takes the doors the body fits through, where the straight line and the coarse graph's
//! distance lead into walls), and by the turn from the pose's heading to the direction in which
//! that distance falls. Near the goal every pose tries the curve to it. The route is then driven
//! by the cheapest collision-free Reeds–Shepp (or Dubins) curve from each of its poses to the
//! furthest one such a curve reaches, else by its own steps ([`drive_route`]).
//!
//! Measured (scrubber, the corpus): see services/planners/lemon/BENCHMARKS.md, thirteenth
//! session.

use crate::bitmap::{floor_fast, Bitmap};
use crate::budget::Budget;
use crate::curves::{dubins_shortest, reeds_shepp, reeds_shepp_shortest, Curve, CurveSeg, SegKind};
use crate::geom::{pose, wrap_angle, Pose, PoseExt};
use crate::planner::{curve_free, curve_free_with_margin, merge_segs, time_cost, HeapItem, KeyMap};
use crate::robot::RobotConfig;
use std::collections::BinaryHeap;
use std::f64::consts::PI;

/// Headings of the route's lattice over a whole turn.
pub const HEADINGS: usize = 64;
/// Cost factor of a sideways step (against one along the heading).
pub const LATERAL_COST: f64 = 4.0;
/// Cost (m) of turning on the spot by one heading of [`HEADINGS`].
pub const TURN_COST: f64 = 0.1;
/// Margin (m) round the body of the route's arcs and manoeuvres and of the curves that drive
/// the route: more than the whole link's 2 mm, with which the link is checked again as driven (a
/// piece's samples fall elsewhere along the whole curve; with 6 mm, one sample of a 13 m link on
/// floor 5 touched a pixel centre).
pub const PIECE_MARGIN: f64 = 0.01;
/// Weight of the A* heuristic: a greedier search (when it was chosen, on two links of floor 5
/// through doors, 30 800 and 13 600 poses expanded against 29 600 and 24 400 with no weight).
const HEURISTIC_WEIGHT: f64 = 1.5;
/// Lattice cell (pixels).
const CELL_PX: f64 = 2.0;
/// Within this many cells of the goal, every pose expanded tries the curve to it.
const SHOT_CELLS: f64 = 4.0;

/// The route searches of a plan, with what they learn of the map: whether the body is free at
/// some heading on a pixel (the distance heuristic's pixels), kept from one route to the next.
#[derive(Debug, Default)]
pub struct ConfigSpace {
    /// Pixels between the clearances that decide alone, by index: whether the body is free
    /// there at one of 16 headings of half a turn.
    passable: KeyMap<usize, bool>,
}

struct RouteNode {
    pose: Pose,
    g: f64,
    parent: usize,
    /// The move from the parent, an index into the route's moves.
    mv: u8,
}

/// A route of free configurations ([`ConfigSpace::route`]): its poses and, between each pose
/// and the next, a collision-free curve that drives it.
#[derive(Debug, Clone)]
pub struct Route {
    /// From the link's start to its end, both included.
    pub poses: Vec<Pose>,
    /// `steps[i]` drives from `poses[i]` to `poses[i + 1]`.
    pub steps: Vec<Curve>,
}

impl ConfigSpace {
    /// Route searches that know nothing of the map yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// True when the body, shrunk by half a pixel (a pose off the pixel's centre, at a heading
    /// between the ones tried, may be free where the centre is not), is free centred on pixel
    /// `k` at one of 16 headings of half a turn.
    fn passable(&mut self, bm: &Bitmap, robot: &RobotConfig, k: usize) -> bool {
        let c = bm.clearance[k] as f64;
        let slack = bm.res * std::f64::consts::FRAC_1_SQRT_2;
        // (Never more than a quarter of the body's smaller side, on a map of coarse pixels.)
        let margin = -(bm.res / 2.0).min(robot.width.min(robot.length) / 4.0);
        let (hw, hl) = (robot.width / 2.0 + margin, robot.length / 2.0 + margin);
        if c - slack > hw.hypot(hl) {
            return true;
        }
        if c + slack < hw.min(hl) {
            return false;
        }
        *self.passable.entry(k).or_insert_with(|| {
            let p = bm.pixel_center(k % bm.width, k / bm.width);
            (0..16).any(|b| {
                let q = pose(p.x, p.y, bm.angle + b as f64 * PI / 16.0);
                bm.footprint_free_with_margin(&q, robot, margin)
            })
        })
    }

    /// A route of free configurations from `a` to `b`, or `None` when none was found within
    /// `max_expansions` poses or the budget.
    pub fn route(
        &mut self,
        bm: &Bitmap,
        robot: &RobotConfig,
        a: &Pose,
        b: &Pose,
        max_expansions: usize,
        budget: &dyn Budget,
    ) -> Option<Route> {
        // Asked first: a plan whose time is up still asks for the links of the lanes left, and
        // the distance heuristic alone can take a tenth of a second (scrubber, floor 24 with
        // partial arcs round specks: 468 lanes left, 39.5 s for a 10 s limit).
        if budget.exhausted() {
            return None;
        }
        let cell = bm.res * CELL_PX;
        let r = robot.turning_radius;
        let origin = pose(0.0, 0.0, 0.0);
        let step = cell * std::f64::consts::SQRT_2;
        let turn = 2.0 * PI / HEADINGS as f64;
        let key = |q: &Pose| -> (i64, i64, i64) {
            let (u, v) = bm.to_local(&q.point());
            (
                floor_fast(u / cell) as i64,
                floor_fast(v / cell) as i64,
                ((q.heading - bm.angle).rem_euclid(2.0 * PI) / turn).round() as i64
                    % HEADINGS as i64,
            )
        };
        // The moves as curves (the same from every pose) and their costs: straight steps
        // forwards and backwards, the shortest Reeds–Shepp manoeuvres that shift the body
        // sideways or turn it on the spot, and arcs of the turning radius forwards and
        // backwards (the hybrid A*'s).
        let one = |kind: SegKind, d: f64| Curve {
            segs: vec![CurveSeg { kind, length: d }],
            radius: r,
        };
        let rs = |q: Pose| reeds_shepp(&origin, &q, r);
        let moves: [(Curve, f64); 10] = [
            (one(SegKind::Straight, step), step),
            (one(SegKind::Straight, -step), step),
            (rs(pose(0.0, step, 0.0)), LATERAL_COST * step),
            (rs(pose(0.0, -step, 0.0)), LATERAL_COST * step),
            (rs(pose(0.0, 0.0, turn)), TURN_COST),
            (rs(pose(0.0, 0.0, -turn)), TURN_COST),
            (one(SegKind::Left, step), step),
            (one(SegKind::Right, step), step),
            (one(SegKind::Left, -step), step),
            (one(SegKind::Right, -step), step),
        ];
        // How far each move takes the body's centre from where it starts: where the clearance
        // holds the body's circumcircle that much further out, the move is free without a test.
        let circum = (robot.width / 2.0 + PIECE_MARGIN).hypot(robot.length / 2.0 + PIECE_MARGIN);
        let slack = bm.res * std::f64::consts::FRAC_1_SQRT_2;
        let open_beyond: Vec<f64> = moves
            .iter()
            .map(|(c, _)| {
                let reach = c
                    .sample(&origin, bm.res / 4.0)
                    .iter()
                    .map(|(q, _)| q.x.hypot(q.y))
                    .fold(0.0, f64::max);
                circum + reach + slack
            })
            .collect();
        let geo = PixelGeodesic::from_goal(self, bm, robot, b, a, budget)?;
        let h = |q: &Pose| -> f64 {
            let dg = geo.at(bm, q);
            let d = q.point().dist(&b.point()).max(dg);
            let mut turns = wrap_angle(q.heading - b.heading).abs() / turn;
            // Away from the goal, the turns to face (or back along) the way the distance falls.
            if dg > 1.0 {
                if let Some(phi) = geo.descent(bm, q) {
                    let off = wrap_angle(q.heading - phi).abs();
                    turns = turns.max(off.min(PI - off) / turn);
                }
            }
            HEURISTIC_WEIGHT * (d + turns * TURN_COST)
        };
        let mut nodes = vec![RouteNode {
            pose: *a,
            g: 0.0,
            parent: usize::MAX,
            mv: 0,
        }];
        let mut best: KeyMap<(i64, i64, i64), f64> = KeyMap::default();
        best.insert(key(a), 0.0);
        let mut heap = BinaryHeap::new();
        heap.push(HeapItem { cost: h(a), idx: 0 });
        let mut expansions = 0usize;
        let mut found = None;
        while let Some(HeapItem { idx, .. }) = heap.pop() {
            let (q, gq) = (nodes[idx].pose, nodes[idx].g);
            if best.get(&key(&q)).is_some_and(|&bg| gq > bg + 1e-9) {
                continue;
            }
            if q.point().dist(&b.point()) <= SHOT_CELLS * cell {
                if let Some(last) = connect(bm, robot, &q, b, true) {
                    found = Some((idx, last));
                    break;
                }
            }
            expansions += 1;
            if expansions > max_expansions
                || (expansions.is_multiple_of(1024) && budget.exhausted())
            {
                return None;
            }
            let open = bm.clearance_at(&q.point());
            for (mv, (curve, cost)) in moves.iter().enumerate() {
                let nq = curve.end(&q);
                let kk = key(&nq);
                let ng = gq + cost;
                // A cell reached no dearer is dropped before the footprint test. The other moves
                // are checked as driven (a straight step sweeps nothing its two ends do not).
                if best.get(&kk).is_some_and(|&bg| ng >= bg - 1e-9)
                    || !bm.footprint_free(&nq, robot)
                    || (mv >= 2
                        && open <= open_beyond[mv]
                        && !curve_free_with_margin(bm, robot, &q, curve, PIECE_MARGIN))
                {
                    continue;
                }
                best.insert(kk, ng);
                nodes.push(RouteNode {
                    pose: nq,
                    g: ng,
                    parent: idx,
                    mv: mv as u8,
                });
                heap.push(HeapItem {
                    cost: ng + h(&nq),
                    idx: nodes.len() - 1,
                });
            }
        }
        let (mut k, last) = found?;
        let mut poses = vec![*b];
        let mut steps = vec![last];
        while k != usize::MAX {
            poses.push(nodes[k].pose);
            if nodes[k].parent != usize::MAX {
                steps.push(moves[nodes[k].mv as usize].0.clone());
            }
            k = nodes[k].parent;
        }
        poses.reverse();
        steps.reverse();
        Some(Route { poses, steps })
    }
}

/// Distances (m) over the pixels where the body fits at some heading ([`ConfigSpace`]'s
/// `passable`), 8-connected, from the goal out to 1.3 times the start's distance and a metre:
/// the route's heuristic, which follows the doors where the straight line crosses walls.
struct PixelGeodesic {
    settled: KeyMap<usize, f32>,
    /// The distance of the last pixel settled: a lower bound for those not settled.
    bound: f64,
}

impl PixelGeodesic {
    /// `None` when the start's pixel is not reached (no route can exist).
    fn from_goal(
        cs: &mut ConfigSpace,
        bm: &Bitmap,
        robot: &RobotConfig,
        goal: &Pose,
        start: &Pose,
        budget: &dyn Budget,
    ) -> Option<Self> {
        let (gi, gj) = bm.world_to_pixel(&goal.point())?;
        let (si, sj) = bm.world_to_pixel(&start.point())?;
        let (w, h) = (bm.width, bm.height);
        let sk = bm.idx(si, sj);
        let mut settled: KeyMap<usize, f32> = KeyMap::default();
        let mut tentative: KeyMap<usize, f64> = KeyMap::default();
        let mut heap = BinaryHeap::new();
        let g0 = bm.idx(gi, gj);
        tentative.insert(g0, 0.0);
        heap.push(HeapItem { cost: 0.0, idx: g0 });
        let mut limit = f64::INFINITY;
        let mut bound = 0.0;
        while let Some(HeapItem { cost: d, idx: k }) = heap.pop() {
            if settled.contains_key(&k) {
                continue;
            }
            if settled.len() % 4096 == 4095 && budget.exhausted() {
                return None;
            }
            if d > limit {
                break;
            }
            settled.insert(k, d as f32);
            bound = d;
            if k == sk {
                limit = 1.3 * d + 1.0;
            }
            let (i, j) = ((k % w) as isize, (k / w) as isize);
            for (di, dj) in crate::bitmap::NEIGHBOURS_8 {
                let (ii, jj) = (i + di, j + dj);
                if ii < 0 || jj < 0 || ii as usize >= w || jj as usize >= h {
                    continue;
                }
                let m = jj as usize * w + ii as usize;
                if settled.contains_key(&m) || (m != sk && !cs.passable(bm, robot, m)) {
                    continue;
                }
                let nd = d + bm.res
                    * if di != 0 && dj != 0 {
                        std::f64::consts::SQRT_2
                    } else {
                        1.0
                    };
                if tentative.get(&m).is_some_and(|&t| t <= nd) {
                    continue;
                }
                tentative.insert(m, nd);
                heap.push(HeapItem { cost: nd, idx: m });
            }
        }
        settled.contains_key(&sk).then_some(Self { settled, bound })
    }

    /// The direction (rad, map frame) in which the distance falls fastest at `q`'s pixel, from
    /// the differences across it; `None` where a neighbour is not settled.
    fn descent(&self, bm: &Bitmap, q: &Pose) -> Option<f64> {
        let (i, j) = bm.world_to_pixel(&q.point())?;
        if i < 1 || j < 1 || i + 1 >= bm.width || j + 1 >= bm.height {
            return None;
        }
        let d = |ii: usize, jj: usize| self.settled.get(&bm.idx(ii, jj)).map(|&v| v as f64);
        let gx = d(i + 1, j)? - d(i - 1, j)?;
        let gy = d(i, j + 1)? - d(i, j - 1)?;
        if gx.abs() + gy.abs() < 1e-9 {
            return None;
        }
        // Grid frame to map frame.
        Some((-gy).atan2(-gx) + bm.angle)
    }

    /// The distance of `q`'s pixel, or the bound beyond the settled ones.
    fn at(&self, bm: &Bitmap, q: &Pose) -> f64 {
        match bm.world_to_pixel(&q.point()) {
            Some((i, j)) => self
                .settled
                .get(&bm.idx(i, j))
                .map_or(self.bound, |&d| d as f64),
            None => self.bound,
        }
    }
}

/// The cheapest collision-free curve of the turning radius from `p` to `q` among the shortest
/// Reeds–Shepp and Dubins ones, by time with the cusp stops, checked with [`PIECE_MARGIN`];
/// with `ends` (a curve from the link's start or to its end, poses that may keep only the plan's
/// 2 mm off a wall) with the plan's margin when none is free with that.
fn connect(bm: &Bitmap, robot: &RobotConfig, p: &Pose, q: &Pose, ends: bool) -> Option<Curve> {
    let r = robot.turning_radius;
    let mut cands = reeds_shepp_shortest(p, q, r, 4);
    cands.extend(dubins_shortest(p, q, r, 2));
    cands.sort_by(|x, y| time_cost(x, robot).total_cmp(&time_cost(y, robot)));
    if let Some(k) = cands
        .iter()
        .position(|c| curve_free_with_margin(bm, robot, p, c, PIECE_MARGIN))
    {
        return Some(cands.swap_remove(k));
    }
    if !ends {
        return None;
    }
    cands.into_iter().find(|c| curve_free(bm, robot, p, c))
}

/// Drives a route ([`ConfigSpace::route`]): from each pose, the cheapest free curve (among the
/// shortest Reeds–Shepp and Dubins ones, by time with the cusp stops) to the furthest pose it
/// reaches (halving the jump until one does, then the furthest between that one and the jump
/// that failed), else the route's own step to the next pose. `None` when the whole curve,
/// checked as driven, is not free.
pub fn drive_route(bm: &Bitmap, robot: &RobotConfig, route: &Route) -> Option<Curve> {
    let poses = &route.poses;
    let n = poses.len();
    let mut segs = Vec::new();
    let mut i = 0;
    let conn = |i: usize, j: usize| connect(bm, robot, &poses[i], &poses[j], i == 0 || j == n - 1);
    while i + 1 < n {
        let mut hi = n - 1;
        let mut best: Option<(usize, Curve)> = None;
        let mut last_fail = None;
        // Halve the jump until a curve is found.
        while hi > i + 1 {
            if let Some(c) = conn(i, hi) {
                best = Some((hi, c));
                break;
            }
            last_fail = Some(hi);
            hi = i + (hi - i) / 2;
        }
        // The furthest between the jump found and the one that failed.
        if let (Some((lo0, _)), Some(f)) = (&best, last_fail) {
            let (mut lo, mut fail) = (*lo0, f);
            while fail > lo + 1 {
                let mid = (lo + fail) / 2;
                match conn(i, mid) {
                    Some(c) => {
                        best = Some((mid, c));
                        lo = mid;
                    }
                    None => fail = mid,
                }
            }
        }
        let (j, c) = best.unwrap_or_else(|| (i + 1, route.steps[i].clone()));
        segs.extend(c.segs);
        i = j;
    }
    let curve = Curve {
        segs: merge_segs(segs),
        radius: robot.turning_radius,
    };
    if curve_free(bm, robot, &poses[0], &curve) {
        return Some(curve);
    }
    // The route's own steps, none skipped (checked with more margin, but for the straight
    // ones, which sweep nothing beyond their ends whatever the samples).
    let steps = Curve {
        segs: merge_segs(
            route
                .steps
                .iter()
                .flat_map(|c| c.segs.iter().copied())
                .collect(),
        ),
        radius: robot.turning_radius,
    };
    curve_free(bm, robot, &poses[0], &steps).then_some(steps)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bitmap::tests_support::box_points;
    use crate::budget::Unlimited;
    use crate::geom::Point;

    /// A 6 m x 4 m room split at x = 3 m by a wall 10 cm thick with a door `door` m wide whose
    /// lower jamb is at y = 1.5 m (no door when `door` is 0).
    fn two_rooms(door: f64) -> (Bitmap, RobotConfig) {
        let mut pts = box_points(6.0, 4.0);
        for k in 0..=200 {
            let y = k as f64 * 0.02;
            if door == 0.0 || !(1.5..=1.5 + door).contains(&y) {
                pts.push(Point::new(3.0, y));
                pts.push(Point::new(3.05, y));
            }
        }
        let mut bm = Bitmap::from_points(&pts, 0.05).unwrap();
        bm.compute_fields();
        (bm, RobotConfig::default())
    }

    #[test]
    fn a_route_through_a_door_the_body_takes_square_is_driven_free() {
        // The 0.7 m x 1.0 m scrubber (turning radius 0.5 m) through a 0.9 m door, from along
        // the far wall of one room to facing down the other.
        let (bm, robot) = two_rooms(0.9);
        let (a, b) = (pose(1.0, 3.3, 0.0), pose(4.5, 1.0, -PI / 2.0));
        assert!(bm.footprint_free(&a, &robot) && bm.footprint_free(&b, &robot));
        let mut cs = ConfigSpace::new();
        let route = cs
            .route(&bm, &robot, &a, &b, 200_000, &Unlimited)
            .expect("a route through the door");
        assert_eq!(route.steps.len() + 1, route.poses.len());
        assert_eq!(route.poses[0], a);
        assert_eq!(*route.poses.last().unwrap(), b);
        for (p, s) in route.poses.iter().zip(&route.steps) {
            assert!(
                curve_free(&bm, &robot, p, s),
                "a step of the route collides at {p:?}"
            );
        }
        let curve = drive_route(&bm, &robot, &route).expect("the route is driven");
        assert!(curve_free(&bm, &robot, &a, &curve));
        let end = curve.end(&a);
        assert!(end.point().dist(&b.point()) < 1e-6, "{end:?}");
        assert!(wrap_angle(end.heading - b.heading).abs() < 1e-6, "{end:?}");
        // Through the door: the curve crosses the wall's line between the jambs only.
        let crossings: Vec<Pose> = curve
            .sample(&a, 0.02)
            .windows(2)
            .filter(|w| (w[0].0.x - 3.025) * (w[1].0.x - 3.025) <= 0.0)
            .map(|w| w[0].0)
            .collect();
        assert!(!crossings.is_empty());
        assert!(
            crossings.iter().all(|q| (1.5..=2.4).contains(&q.y)),
            "{crossings:?}"
        );
    }

    #[test]
    fn a_route_asks_the_budget_before_any_search() {
        // A plan whose time is up still asks for the links of the lanes left: the route answers
        // at the first question, before its distance heuristic (which fills `passable`).
        let (bm, robot) = two_rooms(0.9);
        let (a, b) = (pose(1.0, 3.3, 0.0), pose(4.5, 1.0, -PI / 2.0));
        let asked = std::cell::Cell::new(0);
        let spent = || {
            asked.set(asked.get() + 1);
            true
        };
        let mut cs = ConfigSpace::new();
        assert!(cs.route(&bm, &robot, &a, &b, 200_000, &spent).is_none());
        assert_eq!(asked.get(), 1);
        assert!(cs.passable.is_empty());
        // With time left, the same route is found and the heuristic has looked at the map.
        assert!(cs.route(&bm, &robot, &a, &b, 200_000, &Unlimited).is_some());
        assert!(!cs.passable.is_empty());
    }

    #[test]
    fn no_route_into_a_room_without_a_door() {
        let (bm, robot) = two_rooms(0.0);
        let (a, b) = (pose(1.0, 2.0, 0.0), pose(4.5, 2.0, 0.0));
        let mut cs = ConfigSpace::new();
        assert!(cs.route(&bm, &robot, &a, &b, 200_000, &Unlimited).is_none());
        // Nor through a door narrower than the body.
        let (bm, robot) = two_rooms(0.6);
        assert!(cs.route(&bm, &robot, &a, &b, 200_000, &Unlimited).is_none());
    }
}
