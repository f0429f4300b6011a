//! Ordering of the lanes and the links between them (thesis sections C.5, C.6, C.8.3).
//!
//! Link costs are estimated with the Reeds–Shepp length, raised to a geodesic distance on a
//! coarse grid of the reachable space, so that a lane behind a wall is known to be far.
//! The order is built greedily from the start pose (wall lanes first, then surface lanes,
//! as in the thesis) and improved by 2-opt, or-opt and direction flips. Links are the
//! cheapest collision-free Dubins or Reeds–Shepp curve, else a deterministic hybrid A*, else
//! (a car-like body) a route through the body's configuration space ([`crate::cspace`]).

use crate::bitmap::{Bitmap, CENTER_OK};
use crate::budget::Budget;
use crate::curves::{
    advance, along, dubins, dubins_all, dubins_shortest, reeds_shepp, reeds_shepp_all,
    reeds_shepp_shortest, Curve, CurveSeg, SegKind,
};
use crate::geom::PoseExt;
use crate::geom::{wrap_angle, Pose};
use crate::robot::RobotConfig;
use crate::rooms::RoomGraph;
use serde::Serialize;
use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};

/// A map for the searches' keys (small integers and the bits of poses, from this program only, so
/// SipHash's resistance to chosen keys buys nothing: it was a twentieth of the hybrid A* search),
/// hashed by rust-lang's Fx hash. The maps are only read by key, never iterated.
pub(crate) type KeyMap<K, V> = rustc_hash::FxHashMap<K, V>;
use std::f64::consts::PI;

/// Coarse grid of the reachable space for geodesic distance estimates.
pub struct CoarseGraph {
    cell: f64,
    cw: usize,
    ch: usize,
    px_per_cell: usize,
    open: Vec<bool>,
    // Edges: bit 0 = east, 1 = north, 2 = north-east, 3 = north-west.
    edges: Vec<u8>,
    cache: HashMap<usize, Vec<f32>>,
    /// The configurations a car-like body's routes go through ([`crate::cspace`]), kept from
    /// one link to the next; `None` for a robot that turns on the spot.
    cspace: Option<crate::cspace::ConfigSpace>,
}

impl CoarseGraph {
    /// Builds the graph with cells of about two robot widths.
    pub fn new(bm: &Bitmap, robot: &RobotConfig) -> Self {
        let px_per_cell = ((2.0 * robot.width) / bm.res).round().max(2.0) as usize;
        let cw = bm.width.div_ceil(px_per_cell);
        let ch = bm.height.div_ceil(px_per_cell);
        let mut open = vec![false; cw * ch];
        let ok =
            |i: usize, j: usize| i < bm.width && j < bm.height && bm.label(i, j) & CENTER_OK != 0;
        for j in 0..bm.height {
            for i in 0..bm.width {
                if ok(i, j) {
                    open[(j / px_per_cell) * cw + i / px_per_cell] = true;
                }
            }
        }
        let mut edges = vec![0u8; cw * ch];
        for cj in 0..ch {
            for ci in 0..cw {
                let k = cj * cw + ci;
                if !open[k] {
                    continue;
                }
                // East edge: a CENTER_OK pixel pair across the shared column boundary.
                if ci + 1 < cw && open[k + 1] {
                    let i = (ci + 1) * px_per_cell;
                    if (cj * px_per_cell..((cj + 1) * px_per_cell).min(bm.height))
                        .any(|j| ok(i - 1, j) && ok(i, j))
                    {
                        edges[k] |= 1;
                    }
                }
                if cj + 1 < ch && open[k + cw] {
                    let j = (cj + 1) * px_per_cell;
                    if (ci * px_per_cell..((ci + 1) * px_per_cell).min(bm.width))
                        .any(|i| ok(i, j - 1) && ok(i, j))
                    {
                        edges[k] |= 2;
                    }
                }
            }
        }
        // Diagonals where both orthogonal detours exist.
        for cj in 0..ch.saturating_sub(1) {
            for ci in 0..cw {
                let k = cj * cw + ci;
                if ci + 1 < cw {
                    let a = edges[k] & 1 != 0 && edges[k + 1] & 2 != 0;
                    let b = edges[k] & 2 != 0 && edges[k + cw] & 1 != 0;
                    if a && b {
                        edges[k] |= 4;
                    }
                }
                if ci > 0 {
                    let a = edges[k - 1] & 1 != 0 && edges[k - 1] & 2 != 0;
                    let b = edges[k] & 2 != 0 && edges[k + cw - 1] & 1 != 0;
                    if a && b {
                        edges[k] |= 8;
                    }
                }
            }
        }
        Self {
            cell: px_per_cell as f64 * bm.res,
            cw,
            ch,
            px_per_cell,
            open,
            edges,
            cache: HashMap::new(),
            cspace: (robot.drive == crate::robot::DriveMode::CarLike)
                .then(crate::cspace::ConfigSpace::new),
        }
    }

    fn cell_of(&self, bm: &Bitmap, p: &Pose) -> Option<usize> {
        let (i, j) = bm.world_to_pixel(&p.point())?;
        Some((j / self.px_per_cell) * self.cw + i / self.px_per_cell)
    }

    fn dijkstra(&self, src: usize) -> Vec<f32> {
        let mut d = vec![f64::INFINITY; self.cw * self.ch];
        let mut heap = BinaryHeap::new();
        d[src] = 0.0;
        heap.push(HeapItem {
            cost: 0.0,
            idx: src,
        });
        let diag = self.cell * std::f64::consts::SQRT_2;
        while let Some(HeapItem { cost, idx }) = heap.pop() {
            if cost > d[idx] {
                continue;
            }
            let (ci, cj) = (idx % self.cw, idx / self.cw);
            let mut nb: [(usize, f64); 8] = [(usize::MAX, 0.0); 8];
            let mut n = 0;
            let e = self.edges[idx];
            if e & 1 != 0 {
                nb[n] = (idx + 1, self.cell);
                n += 1;
            }
            if e & 2 != 0 {
                nb[n] = (idx + self.cw, self.cell);
                n += 1;
            }
            if e & 4 != 0 {
                nb[n] = (idx + self.cw + 1, diag);
                n += 1;
            }
            if e & 8 != 0 {
                nb[n] = (idx + self.cw - 1, diag);
                n += 1;
            }
            if ci > 0 && self.edges[idx - 1] & 1 != 0 {
                nb[n] = (idx - 1, self.cell);
                n += 1;
            }
            if cj > 0 && self.edges[idx - self.cw] & 2 != 0 {
                nb[n] = (idx - self.cw, self.cell);
                n += 1;
            }
            if cj > 0 && ci > 0 && self.edges[idx - self.cw - 1] & 4 != 0 {
                nb[n] = (idx - self.cw - 1, diag);
                n += 1;
            }
            if cj > 0 && ci + 1 < self.cw && self.edges[idx - self.cw + 1] & 8 != 0 {
                nb[n] = (idx - self.cw + 1, diag);
                n += 1;
            }
            for &(m, w) in &nb[..n] {
                let c = cost + w;
                if c < d[m] {
                    d[m] = c;
                    heap.push(HeapItem { cost: c, idx: m });
                }
            }
        }
        d.into_iter().map(|v| v as f32).collect()
    }

