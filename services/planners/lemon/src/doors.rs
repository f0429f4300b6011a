//! The room/door graph: links between rooms planned door by door, with a bounded and cached
//! search.
//!
//! The rooms are those of [`crate::rooms::segment_rooms`]. A door is a stretch of the border between
//! two rooms where the robot centre can be on both sides; its crossing is a straight piece through
//! the narrowest place, along the direction with the longest free run on both sides, driven from
//! half a body length before it to half a body length after it. A link from a lane in one room to
//! a lane in another follows the cheapest sequence of crossings (Dijkstra over the crossings, edge
//! costs the coarse geodesic distance), and each leg is a short search inside one room: the legs
//! from a crossing to the next are cached (they do not depend on the lanes), legs or crossings that
//! failed are not tried again, and every search has a fixed expansion bound. Before, a link into
//! another room was one hybrid A* across the floor, which took 0.4 s when it succeeded and about
//! 4 s when it failed (floor 7).

use crate::geom::{pose, PoseExt};
use std::collections::{BTreeMap, BinaryHeap, HashMap, HashSet};

use crate::bitmap::{Bitmap, CENTER_OK};
use crate::budget::Budget;
use crate::curves::{Curve, CurveSeg, SegKind};
use crate::geom::{wrap_angle, Point, Pose};
use crate::planner::{self, CoarseGraph, Link, LinkMethod};
use crate::robot::RobotConfig;
use crate::rooms::NO_ROOM;

/// Expansion bound of the hybrid A* of one leg (a leg stays in one room).
pub const LEG_EXPANSIONS: usize = 12_000;

/// Routes tried for one link before giving up.
const ROUTES: usize = 3;

/// A directed crossing of a door, from room `from` to room `to`.
#[derive(Debug, Clone, Copy)]
pub struct Crossing {
    /// Room left.
    pub from: u32,
    /// Room entered.
    pub to: u32,
    /// Pose before the door (in `from`), heading through it.
    pub entry: Pose,
    /// Length of the straight piece through the door (m).
    pub length: f64,
}

impl Crossing {
    /// Pose after the door (in `to`).
    pub fn exit(&self, r: f64) -> Pose {
        crate::curves::advance(&self.entry, SegKind::Straight, self.length, r)
    }
}

/// The crossings of every door (each door gives two, one each way), and the cache of legs.
pub struct DoorGraph {
    /// Directed crossings.
    pub crossings: Vec<Crossing>,
    /// Doors found (one per border stretch between two rooms), passable or not.
    pub doors: usize,
    legs: HashMap<(usize, usize), Option<Curve>>,
}

/// The neighbours of pixel `k` in a `w` × `h` grid (4-connected; `usize::MAX` where outside).
fn neighbours4(k: usize, w: usize, h: usize) -> [usize; 4] {
    let (i, j) = (k % w, k / w);
    [
        if i > 0 { k - 1 } else { usize::MAX },
        if i + 1 < w { k + 1 } else { usize::MAX },
        if j > 0 { k - w } else { usize::MAX },
        if j + 1 < h { k + w } else { usize::MAX },
    ]
}

