//! Room segmentation at doors, for ordering the lanes room by room.
//!
//! A door is where the free space narrows: the pixels with at least [`DOOR_CLEARANCE`] to the nearest
//! obstacle (farther than half of a wide door) fall into separate cores, one per room or corridor
//! (a cluttered room may give a few); every other reachable pixel joins the core it reaches first
//! through reachable pixels (a breadth-first watershed). The planner then finishes a room before it
//! goes through a door to the next.

use std::collections::VecDeque;

use crate::bitmap::{Bitmap, OBSTACLE, REACHABLE};

/// Clearance (m) above which a pixel is inside a room rather than in a doorway: half of a 1.2 m
/// door plus a little.
pub const DOOR_CLEARANCE: f64 = 0.65;

/// Cores smaller than this (m²) are merged into their neighbours.
pub const MIN_ROOM_AREA: f64 = 1.0;

/// Obstacles smaller than this (m²: specks of noise, a pillar, a chair's leg) do not separate
/// rooms: the clearance that finds the rooms' cores ignores them, so that speckle does not cut an
/// open room into pieces joined by "doors" of open floor.
pub const MAX_SPECK_AREA: f64 = 0.1;

/// No room: unreachable pixels.
pub const NO_ROOM: u32 = u32::MAX;

/// Room label of every pixel ([`NO_ROOM`] where not reachable) and the number of rooms.
pub fn segment_rooms(bm: &Bitmap) -> (Vec<u32>, usize) {
    let (w, h) = (bm.width, bm.height);
    let n = w * h;
    let reach = |k: usize| bm.labels()[k] & REACHABLE != 0;
    let mut label = vec![NO_ROOM; n];
    let min_px = (MIN_ROOM_AREA / (bm.res * bm.res)).ceil() as usize;
    let mut rooms = 0u32;
    let neighbours = |k: usize| {
        let (i, j) = (k % w, k / w);
        let mut out = [usize::MAX; 4];
        if i > 0 {
            out[0] = k - 1;
        }
        if i + 1 < w {
            out[1] = k + 1;
        }
        if j > 0 {
            out[2] = k - w;
        }
        if j + 1 < h {
            out[3] = k + w;
        }
        out
    };
    let clearance = clearance_without_specks(bm);
    let limit = (3.0 * DOOR_CLEARANCE / bm.res)
        .round()
        .min(f64::from(u16::MAX)) as u16;
    let core = |k: usize| reach(k) && clearance[k] >= limit;
    let mut queue = VecDeque::new();
    let mut members = Vec::new();
    for seed in 0..n {
        if label[seed] != NO_ROOM || !core(seed) {
            continue;
        }
        members.clear();
        label[seed] = rooms;
        queue.push_back(seed);
        while let Some(k) = queue.pop_front() {
            members.push(k);
            for m in neighbours(k) {
                if m != usize::MAX && label[m] == NO_ROOM && core(m) {
                    label[m] = rooms;
                    queue.push_back(m);
                }
            }
        }
        if members.len() < min_px {
            for &k in &members {
                label[k] = NO_ROOM;
            }
        } else {
            rooms += 1;
        }
    }
    // Watershed: the other reachable pixels join the nearest core through reachable pixels.
    let mut queue: VecDeque<usize> = (0..n).filter(|&k| label[k] != NO_ROOM).collect();
    while let Some(k) = queue.pop_front() {
        for m in neighbours(k) {
            if m != usize::MAX && label[m] == NO_ROOM && reach(m) {
                label[m] = label[k];
                queue.push_back(m);
            }
        }
    }
    if rooms == 0 {
        // No core at all (a narrow place): one room.
        for (k, l) in label.iter_mut().enumerate() {
            if reach(k) {
                *l = 0;
            }
        }
        rooms = 1;
    }
    (label, rooms as usize)
}