    /// True when a 4-connected walk along the straight line between the two cells crosses
    /// only cell boundaries that the robot centre can cross: the geodesic is then the
    /// straight distance, and no Dijkstra search is needed.
    fn line_of_sight(&self, ca: usize, cb: usize) -> bool {
        let (mut x, mut y) = ((ca % self.cw) as i64, (ca / self.cw) as i64);
        let (x1, y1) = ((cb % self.cw) as i64, (cb / self.cw) as i64);
        let (dx, dy) = ((x1 - x).abs(), (y1 - y).abs());
        let (sx, sy) = ((x1 - x).signum(), (y1 - y).signum());
        // Error term of a 4-connected line walk.
        let mut err = dx - dy;
        let cw = self.cw as i64;
        while (x, y) != (x1, y1) {
            let k = (y * cw + x) as usize;
            if x != x1 && (y == y1 || 2 * err > -dy) {
                // Step in x.
                let ok = if sx > 0 {
                    self.edges[k] & 1 != 0
                } else {
                    self.edges[k - 1] & 1 != 0
                };
                if !ok {
                    return false;
                }
                err -= dy;
                x += sx;
            } else {
                let ok = if sy > 0 {
                    self.edges[k] & 2 != 0
                } else {
                    self.edges[k - self.cw] & 2 != 0
                };
                if !ok {
                    return false;
                }
                err += dx;
                y += sy;
            }
        }
        true
    }

    /// Geodesic distance estimate (m) between two poses; infinite when disconnected.
    pub fn distance(&mut self, bm: &Bitmap, a: &Pose, b: &Pose) -> f64 {
        let (Some(ca), Some(cb)) = (self.cell_of(bm, a), self.cell_of(bm, b)) else {
            return f64::INFINITY;
        };
        if ca == cb {
            return 0.0;
        }
        if !self.open[ca] || !self.open[cb] {
            return a.point().dist(&b.point());
        }
        if self.line_of_sight(ca, cb) {
            return a.point().dist(&b.point());
        }
        let (src, dst) = if self.cache.contains_key(&cb) && !self.cache.contains_key(&ca) {
            (cb, ca)
        } else {
            (ca, cb)
        };
        if !self.cache.contains_key(&src) {
            let d = self.dijkstra(src);
            self.cache.insert(src, d);
        }
        let d = self.cache[&src][dst] as f64;
        // Cell-centre distances overestimate by up to a cell at each end.
        (d - self.cell).max(0.0)
    }
}

/// An entry of the searches' open lists: least cost first, ties by index (deterministic).
#[derive(PartialEq)]
pub(crate) struct HeapItem {
    pub(crate) cost: f64,
    pub(crate) idx: usize,
}
impl Eq for HeapItem {}
impl PartialOrd for HeapItem {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for HeapItem {
    fn cmp(&self, o: &Self) -> Ordering {
        o.cost
            .total_cmp(&self.cost)
            .then_with(|| o.idx.cmp(&self.idx))
    }
}

/// A lane as seen by the ordering: its end poses and whether it may be reversed.
#[derive(Debug, Clone, Copy)]
pub struct Task {
    /// Start pose when driven forward.
    pub start: Pose,
    /// End pose when driven forward.
    pub end: Pose,
    /// True when the lane may be driven the other way.
    pub reversible: bool,
    /// Room of the lane's start ([`crate::rooms`]): the greedy order finishes a room before it
    /// leaves it. Zero everywhere when rooms are not used.
    pub room: u32,
    /// Within a room, lower ranks first (wall lanes 0, surface lanes 1).
    pub rank: u8,
}

impl Task {
    fn ends(&self, rev: bool) -> (Pose, Pose) {
        if rev {
            (self.end.flipped(), self.start.flipped())
        } else {
            (self.start, self.end)
        }
    }
}

/// The smallest and largest heading change (degrees) of a wall corner turned on the spot
/// ([`turn_on_the_spot`]): the inner corners of rectangular rooms and of hexagons (a 120° corner
/// turns by 60°; the wall lanes found along the TurtleBot arenas' hexagons turn by 50°–66°: with
/// 60° at the least their corners were cut instead of poked, checked coverage 0.969/0.973 against
/// 0.980/0.978 with the home robot).
pub const CORNER_TURN_DEG: (f64, f64) = (45.0, 135.0);

/// The heading change (rad, left positive) from `a` to `b` when it is a turn of 45° to 135°
/// ([`CORNER_TURN_DEG`]) either way with `b` within `reach` of `a`: a wall corner between a lane's
/// end and the next lane's start, which the ordering counts as its arc and the corner poke drives
/// into (left turns, the inner corners, for a side brush on the right).
pub fn turn_on_the_spot(a: &Pose, b: &Pose, reach: f64) -> Option<f64> {
    let turn = crate::geom::wrap_angle(b.heading - a.heading);
    let (lo, hi) = CORNER_TURN_DEG;
    (a.point().dist(&b.point()) <= reach
        && (lo.to_radians()..=hi.to_radians()).contains(&turn.abs()))
    .then_some(turn)
}

/// Link cost estimate in metres of driving: the cheaper of the Dubins curve and the
/// Reeds–Shepp curve with its cusp stops converted to distance, raised to the geodesic
/// distance, except that a turn of 45° to 135° within half a body length costs its arc (a wall
/// corner, turned by the corner poke or shortcut). It is unchanged when a block of lanes is
/// reversed and flipped (both curve families are invariant under time reversal with flipped
/// headings, and so is the turn's rule), which keeps 2-opt moves exact.
pub struct CostModel<'a> {
    bm: &'a Bitmap,
    graph: &'a mut CoarseGraph,
    radius: f64,
    cusp_m: f64,
    half_length: f64,
    // Curve part of the cost by the exact bits of both poses: the local search asks for the same
    // pairs pass after pass.
    memo: KeyMap<[u64; 6], f64>,
}