impl DoorGraph {
    /// Finds the doors between the rooms of `labels` and their crossings for `robot`.
    pub fn new(bm: &Bitmap, robot: &RobotConfig, labels: &[u32]) -> DoorGraph {
        let (w, h) = (bm.width, bm.height);
        let centre_ok = |k: usize| bm.labels()[k] & CENTER_OK != 0;
        // Border pixels: a robot-centre pixel of one room next to one of another room.
        let mut border: BTreeMap<(u32, u32), Vec<usize>> = BTreeMap::new();
        for k in 0..w * h {
            let a = labels[k];
            if a == NO_ROOM || !centre_ok(k) {
                continue;
            }
            for m in neighbours4(k, w, h) {
                if m != usize::MAX && labels[m] != NO_ROOM && labels[m] != a && centre_ok(m) {
                    let key = (a.min(labels[m]), a.max(labels[m]));
                    border.entry(key).or_default().push(k);
                    break;
                }
            }
        }
        let mut crossings = Vec::new();
        let mut doors = 0;
        let mut in_border = vec![false; w * h];
        for (&(a, b), pixels) in &border {
            for &k in pixels {
                in_border[k] = true;
            }
            // Stretches: 8-connected groups of border pixels (both sides of the border).
            let mut seen: HashSet<usize> = HashSet::new();
            for &k0 in pixels {
                if !seen.insert(k0) {
                    continue;
                }
                let mut group = vec![k0];
                let mut stack = vec![k0];
                while let Some(k) = stack.pop() {
                    let (i, j) = ((k % w) as i64, (k / w) as i64);
                    for dj in -2..=2i64 {
                        for di in -2..=2i64 {
                            let (ii, jj) = (i + di, j + dj);
                            if ii < 0 || jj < 0 || ii >= w as i64 || jj >= h as i64 {
                                continue;
                            }
                            let m = jj as usize * w + ii as usize;
                            if in_border[m] && seen.insert(m) {
                                group.push(m);
                                stack.push(m);
                            }
                        }
                    }
                }
                doors += 1;
                // The door point: the most open pixel of the stretch.
                let &best = group
                    .iter()
                    .max_by(|x, y| {
                        bm.clearance[**x]
                            .total_cmp(&bm.clearance[**y])
                            .then(y.cmp(x))
                    })
                    .expect("a group is never empty");
                let p = bm.pixel_center(best % w, best / w);
                let cr = crossing_at(bm, robot, labels, &p, a, b);
                if let Some(c) = cr {
                    crossings.push(c);
                    let r = robot.turning_radius;
                    let exit = c.exit(r);
                    crossings.push(Crossing {
                        from: c.to,
                        to: c.from,
                        entry: exit.flipped(),
                        length: c.length,
                    });
                }
            }
            for &k in pixels {
                in_border[k] = false;
            }
        }
        DoorGraph {
            crossings,
            doors,
            legs: HashMap::new(),
        }
    }

    /// Plans a link from `a` (room `ra`) to `b` (room `rb`, another room) through doors: the
    /// cheapest route whose legs are found, among up to three; the first leg's search (out of the
    /// place where the last lane ended) is bounded by `first_expansions`, the others by
    /// [`LEG_EXPANSIONS`]. `None` when no route exists
    /// (`Some(None)`: routes existed and every one failed).
    // The map, robot, geodesic cache, both poses and rooms, the driven history, the next lane and
    // the budget are all independent inputs of one search.
    #[allow(clippy::too_many_arguments)]
    pub fn link(
        &mut self,
        bm: &Bitmap,
        robot: &RobotConfig,
        graph: &mut CoarseGraph,
        (a, ra): (&Pose, u32),
        (b, rb): (&Pose, u32),
        history: &[CurveSeg],
        next_straight: Option<f64>,
        budget: &dyn Budget,
        first_expansions: usize,
    ) -> Option<Option<Link>> {
        if ra == NO_ROOM || rb == NO_ROOM || ra == rb {
            return None;
        }
        let r = robot.turning_radius;
        let mut any_route = false;
        let mut banned_first: HashSet<usize> = HashSet::new();
        let mut banned_last: HashSet<usize> = HashSet::new();
        for _ in 0..ROUTES {
            if budget.exhausted() {
                return Some(None);
            }
            let Some(route) = self.route(bm, graph, (a, ra), (b, rb), &banned_first, &banned_last)
            else {
                break;
            };
            any_route = true;
            let first = route[0];
            let last = *route.last().expect("a route has a crossing");
            // First leg: from the lane end (maybe in a tight slot: the full link search with its
            // escapes), bounded.
            let entry = self.crossings[first].entry;
            let Some(l0) = planner::plan_link_bounded(
                bm,
                robot,
                graph,
                a,
                &entry,
                history,
                Some(self.crossings[first].length),
                budget,
                first_expansions,
            ) else {
                banned_first.insert(first);
                continue;
            };
            let mut segs: Vec<CurveSeg> = l0.curve.segs.clone();
            let mut ok = true;
            for (k, &c) in route.iter().enumerate() {
                segs.push(CurveSeg {
                    kind: SegKind::Straight,
                    length: self.crossings[c].length,
                });
                if let Some(&n) = route.get(k + 1) {
                    match self.leg(bm, robot, graph, c, n, budget) {
                        Some(leg) => segs.extend(leg.segs),
                        None => {
                            ok = false;
                            break;
                        }
                    }
                }
            }
            if !ok {
                continue;
            }
            // Last leg: into the lane (maybe in a tight slot), retracing the crossing if needed.
            let exit = self.crossings[last].exit(r);
            let back = [CurveSeg {
                kind: SegKind::Straight,
                length: self.crossings[last].length,
            }];
            let Some(ln) = planner::plan_link_bounded(
                bm,
                robot,
                graph,
                &exit,
                b,
                &back,
                next_straight,
                budget,
                LEG_EXPANSIONS,
            ) else {
                banned_last.insert(last);
                continue;
            };
            segs.extend(ln.curve.segs);
            let curve = Curve {
                segs: planner::merge_segs(segs),
                radius: r,
            };
            // Checked as driven from `a` (each piece was checked from its own start).
            if planner::curve_free(bm, robot, a, &curve) {
                return Some(Some(Link {
                    curve,
                    method: LinkMethod::Doors,
                }));
            }
            banned_last.insert(last);
        }
        any_route.then_some(None)
    }