/// Distance from each pixel to the nearest obstacle pixel of a component larger than
/// [`MAX_SPECK_AREA`] or touching the grid's edge, in thirds of a pixel (a 3-4 chamfer: within 6 %
/// of the Euclidean distance, two bytes a pixel, capped at `u16::MAX`). Obstacle pixels up to two
/// pixels apart are of one component: a wall drawn from laser points as far apart as the pixels is
/// dotted.
fn clearance_without_specks(bm: &Bitmap) -> Vec<u16> {
    let (w, h) = (bm.width, bm.height);
    let max_px = (MAX_SPECK_AREA / (bm.res * bm.res)).ceil() as usize;
    let obstacle = |k: usize| bm.labels()[k] & OBSTACLE != 0;
    // 0 where a wall (an obstacle that is not a speck), u16::MAX elsewhere.
    let mut d = vec![u16::MAX; w * h];
    let mut seen = vec![false; w * h];
    // A component's first pixels (enough to tell a speck) and the pixels still to visit.
    let (mut stack, mut first): (Vec<u32>, Vec<u32>) = (Vec::new(), Vec::new());
    for k0 in 0..w * h {
        if seen[k0] || !obstacle(k0) {
            continue;
        }
        seen[k0] = true;
        stack.push(k0 as u32);
        first.clear();
        let mut big = false;
        while let Some(k) = stack.pop() {
            let k = k as usize;
            let (i, j) = ((k % w) as i64, (k / w) as i64);
            big |= i == 0 || j == 0 || i + 1 == w as i64 || j + 1 == h as i64;
            if first.len() <= max_px {
                first.push(k as u32);
            } else {
                big = true;
            }
            if big {
                d[k] = 0;
            }
            for dj in -2..=2 {
                for di in -2..=2 {
                    let (a, b) = (i + di, j + dj);
                    if a < 0 || b < 0 || a >= w as i64 || b >= h as i64 {
                        continue;
                    }
                    let m = b as usize * w + a as usize;
                    if !seen[m] && obstacle(m) {
                        seen[m] = true;
                        stack.push(m as u32);
                    }
                }
            }
        }
        if big {
            for &k in &first {
                d[k as usize] = 0;
            }
        }
    }
    drop(seen);
    // Two passes of the 3-4 chamfer.
    let relax = |d: &mut Vec<u16>, k: usize, m: usize, cost: u16| {
        let via = d[m].saturating_add(cost);
        if via < d[k] {
            d[k] = via;
        }
    };
    for j in 0..h {
        for i in 0..w {
            let k = j * w + i;
            if i > 0 {
                relax(&mut d, k, k - 1, 3);
            }
            if j > 0 {
                relax(&mut d, k, k - w, 3);
                if i > 0 {
                    relax(&mut d, k, k - w - 1, 4);
                }
                if i + 1 < w {
                    relax(&mut d, k, k - w + 1, 4);
                }
            }
        }
    }
    for j in (0..h).rev() {
        for i in (0..w).rev() {
            let k = j * w + i;
            if i + 1 < w {
                relax(&mut d, k, k + 1, 3);
            }
            if j + 1 < h {
                relax(&mut d, k, k + w, 3);
                if i + 1 < w {
                    relax(&mut d, k, k + w + 1, 4);
                }
                if i > 0 {
                    relax(&mut d, k, k + w - 1, 4);
                }
            }
        }
    }
    d
}

/// The room of the pixel under a map-frame point (`NO_ROOM` outside or unreachable).
pub fn room_at(bm: &Bitmap, labels: &[u32], p: &crate::geom::Point) -> u32 {
    bm.world_to_pixel(p)
        .map_or(NO_ROOM, |(i, j)| labels[bm.idx(i, j)])
}

/// How far (m) a path must go on in another room before [`door_crossings`] counts it there: a
/// lane that ends in a doorway touches the pixels the next room's watershed took without going
/// through the door.
pub const DOOR_DWELL: f64 = 0.5;

/// Door crossings of a path: how many times the room of its successive `rooms` (one per path
/// sample, [`NO_ROOM`] for a sample over no reachable pixel, which is skipped) changes to another
/// one that then holds for at least `dwell` labelled samples. A path that finishes each room
/// before it goes on, over a tree of rooms, crosses each door at most twice: at most
/// `2 × (rooms − 1)` ([`door_crossing_bound`]).
pub fn door_crossings(rooms: impl IntoIterator<Item = u32>, dwell: usize) -> usize {
    let dwell = dwell.max(1);
    let mut current = NO_ROOM;
    let (mut candidate, mut run) = (NO_ROOM, 0);
    let mut crossings = 0;
    for room in rooms.into_iter().filter(|&r| r != NO_ROOM) {
        if current == NO_ROOM {
            current = room;
            continue;
        }
        if room == current {
            run = 0;
            continue;
        }
        if room == candidate {
            run += 1;
        } else {
            (candidate, run) = (room, 1);
        }
        if run >= dwell {
            crossings += 1;
            current = room;
            run = 0;
        }
    }
    crossings
}