impl<'a> CostModel<'a> {
    /// Creates the model.
    pub fn new(bm: &'a Bitmap, graph: &'a mut CoarseGraph, robot: &RobotConfig) -> Self {
        Self {
            bm,
            graph,
            radius: robot.turning_radius,
            cusp_m: robot.effective_cusp_time() * robot.speed,
            half_length: robot.length / 2.0,
            memo: KeyMap::default(),
        }
    }
    /// Estimated link cost from `a` to `b` (m).
    pub fn cost(&mut self, a: &Pose, b: &Pose) -> f64 {
        let key = [a.x, a.y, a.heading, b.x, b.y, b.heading].map(f64::to_bits);
        let c = match self.memo.get(&key) {
            Some(&c) => c,
            None => {
                let rs = reeds_shepp(a, b, self.radius);
                let mut c = rs.length() + rs.cusps() as f64 * self.cusp_m;
                if rs.cusps() > 0 && self.cusp_m > 0.0 {
                    c = c.min(dubins(a, b, self.radius).length());
                }
                // A turn of 45° to 135° on the spot (within half a body): the turn round a corner
                // between two wall lanes, which the corner shortcut or poke drives; counted as its
                // arc, so that the lanes round a room follow one another (before, a lane a metre
                // ahead was cheaper than the corner's manoeuvre, and 5 of floor 15's 21 corners
                // were turned between consecutive lanes).
                if let Some(turn) = turn_on_the_spot(a, b, self.half_length) {
                    c = c.min(turn.abs() * self.radius + a.point().dist(&b.point()));
                }
                self.memo.insert(key, c);
                c
            }
        };
        let g = self.graph.distance(self.bm, a, b);
        c.max(g)
    }

    /// A lower bound of [`CostModel::cost`] from `a` to `b` that needs no curve: the straight
    /// distance (no curve and no geodesic is shorter), less a micrometre for rounding. The local
    /// search skips a move whose bound already shows it cannot win.
    pub fn lower_bound(a: &Pose, b: &Pose) -> f64 {
        a.point().dist(&b.point()) * (1.0 - 1e-9) - 1e-6
    }
}

/// Orders `tasks` from `from`: greedy nearest neighbour then local search. Returns
/// (task index, reversed) in driving order, and whether `budget` cut the search short (then the
/// tasks not placed yet follow in nearest-neighbour order by straight distance, and the local
/// search stops where it is).
///
/// With a room graph, a finished room is followed by a room next to it (through doors, or
/// through rooms that have no lanes) that has lanes left, else by one next to the room entered
/// before it, and so on back to the first: a walk over the rooms that crosses each door of a
/// tree of rooms at most twice. Rooms the graph does not join are taken by cost at the end.
pub fn order_tasks(
    model: &mut CostModel,
    from: &Pose,
    tasks: &[Task],
    rooms: &RoomGraph,
    progress: &mut dyn FnMut(f64),
    budget: &dyn Budget,
) -> (Vec<(usize, bool)>, bool) {
    let n = tasks.len();
    let mut used = vec![false; n];
    let mut tour = Vec::with_capacity(n);
    let mut cur = *from;
    let mut room = rooms
        .start()
        .unwrap_or_else(|| tasks.first().map_or(0, |t| t.room));
    // Lanes not yet placed, per room, and the rooms entered (the walk's way back).
    let mut left: KeyMap<u32, usize> = KeyMap::default();
    for t in tasks {
        *left.entry(t.room).or_default() += 1;
    }
    let has_lanes: Vec<u32> = left.keys().copied().collect();
    let mut walk = vec![room];
    for step in 0..n {
        if budget.exhausted() {
            straight_order(tasks, &mut used, &mut tour, cur);
            return (tour, true);
        }
        // The current room first, lowest rank first; when the room is done, any room (its lowest
        // rank first once there).
        let in_room = tasks
            .iter()
            .enumerate()
            .filter(|(k, t)| !used[*k] && t.room == room)
            .map(|(_, t)| t.rank)
            .min();
        // The current room done: the rooms next to the walk's latest room that has any.
        let next_rooms: Option<Vec<u32>> = match in_room {
            Some(_) => None,
            None if rooms.is_empty() => None,
            None => {
                let open = |r: u32| left.get(&r).is_some_and(|&c| c > 0);
                let pass = |r: u32| !has_lanes.contains(&r);
                let mut found = None;
                while let Some(&back) = walk.last() {
                    let near = rooms.open_neighbours(back, &open, &pass);
                    if !near.is_empty() {
                        found = Some(near);
                        break;
                    }
                    walk.pop();
                }
                found
            }
        };
        let allowed = |t: &Task| match (in_room, &next_rooms) {
            (Some(rank), _) => t.room == room && t.rank == rank,
            (None, Some(near)) => near.contains(&t.room),
            (None, None) => true,
        };
        // Candidates by straight distance, a lower bound of the cost: stop as soon as it
        // exceeds the best cost found.
        let mut cands: Vec<(f64, usize, bool)> = Vec::new();
        for (k, t) in tasks.iter().enumerate() {
            if used[k] || !allowed(t) {
                continue;
            }
            for rev in [false, true] {
                if rev && !t.reversible {
                    continue;
                }
                cands.push((cur.point().dist(&t.ends(rev).0.point()), k, rev));
            }
        }
        cands.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut best: Option<(f64, usize, bool)> = None;
        for &(lb, k, rev) in &cands {
            if best.map(|b| lb >= b.0).unwrap_or(false) {
                break;
            }
            let c = model.cost(&cur, &tasks[k].ends(rev).0);
            if best.map(|b| c < b.0).unwrap_or(true) {
                best = Some((c, k, rev));
            }
        }
        let Some((_, k, rev)) = best else { break };
        used[k] = true;
        tour.push((k, rev));
        if let Some(c) = left.get_mut(&tasks[k].room) {
            *c -= 1;
        }
        if in_room.is_none() {
            room = tasks[k].room;
            walk.push(room);
        }
        cur = tasks[k].ends(rev).1;
        if step % 16 == 0 {
            progress(0.5 * step as f64 / n.max(1) as f64);
        }
    }
    let cut = improve(model, from, tasks, &mut tour, progress, budget);
    (tour, cut)
}

/// Appends the unused tasks to `tour` by nearest straight distance from `cur` (no cost model).
fn straight_order(tasks: &[Task], used: &mut [bool], tour: &mut Vec<(usize, bool)>, mut cur: Pose) {
    loop {
        let mut best: Option<(f64, usize, bool)> = None;
        for (k, t) in tasks.iter().enumerate() {
            if used[k] {
                continue;
            }
            for rev in [false, true] {
                if rev && !t.reversible {
                    continue;
                }
                let d = cur.point().dist(&t.ends(rev).0.point());
                if best.map(|b| d < b.0).unwrap_or(true) {
                    best = Some((d, k, rev));
                }
            }
        }
        let Some((_, k, rev)) = best else { return };
        used[k] = true;
        tour.push((k, rev));
        cur = tasks[k].ends(rev).1;
    }
}

/// Total estimated cost of a tour (m).
pub fn tour_cost(
    model: &mut CostModel,
    from: &Pose,
    tasks: &[Task],
    tour: &[(usize, bool)],
) -> f64 {
    let mut cur = *from;
    let mut c = 0.0;
    for &(k, r) in tour {
        let (s, e) = tasks[k].ends(r);
        c += model.cost(&cur, &s);
        cur = e;
    }
    c
}