    /// A leg from the exit of crossing `c` to the entry of crossing `n` (cached, failures too).
    fn leg(
        &mut self,
        bm: &Bitmap,
        robot: &RobotConfig,
        graph: &mut CoarseGraph,
        c: usize,
        n: usize,
        budget: &dyn Budget,
    ) -> Option<Curve> {
        if let Some(l) = self.legs.get(&(c, n)) {
            return l.clone();
        }
        let r = robot.turning_radius;
        let from = self.crossings[c].exit(r);
        let to = self.crossings[n].entry;
        let back = [CurveSeg {
            kind: SegKind::Straight,
            length: self.crossings[c].length,
        }];
        let found = planner::plan_link_bounded(
            bm,
            robot,
            graph,
            &from,
            &to,
            &back,
            Some(self.crossings[n].length),
            budget,
            LEG_EXPANSIONS,
        )
        .map(|l| l.curve);
        // A leg cut by the budget is not known to fail: not cached.
        if found.is_some() || !budget.exhausted() {
            self.legs.insert((c, n), found.clone());
        }
        found
    }

    /// The cheapest sequence of crossings from room `ra` to room `rb` (Dijkstra, costs the
    /// coarse geodesic distances), avoiding failed legs and the banned first and last crossings.
    fn route(
        &self,
        bm: &Bitmap,
        graph: &mut CoarseGraph,
        (a, ra): (&Pose, u32),
        (b, rb): (&Pose, u32),
        banned_first: &HashSet<usize>,
        banned_last: &HashSet<usize>,
    ) -> Option<Vec<usize>> {
        let n = self.crossings.len();
        // Crossings are straight: the radius does not matter.
        let r = 1.0;
        let mut dist = vec![f64::INFINITY; n];
        let mut parent = vec![usize::MAX; n];
        let mut heap = BinaryHeap::new();
        for (k, c) in self.crossings.iter().enumerate() {
            if c.from == ra && !banned_first.contains(&k) {
                let d = graph.distance(bm, a, &c.entry) + c.length;
                if d.is_finite() {
                    dist[k] = d;
                    heap.push(Item(d, k));
                }
            }
        }
        let mut best: Option<(f64, usize)> = None;
        while let Some(Item(d, k)) = heap.pop() {
            if d > dist[k] || best.is_some_and(|b| d >= b.0) {
                continue;
            }
            let c = self.crossings[k];
            let exit = c.exit(r);
            if c.to == rb {
                if !banned_last.contains(&k) {
                    let total = d + graph.distance(bm, &exit, b);
                    if total.is_finite() && best.is_none_or(|x| total < x.0) {
                        best = Some((total, k));
                    }
                }
                continue;
            }
            for (m, cm) in self.crossings.iter().enumerate() {
                if cm.from != c.to || (m == (k ^ 1)) {
                    continue;
                }
                if matches!(self.legs.get(&(k, m)), Some(None)) {
                    continue;
                }
                let nd = d + graph.distance(bm, &exit, &cm.entry) + cm.length;
                if nd < dist[m] {
                    dist[m] = nd;
                    parent[m] = k;
                    heap.push(Item(nd, m));
                }
            }
        }
        let (_, mut k) = best?;
        let mut route = vec![k];
        while parent[k] != usize::MAX {
            k = parent[k];
            route.push(k);
        }
        route.reverse();
        Some(route)
    }
}