/// Which rooms a door joins, for visiting the rooms as a walk over that graph: finish a room,
/// then go on to a neighbour that has lanes left, or back towards the start when none has.
#[derive(Debug, Clone, Default)]
pub struct RoomGraph {
    neighbours: Vec<Vec<u32>>,
    start: Option<u32>,
}

impl RoomGraph {
    /// The graph of `rooms` rooms whose doors join the pairs `doors` (either way; pairs naming
    /// a room out of range are ignored).
    pub fn new(rooms: usize, doors: impl IntoIterator<Item = (u32, u32)>) -> RoomGraph {
        let mut neighbours = vec![Vec::new(); rooms];
        for (a, b) in doors {
            let (ia, ib) = (a as usize, b as usize);
            if a == b || ia >= rooms || ib >= rooms {
                continue;
            }
            for (x, y) in [(ia, b), (ib, a)] {
                if !neighbours[x].contains(&y) {
                    neighbours[x].push(y);
                }
            }
        }
        for n in &mut neighbours {
            n.sort_unstable();
        }
        RoomGraph {
            neighbours,
            start: None,
        }
    }

    /// The same graph, the walk starting in room `start` (the robot's).
    pub fn starting_in(self, start: u32) -> RoomGraph {
        RoomGraph {
            start: Some(start),
            ..self
        }
    }

    /// The room the walk starts in, when given.
    pub fn start(&self) -> Option<u32> {
        self.start
    }

    /// True when the graph constrains nothing (no room has a neighbour).
    pub fn is_empty(&self) -> bool {
        self.neighbours.iter().all(Vec::is_empty)
    }

    /// The rooms where `open` holds that are reached from `room` through doors, passing only
    /// through rooms where `pass` holds (rooms with no lanes at all: going through them is no
    /// detour).
    pub fn open_neighbours(
        &self,
        room: u32,
        open: &dyn Fn(u32) -> bool,
        pass: &dyn Fn(u32) -> bool,
    ) -> Vec<u32> {
        let mut found = Vec::new();
        let Some(first) = self.neighbours.get(room as usize) else {
            return found;
        };
        let mut seen = vec![false; self.neighbours.len()];
        seen[room as usize] = true;
        let mut todo: Vec<u32> = first.clone();
        while let Some(r) = todo.pop() {
            if std::mem::replace(&mut seen[r as usize], true) {
                continue;
            }
            if open(r) {
                found.push(r);
            } else if pass(r) {
                todo.extend(self.neighbours[r as usize].iter().copied());
            }
        }
        found.sort_unstable();
        found
    }
}