fn improve(
    model: &mut CostModel,
    from: &Pose,
    tasks: &[Task],
    tour: &mut Vec<(usize, bool)>,
    progress: &mut dyn FnMut(f64),
    budget: &dyn Budget,
) -> bool {
    let n = tour.len();
    if n < 2 {
        return false;
    }
    let window = 40usize;
    let end_of = |tour: &Vec<(usize, bool)>, i: usize| -> Option<Pose> {
        if i == 0 {
            Some(*from)
        } else {
            Some(tasks[tour[i - 1].0].ends(tour[i - 1].1).1)
        }
    };
    for pass in 0..8 {
        let mut improved = false;
        // 2-opt on blocks of reversible lanes.
        for i in 0..n {
            if budget.exhausted() {
                return true;
            }
            if !tasks[tour[i].0].reversible {
                continue;
            }
            let prev = end_of(tour, i).unwrap_or(*from);
            let (si, _) = tasks[tour[i].0].ends(tour[i].1);
            for j in i..(i + window).min(n) {
                // A block stays in one room: reversing one that spans a room change would leave
                // the rooms' lanes interleaved.
                if !tasks[tour[j].0].reversible || tasks[tour[j].0].room != tasks[tour[i].0].room {
                    break;
                }
                let (_, ej) = tasks[tour[j].0].ends(tour[j].1);
                let next = if j + 1 < n {
                    Some(tasks[tour[j + 1].0].ends(tour[j + 1].1).0)
                } else {
                    None
                };
                // After reversal the block starts with flipped j and ends with flipped i.
                let new_s = ej.flipped();
                let new_e = si.flipped();
                let old = model.cost(&prev, &si) + next.map(|x| model.cost(&ej, &x)).unwrap_or(0.0);
                let bound = CostModel::lower_bound(&prev, &new_s)
                    + next
                        .map(|x| CostModel::lower_bound(&new_e, &x))
                        .unwrap_or(0.0);
                if bound + 1e-6 >= old {
                    // The reversal cannot win (the test below would fail): no curve needed.
                    continue;
                }
                let new =
                    model.cost(&prev, &new_s) + next.map(|x| model.cost(&new_e, &x)).unwrap_or(0.0);
                if new + 1e-6 < old {
                    tour[i..=j].reverse();
                    for t in tour[i..=j].iter_mut() {
                        t.1 = !t.1;
                    }
                    improved = true;
                    break;
                }
            }
        }
        // Or-opt: move one lane elsewhere within the window (either way when reversible).
        let mut i = 0;
        while i < n {
            if budget.exhausted() {
                return true;
            }
            let (k, r) = tour[i];
            let prev = end_of(tour, i).unwrap_or(*from);
            let (s, e) = tasks[k].ends(r);
            let next = if i + 1 < n {
                Some(tasks[tour[i + 1].0].ends(tour[i + 1].1).0)
            } else {
                None
            };
            let removal_gain = model.cost(&prev, &s)
                + next.map(|x| model.cost(&e, &x)).unwrap_or(0.0)
                - next.map(|x| model.cost(&prev, &x)).unwrap_or(0.0);
            let mut best: Option<(f64, usize, bool)> = None;
            let lo = i.saturating_sub(window);
            let hi = (i + window).min(n);
            for pos in lo..=hi {
                // Insert before the element currently at `pos` (in the tour without i).
                if pos == i || pos == i + 1 {
                    continue;
                }
                // Only beside a lane of its own room, so that each room's lanes stay one block
                // (`pos - 1` is never `i` here).
                let room = tasks[k].room;
                let beside = |q: usize| q < n && tasks[tour[q].0].room == room;
                if !(pos > 0 && beside(pos - 1) || beside(pos)) {
                    continue;
                }
                let before = if pos == 0 {
                    *from
                } else {
                    tasks[tour[pos - 1].0].ends(tour[pos - 1].1).1
                };
                let after = if pos < n {
                    Some(tasks[tour[pos].0].ends(tour[pos].1).0)
                } else {
                    None
                };
                for rr in [r, !r] {
                    if rr != r && !tasks[k].reversible {
                        continue;
                    }
                    let (s2, e2) = tasks[k].ends(rr);
                    let kept = after.map(|x| model.cost(&before, &x)).unwrap_or(0.0);
                    let bound = CostModel::lower_bound(&before, &s2)
                        + after
                            .map(|x| CostModel::lower_bound(&e2, &x))
                            .unwrap_or(0.0)
                        - kept;
                    // A move that cannot beat the removal gain or the best move so far (the
                    // test below would fail) needs no curve.
                    if bound + 1e-6 >= removal_gain || best.map(|b| bound >= b.0).unwrap_or(false) {
                        continue;
                    }
                    let add = model.cost(&before, &s2)
                        + after.map(|x| model.cost(&e2, &x)).unwrap_or(0.0)
                        - kept;
                    if add + 1e-6 < removal_gain && best.map(|b| add < b.0).unwrap_or(true) {
                        best = Some((add, pos, rr));
                    }
                }
            }
            if let Some((_, pos, rr)) = best {
                tour.remove(i);
                let p = if pos > i { pos - 1 } else { pos };
                tour.insert(p, (k, rr));
                improved = true;
            } else if tasks[k].reversible {
                // Flip in place.
                let (s2, e2) = tasks[k].ends(!r);
                let old = model.cost(&prev, &s) + next.map(|x| model.cost(&e, &x)).unwrap_or(0.0);
                let new = model.cost(&prev, &s2) + next.map(|x| model.cost(&e2, &x)).unwrap_or(0.0);
                if new + 1e-6 < old {
                    tour[i].1 = !r;
                    improved = true;
                }
            }
            i += 1;
        }
        progress(0.5 + 0.5 * (pass + 1) as f64 / 8.0);
        if !improved {
            break;
        }
    }
    false
}

/// How a link was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkMethod {
    /// Forward-only Dubins curve.
    Dubins,
    /// Reeds–Shepp curve.
    ReedsShepp,
    /// Hybrid A* search on the bitmap, ended by an analytic curve.
    HybridAStar,
    /// Thesis C.6: a Dubins curve between two wall lanes cut short at a corner, driven with the
    /// side brush out.
    CornerShortcut,
    /// Between rooms, door by door ([`crate::doors`]): searches inside each room joined by
    /// straight crossings of the doors.
    Doors,
    /// At an inner corner between two wall lanes: into the corner and out twice, the body turned
    /// so that the side brush reaches the corner's floor that neither lane's brush does
    /// ([`crate::corner_poke`]), driven with the side brush out.
    CornerPoke,
    /// Where the hybrid A* gave up, for a car-like body: Reeds–Shepp curves along a route of
    /// free configurations ([`crate::cspace`]).
    ConfigRoute,
}

/// A collision-free connection between two poses.
#[derive(Debug, Clone)]
pub struct Link {
    /// Motions from the start pose.
    pub curve: Curve,
    /// How it was found.
    pub method: LinkMethod,
}