/// The crossing of the door at `p` between rooms `a` and `b`. Its direction is first the normal of
/// the border (from the mean of the nearby robot-centre pixels of `a` to that of `b`), then the
/// direction within 20° of it with the longest collision-free straight run of the body on both
/// sides (up to half a body length and a little beyond the door); `None` when the body cannot
/// drive straight through.
fn crossing_at(
    bm: &Bitmap,
    robot: &RobotConfig,
    labels: &[u32],
    p: &Point,
    a: u32,
    b: u32,
) -> Option<Crossing> {
    let (w, h) = (bm.width, bm.height);
    let (pi, pj) = bm.world_to_pixel(p)?;
    let rad = (1.0 / bm.res).ceil() as i64;
    let (mut sa, mut na, mut sb, mut nb) = (Point::new(0.0, 0.0), 0.0, Point::new(0.0, 0.0), 0.0);
    for dj in -rad..=rad {
        for di in -rad..=rad {
            let (i, j) = (pi as i64 + di, pj as i64 + dj);
            if i < 0 || j < 0 || i >= w as i64 || j >= h as i64 || di * di + dj * dj > rad * rad {
                continue;
            }
            let (i, j) = (i as usize, j as usize);
            if bm.label(i, j) & CENTER_OK == 0 {
                continue;
            }
            let q = bm.pixel_center(i, j);
            let l = labels[bm.idx(i, j)];
            if l == a {
                (sa.x, sa.y, na) = (sa.x + q.x, sa.y + q.y, na + 1.0);
            } else if l == b {
                (sb.x, sb.y, nb) = (sb.x + q.x, sb.y + q.y, nb + 1.0);
            }
        }
    }
    if na == 0.0 || nb == 0.0 {
        return None;
    }
    let normal = (sb.y / nb - sa.y / na).atan2(sb.x / nb - sa.x / na);
    let reach = 0.5 * robot.length + 0.15;
    let step = bm.res.max(0.025);
    let run = |theta: f64, sign: f64| {
        let (s, c) = theta.sin_cos();
        let mut d = 0.0;
        while d + step <= reach {
            let e = sign * (d + step);
            if !bm.footprint_free(&pose(p.x + e * c, p.y + e * s, theta), robot) {
                break;
            }
            d += step;
        }
        d
    };
    let mut best: Option<(f64, f64)> = None;
    // Nearest the normal first, so that ties keep the direction nearest it.
    for k in (0..=40i32).map(|k| if k % 2 == 0 { k / 2 } else { -(k + 1) / 2 }) {
        let theta = normal + (k as f64).to_radians();
        if !bm.footprint_free(&pose(p.x, p.y, theta), robot) {
            continue;
        }
        let score = run(theta, 1.0).min(run(theta, -1.0));
        if best.is_none_or(|b| score > b.0 + 1e-9) {
            best = Some((score, theta));
        }
    }
    let (d, theta) = best?;
    if d < 0.2 * robot.length {
        return None;
    }
    let (s, c) = theta.sin_cos();
    let entry = pose(p.x - d * c, p.y - d * s, wrap_angle(theta));
    let curve = Curve {
        segs: vec![CurveSeg {
            kind: SegKind::Straight,
            length: 2.0 * d,
        }],
        radius: robot.turning_radius,
    };
    if !planner::curve_free(bm, robot, &entry, &curve) {
        return None;
    }
    Some(Crossing {
        from: a,
        to: b,
        entry,
        length: 2.0 * d,
    })
}

