//! Room segmentation at doors, for ordering the lanes room by room.
//!
//! A door is where the free space narrows: the pixels with at least [`DOOR_CLEARANCE`] to the nearest
//! obstacle (farther than half of a wide door) fall into separate cores, one per room or corridor
//! (a cluttered room may give a few); every other reachable pixel joins the core it reaches first
//! through reachable pixels (a breadth-first watershed). The planner then finishes a room before it
//! goes through a door to the next.

use std::collections::VecDeque;

use crate::bitmap::{Bitmap, REACHABLE};

/// Clearance (m) above which a pixel is inside a room rather than in a doorway: half of a 1.2 m
/// door plus a little.
pub const DOOR_CLEARANCE: f64 = 0.65;

/// Cores smaller than this (m²) are merged into their neighbours.
pub const MIN_ROOM_AREA: f64 = 1.0;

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
    let core = |k: usize| reach(k) && bm.clearance[k] as f64 >= DOOR_CLEARANCE;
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
}