/// True when the robot can drive the curve from `a` without collision (checked every
/// pixel of travel).
pub fn curve_free(bm: &Bitmap, robot: &RobotConfig, a: &Pose, c: &Curve) -> bool {
    curve_free_with_margin(bm, robot, a, c, crate::bitmap::FOOTPRINT_MARGIN)
}

/// [`curve_free`] with the body grown by `margin` metres on every side.
pub fn curve_free_with_margin(
    bm: &Bitmap,
    robot: &RobotConfig,
    a: &Pose,
    c: &Curve,
    margin: f64,
) -> bool {
    let main = c.sampler(a, bm.res);
    // The plan document samples links from their start every `PATH_STEP`: on a map whose pixels
    // are smaller, those poses fall between the ones above and are checked too (on a 3 cm map the
    // checker found a body corner on an occupied cell between two 3 cm samples).
    let fine = ((bm.res - crate::output::PATH_STEP).abs() > 1e-12)
        .then(|| c.sampler(a, crate::output::PATH_STEP));
    // Coarse to fine: a curve that collides usually does so over many samples, so one sample in
    // eight finds most collisions at an eighth of the cost; the answer is the same. The poses are
    // computed one by one, so a colliding curve stops at the first collision found.
    let n0 = main.len();
    // (A straight piece's samples share a heading, and so its sine and cosine.)
    let mut trig = crate::geom::HeadingTrig::default();
    let mut free = |k: usize| {
        let q = match &fine {
            Some(f) if k >= n0 => f.pose(k - n0).0,
            _ => main.pose(k).0,
        };
        bm.footprint_free_with_trig(&q, robot, margin, &mut trig)
    };
    let n = n0 + fine.as_ref().map_or(0, |f| f.len());
    (0..n).step_by(8).all(&mut free) && (0..n).filter(|k| k % 8 != 0).all(&mut free)
}

/// Time (s) to drive a curve: its length at the robot's speed and a stop at each cusp.
pub(crate) fn time_cost(c: &Curve, robot: &RobotConfig) -> f64 {
    c.length() / robot.speed + c.cusps() as f64 * robot.effective_cusp_time()
}

/// Motions that drive `history` (motions in driving order, all arcs of the turning radius
/// or straight) backwards over its last `d` metres: the robot retraces its own free path.
pub fn retrace(history: &[CurveSeg], d: f64) -> Vec<CurveSeg> {
    let mut out = Vec::new();
    let mut left = d;
    for seg in history.iter().rev() {
        if left <= 1e-9 {
            break;
        }
        let l = seg.length.abs().min(left);
        out.push(CurveSeg {
            kind: seg.kind,
            length: -l * seg.length.signum(),
        });
        left -= l;
    }
    out
}

/// How many escape-and-entry options [`plan_link_bounded`] searches from, cheapest first, after
/// the direct search and the retrace to open space have failed. On generated floors 5, 13 and 25
/// with the scrubber (no time limit) the options found 5 links, all among the first six, and
/// failed 92 times: every failure searched all of them (16 before, each up to 5/12 of the
/// expansions), which made a lane that cannot be reached the dearest thing in the plan.
const ESCAPE_OPTIONS: usize = 6;

/// Plans a link: cheapest collision-free direct curve (Dubins or Reeds–Shepp, by time with
/// cusp stops), else hybrid A*. When that fails, the robot may first retrace part of the
/// path it has driven (`history`, known to be free) and/or reach the next lane further
/// along it (`next_straight`: its length when straight) and back into its start: a wall
/// lane can end in a slot too tight to turn in. `None` when nothing was found.
// The map, robot, geodesic cache, both poses, the driven history, the next lane and the budget are
// all independent inputs of one search.
#[allow(clippy::too_many_arguments)]
pub fn plan_link(
    bm: &Bitmap,
    robot: &RobotConfig,
    graph: &mut CoarseGraph,
    a: &Pose,
    b: &Pose,
    history: &[CurveSeg],
    next_straight: Option<f64>,
    budget: &dyn Budget,
) -> Option<Link> {
    plan_link_bounded(
        bm,
        robot,
        graph,
        a,
        b,
        history,
        next_straight,
        budget,
        60_000,
    )
}

/// [`plan_link`] with the hybrid A* of the first search bounded by `expansions` (the searches
/// after an escape by 5/12 of it): the legs of a link through doors stay in one room.
#[allow(clippy::too_many_arguments)]
pub fn plan_link_bounded(
    bm: &Bitmap,
    robot: &RobotConfig,
    graph: &mut CoarseGraph,
    a: &Pose,
    b: &Pose,
    history: &[CurveSeg],
    next_straight: Option<f64>,
    budget: &dyn Budget,
    expansions: usize,
) -> Option<Link> {
    // A goal no stance of the body reaches: every search would run to its bound for nothing.
    if !bm.stance_reachable(b) {
        return None;
    }
    if let Some(l) = plan_link_direct(bm, robot, graph, a, b, expansions, budget) {
        return Some(l);
    }
    let r = robot.turning_radius;
    // A car-like body: a route through the configuration space, before the retraced and other
    // escapes (its moves back out of a slot and enter a lane from behind where they can).
    if let Some(l) = plan_link_route(bm, robot, graph, a, b, budget) {
        return Some(l);
    }
    let driven: f64 = history.iter().map(|s| s.length.abs()).sum();
    // First resort: retrace the driven path back to the nearest place open enough to turn
    // in, then search with the full budget.
    let open_clear = (robot.width / 2.0).hypot(robot.length / 2.0) + 0.1;
    let back_all = retrace(history, driven.min(200.0));
    let back_curve = Curve {
        segs: back_all.clone(),
        radius: r,
    };
    let mut walked = 0.0;
    let mut prev = *a;
    for (q, _) in back_curve.sample(a, 0.1) {
        walked += prev.point().dist(&q.point());
        prev = q;
        if walked > 0.05 && bm.clearance_at(&q.point()) >= open_clear {
            let back = retrace(history, walked);
            let a2 = Curve {
                segs: back.clone(),
                radius: r,
            }
            .end(a);
            if let Some(mid) = plan_link_direct(bm, robot, graph, &a2, b, expansions, budget) {
                let mut segs = back;
                segs.extend(mid.curve.segs);
                let curve = Curve {
                    segs: merge_segs(segs),
                    radius: r,
                };
                // Checked as driven from `a` (the pieces were checked from their own starts).
                if curve_free(bm, robot, a, &curve) {
                    return Some(Link {
                        curve,
                        method: mid.method,
                    });
                }
            }
            break;
        }
    }
    // Escapes: retrace the driven path (always free) or drive on straight ahead.
    let mut escapes: Vec<(f64, Vec<CurveSeg>)> = vec![(0.0, Vec::new())];
    for d in [0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0] {
        if d <= driven + 1e-9 {
            escapes.push((d, retrace(history, d)));
        }
    }
    for d in [0.5, 1.0, 2.0] {
        let fwd = vec![CurveSeg {
            kind: SegKind::Straight,
            length: d,
        }];
        if curve_free(
            bm,
            robot,
            a,
            &Curve {
                segs: fwd.clone(),
                radius: r,
            },
        ) {
            escapes.push((d, fwd));
        }
    }
    // Entries: overshoot along the next lane and back into its start, or come in straight
    // along the lane's line from behind its start.
    let mut entries: Vec<(f64, f64)> = vec![(0.0, 0.0)];
    for d in [0.5, 1.0, 2.0, 4.0] {
        if next_straight.map(|l| d <= l + 1e-9).unwrap_or(false) {
            entries.push((d, d));
        }
        let behind = advance(b, SegKind::Straight, -d, r);
        let seg = Curve {
            segs: vec![CurveSeg {
                kind: SegKind::Straight,
                length: d,
            }],
            radius: r,
        };
        if curve_free(bm, robot, &behind, &seg) {
            entries.push((d, -d));
        }
    }
    let mut options: Vec<(f64, usize, usize)> = Vec::new();
    for (ei, e) in escapes.iter().enumerate() {
        for (ni, n) in entries.iter().enumerate() {
            if ei > 0 || ni > 0 {
                options.push((e.0 + n.0, ei, ni));
            }
        }
    }
    options.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
    for (_, ei, ni) in options.into_iter().take(ESCAPE_OPTIONS) {
        if budget.exhausted() {
            return None;
        }
        let back = &escapes[ei].1;
        let a2 = Curve {
            segs: back.clone(),
            radius: r,
        }
        .end(a);
        let shift = entries[ni].1;
        // Positive shift: past the start along the lane; negative: behind it.
        let b2 = advance(b, SegKind::Straight, shift, r);
        if let Some(mid) = plan_link_direct(bm, robot, graph, &a2, &b2, expansions * 5 / 12, budget)
        {
            let mut segs = back.clone();
            segs.extend(mid.curve.segs);
            if shift != 0.0 {
                segs.push(CurveSeg {
                    kind: SegKind::Straight,
                    length: -shift,
                });
            }
            let curve = Curve {
                segs: merge_segs(segs),
                radius: r,
            };
            if curve_free(bm, robot, a, &curve) {
                return Some(Link {
                    curve,
                    method: mid.method,
                });
            }
        }
    }
    None
}