#[derive(PartialEq)]
struct Item(f64, usize);
impl Eq for Item {}
impl PartialOrd for Item {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Item {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        o.0.total_cmp(&self.0).then_with(|| o.1.cmp(&self.1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bitmap::tests_support::box_points;
    use crate::budget::Unlimited;
    use crate::rooms::{room_at, segment_rooms};

    /// Three rooms in a row, 8 m × 6 m each, joined by 1 m doors at different heights.
    fn three_rooms() -> (Bitmap, RobotConfig) {
        let mut pts = box_points(24.0, 6.0);
        for (x, door) in [(8.0, 1.0..=2.0), (16.0, 4.0..=5.0)] {
            for k in 0..=300 {
                let y = k as f64 * 0.02;
                if !door.contains(&y) {
                    pts.push(Point::new(x, y));
                }
            }
        }
        let mut bm = Bitmap::from_points(&pts, 0.05).expect("bitmap");
        bm.compute_fields();
        let robot = RobotConfig::default();
        bm.compute_reachable(&pose(3.0, 3.0, 0.0), &robot)
            .expect("reachable");
        (bm, robot)
    }

    #[test]
    fn doors_are_found_and_crossed_straight() {
        let (bm, robot) = three_rooms();
        let (labels, rooms) = segment_rooms(&bm);
        assert_eq!(rooms, 3);
        let dg = DoorGraph::new(&bm, &robot, &labels);
        assert_eq!(dg.doors, 2);
        assert_eq!(dg.crossings.len(), 4);
        for c in &dg.crossings {
            // Through the door: horizontal, near the door's middle height, collision-free.
            assert!(c.entry.heading.cos().abs() > 0.99, "{c:?}");
            let door_y = if (c.entry.x - 8.0).abs() < 2.0 {
                1.5
            } else {
                4.5
            };
            assert!((c.entry.y - door_y).abs() < 0.1, "{c:?}");
            let exit = c.exit(robot.turning_radius);
            assert_eq!(room_at(&bm, &labels, &c.entry.point()), c.from);
            assert_eq!(room_at(&bm, &labels, &exit.point()), c.to);
            assert!(c.length >= 0.4 * robot.length, "{c:?}");
        }
    }

    #[test]
    fn a_link_two_rooms_away_goes_door_by_door_and_is_cached() {
        let (bm, robot) = three_rooms();
        let (labels, _) = segment_rooms(&bm);
        let mut dg = DoorGraph::new(&bm, &robot, &labels);
        let mut graph = CoarseGraph::new(&bm, &robot);
        let a = pose(3.0, 3.0, 0.0);
        let b = pose(21.0, 2.0, std::f64::consts::PI);
        let (ra, rb) = (
            room_at(&bm, &labels, &a.point()),
            room_at(&bm, &labels, &b.point()),
        );
        let link = dg
            .link(
                &bm,
                &robot,
                &mut graph,
                (&a, ra),
                (&b, rb),
                &[],
                None,
                &Unlimited,
                LEG_EXPANSIONS,
            )
            .expect("a route exists")
            .expect("and is driven");
        assert_eq!(link.method, LinkMethod::Doors);
        assert!(planner::curve_free(&bm, &robot, &a, &link.curve));
        let end = link.curve.end(&a);
        assert!(end.point().dist(&b.point()) < 1e-6, "{end:?}");
        assert!(wrap_angle(end.heading - b.heading).abs() < 1e-6);
        // Through both doors: at least the way from door to door (8 m apart, 3 m up).
        assert!(link.curve.length() > 18.0, "{}", link.curve.length());
        // The leg between the doors is cached: one leg, found.
        assert_eq!(dg.legs.len(), 1);
        assert!(dg.legs.values().all(Option::is_some));
        // The same room pair again reuses it.
        let c = pose(4.0, 4.0, 0.0);
        dg.link(
            &bm,
            &robot,
            &mut graph,
            (&c, ra),
            (&b, rb),
            &[],
            None,
            &Unlimited,
            LEG_EXPANSIONS,
        )
        .expect("a route")
        .expect("driven");
        assert_eq!(dg.legs.len(), 1);
        // No route into a room that is not a room.
        assert!(dg
            .link(
                &bm,
                &robot,
                &mut graph,
                (&a, ra),
                (&b, NO_ROOM),
                &[],
                None,
                &Unlimited,
                LEG_EXPANSIONS
            )
            .is_none());
    }
}