/// The door crossings of a plan that visits `rooms` rooms one by one: `2 × (rooms − 1)` (issue 14).
pub fn door_crossing_bound(rooms: usize) -> usize {
    2 * rooms.saturating_sub(1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bitmap::tests_support::box_points;
    use crate::geom::pose;
    use crate::geom::Point;
    use crate::robot::RobotConfig;

    #[test]
    fn door_crossings_count_room_changes_through_unlabelled_samples() {
        assert_eq!(door_crossings([], 1), 0);
        assert_eq!(door_crossings([0, 0, 0], 1), 0);
        // Into room 1 and back, over a sample of no room each time.
        assert_eq!(door_crossings([0, NO_ROOM, 1, 1, NO_ROOM, 0], 1), 2);
        // No room first, then a room: no crossing yet.
        assert_eq!(door_crossings([NO_ROOM, 2, 2, 3], 1), 1);
        // Through room 1 from 0 to 2 and straight back: four doors.
        assert_eq!(door_crossings([0, 1, 2, 1, 0], 1), 4);
        // A dip of two samples into room 1 is not a crossing when three are asked; three are.
        assert_eq!(door_crossings([0, 0, 1, 1, 0, 0], 3), 0);
        assert_eq!(door_crossings([0, 0, 1, 1, 1, 0, 0, 0], 3), 2);
        // Interrupted runs start again.
        assert_eq!(door_crossings([0, 1, 1, 0, 1, 1, 0], 3), 0);
        assert_eq!(door_crossing_bound(0), 0);
        assert_eq!(door_crossing_bound(1), 0);
        assert_eq!(door_crossing_bound(3), 4);
    }

    #[test]
    fn two_rooms_joined_by_a_door() {
        // 12 m x 6 m, a wall at x = 6 with a 1 m door from y = 2.5 to 3.5.
        let mut pts = box_points(12.0, 6.0);
        for k in 0..=120 {
            let y = k as f64 * 0.05;
            if !(2.5..=3.5).contains(&y) {
                pts.push(Point::new(6.0, y));
            }
        }
        let mut bm = Bitmap::from_points(&pts, 0.05).expect("bitmap");
        bm.compute_fields();
        bm.compute_reachable(
            &pose(2.0, 2.0, 0.0),
            &RobotConfig::preset("home").expect("home"),
        )
        .expect("reachable");
        let (labels, rooms) = segment_rooms(&bm);
        assert_eq!(rooms, 2);
        let left = room_at(&bm, &labels, &Point::new(2.0, 3.0));
        let right = room_at(&bm, &labels, &Point::new(10.0, 3.0));
        assert!(left != NO_ROOM && right != NO_ROOM && left != right);
        assert_eq!(room_at(&bm, &labels, &Point::new(5.0, 1.0)), left);
    }

    #[test]
    fn speckle_does_not_cut_a_room_but_a_wall_does() {
        // 10 m x 6 m at 5 cm, a line of one-pixel specks across it every 1.2 m: their clearance
        // discs (0.65 m) would cut the room's core in two; they are ignored. A wall with a 1 m door
        // in their place still cuts.
        let (w, h) = (200, 120);
        let plan = |wall: bool| {
            let mut rows = vec![vec![false; w]; h];
            for (r, row) in rows.iter_mut().enumerate() {
                for (c, cell) in row.iter_mut().enumerate() {
                    let border = r == 0 || c == 0 || r + 1 == h || c + 1 == w;
                    let speck = c == 100 && r % 24 == 12;
                    let door = (50..70).contains(&r);
                    *cell = border || speck || (wall && (c == 100 || c == 101) && !door);
                }
            }
            let mut bm = Bitmap::from_occupancy_rows(&rows, 0.05).expect("bitmap");
            bm.compute_fields();
            bm.compute_reachable(
                &pose(1.0, 1.0, 0.0),
                &RobotConfig::preset("home").expect("home"),
            )
            .expect("reachable");
            segment_rooms(&bm).1
        };
        assert_eq!(plan(false), 1);
        assert_eq!(plan(true), 2);
    }

    #[test]
    fn a_room_graph_gives_the_open_rooms_through_empty_ones() {
        // 0 - 1 - 2, 1 - 3 (3 has no lanes) - 4; 5 alone; a pair out of range ignored.
        let g = RoomGraph::new(6, [(0, 1), (1, 2), (2, 1), (1, 3), (3, 4), (4, 9)]);
        assert!(!g.is_empty());
        assert!(RoomGraph::new(3, []).is_empty());
        let lanes = |r: u32| r != 3;
        let open = |r: u32| lanes(r) && r != 0;
        let pass = |r: u32| !lanes(r);
        assert_eq!(g.open_neighbours(1, &open, &pass), vec![2, 4]);
        assert_eq!(g.open_neighbours(0, &open, &pass), vec![1]);
        assert_eq!(g.open_neighbours(5, &open, &pass), Vec::<u32>::new());
        assert_eq!(g.open_neighbours(42, &open, &pass), Vec::<u32>::new());
        // Room 1 done: from 0 nothing is open next door.
        let open = |r: u32| lanes(r) && r > 1;
        assert_eq!(g.open_neighbours(0, &open, &pass), Vec::<u32>::new());
    }
}