fn plan_link_direct(
    bm: &Bitmap,
    robot: &RobotConfig,
    graph: &mut CoarseGraph,
    a: &Pose,
    b: &Pose,
    expansions: usize,
    budget: &dyn Budget,
) -> Option<Link> {
    let r = robot.turning_radius;
    if a.point().dist(&b.point()) < 1e-9 && wrap_angle(a.heading - b.heading).abs() < 1e-9 {
        return Some(Link {
            curve: Curve {
                segs: Vec::new(),
                radius: r,
            },
            method: LinkMethod::ReedsShepp,
        });
    }
    let mut cands: Vec<(f64, Curve, LinkMethod)> = Vec::new();
    for c in dubins_all(a, b, r) {
        cands.push((time_cost(&c, robot), c, LinkMethod::Dubins));
    }
    for c in reeds_shepp_all(a, b, r) {
        cands.push((time_cost(&c, robot), c, LinkMethod::ReedsShepp));
    }
    cands.sort_by(|x, y| x.0.total_cmp(&y.0));
    let direct_len = cands.first().map(|c| c.1.length()).unwrap_or(0.0);
    let geo = graph.distance(bm, a, b);
    // Only try direct curves when the space between is plausibly open.
    if geo <= 1.5 * direct_len + 2.0 * robot.width {
        for (_, c, m) in cands.iter().take(8) {
            if curve_free(bm, robot, a, c) {
                return Some(Link {
                    curve: c.clone(),
                    method: *m,
                });
            }
        }
    }
    hybrid_a_star(bm, robot, graph, a, b, expansions, budget).map(|curve| Link {
        curve,
        method: LinkMethod::HybridAStar,
    })
}

/// States a configuration-space route may expand ([`crate::cspace::ConfigSpace::route`]).
const ROUTE_EXPANSIONS: usize = 60_000;

/// A link along a route of free configurations ([`crate::cspace`]), for a car-like body: where
/// the hybrid A* gave up.
fn plan_link_route(
    bm: &Bitmap,
    robot: &RobotConfig,
    graph: &mut CoarseGraph,
    a: &Pose,
    b: &Pose,
    budget: &dyn Budget,
) -> Option<Link> {
    let route = graph
        .cspace
        .as_mut()?
        .route(bm, robot, a, b, ROUTE_EXPANSIONS, budget)?;
    crate::cspace::drive_route(bm, robot, &route).map(|curve| Link {
        curve,
        method: LinkMethod::ConfigRoute,
    })
}

struct Node {
    pose: Pose,
    g: f64,
    parent: usize,
    seg: Option<CurveSeg>,
    reverse: bool,
}

/// Deterministic hybrid A*: arcs of the turning radius and straight steps, forward and
/// reverse, on a 3-D lattice (position cells of two pixels, 5 degree headings), guided by
/// the coarse geodesic distance and closed by an analytic Reeds–Shepp/Dubins shot. Gives up
/// after `max_expansions` nodes, or when `budget` is exhausted (asked every 256 expansions).
pub fn hybrid_a_star(
    bm: &Bitmap,
    robot: &RobotConfig,
    graph: &mut CoarseGraph,
    a: &Pose,
    b: &Pose,
    max_expansions: usize,
    budget: &dyn Budget,
) -> Option<Curve> {
    if budget.exhausted() {
        return None;
    }
    let r = robot.turning_radius;
    let cell = (2.0 * bm.res).max(0.1);
    let step = 1.5 * cell;
    let n_head = 72;
    let key = |q: &Pose| -> (i64, i64, i64) {
        (
            crate::bitmap::floor_fast(q.x / cell) as i64,
            crate::bitmap::floor_fast(q.y / cell) as i64,
            crate::bitmap::floor_fast((wrap_angle(q.heading) + PI) / (2.0 * PI / n_head as f64))
                as i64
                % n_head,
        )
    };
    let cusp_m = robot.effective_cusp_time() * robot.speed;
    let geo_goal = |graph: &mut CoarseGraph, q: &Pose| graph.distance(bm, b, q);
    // Weighted A*: far goals get a greedier search (weight up to 2), near ones stay close
    // to optimal.
    let weight = 1.0 + (a.point().dist(&b.point()) / 20.0).min(1.0);
    let h = |graph: &mut CoarseGraph, q: &Pose| -> f64 {
        weight * q.point().dist(&b.point()).max(geo_goal(graph, q))
    };
    let mut nodes: Vec<Node> = vec![Node {
        pose: *a,
        g: 0.0,
        parent: usize::MAX,
        seg: None,
        reverse: false,
    }];
    let mut best_g: KeyMap<(i64, i64, i64), f64> = KeyMap::default();
    let mut heap = BinaryHeap::new();
    let h0 = h(graph, a);
    if !h0.is_finite() {
        return None;
    }
    heap.push(HeapItem { cost: h0, idx: 0 });
    let mut expansions = 0usize;
    let motions: [(SegKind, f64); 6] = [
        (SegKind::Straight, 1.0),
        (SegKind::Left, 1.0),
        (SegKind::Right, 1.0),
        (SegKind::Straight, -1.0),
        (SegKind::Left, -1.0),
        (SegKind::Right, -1.0),
    ];
    let substeps = (step / bm.res).ceil() as usize;
    while let Some(HeapItem { idx, .. }) = heap.pop() {
        expansions += 1;
        if expansions > max_expansions || (expansions.is_multiple_of(256) && budget.exhausted()) {
            return None;
        }
        let (q, g, rev) = (nodes[idx].pose, nodes[idx].g, nodes[idx].reverse);
        let d_goal = q.point().dist(&b.point());
        // Analytic shots every 3rd expansion within 2 m of the goal, every 6th within 8 m,
        // every 20th beyond (every 3rd within 8 m before: the shots, mostly colliding, were
        // about half of the search's time).
        let every = if d_goal < 2.0 {
            3
        } else if d_goal < 8.0 {
            6
        } else {
            20
        };
        if expansions % every == 1 {
            // Analytic expansion.
            let mut shots: Vec<Curve> = dubins_shortest(&q, b, r, 2);
            shots.extend(reeds_shepp_shortest(&q, b, r, 3));
            shots.sort_by(|x, y| time_cost(x, robot).total_cmp(&time_cost(y, robot)));
            for shot in shots {
                if shot.length() < 3.0 * d_goal + 4.0 * r && curve_free(bm, robot, &q, &shot) {
                    let mut segs = shot.segs.clone();
                    let mut k = idx;
                    let mut back = Vec::new();
                    while k != usize::MAX {
                        if let Some(s) = nodes[k].seg {
                            back.push(s);
                        }
                        k = nodes[k].parent;
                    }
                    back.reverse();
                    back.append(&mut segs);
                    let full = Curve {
                        segs: merge_segs(back),
                        radius: r,
                    };
                    // The lattice checks the motions at its own sub-steps; the path is driven
                    // (and sampled) from the start, so it is checked again as a whole.
                    if curve_free(bm, robot, a, &full) {
                        return Some(full);
                    }
                }
            }
        }
        // The sine and cosine of the node's heading, once for its six motions (`along` gives
        // the same numbers as `advance`).
        let sc = q.heading.sin_cos();
        for &(kind, dir) in &motions {
            let s = step * dir;
            let nq = along(&q, sc, kind, s, r);
            let is_rev = dir < 0.0;
            let mut ng = g
                + step * if is_rev { 1.1 } else { 1.0 }
                + if kind == SegKind::Straight { 0.0 } else { 0.01 };
            if idx != 0 && is_rev != rev {
                ng += cusp_m + 0.2;
            }
            let kk = key(&nq);
            // A motion into a lattice cell already reached at no greater cost is dropped before
            // its footprint tests (they would not change that), not after them.
            if best_g.get(&kk).map(|&bg| ng >= bg - 1e-9).unwrap_or(false) {
                continue;
            }
            let free = (1..=substeps).all(|t| {
                bm.footprint_free(
                    &along(&q, sc, kind, s * t as f64 / substeps as f64, r),
                    robot,
                )
            });
            if !free {
                continue;
            }
            best_g.insert(kk, ng);
            let hn = h(graph, &nq);
            if !hn.is_finite() {
                continue;
            }
            nodes.push(Node {
                pose: nq,
                g: ng,
                parent: idx,
                seg: Some(CurveSeg { kind, length: s }),
                reverse: is_rev,
            });
            heap.push(HeapItem {
                cost: ng + hn,
                idx: nodes.len() - 1,
            });
        }
    }
    None
}

pub(crate) fn merge_segs(segs: Vec<CurveSeg>) -> Vec<CurveSeg> {
    let mut out: Vec<CurveSeg> = Vec::with_capacity(segs.len());
    for s in segs {
        if s.length.abs() < 1e-12 {
            continue;
        }
        if let Some(last) = out.last_mut() {
            if last.kind == s.kind && (last.length < 0.0) == (s.length < 0.0) {
                last.length += s.length;
                continue;
            }
        }
        out.push(s);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bitmap::tests_support::box_points;
    use crate::budget::Unlimited;
    use crate::geom::pose;
    use crate::geom::Point;

    fn split_room() -> (Bitmap, RobotConfig) {
        // 20 m x 10 m room with a wall at x = 10 from y = 0 to y = 8 (gap of 2 m at the top).
        let mut pts = box_points(20.0, 10.0);
        for k in 0..400 {
            pts.push(Point::new(10.0, k as f64 * 0.02));
        }
        let mut bm = Bitmap::from_points(&pts, 0.05).unwrap();
        bm.compute_fields();
        let robot = RobotConfig::default();
        bm.compute_reachable(&pose(3.0, 3.0, 0.0), &robot).unwrap();
        (bm, robot)
    }

    #[test]
    fn a_turn_on_the_spot_costs_its_arc() {
        // The turn round a corner between two wall lanes (90° where one lane ends and the next
        // starts) costs the quarter circle of the turning radius, either way round and reversed
        // and flipped, and so does a 45° turn its eighth; the same turn a metre away, or a 30°
        // turn, costs its curve.
        let (bm, robot) = split_room();
        let mut g = CoarseGraph::new(&bm, &robot);
        let mut model = CostModel::new(&bm, &mut g, &robot);
        let quarter = std::f64::consts::FRAC_PI_2 * robot.turning_radius;
        let (a, b) = (
            pose(3.0, 3.0, 0.0),
            pose(3.0, 3.02, std::f64::consts::FRAC_PI_2),
        );
        assert!((model.cost(&a, &b) - (quarter + 0.02)).abs() < 1e-9);
        assert!((model.cost(&b.flipped(), &a.flipped()) - (quarter + 0.02)).abs() < 1e-9);
        let right = pose(3.0, 3.02, -std::f64::consts::FRAC_PI_2);
        assert!((model.cost(&a, &right) - (quarter + 0.02)).abs() < 1e-9);
        let far = pose(4.0, 4.0, std::f64::consts::FRAC_PI_2);
        let rs = reeds_shepp(&a, &far, robot.turning_radius);
        let curve = (rs.length() + rs.cusps() as f64 * model.cusp_m)
            .min(dubins(&a, &far, robot.turning_radius).length());
        assert!((model.cost(&a, &far) - curve).abs() < 1e-9);
        let eighth = std::f64::consts::FRAC_PI_4 * robot.turning_radius;
        let half = pose(3.0, 3.0, std::f64::consts::FRAC_PI_4);
        assert!((model.cost(&a, &half) - eighth).abs() < 1e-9);
        let third = pose(3.0, 3.0, std::f64::consts::FRAC_PI_6);
        assert!(model.cost(&a, &third) > std::f64::consts::FRAC_PI_6 * robot.turning_radius + 0.1);
    }

    #[test]
    fn geodesic_goes_around_the_wall() {
        let (bm, robot) = split_room();
        let mut g = CoarseGraph::new(&bm, &robot);
        let a = pose(8.5, 2.0, 0.0);
        let b = pose(11.5, 2.0, 0.0);
        let d = g.distance(&bm, &a, &b);
        // Up to the gap (about 7 m), across, and down: well above the 3 m straight line.
        assert!(d > 10.0 && d < 20.0, "geodesic {d}");
        // In open space the estimate is the straight distance (line of sight).
        let c = pose(2.0, 1.5, 0.0);
        let e = pose(8.0, 6.5, 0.0);
        assert!((g.distance(&bm, &c, &e) - c.point().dist(&e.point())).abs() < 1e-9);
    }

    #[test]
    fn link_behind_a_wall_is_found_and_collision_free() {
        let (bm, robot) = split_room();
        let mut g = CoarseGraph::new(&bm, &robot);
        let a = pose(8.5, 2.0, PI / 2.0);
        let b = pose(11.5, 2.0, -PI / 2.0);
        let link = plan_link(&bm, &robot, &mut g, &a, &b, &[], None, &Unlimited)
            .expect("a link exists through the gap");
        assert_eq!(link.method, LinkMethod::HybridAStar);
        let end = link.curve.end(&a);
        assert!(end.point().dist(&b.point()) < 1e-6, "{end:?}");
        assert!(curve_free(&bm, &robot, &a, &link.curve));
        assert!(link.curve.length() > 12.0);
    }

    #[test]
    fn direct_link_in_open_space_prefers_no_cusp() {
        let (bm, robot) = split_room();
        let mut g = CoarseGraph::new(&bm, &robot);
        let a = pose(3.0, 3.0, 0.0);
        let b = pose(3.0, 4.2, PI);
        let link = plan_link(&bm, &robot, &mut g, &a, &b, &[], None, &Unlimited).unwrap();
        assert_ne!(link.method, LinkMethod::HybridAStar);
        assert_eq!(link.curve.cusps(), 0);
    }

    #[test]
    fn cost_lower_bound_never_exceeds_the_cost() {
        let (bm, robot) = split_room();
        let mut g = CoarseGraph::new(&bm, &robot);
        let mut model = CostModel::new(&bm, &mut g, &robot);
        // Poses on both sides of the wall, some in line (straight links), some turned.
        let mut seed = 7u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut poses = vec![pose(2.0, 3.0, 0.0), pose(6.0, 3.0, 0.0), pose(2.0, 3.0, PI)];
        for _ in 0..60 {
            poses.push(pose(
                1.0 + 18.0 * next(),
                1.0 + 8.0 * next(),
                (2.0 * next() - 1.0) * PI,
            ));
        }
        for a in &poses {
            for b in &poses {
                let (c, lb) = (model.cost(a, b), CostModel::lower_bound(a, b));
                assert!(lb <= c, "bound {lb} above cost {c} from {a:?} to {b:?}");
            }
        }
    }

    /// [`order_tasks`] without a time limit or progress reports.
    fn order_unlimited(
        model: &mut CostModel,
        from: &Pose,
        tasks: &[Task],
        rooms: &RoomGraph,
    ) -> (Vec<(usize, bool)>, bool) {
        order_tasks(model, from, tasks, rooms, &mut |_| {}, &Unlimited)
    }

    #[test]
    fn ordering_beats_the_input_order() {
        let (bm, robot) = split_room();
        let mut g = CoarseGraph::new(&bm, &robot);
        let mut model = CostModel::new(&bm, &mut g, &robot);
        // Ten parallel lanes given in a scrambled order.
        let ys = [1.0, 5.0, 2.0, 7.0, 3.0, 6.0, 4.0, 8.0, 1.5, 4.5];
        let tasks: Vec<Task> = ys
            .iter()
            .map(|&y| Task {
                start: pose(1.0, y, 0.0),
                end: pose(8.0, y, 0.0),
                reversible: true,
                room: 0,
                rank: 0,
            })
            .collect();
        let from = pose(1.0, 0.8, 0.0);
        let naive: Vec<(usize, bool)> = (0..tasks.len()).map(|k| (k, false)).collect();
        let c0 = tour_cost(&mut model, &from, &tasks, &naive);
        let (tour, cut) = order_unlimited(&mut model, &from, &tasks, &RoomGraph::default());
        assert!(!cut);
        let c1 = tour_cost(&mut model, &from, &tasks, &tour);
        assert_eq!(tour.len(), tasks.len());
        let mut seen: Vec<usize> = tour.iter().map(|t| t.0).collect();
        seen.sort();
        assert_eq!(seen, (0..tasks.len()).collect::<Vec<_>>());
        assert!(c1 < 0.5 * c0, "ordered {c1} vs naive {c0}");
    }

    #[test]
    fn rooms_follow_the_doors_when_a_room_graph_is_given() {
        let (bm, robot) = split_room();
        let mut g = CoarseGraph::new(&bm, &robot);
        let mut model = CostModel::new(&bm, &mut g, &robot);
        // Room 0's lanes end next to room 2's first lane; room 1 is farther, up the room.
        let lane = |x: f64, y: f64, room: u32| Task {
            start: pose(x, y, 0.0),
            end: pose(x + 2.0, y, 0.0),
            reversible: false,
            room,
            rank: 0,
        };
        let tasks = vec![
            lane(1.0, 1.5, 0),
            lane(1.0, 2.5, 0),
            lane(4.5, 2.0, 2),
            lane(5.5, 6.5, 1),
            lane(7.0, 3.0, 2),
        ];
        let from = pose(0.8, 1.5, 0.0);
        let rooms_of = |tour: &[(usize, bool)]| -> Vec<u32> {
            let mut r: Vec<u32> = tour.iter().map(|&(k, _)| tasks[k].room).collect();
            r.dedup();
            r
        };
        let (free, _) = order_unlimited(&mut model, &from, &tasks, &RoomGraph::default());
        assert_eq!(rooms_of(&free)[..2], [0, 2], "{free:?}");
        // Doors 0-1 and 1-2 only: room 1 before room 2, each room one block.
        let graph = RoomGraph::new(3, [(0, 1), (1, 2)]);
        let (walk, cut) = order_unlimited(&mut model, &from, &tasks, &graph);
        assert!(!cut);
        assert_eq!(rooms_of(&walk), vec![0, 1, 2], "{walk:?}");
        assert_eq!(walk.len(), tasks.len());
    }
}
