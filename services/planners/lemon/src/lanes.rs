//! Wall lanes (thesis algorithm C-2 and annex 1) and surface lanes (section C.4).

use crate::bitmap::{band_offsets, dilate_square, Bitmap, BOUNDARY, CENTER_OK, CLEANED, REACHABLE};
use crate::geom::{pose, PoseExt};
use crate::geom::{wrap_angle, HeadingTrig, Point, Pose};
use crate::hough::{find_circles, refine_line, HoughLine, LineAccumulator};
use crate::robot::RobotConfig;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// What a lane cleans and with which brush.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LaneKind {
    /// Along a straight wall, side brush out.
    Wall,
    /// Around a round pillar of known radius, side brush out.
    Pillar,
    /// Open surface, main brush only.
    Surface,
}

/// Shape of a lane, in the map frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case")]
pub enum LaneShape {
    /// Straight segment.
    Line,
    /// A straight surface lane that swerves sideways round short blocked stretches of its line
    /// (a speck, a chair leg) instead of stopping before them and starting again after them
    /// (`swerve_round_blocks`): its poses, not its ends, say where it goes.
    Swerve,
    /// Clockwise arc around `center` with the robot centre at `radius`.
    Arc {
        /// Pillar centre.
        center: Point,
        /// Radius of the robot centre's circle (m).
        radius: f64,
    },
}

/// A cleaning lane: the robot-centre poses, at most half a pixel apart.
#[derive(Debug, Clone, PartialEq)]
pub struct Lane {
    /// Kind of lane.
    pub kind: LaneKind,
    /// Geometry.
    pub shape: LaneShape,
    /// Robot-centre poses in driving order.
    pub poses: Vec<Pose>,
    /// True for a surface lane, which may be driven either way (the symmetric pair of C.4).
    pub reversible: bool,
    /// Cell of the surface decomposition the lane belongs to.
    pub cell: Option<usize>,
}

impl Lane {
    /// First pose.
    pub fn start(&self) -> Pose {
        self.poses[0]
    }
    /// Last pose.
    pub fn end(&self) -> Pose {
        self.poses[self.poses.len() - 1]
    }
    /// Driven length (m).
    pub fn length(&self) -> f64 {
        self.poses
            .windows(2)
            .map(|w| w[0].point().dist(&w[1].point()))
            .sum()
    }
    /// The symmetric lane: same strip driven the other way.
    pub fn reversed(&self) -> Lane {
        Lane {
            kind: self.kind,
            shape: self.shape,
            poses: self.poses.iter().rev().map(|p| p.flipped()).collect(),
            reversible: self.reversible,
            cell: self.cell,
        }
    }
}

/// Start S and end E (grid metres) of the line rho = x cos(theta) + y sin(theta) across the
/// grid rectangle [0, w] x [0, h] (annex 1, algorithm 1-2, written as a parametric clip so
/// that the vertical, horizontal and oblique cases share one code path). `None` when the
/// line misses the rectangle.
pub fn find_extremities(rho: f64, theta: f64, w: f64, h: f64) -> Option<((f64, f64), (f64, f64))> {
    let (s, c) = theta.sin_cos();
    let (px, py) = (rho * c, rho * s);
    let (dx, dy) = (-s, c);
    let mut t0 = f64::NEG_INFINITY;
    let mut t1 = f64::INFINITY;
    for (p, d, lo, hi) in [(px, dx, 0.0, w), (py, dy, 0.0, h)] {
        if d.abs() < 1e-12 {
            if p < lo || p > hi {
                return None;
            }
        } else {
            let a = (lo - p) / d;
            let b = (hi - p) / d;
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
    }
    if t1 <= t0 {
        return None;
    }
    Some(((px + t0 * dx, py + t0 * dy), (px + t1 * dx, py + t1 * dy)))
}

/// Configurations along the line (annex 1, algorithm 1-1) in grid metres, every `step`
/// metres, heading along the travel direction given by `sigma` (+1 or -1).
pub fn line(rho: f64, theta: f64, sigma: i32, step: f64, w: f64, h: f64) -> Vec<(f64, f64, f64)> {
    let Some((mut s, mut e)) = find_extremities(rho, theta, w, h) else {
        return Vec::new();
    };
    if sigma < 0 {
        std::mem::swap(&mut s, &mut e);
    }
    let len = (e.0 - s.0).hypot(e.1 - s.1);
    let heading = (e.1 - s.1).atan2(e.0 - s.0);
    let n = (len / step).floor() as usize;
    let (sin_h, cos_h) = (heading.sin(), heading.cos());
    (0..=n)
        .map(|k| {
            let t = k as f64 * step;
            (s.0 + t * cos_h, s.1 + t * sin_h, heading)
        })
        .collect()
}

/// Counters of the wall-lane extraction.
#[derive(Debug, Clone, Default, Serialize)]
pub struct WallStats {
    /// Reachable BOUNDARY pixels at the start.
    pub boundary_pixels: usize,
    /// Of which cleaned by wall and pillar lanes.
    pub boundary_cleaned: usize,
    /// Hough peaks examined.
    pub hough_iterations: usize,
    /// Number of theta bins used.
    pub theta_bins: usize,
    /// Circles accepted by the circular transform.
    pub circles_found: usize,
    /// Arcs kept round specks (small isolated obstacles, and round ones up to [`ROUND_MAX_RADIUS`]).
    pub specks_swept: usize,
    /// Wall ends ([`wall_ends`]) driven round by at least one arc.
    pub wall_ends_swept: usize,
}

/// Result of the wall stage.
#[derive(Debug, Clone)]
pub struct WallResult {
    /// Wall and pillar lanes.
    pub lanes: Vec<Lane>,
    /// Direction (grid frame, rad) of the strongest Hough line, for the surface lanes.
    pub dominant_local: f64,
    /// Other distinct wall directions (grid frame), strongest first.
    pub directions_local: Vec<f64>,
    /// Counters.
    pub stats: WallStats,
    /// The Hough loop was stopped by the time budget before it ran out of peaks.
    pub cut_by_budget: bool,
}

/// Largest obstacle component (pixels, 8-connected) swept around as a speck.
pub const SPECK_MAX_PIXELS: usize = 12;

/// Largest radius (m) of a round obstacle swept around as a pillar without being told its radius
/// (`--pillar-radius`): a column, a pot, the cylinders of the TurtleBot arenas.
pub const ROUND_MAX_RADIUS: f64 = 0.75;

/// How round a larger component must be to be swept around as a pillar: the distances from its
/// centre to its edge pixels spread over at most this share of the largest (or 1.5 px, whichever
/// is larger), between their [`ROUND_EDGE_QUANTILE`] quantiles. A regular hexagon's spread is
/// 13 %, a square's 29 %.
pub const ROUND_SPREAD: f64 = 0.15;

/// The share of a round component's edge pixels left out at either end of their distances from
/// its centre when its spread is measured: a notch or a bump of a pixel or two does not make a
/// column square (one of the TurtleBot sandbox's cylinders has a notch 2.4 px deep: swept round,
/// the sandbox's checked coverage with the home robot is 0.978 -> 0.982).
pub const ROUND_EDGE_QUANTILE: f64 = 0.1;

/// Specks of the map: obstacle components of at most `max_pixels` pixels (8-connected), and round
/// ones ([`ROUND_SPREAD`]) of at most `round_max_radius` m, with a reachable boundary pixel beside
/// them, as (centre in the map frame, radius in m of the disc round their pixels' centres that
/// holds the pixels). A component touching the grid's border is not a speck.
pub fn specks(bm: &Bitmap, max_pixels: usize, round_max_radius: f64) -> Vec<(Point, f64)> {
    use crate::bitmap::OBSTACLE;
    let (w, h) = (bm.width, bm.height);
    let labels = bm.labels();
    let mut seen = vec![false; w * h];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    let mut comp: Vec<usize> = Vec::new();
    // Of which the edge pixels (beside a pixel that is not an obstacle, 4-neighbours).
    let mut edge: Vec<usize> = Vec::new();
    let round_r_px = round_max_radius.max(0.0) / bm.res;
    let limit = max_pixels.max((std::f64::consts::PI * round_r_px * round_r_px).ceil() as usize);
    for k0 in 0..w * h {
        if seen[k0] || labels[k0] & OBSTACLE == 0 {
            continue;
        }
        seen[k0] = true;
        stack.push(k0);
        comp.clear();
        edge.clear();
        let mut too_big = false;
        let mut reachable_side = false;
        while let Some(k) = stack.pop() {
            let (i, j) = (k % w, k / w);
            if i == 0 || j == 0 || i + 1 == w || j + 1 == h {
                too_big = true;
            }
            if comp.len() < limit {
                comp.push(k);
            } else {
                too_big = true;
            }
            let mut on_edge = false;
            for (di, dj) in crate::bitmap::NEIGHBOURS_8 {
                let (ii, jj) = (i as isize + di, j as isize + dj);
                if ii < 0 || jj < 0 || ii as usize >= w || jj as usize >= h {
                    continue;
                }
                let m = jj as usize * w + ii as usize;
                if labels[m] & OBSTACLE != 0 {
                    if !seen[m] {
                        seen[m] = true;
                        stack.push(m);
                    }
                } else {
                    on_edge |= di == 0 || dj == 0;
                    if labels[m] & REACHABLE != 0 && labels[m] & BOUNDARY != 0 {
                        reachable_side = true;
                    }
                }
            }
            if on_edge && !too_big {
                edge.push(k);
            }
        }
        if too_big || !reachable_side || comp.is_empty() {
            continue;
        }
        let n = comp.len() as f64;
        let (su, sv) = comp.iter().fold((0.0, 0.0), |(a, b), &k| {
            (a + (k % w) as f64 + 0.5, b + (k / w) as f64 + 0.5)
        });
        let (cu, cv) = (su / n, sv / n);
        let dist = |k: usize| {
            let (du, dv) = ((k % w) as f64 + 0.5 - cu, (k / w) as f64 + 0.5 - cv);
            (du * du + dv * dv).sqrt()
        };
        let r_px = if comp.len() > max_pixels {
            // A larger component only when round and small enough.
            let mut d: Vec<f64> = edge.iter().map(|&k| dist(k)).collect();
            if d.is_empty() {
                continue;
            }
            d.sort_by(f64::total_cmp);
            let at = |q: f64| d[((d.len() - 1) as f64 * q).round() as usize];
            let (lo, hi) = (at(ROUND_EDGE_QUANTILE), at(1.0 - ROUND_EDGE_QUANTILE));
            if hi - lo > (ROUND_SPREAD * hi).max(1.5) || d[d.len() - 1] > round_r_px {
                continue;
            }
            // The brush tip a pixel beyond the near edge pixels' centres, over the floor pixels
            // beside them (the disc holding the pixels, as for a speck, leaves the floor beside
            // the nearer edge pixels: TurtleBot arena 0.956 against 0.969).
            (lo + 1.0).min(d[d.len() - 1] + std::f64::consts::FRAC_1_SQRT_2)
        } else {
            comp.iter().map(|&k| dist(k)).fold(0.0, f64::max) + std::f64::consts::FRAC_1_SQRT_2
        };
        out.push((bm.to_world(cu * bm.res, cv * bm.res), r_px * bm.res));
    }
    out
}

/// True when no obstacle pixel lies within two pixels beyond a speck's disc (centre and
/// radius of [`specks`]): a chair leg, not a point of a wall that a laser saw as dots, whose
/// specks only the whole circle is tried round (partial arcs along the dotted walls of the
/// room_pillars point cloud: 248 pillar lanes instead of 2, a path of 854 m instead of 533 m).
pub fn isolated(bm: &Bitmap, center: Point, ring: f64) -> bool {
    use crate::bitmap::OBSTACLE;
    let (u, v) = bm.to_local(&center);
    let (cu, cv) = (u / bm.res, v / bm.res);
    let (inner, outer) = (ring / bm.res + 0.5, ring / bm.res + 2.5);
    let r = outer.ceil() as isize;
    let (ci, cj) = (cu.floor() as isize, cv.floor() as isize);
    for dj in -r..=r {
        for di in -r..=r {
            let (i, j) = (ci + di, cj + dj);
            if i < 0 || j < 0 || i as usize >= bm.width || j as usize >= bm.height {
                return false;
            }
            let d = (i as f64 + 0.5 - cu).hypot(j as f64 + 0.5 - cv);
            if d > inner && d <= outer && bm.label(i as usize, j as usize) & OBSTACLE != 0 {
                return false;
            }
        }
    }
    true
}

/// Least distance (m) between two wall ends ([`wall_ends`]): one end of a wall two pixels thick
/// has two tip pixels, and a corner of a desk is one end.
pub const WALL_END_SPACING: f64 = 0.3;

/// How one-sided the obstacle round a wall end must be ([`wall_ends`]): the length of the mean of
/// the unit vectors from the tip to the other obstacle pixels within [`WALL_END_SPACING`]. A thin
/// wall's end is about 1, a square corner 0.9, the straight edge of a thick wall 0.64 (a half
/// plane), a pixel step of a thin diagonal wall about 0 (the wall goes on both ways).
pub const WALL_END_POINTEDNESS: f64 = 0.8;

/// The convex tips of the obstacles, in the map frame: obstacle pixels (centres) with at least 5
/// of their 8 neighbours free, one of them reachable floor beside the obstacle, and the rest of
/// the obstacle within [`WALL_END_SPACING`] on one side ([`WALL_END_POINTEDNESS`]): the end of a
/// wall, the corner of a block (not the pixel steps of a wall at an angle to the grid); at most one
/// within [`WALL_END_SPACING`] of another (the first in row order).
pub fn wall_ends(bm: &Bitmap) -> Vec<Point> {
    use crate::bitmap::OBSTACLE;
    let (w, h) = (bm.width, bm.height);
    // The pointedness disc, in pixels (bounded on fine maps: its shape is what counts).
    let reach = (WALL_END_SPACING / bm.res).round().clamp(2.0, 16.0) as isize;
    let pointed = |i: usize, j: usize| {
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
        for dj in -reach..=reach {
            for di in -reach..=reach {
                let d2 = di * di + dj * dj;
                if d2 == 0 || d2 > reach * reach {
                    continue;
                }
                let (ii, jj) = (i as isize + di, j as isize + dj);
                if ii < 0 || jj < 0 || ii as usize >= w || jj as usize >= h {
                    continue;
                }
                if bm.label(ii as usize, jj as usize) & OBSTACLE != 0 {
                    let d = (d2 as f64).sqrt();
                    sx += di as f64 / d;
                    sy += dj as f64 / d;
                    n += 1;
                }
            }
        }
        n > 0 && sx.hypot(sy) / n as f64 >= WALL_END_POINTEDNESS
    };
    let cell = (WALL_END_SPACING / bm.res).ceil().max(1.0) as usize;
    let mut taken: std::collections::HashMap<(usize, usize), Vec<(f64, f64)>> =
        std::collections::HashMap::new();
    let mut out = Vec::new();
    let min_px = WALL_END_SPACING / bm.res;
    for j in 1..h.saturating_sub(1) {
        for i in 1..w.saturating_sub(1) {
            if bm.label(i, j) & OBSTACLE == 0 {
                continue;
            }
            let (mut free, mut reachable) = (0, false);
            for (di, dj) in crate::bitmap::NEIGHBOURS_8 {
                let l = bm.label((i as isize + di) as usize, (j as isize + dj) as usize);
                if l & OBSTACLE == 0 {
                    free += 1;
                    reachable |= l & REACHABLE != 0 && l & BOUNDARY != 0;
                }
            }
            if free < 5 || !reachable || !pointed(i, j) {
                continue;
            }
            let (u, v) = (i as f64 + 0.5, j as f64 + 0.5);
            let (ci, cj) = (i / cell, j / cell);
            let near = (ci.saturating_sub(1)..=ci + 1)
                .flat_map(|a| (cj.saturating_sub(1)..=cj + 1).map(move |b| (a, b)))
                .filter_map(|k| taken.get(&k))
                .flatten()
                .any(|&(x, y)| (x - u).hypot(y - v) <= min_px);
            if near {
                continue;
            }
            taken.entry((ci, cj)).or_default().push((u, v));
            out.push(bm.to_world(u * bm.res, v * bm.res));
        }
    }
    out
}

struct Remaining {
    mask: Vec<bool>,
    width: usize,
    /// `near[k]`: some pixel of the initial mask lies in the square of half side `near_r` round
    /// pixel `k` (pixels only leave the mask, so none there means none now).
    near: Vec<bool>,
    near_r: isize,
}

/// Geometric tolerances derived from the robot and the map.
#[derive(Debug, Clone, Copy)]
pub struct Tolerances {
    /// Distance (m) from the side-brush tip within which a boundary pixel counts as cleaned.
    pub brush_tol: f64,
    /// Sampling step along lanes (m).
    pub step: f64,
    /// Longest stretch (m) without boundary that a wall lane may bridge.
    pub gap: f64,
    /// Shortest wall lane kept (m).
    pub min_wall_len: f64,
    /// Fewest votes for a Hough peak to be followed.
    pub min_votes: u32,
}

impl Tolerances {
    /// Derives every threshold from the robot geometry and the map resolution.
    pub fn derive(robot: &RobotConfig, res: f64) -> Self {
        let brush_tol = (robot.side_brush_reach / 2.0).max(1.5 * res);
        Self {
            brush_tol,
            step: res / 2.0,
            gap: robot.length,
            min_wall_len: (robot.length / 4.0).max(4.0 * res),
            min_votes: ((robot.length / 2.0) / res).ceil().max(5.0) as u32,
        }
    }
}

/// Extracts wall lanes from the reachable BOUNDARY pixels: pillars first for each operator
/// radius (m), then Hough lines until no peak is worth following (algorithm C-2).
pub fn wall_lanes(
    bm: &Bitmap,
    robot: &RobotConfig,
    pillar_radii: &[f64],
    progress: &mut dyn FnMut(f64),
    budget: &dyn crate::budget::Budget,
) -> WallResult {
    let tol = Tolerances::derive(robot, bm.res);
    let res = bm.res;
    let mut rem = Remaining {
        mask: vec![false; bm.width * bm.height],
        width: bm.width,
        near: Vec::new(),
        near_r: 0,
    };
    let mut total = 0;
    for j in 0..bm.height {
        for i in 0..bm.width {
            let l = bm.label(i, j);
            if l & BOUNDARY != 0 && l & REACHABLE != 0 {
                rem.mask[j * bm.width + i] = true;
                total += 1;
            }
        }
    }
    rem.near_r = (tol.brush_tol / res).ceil() as isize;
    rem.near = dilate_square(&rem.mask, rem.width, rem.near_r as usize);
    let mut stats = WallStats {
        boundary_pixels: total,
        ..Default::default()
    };
    let mut lanes = Vec::new();
    let points_of = |rem: &Remaining| -> Vec<(f64, f64)> {
        rem.mask
            .iter()
            .enumerate()
            .filter(|(_, &m)| m)
            .map(|(k, _)| ((k % rem.width) as f64 + 0.5, (k / rem.width) as f64 + 0.5))
            .collect()
    };
    // Pillars.
    for &r in pillar_radii {
        let ring_px = r / res + 0.5;
        let pts = points_of(&rem);
        for c in find_circles(&pts, bm.width, bm.height, ring_px) {
            // A pillar's inside cannot be reachable floor (it is solid, or a hollow ring of
            // laser points): this rejects rings fitted into room corners and the like.
            let (ci, cj) = (c.cx.floor() as usize, c.cy.floor() as usize);
            if ci < bm.width && cj < bm.height && bm.label(ci, cj) & REACHABLE != 0 {
                continue;
            }
            stats.circles_found += 1;
            let center = bm.to_world(c.cx * res, c.cy * res);
            let (arcs, cleaned) =
                arcs_round(bm, robot, (center, c.radius * res), false, &tol, &mut rem);
            lanes.extend(arcs);
            stats.boundary_cleaned += cleaned;
        }
    }
    // Specks: small isolated obstacles (a chair leg, laser noise), and round ones up to
    // ROUND_MAX_RADIUS (a column, a pot) whose radius nobody gave, are swept around with the side
    // brush on their edge, as pillars of their own size. A straight lane stops half a body
    // length before a speck and the next lane passes beside it, which leaves a patch unswept
    // before and after every speck (46 % of what the checker found missed on floor 7, home
    // robot). Where the whole circle is not free (a speck beside a wall or another speck), the
    // stretches of it where the body is, for an isolated speck (partial arcs; before arcs were
    // retraced by a back-out, one ended in a slot no link left: floor 21, 350 lanes dropped; a
    // car-like body's stop CAR_ARC_END_MARGIN off the obstacle). Scrubber: generated floors'
    // mean 0.923 -> 0.932, lowest 0.865 -> 0.903; home robot 0.986 -> 0.988.
    for (center, ring) in specks(bm, SPECK_MAX_PIXELS, ROUND_MAX_RADIUS) {
        if budget.exhausted() {
            continue;
        }
        let whole = !isolated(bm, center, ring);
        let (arcs, cleaned) = arcs_round(bm, robot, (center, ring), whole, &tol, &mut rem);
        stats.specks_swept += arcs.len();
        lanes.extend(arcs);
        stats.boundary_cleaned += cleaned;
    }
    // Wall ends: the free end of a wall beside a door, a corner of furniture. A straight lane
    // along a wall stops half a body before its end, and the lane along the wall's other side (or
    // the next wall) starts half a body after it, which leaves the floor round the end unswept
    // (two thirds of what the home robot missed on floors 2 and 14 lay within 0.3 m of a wall,
    // most of it round wall ends). The robot drives round each end with the side brush on its
    // tip, along the stretches of the circle where the body is free (a partial arc: its lane
    // ends where the body meets the wall, which the links leave by backing out along it). Only
    // a robot that turns on the spot: for a car-like body the many more links (hybrid A*
    // searches) ran out of time (scrubber floor 10: 0.913 -> 0.814, floor 11: 0.944 -> 0.831),
    // and still do with the configuration-space routes and partial speck arcs (floor 13: 151
    // lanes dropped, floor 10: 33; generated floors' mean 0.932 -> 0.925).
    let ends = if robot.drive == crate::robot::DriveMode::Differential {
        wall_ends(bm)
    } else {
        Vec::new()
    };
    for center in ends {
        if budget.exhausted() {
            continue;
        }
        let ring = std::f64::consts::FRAC_1_SQRT_2 * res;
        let (arcs, cleaned) = arcs_round(bm, robot, (center, ring), false, &tol, &mut rem);
        stats.wall_ends_swept += usize::from(!arcs.is_empty());
        lanes.extend(arcs);
        stats.boundary_cleaned += cleaned;
    }
    // Lines.
    let theta_bins = LineAccumulator::theta_bins_for(4.0 * robot.length / res);
    stats.theta_bins = theta_bins;
    let mut acc = LineAccumulator::new(bm.width, bm.height, theta_bins);
    let mut pts = points_of(&rem);
    for p in &pts {
        acc.vote(p.0, p.1, 1);
    }
    let mut dominant: Option<f64> = None;
    let mut directions: Vec<(f64, usize)> = Vec::new();
    let total_f = total.max(1) as f64;
    let mut iterations = 0usize;
    let max_iterations = 20 * (total / tol.min_votes as usize + 10);
    let mut cut_by_budget = false;
    while let Some(peak) = acc.best() {
        if peak.votes < tol.min_votes || iterations >= max_iterations {
            break;
        }
        if budget.exhausted() {
            cut_by_budget = true;
            break;
        }
        iterations += 1;
        let (refined, inliers) = refine_line(&pts, &peak, tol.brush_tol / res);
        let mut removed = Vec::new();
        let mut got = 0;
        for sigma in [1, -1] {
            for lane in follow_line(bm, robot, &refined, sigma, &tol, &mut rem, &mut removed) {
                // A lane running beside an earlier one, a few centimetres closer to a noisy
                // wall, would sweep the same strip again from a slot too tight to reach:
                // its pixels are withdrawn but the lane is not kept.
                if lanes
                    .iter()
                    .any(|e| duplicates(e, &lane, 2.0 * tol.brush_tol + bm.res))
                {
                    continue;
                }
                lanes.push(lane);
                got += 1;
            }
        }
        if got > 0 {
            let dir = wrap_angle(refined.theta - PI / 2.0).rem_euclid(PI);
            if dominant.is_none() {
                dominant = Some(dir);
            }
            let cleaned = removed.len();
            match directions.iter_mut().find(|(d, _)| {
                let diff = (d.rem_euclid(PI) - dir).abs();
                diff.min(PI - diff) < 5f64.to_radians()
            }) {
                Some(e) => e.1 += cleaned,
                None => directions.push((dir, cleaned)),
            }
        }
        if removed.is_empty() {
            acc.kill(&peak);
        } else {
            for &(i, j) in &removed {
                acc.vote(i as f64 + 0.5, j as f64 + 0.5, -1);
            }
            stats.boundary_cleaned += removed.len();
            // The points left, in the same order as a fresh scan of the mask.
            pts.retain(|p| rem.mask[p.1 as usize * rem.width + p.0 as usize]);
        }
        let _ = inliers;
        progress(stats.boundary_cleaned as f64 / total_f);
    }
    stats.hough_iterations = iterations;
    directions.sort_by_key(|d| std::cmp::Reverse(d.1));
    WallResult {
        lanes,
        dominant_local: dominant.unwrap_or(0.0),
        directions_local: directions.into_iter().map(|d| d.0).collect(),
        stats,
        cut_by_budget,
    }
}

/// True when straight lane `new` runs along straight lane `old`, same way, within `lateral`
/// metres, over at least half of its length.
fn duplicates(old: &Lane, new: &Lane, lateral: f64) -> bool {
    if old.shape != LaneShape::Line || new.shape != LaneShape::Line {
        return false;
    }
    let (a, b) = (old.start(), old.end());
    if wrap_angle(a.heading - new.start().heading).abs() > 3f64.to_radians() {
        return false;
    }
    let len = a.point().dist(&b.point());
    if len < 1e-9 {
        return false;
    }
    let (dx, dy) = ((b.x - a.x) / len, (b.y - a.y) / len);
    let proj = |p: &Pose| {
        (
            (p.x - a.x) * dx + (p.y - a.y) * dy,
            -(p.x - a.x) * dy + (p.y - a.y) * dx,
        )
    };
    let (s0, l0) = proj(&new.start());
    let (s1, l1) = proj(&new.end());
    if l0.abs() > lateral || l1.abs() > lateral {
        return false;
    }
    let overlap = s0.max(s1).min(len) - s0.min(s1).max(0.0);
    overlap >= 0.5 * (s1 - s0).abs()
}

/// True when a remaining boundary pixel lies within `tol_px` of the brush tip.
fn brush_hits(rem: &Remaining, height: usize, tip: (f64, f64), tol_px: f64) -> bool {
    let r = tol_px.ceil() as isize;
    let (ci, cj) = (tip.0.floor() as isize, tip.1.floor() as isize);
    // Most stations have no boundary pixel anywhere near: one look-up decides.
    if r == rem.near_r
        && ci >= 0
        && cj >= 0
        && (ci as usize) < rem.width
        && (cj as usize) < height
        && !rem.near[cj as usize * rem.width + ci as usize]
    {
        return false;
    }
    brush_hits_scan(rem, height, (ci, cj), tip, tol_px)
}

/// [`brush_hits`] by scanning the square round the tip's pixel `(ci, cj)`.
fn brush_hits_scan(
    rem: &Remaining,
    height: usize,
    (ci, cj): (isize, isize),
    tip: (f64, f64),
    tol_px: f64,
) -> bool {
    let r = tol_px.ceil() as isize;
    for dj in -r..=r {
        for di in -r..=r {
            let (i, j) = (ci + di, cj + dj);
            if i < 0 || j < 0 || i as usize >= rem.width || j as usize >= height {
                continue;
            }
            let (x, y) = (i as f64 - tip.0 + 0.5, j as f64 - tip.1 + 0.5);
            if rem.mask[j as usize * rem.width + i as usize] && x * x + y * y <= tol_px * tol_px {
                return true;
            }
        }
    }
    false
}

fn take_hits(
    rem: &mut Remaining,
    height: usize,
    tip: (f64, f64),
    tol_px: f64,
    removed: &mut Vec<(usize, usize)>,
) {
    let r = tol_px.ceil() as isize;
    let (ci, cj) = (tip.0.floor() as isize, tip.1.floor() as isize);
    for dj in -r..=r {
        for di in -r..=r {
            let (i, j) = (ci + di, cj + dj);
            if i < 0 || j < 0 || i as usize >= rem.width || j as usize >= height {
                continue;
            }
            let (x, y) = (i as f64 - tip.0 + 0.5, j as f64 - tip.1 + 0.5);
            let k = j as usize * rem.width + i as usize;
            if rem.mask[k] && x * x + y * y <= tol_px * tol_px {
                rem.mask[k] = false;
                removed.push((i as usize, j as usize));
            }
        }
    }
}

/// A candidate station of a lane: robot-centre pose and side-brush tip (grid pixels).
struct Station {
    pose: Pose,
    tip: (f64, f64),
}

/// Splits stations into lanes (algorithm C-2's `followLine` loop): a lane starts at a valid
/// station that cleans boundary, may bridge collision-free stretches without boundary up
/// to `tol.gap`, and ends at its last cleaning station.
#[allow(clippy::too_many_arguments)]
fn runs_to_lanes(
    bm: &Bitmap,
    robot: &RobotConfig,
    stations: &[Station],
    tol: &Tolerances,
    rem: &mut Remaining,
    removed: &mut Vec<(usize, usize)>,
    kind: LaneKind,
    shape: LaneShape,
    margin: f64,
) -> Vec<Lane> {
    let tol_px = tol.brush_tol / bm.res;
    let gap_steps = (tol.gap / tol.step).ceil() as usize;
    let mut lanes = Vec::new();
    let mut start: Option<usize> = None;
    let mut last_clean = 0usize;
    let emit = |a: usize,
                b: usize,
                rem: &mut Remaining,
                removed: &mut Vec<(usize, usize)>,
                lanes: &mut Vec<Lane>| {
        let len = (b - a) as f64 * tol.step;
        if len < tol.min_wall_len {
            return;
        }
        // Everything the brushes sweep, from just beyond the tip to the main brush's far
        // edge, is cleaned: those pixels must not seed a parallel duplicate lane.
        let inward = (robot.side_brush_offset() + robot.main_brush_width / 2.0) / bm.res;
        let mut trig = HeadingTrig::default();
        for st in &stations[a..=b] {
            let (s, c) = trig.of(st.pose.heading);
            // Unit vector from the tip towards the body, in grid pixels.
            let (dx, dy) = (
                -(s * bm.cos_angle() - c * bm.sin_angle()),
                c * bm.cos_angle() + s * bm.sin_angle(),
            );
            let n = (inward / 0.5).ceil() as usize;
            for t in 0..=n {
                let d = inward * t as f64 / n as f64;
                take_hits(
                    rem,
                    bm.height,
                    (st.tip.0 + d * dx, st.tip.1 + d * dy),
                    tol_px,
                    removed,
                );
            }
        }
        lanes.push(Lane {
            kind,
            shape,
            poses: stations[a..=b].iter().map(|s| s.pose).collect(),
            reversible: false,
            cell: None,
        });
    };
    // The footprint test (the costly one) only where its answer matters: at a station whose
    // brush cleans something, or inside a lane within the bridged gap.
    // The brush test first (mostly one look-up in the dilated mask), the centre and footprint
    // tests (together `valid`) only where their answer matters.
    let mut trig = HeadingTrig::default();
    for (k, st) in stations.iter().enumerate() {
        let hits = brush_hits(rem, bm.height, st.tip, tol_px);
        let mut valid = || {
            center_ok(bm, &st.pose)
                && bm.footprint_free_with_trig(&st.pose, robot, margin, &mut trig)
        };
        match start {
            None => {
                if hits && valid() {
                    start = Some(k);
                    last_clean = k;
                }
            }
            Some(a) => {
                // As `valid && hits` then `!valid || beyond the gap`, with `valid` asked last.
                let beyond = k - last_clean > gap_steps;
                if hits && valid() {
                    last_clean = k;
                } else if hits || beyond || !valid() {
                    emit(a, last_clean, rem, removed, &mut lanes);
                    start = None;
                }
            }
        }
    }
    if let Some(a) = start {
        emit(a, last_clean, rem, removed, &mut lanes);
    }
    lanes
}

fn center_ok(bm: &Bitmap, q: &Pose) -> bool {
    match bm.world_to_pixel(&q.point()) {
        Some((i, j)) => bm.label(i, j) & CENTER_OK != 0,
        None => false,
    }
}

/// `followLine` of algorithm C-2: drives along the line with the side brush (right-hand
/// side) on it, in direction `sigma`, and keeps the collision-free portions that clean
/// boundary pixels. Cleaned pixels are appended to `removed`.
fn follow_line(
    bm: &Bitmap,
    robot: &RobotConfig,
    l: &HoughLine,
    sigma: i32,
    tol: &Tolerances,
    rem: &mut Remaining,
    removed: &mut Vec<(usize, usize)>,
) -> Vec<Lane> {
    let res = bm.res;
    let (w, h) = (bm.width as f64 * res, bm.height as f64 * res);
    // Brush tip a third of a pixel beyond the line through boundary pixel centres, body to its
    // left, so that the strip holds those centres. (Putting the tip half a pixel further, on
    // the wall surface, would bring the body so close that single noisy obstacle pixels split
    // the lanes.) A wall at an angle to the grid is a staircase of pixels whose boundary pixel
    // centres spread further from the line through them: the tip goes (|sin| + |cos| − 1) pixels
    // further (a quarter of a pixel at 15°, two fifths at 45°; 1.5 times that was worse), or the
    // steps' outer pixels are left (the home robot's turned floors 2, 5, 11, 14, 17, 23: 0.973–0.982
    // → 0.979–0.987 checked coverage).
    let (st, ct) = l.theta.sin_cos();
    let beyond = 1.0 / 3.0 + (st.abs() + ct.abs() - 1.0);
    let off = robot.side_brush_offset() - res * beyond;
    let mut trig = HeadingTrig::default();
    let stations: Vec<Station> = line(l.rho * res, l.theta, sigma, tol.step, w, h)
        .into_iter()
        .map(|(u, v, hd)| {
            let (s, c) = trig.of(hd);
            let cu = u - off * s;
            let cv = v + off * c;
            let c = bm.to_world(cu, cv);
            Station {
                pose: pose(c.x, c.y, wrap_angle(hd + bm.angle)),
                tip: (u / res, v / res),
            }
        })
        .collect();
    runs_to_lanes(
        bm,
        robot,
        &stations,
        tol,
        rem,
        removed,
        LaneKind::Wall,
        LaneShape::Line,
        crate::bitmap::FOOTPRINT_MARGIN,
    )
}

/// Drives clockwise around a pillar with the side brush on the ring of radius `ring`
/// (centre at radius `rc`), keeping the valid arcs; with `whole`, nothing unless the whole circle
/// is free (its lane then ends where it starts, where a link reached it: a partial arc can end in
/// a slot between the obstacle and a wall that no link leaves but a back-out along the arc).
/// The arcs round an obstacle (a pillar, a speck, a wall end) of radius `ring` about `center`,
/// driven clockwise with the side brush on its edge ([`follow_arc`]; `whole`: only if the whole
/// circle is free), and the boundary pixels they clean; none when that circle is tighter than
/// the turning radius.
fn arcs_round(
    bm: &Bitmap,
    robot: &RobotConfig,
    (center, ring): (Point, f64),
    whole: bool,
    tol: &Tolerances,
    rem: &mut Remaining,
) -> (Vec<Lane>, usize) {
    let rc = ring + robot.side_brush_offset();
    if rc < robot.turning_radius {
        return (Vec::new(), 0);
    }
    let mut removed = Vec::new();
    let arcs = follow_arc(bm, robot, (center, ring, rc), whole, tol, rem, &mut removed);
    (arcs, removed.len())
}

fn follow_arc(
    bm: &Bitmap,
    robot: &RobotConfig,
    (center, ring, rc): (Point, f64, f64),
    whole: bool,
    tol: &Tolerances,
    rem: &mut Remaining,
    removed: &mut Vec<(usize, usize)>,
) -> Vec<Lane> {
    let res = bm.res;
    let n = ((2.0 * PI * rc) / tol.step).ceil() as usize;
    let make = |k: usize| {
        // Clockwise: polar angle decreases; heading is polar angle - pi/2.
        let a = -2.0 * PI * k as f64 / n as f64;
        let c = Point::new(center.x + rc * a.cos(), center.y + rc * a.sin());
        let tip = Point::new(center.x + ring * a.cos(), center.y + ring * a.sin());
        let (tu, tv) = bm.to_local(&tip);
        Station {
            pose: pose(c.x, c.y, wrap_angle(a - PI / 2.0)),
            tip: (tu / res, tv / res),
        }
    };
    let all: Vec<Station> = (0..n).map(make).collect();
    // A car-like body's partial arc ends that far off the obstacle that stops it: at the plan's
    // 2 mm, no motion of the turning radius left the end of an arc between specks (scrubber,
    // floor 24: 468 lanes dropped from one such end, every back-out failing).
    let margin = if !whole && robot.drive == crate::robot::DriveMode::CarLike {
        CAR_ARC_END_MARGIN
    } else {
        crate::bitmap::FOOTPRINT_MARGIN
    };
    // Start the sweep at an invalid station so that arcs are not cut at angle 0.
    let first_bad = all.iter().position(|s| {
        !(center_ok(bm, &s.pose) && bm.footprint_free_with_margin(&s.pose, robot, margin))
    });
    if whole && first_bad.is_some() {
        return Vec::new();
    }
    let stations: Vec<Station> = match first_bad {
        None => (0..=n + n / 20).map(|k| make(k % n)).collect(),
        Some(b) => (b..b + n).map(|k| make(k % n)).collect(),
    };
    let shape = LaneShape::Arc { center, radius: rc };
    runs_to_lanes(
        bm,
        robot,
        &stations,
        tol,
        rem,
        removed,
        LaneKind::Pillar,
        shape,
        margin,
    )
}

/// Margin (m) round a car-like body of the stations of its partial arcs (round pillars, specks
/// and wall ends whose whole circle is not free).
pub const CAR_ARC_END_MARGIN: f64 = 0.03;

/// Lateral band (left_min, left_max) swept by the brushes of a lane kind, to the left of the
/// robot centre, for a map of resolution `res`; `None` when no brush cleans.
pub fn brush_band(kind: Option<LaneKind>, robot: &RobotConfig, res: f64) -> Option<(f64, f64)> {
    let m = robot.main_brush_width / 2.0;
    match kind {
        // The side strip up to the brush tip, as the robot is described in the plan document
        // (the checker's strip); `res` is kept for callers that widen nothing.
        Some(LaneKind::Wall) | Some(LaneKind::Pillar) => {
            let _ = res;
            Some((-robot.side_brush_offset(), m))
        }
        Some(LaneKind::Surface) => Some((-m, m)),
        None => None,
    }
}

/// Surface lanes parallel to `dir_local` (grid frame), spaced by the main brush width less
/// one pixel of overlap, restricted to `mask` pixels when given. Pixels already flagged
/// CLEANED (by earlier lanes) do not count as gain; lanes are trimmed to the stretches that
/// clean something new, and the new lanes' pixels are flagged CLEANED.
pub fn surface_lanes(
    bm: &mut Bitmap,
    robot: &RobotConfig,
    dir_local: f64,
    mask: Option<&[bool]>,
    mark: bool,
) -> Vec<Lane> {
    surface_lanes_in(bm, robot, dir_local, mask, mark, true)
}

/// The grid-frame box (metres: u from, u to, v from, v to) of the pixels `mask` allows, grown by
/// one pixel on every side; `None` when it allows none. A station outside it is outside the mask
/// (the round trip through the map frame moves a point by far less than a pixel).
fn mask_window(mask: &[bool], width: usize, res: f64) -> Option<(f64, f64, f64, f64)> {
    let (mut i0, mut i1, mut j0, mut j1) = (usize::MAX, 0, usize::MAX, 0);
    for (j, row) in mask.chunks(width).enumerate() {
        if let Some(a) = row.iter().position(|&m| m) {
            let b = row.iter().rposition(|&m| m).unwrap_or(a);
            (i0, i1) = (i0.min(a), i1.max(b));
            (j0, j1) = (j0.min(j), j);
        }
    }
    (i0 != usize::MAX).then_some((
        (i0 as f64 - 1.0) * res,
        (i1 as f64 + 2.0) * res,
        (j0 as f64 - 1.0) * res,
        (j1 as f64 + 2.0) * res,
    ))
}

/// [`surface_lanes`]; `window`: with a mask, skip the lines and stations outside the box of the
/// pixels it allows without computing their poses (the same lanes: the test compares both).
fn surface_lanes_in(
    bm: &mut Bitmap,
    robot: &RobotConfig,
    dir_local: f64,
    mask: Option<&[bool]>,
    mark: bool,
    window: bool,
) -> Vec<Lane> {
    let res = bm.res;
    let step = res / 2.0;
    let (w, h) = (bm.width as f64 * res, bm.height as f64 * res);
    let spacing = (robot.main_brush_width - res).max(res);
    let theta_n = dir_local + PI / 2.0;
    let (ns, nc) = theta_n.sin_cos();
    let proj: Vec<f64> = [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)]
        .iter()
        .map(|(x, y)| x * nc + y * ns)
        .collect();
    let omin = proj.iter().cloned().fold(f64::MAX, f64::min);
    let omax = proj.iter().cloned().fold(f64::MIN, f64::max);
    let band = (-robot.main_brush_width / 2.0, robot.main_brush_width / 2.0);
    let lats = band_offsets(band.0, band.1, res * 0.5);
    let min_len = (robot.length / 2.0).max(4.0 * res);
    let mut out = Vec::new();
    let boxed = match mask {
        Some(m) if window => match mask_window(m, bm.width, res) {
            Some(b) => Some(b),
            None => return out,
        },
        _ => None,
    };
    // The offsets of the lines that cross the box (its corners projected on the normal).
    let offsets = boxed.map(|(u0, u1, v0, v1)| {
        let p = [(u0, v0), (u1, v0), (u1, v1), (u0, v1)].map(|(x, y)| x * nc + y * ns);
        (
            p.iter().cloned().fold(f64::MAX, f64::min) - res,
            p.iter().cloned().fold(f64::MIN, f64::max) + res,
        )
    });
    let mut o = omin + spacing / 2.0;
    while o < omax {
        if offsets.is_some_and(|(lo, hi)| o < lo || o > hi) {
            o += spacing;
            continue;
        }
        let pts = line(o, theta_n, 1, step, w, h);
        o += spacing;
        if pts.is_empty() {
            continue;
        }
        // One heading for the whole line (`line` gives every station the same one).
        let heading = wrap_angle(pts[0].2 + bm.angle);
        let mut poses: Vec<Pose> = Vec::with_capacity(pts.len());
        let mut valid: Vec<bool> = Vec::with_capacity(pts.len());
        let mut trig = HeadingTrig::default();
        for &(u, v, hd) in &pts {
            if boxed.is_some_and(|(u0, u1, v0, v1)| u < u0 || u > u1 || v < v0 || v > v1) {
                // Outside the mask: never part of a run, its pose is not used.
                poses.push(pose(u, v, heading));
                valid.push(false);
                continue;
            }
            let c = bm.to_world(u, v);
            let q = if hd == pts[0].2 {
                pose(c.x, c.y, heading)
            } else {
                pose(c.x, c.y, wrap_angle(hd + bm.angle))
            };
            // Inside the mask and on a CENTER_OK pixel (`center_ok`, the pixel found once).
            let centre = bm.world_to_pixel(&q.point()).filter(|&(i, j)| {
                mask.is_none_or(|m| m[bm.idx(i, j)]) && bm.label(i, j) & CENTER_OK != 0
            });
            poses.push(q);
            valid.push(
                centre.is_some()
                    && bm.footprint_free_with_trig(
                        &q,
                        robot,
                        crate::bitmap::FOOTPRINT_MARGIN,
                        &mut trig,
                    ),
            );
        }
        let bent = swerve_round_blocks(bm, robot, mask, &mut poses, &mut valid, step, spacing);
        let mut k = 0;
        while k < poses.len() {
            if !valid[k] {
                k += 1;
                continue;
            }
            let a = k;
            while k < poses.len() && valid[k] {
                k += 1;
            }
            let run = &poses[a..k];
            // Per-station gain, then split on long stretches of no gain.
            let mut trig = HeadingTrig::default();
            let gains: Vec<bool> = run
                .iter()
                .map(|q| band_has_new(bm, q, &lats, &mut trig))
                .collect();
            let gap = (robot.length / step).ceil() as usize;
            let mut s = 0;
            while s < run.len() {
                while s < run.len() && !gains[s] {
                    s += 1;
                }
                if s >= run.len() {
                    break;
                }
                let mut e = s;
                let mut last = s;
                while e < run.len() && e - last <= gap {
                    if gains[e] {
                        last = e;
                    }
                    e += 1;
                }
                if (last - s) as f64 * step >= min_len {
                    // One pixel more at each end (still valid stations): the strip painted
                    // between samples starts at the first sample, so the first pixel with a gain
                    // would otherwise keep the half before its centre.
                    let (s0, e0) = (s.saturating_sub(2), (last + 2).min(run.len() - 1));
                    let shape = if bent[a + s0..=a + e0].contains(&true) {
                        LaneShape::Swerve
                    } else {
                        LaneShape::Line
                    };
                    let lane = Lane {
                        kind: LaneKind::Surface,
                        shape,
                        poses: run[s0..=e0].to_vec(),
                        reversible: true,
                        cell: None,
                    };
                    if mark {
                        bm.sweep_band(&lane.poses, band.0, band.1, CLEANED, 0);
                    }
                    out.push(lane);
                }
                s = last + 1;
            }
        }
    }
    out
}

/// Longest blocked stretch of a surface line (m, beyond the body length) that a lane swerves
/// round: a speck or a chair's legs, not a piece of furniture.
const SWERVE_MAX_BLOCK: f64 = 2.0;

/// True when every obstacle pixel whose centre lies under the body at `q` belongs to an
/// obstacle component (8-connected) no larger than the room segmentation's speck
/// ([`crate::rooms::MAX_SPECK_AREA`], 0.1 m²: 40 pixels at 5 cm) that does not touch the grid's
/// border. A stretch blocked by a wall (a door jamb beside the line, a wall the line crosses) is
/// not swerved round: swerving through a doorway would make a lane of two rooms.
fn blocked_by_specks_only(
    bm: &Bitmap,
    robot: &RobotConfig,
    q: &Pose,
    seen: &mut std::collections::HashSet<usize>,
) -> bool {
    use crate::bitmap::OBSTACLE;
    let (w, h) = (bm.width, bm.height);
    let (hl, hw) = (robot.length / 2.0, robot.width / 2.0);
    let (u, v) = bm.to_local(&q.point());
    let local_heading = q.heading - bm.angle;
    let (s, c) = local_heading.sin_cos();
    let ext = (hl * c.abs() + hw * s.abs()).max(hl * s.abs() + hw * c.abs());
    let lo = |x: f64| ((x - ext) / bm.res - 0.5).floor().max(0.0) as usize;
    let hi = |x: f64, n: usize| (((x + ext) / bm.res - 0.5).ceil().max(0.0) as usize).min(n - 1);
    let max_px = (crate::rooms::MAX_SPECK_AREA / (bm.res * bm.res)).round() as usize;
    seen.clear();
    let mut stack = Vec::new();
    for j in lo(v)..=hi(v, h) {
        for i in lo(u)..=hi(u, w) {
            if bm.label(i, j) & OBSTACLE == 0 {
                continue;
            }
            let (du, dv) = ((i as f64 + 0.5) * bm.res - u, (j as f64 + 0.5) * bm.res - v);
            if (du * c + dv * s).abs() > hl || (-du * s + dv * c).abs() > hw {
                continue;
            }
            let k0 = j * w + i;
            if !seen.insert(k0) {
                continue;
            }
            // Its component, up to one pixel more than a speck may have.
            // Earlier components were flooded whole: a pixel seen is this component's.
            let mut size = 1;
            stack.clear();
            stack.push(k0);
            while let Some(k) = stack.pop() {
                let (ci, cj) = (k % w, k / w);
                if ci == 0 || cj == 0 || ci + 1 == w || cj + 1 == h {
                    return false;
                }
                for (di, dj) in crate::bitmap::NEIGHBOURS_8 {
                    let n = (cj as isize + dj) as usize * w + (ci as isize + di) as usize;
                    if bm.labels()[n] & OBSTACLE != 0 && seen.insert(n) {
                        if size >= max_px {
                            return false;
                        }
                        size += 1;
                        stack.push(n);
                    }
                }
            }
        }
    }
    true
}

/// Sideways detours of one surface line round its short blocked stretches (algorithm C-2 stops
/// a lane half a body before a speck and starts the next half a body after it, leaving the
/// strip before and after the speck to no lane: most of what the scrubber missed beside specks).
///
/// `poses` are the line's stations, `step` apart along one straight line, and `valid` whether
/// each is a pose the lane may use. A blocked stretch between two valid runs, at most a body
/// length and [`SWERVE_MAX_BLOCK`] long and blocked by specks only
/// ([`blocked_by_specks_only`]), is replaced by the smallest sideways offset (either side, in
/// steps of a pixel up to the lane spacing, so never beyond the next line) at which every pose
/// is valid: a half-cosine ramp into the offset over the valid run before, the offset held
/// across the block and two stations either side, a ramp back over the run after. The ramps are
/// long enough that their curvature stays within 0.8 of the turning radius's; a ramp may begin
/// before the start of the line's valid run (the lane then starts on it, offset already) but
/// not inside an earlier detour. The detoured stations become valid; the returned flags mark
/// them.
fn swerve_round_blocks(
    bm: &Bitmap,
    robot: &RobotConfig,
    mask: Option<&[bool]>,
    poses: &mut [Pose],
    valid: &mut [bool],
    step: f64,
    spacing: f64,
) -> Vec<bool> {
    let n = poses.len();
    let mut bent = vec![false; n];
    if n < 2 {
        return bent;
    }
    let max_block = ((robot.length + SWERVE_MAX_BLOCK) / step).ceil() as usize;
    let ok = |q: &Pose| {
        bm.world_to_pixel(&q.point()).is_some_and(|(i, j)| {
            mask.is_none_or(|m| m[bm.idx(i, j)]) && bm.label(i, j) & CENTER_OK != 0
        }) && bm.footprint_free(q, robot)
    };
    const HOLD: usize = 2;
    // The straight line of the stations (a detour replaces some of `poses`), from a valid one
    // (the others may hold grid coordinates, never used).
    let Some(r) = valid.iter().position(|&v| v) else {
        return bent;
    };
    let heading = poses[r].heading;
    let (s, c) = heading.sin_cos();
    let origin = Point::new(
        poses[r].x - r as f64 * step * c,
        poses[r].y - r as f64 * step * s,
    );
    let base = |i: usize| {
        Point::new(
            origin.x + i as f64 * step * c,
            origin.y + i as f64 * step * s,
        )
    };
    let straight = |i: usize| pose(base(i).x, base(i).y, heading);
    let max_m = (spacing / bm.res).floor() as usize;
    let brush = robot.main_brush_width;
    let mut seen = std::collections::HashSet::new();
    // Stations before this one belong to an earlier detour or precede it.
    let mut free_from = 0usize;
    let mut k = 0;
    while k < n {
        if valid[k] {
            k += 1;
            continue;
        }
        // The blocked stretch [g0, g1) and the valid runs [a0, g0) and [g1, b1) beside it.
        let g0 = k;
        while k < n && !valid[k] {
            k += 1;
        }
        let g1 = k;
        if g0 == 0 || g1 == n || g1 - g0 > max_block {
            continue;
        }
        let a0 = (0..g0).rev().take_while(|&i| valid[i]).last().unwrap_or(g0);
        let b1 = (g1..n)
            .take_while(|&i| valid[i])
            .last()
            .map_or(g1, |i| i + 1);
        // A ramp clipped at the run's start begins the lane; one clipped by an earlier detour
        // would jump off it.
        let run_start = a0.max(free_from);
        let clip_ok = a0 >= free_from;
        if g0 < run_start + HOLD || g1 + HOLD > b1 {
            continue;
        }
        let blocked = [g0, (g0 + g1) / 2, g1 - 1];
        if !blocked
            .iter()
            .all(|&i| blocked_by_specks_only(bm, robot, &straight(i), &mut seen))
        {
            continue;
        }
        let mut chosen: Option<Vec<(usize, Pose)>> = None;
        'offsets: for m in 1..=max_m {
            let d_abs = m as f64 * bm.res;
            // Half-cosine ramp y = d (1 - cos(pi t / L)) / 2: curvature at most d pi^2 / (2 L^2).
            let ramp = PI * (d_abs * robot.turning_radius / (2.0 * 0.8)).sqrt();
            let nr = (ramp / step).ceil().max(1.0) as usize;
            // The ramps' ends, which may lie beyond the valid runs.
            let (r0, r1) = (g0 as f64 - (HOLD + nr) as f64, (g1 - 1 + HOLD + nr) as f64);
            if !clip_ok && r0 < run_start as f64 {
                continue;
            }
            let i0 = (g0 - HOLD).saturating_sub(nr).max(run_start);
            let i1 = (g1 - 1 + HOLD + nr).min(b1 - 1);
            let w = PI / (nr as f64 * step);
            for sign in [1.0, -1.0] {
                let d = sign * d_abs;
                let at = |i: usize| {
                    let fi = i as f64;
                    let (y, dy) = if fi < r0 + nr as f64 {
                        let t = (fi - r0) / nr as f64;
                        (
                            d * (1.0 - (PI * t).cos()) / 2.0,
                            d * w * (PI * t).sin() / 2.0,
                        )
                    } else if fi > r1 - nr as f64 {
                        let t = (r1 - fi) / nr as f64;
                        (
                            d * (1.0 - (PI * t).cos()) / 2.0,
                            -d * w * (PI * t).sin() / 2.0,
                        )
                    } else {
                        (d, 0.0)
                    };
                    let p = base(i);
                    pose(p.x - y * s, p.y + y * c, wrap_angle(heading + dy.atan()))
                };
                // The held offset first, from the block's middle out (where a detour fails
                // first), then the ramps.
                let mid = (g0 + g1) / 2;
                let mut order: Vec<usize> = (i0..=i1).collect();
                order.sort_by_key(|i| i.abs_diff(mid));
                let mut detour = Vec::with_capacity(order.len());
                for i in order {
                    let q = at(i);
                    if !ok(&q) {
                        break;
                    }
                    detour.push((i, q));
                }
                if detour.len() == i1 - i0 + 1 {
                    // The lane's own strip the detour leaves (its offset, up to the brush width,
                    // along it) against what stopping before the block and starting after it
                    // leaves (the block, the brush wide); a larger offset only leaves more.
                    let left: f64 = detour
                        .iter()
                        .map(|(i, q)| {
                            let b = base(*i);
                            ((q.y - b.y) * c - (q.x - b.x) * s).abs().min(brush) * step
                        })
                        .sum();
                    if left <= (g1 - g0) as f64 * step * brush {
                        chosen = Some(detour);
                    }
                    break 'offsets;
                }
            }
        }
        if let Some(detour) = chosen {
            for (i, q) in detour {
                poses[i] = q;
                valid[i] = true;
                bent[i] = true;
                free_from = free_from.max(i + 1);
            }
        }
    }
    bent
}

/// True when the band at the lateral offsets `lats` (the main brush's, [`band_offsets`]) across
/// the pose holds a reachable pixel not yet cleaned.
fn band_has_new(bm: &Bitmap, q: &Pose, lats: &[f64], trig: &mut HeadingTrig) -> bool {
    // `q.local_to_world(0.0, lat)` with the sine and cosine taken once per heading.
    let (s, c) = trig.of(q.heading);
    lats.iter().any(
        |&lat| match bm.world_to_pixel(&Point::new(q.x - lat * s, q.y + lat * c)) {
            Some((i, j)) => {
                let l = bm.label(i, j);
                l & REACHABLE != 0 && l & CLEANED == 0
            }
            None => false,
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bitmap::tests_support::box_room;

    #[test]
    fn extremities_cover_the_three_cases() {
        // Vertical line x = 3 (theta = 0), horizontal y = 2 (theta = pi/2), oblique.
        let (s, e) = find_extremities(3.0, 0.0, 10.0, 5.0).unwrap();
        assert!((s.0 - 3.0).abs() < 1e-9 && (e.0 - 3.0).abs() < 1e-9);
        assert!(((s.1 - e.1).abs() - 5.0).abs() < 1e-9);
        let (s, e) = find_extremities(2.0, PI / 2.0, 10.0, 5.0).unwrap();
        assert!(((s.0 - e.0).abs() - 10.0).abs() < 1e-9 && (s.1 - 2.0).abs() < 1e-9);
        let t = PI / 4.0;
        let (s, e) = find_extremities(2.0f64.sqrt(), t, 10.0, 5.0).unwrap();
        // x + y = 2: from (2, 0) to (0, 2).
        let mut ends = [s, e];
        ends.sort_by(|a, b| a.0.total_cmp(&b.0));
        assert!((ends[0].0).abs() < 1e-9 && (ends[0].1 - 2.0).abs() < 1e-9);
        assert!((ends[1].0 - 2.0).abs() < 1e-9 && (ends[1].1).abs() < 1e-9);
        assert!(find_extremities(20.0, 0.0, 10.0, 5.0).is_none());
        let fwd = line(3.0, 0.0, 1, 0.5, 10.0, 5.0);
        let back = line(3.0, 0.0, -1, 0.5, 10.0, 5.0);
        assert_eq!(fwd.len(), 11);
        assert!((fwd[0].1 - back[back.len() - 1].1).abs() < 1e-9);
        assert!((wrap_angle(fwd[0].2 - back[0].2).abs() - PI).abs() < 1e-9);
    }

    #[test]
    fn wall_lanes_follow_the_four_walls_of_a_box() {
        let (bm, robot) = box_room(12.0, 8.0);
        let res = wall_lanes(&bm, &robot, &[], &mut |_| {}, &crate::budget::Unlimited);
        // Four walls, each swept by (at least) one long lane with the brush 0.5 m from it.
        let long: Vec<&Lane> = res.lanes.iter().filter(|l| l.length() > 5.0).collect();
        assert!(
            long.len() >= 4,
            "{} long lanes of {}",
            long.len(),
            res.lanes.len()
        );
        let cleaned = res.stats.boundary_cleaned as f64 / res.stats.boundary_pixels as f64;
        assert!(cleaned > 0.8, "cleaned boundary share {cleaned}");
        for l in &long {
            let q = l.poses[l.poses.len() / 2];
            let to_wall = q.x.min(12.0 - q.x).min(q.y).min(8.0 - q.y);
            let off = robot.side_brush_offset();
            assert!(
                (to_wall - off).abs() < 0.1,
                "lane centre {to_wall} m from wall"
            );
            // Brush on the right: the wall is on the right of the heading.
            let right = q.local_to_world(0.0, -off);
            assert!(right.x.min(12.0 - right.x).min(right.y).min(8.0 - right.y) < 0.1);
        }
        // The dominant direction is along a long wall (x axis of the grid).
        let d = res.dominant_local.rem_euclid(PI);
        assert!(d.min(PI - d) < 1f64.to_radians(), "dominant {d}");
    }

    #[test]
    fn wall_lanes_sweep_the_steps_of_a_turned_wall() {
        // An 8 m × 5 m room turned by 15° in the grid: each wall is a staircase of pixels. The
        // wall lanes' strips hold the boundary pixels along the walls (away from the corners,
        // where the lanes end), the steps' outer ones included.
        let (w, h) = (220usize, 170usize);
        let (s, c) = 15f64.to_radians().sin_cos();
        let inside = |i: usize, j: usize| {
            let (x, y) = (
                (i as f64 + 0.5) * 0.05 - 5.5,
                (j as f64 + 0.5) * 0.05 - 4.25,
            );
            let (u, v) = (x * c + y * s, -x * s + y * c);
            u.abs() < 4.0 && v.abs() < 2.5
        };
        let (mut bm, robot) = labelled_room(
            w,
            h,
            |i, j| !inside(i, j),
            RobotConfig::preset("home").unwrap(),
            pose(5.5, 4.25, 0.0),
        );
        let res = wall_lanes(&bm, &robot, &[], &mut |_| {}, &crate::budget::Unlimited);
        let (lo, hi) = brush_band(Some(LaneKind::Wall), &robot, bm.res).unwrap();
        for l in &res.lanes {
            bm.sweep_band(&l.poses, lo, hi, CLEANED, 0);
        }
        let (mut along, mut swept) = (0, 0);
        for j in 0..h {
            for i in 0..w {
                let (x, y) = (
                    (i as f64 + 0.5) * 0.05 - 5.5,
                    (j as f64 + 0.5) * 0.05 - 4.25,
                );
                let (u, v) = (x * c + y * s, -x * s + y * c);
                // Boundary pixels at least 0.6 m from the corners.
                if bm.label(i, j) & BOUNDARY != 0 && (u.abs() < 3.4 || v.abs() < 1.9) {
                    along += 1;
                    swept += usize::from(bm.label(i, j) & CLEANED != 0);
                }
            }
        }
        // 410 of 410 when this was written; 342 with the tip a third of a pixel beyond the line.
        let share = swept as f64 / along as f64;
        assert!(along > 400, "{along}");
        assert!(share > 0.995, "{swept} of {along} boundary pixels swept");
    }

    /// A 6 m × 4 m room of 5 cm pixels (walls two pixels thick) holding a 2 × 2 speck at pixels
    /// (40..42, 40..42), a 5 × 5 block at (80..85, 20..25), a 3-pixel bump on the bottom wall at
    /// (100, 2..5), and a closed 10 × 10 box at (20..30, 60..70) with a 1-pixel speck inside it
    /// that the robot cannot reach; labelled for the home robot started at (1, 1).
    fn room_with_specks() -> (Bitmap, RobotConfig) {
        let (w, h) = (120usize, 80usize);
        let occ = |i: usize, j: usize| {
            let wall = i < 2 || j < 2 || i >= w - 2 || j >= h - 2;
            let speck = (40..42).contains(&i) && (40..42).contains(&j);
            let block = (80..85).contains(&i) && (20..25).contains(&j);
            let bump = i == 100 && j < 5;
            let in_box = (20..30).contains(&i) && (60..70).contains(&j);
            let box_wall = in_box && (i == 20 || i == 29 || j == 60 || j == 69);
            let hidden = i == 25 && j == 65;
            wall || speck || block || bump || box_wall || hidden
        };
        labelled_room(
            w,
            h,
            occ,
            RobotConfig::preset("home").unwrap(),
            pose(1.0, 1.0, 0.0),
        )
    }

    #[test]
    fn specks_are_the_small_reachable_components() {
        let (bm, _) = room_with_specks();
        // Only the 2 × 2 speck: the block is too big, the bump belongs to the wall, the hidden
        // pixel has no reachable floor beside it and the box round it is too big.
        let found = specks(&bm, SPECK_MAX_PIXELS, 0.0);
        assert_eq!(found.len(), 1, "{found:?}");
        let (c, r) = found[0];
        assert!(c.dist(&Point::new(2.05, 2.05)) < 1e-9, "{c:?}");
        // Pixel centres 0.707 px from the centre, plus half a pixel's diagonal.
        assert!((r - 2f64.sqrt() * 0.05).abs() < 1e-9, "{r}");
        // The limit counts pixels: the speck has 4, the block 25.
        assert!(specks(&bm, 3, 0.0).is_empty());
        let mut big = specks(&bm, 25, 0.0);
        big.sort_by(|a, b| a.0.x.total_cmp(&b.0.x));
        assert_eq!(big.len(), 2, "{big:?}");
        assert!(big[1].0.dist(&Point::new(4.125, 1.125)) < 1e-9, "{big:?}");
        assert!(specks(&bm, 0, 0.0).is_empty());
    }

    /// An 8 m × 5 m room of 5 cm pixels holding a disc of radius 0.3 m centred at (2, 2.5), a
    /// 0.6 m square at (4..4.6, 2.2..2.8) and a disc of radius 0.9 m centred at (6.5, 2.5);
    /// labelled for the home robot started at (0.5, 0.5).
    fn room_with_round_and_square_obstacles() -> (Bitmap, RobotConfig) {
        let (w, h) = (160usize, 100usize);
        let occ = |i: usize, j: usize| {
            let (x, y) = (i as f64 * 0.05 + 0.025, j as f64 * 0.05 + 0.025);
            let wall = i < 2 || j < 2 || i >= w - 2 || j >= h - 2;
            let disc = (x - 2.0).hypot(y - 2.5) <= 0.3;
            let square = (80..92).contains(&i) && (44..56).contains(&j);
            let big = (x - 6.5).hypot(y - 2.5) <= 0.9;
            wall || disc || square || big
        };
        labelled_room(
            w,
            h,
            occ,
            RobotConfig::preset("home").unwrap(),
            pose(0.5, 0.5, 0.0),
        )
    }

    #[test]
    fn round_obstacles_up_to_the_largest_radius_are_specks() {
        let (bm, robot) = room_with_round_and_square_obstacles();
        // Without the round extension none is a speck (all are over 12 pixels).
        assert!(specks(&bm, SPECK_MAX_PIXELS, 0.0).is_empty());
        // With it, only the small disc: the square is not round, the large disc too large.
        let found = specks(&bm, SPECK_MAX_PIXELS, ROUND_MAX_RADIUS);
        assert_eq!(found.len(), 1, "{found:?}");
        let (c, ring) = found[0];
        assert!(c.dist(&Point::new(2.0, 2.5)) < 1e-9, "{c:?}");
        // The brush tip a pixel beyond the nearest edge pixel's centre: past the disc's radius
        // less half a pixel, within the disc holding its pixels plus a pixel.
        assert!(ring > 0.3 - 0.025 && ring <= 0.3 + 0.05, "{ring}");
        // The large disc is one when the largest radius allows it.
        assert_eq!(specks(&bm, SPECK_MAX_PIXELS, 1.0).len(), 2);
        // Wall lanes sweep round the small disc with the side brush on its edge.
        let res = wall_lanes(&bm, &robot, &[], &mut |_| {}, &crate::budget::Unlimited);
        let round: Vec<f64> = res
            .lanes
            .iter()
            .filter_map(|l| match l.shape {
                LaneShape::Arc { center, radius } if center.dist(&c) < 1e-9 => Some(radius),
                _ => None,
            })
            .collect();
        assert_eq!(round.len(), 1, "{round:?}");
        assert!((round[0] - ring - robot.side_brush_offset()).abs() < 1e-9);
    }

    #[test]
    fn wall_lanes_drive_round_a_wall_end() {
        // An 8 m × 5 m room of 5 cm pixels with a wall two pixels thick from the bottom wall up to
        // y = 3 m at x = 4.0-4.1 m: its tip is the one wall end (the room's corners and the foot of
        // the wall are concave), and the wall lanes drive round it with the side brush on the tip.
        let (w, h) = (160usize, 100usize);
        let occ = |i: usize, j: usize| {
            let wall = i < 2 || j < 2 || i >= w - 2 || j >= h - 2;
            wall || ((80..82).contains(&i) && j < 60)
        };
        let (bm, robot) = labelled_room(
            w,
            h,
            occ,
            RobotConfig::preset("home").unwrap(),
            pose(1.0, 4.0, 0.0),
        );
        let ends = wall_ends(&bm);
        assert_eq!(ends.len(), 1, "{ends:?}");
        assert!(ends[0].dist(&Point::new(4.025, 2.975)) < 1e-9, "{ends:?}");
        let res = wall_lanes(&bm, &robot, &[], &mut |_| {}, &crate::budget::Unlimited);
        assert_eq!(res.stats.wall_ends_swept, 1, "{:?}", res.stats);
        let round: Vec<&Lane> = res
            .lanes
            .iter()
            .filter(|l| match l.shape {
                LaneShape::Arc { center, .. } => center.dist(&ends[0]) < 1e-9,
                _ => false,
            })
            .collect();
        // Round the tip from one side of the wall to the other: over half a circle.
        let arc: f64 = round.iter().map(|l| l.length()).sum();
        let rc = std::f64::consts::FRAC_1_SQRT_2 * 0.05 + robot.side_brush_offset();
        assert!(
            arc > std::f64::consts::PI * rc,
            "{arc} for a radius of {rc}"
        );
        // Every pose of it is free.
        for l in &round {
            assert!(l.poses.iter().all(|q| bm.footprint_free(q, &robot)));
        }
        // Not for a car-like body.
        let car = RobotConfig {
            drive: crate::robot::DriveMode::CarLike,
            ..robot.clone()
        };
        let res = wall_lanes(&bm, &car, &[], &mut |_| {}, &crate::budget::Unlimited);
        assert_eq!(res.stats.wall_ends_swept, 0, "{:?}", res.stats);
    }

    #[test]
    fn wall_lanes_sweep_round_a_speck() {
        let (bm, robot) = room_with_specks();
        let res = wall_lanes(&bm, &robot, &[], &mut |_| {}, &crate::budget::Unlimited);
        assert!(res.stats.specks_swept >= 1, "{:?}", res.stats);
        let round: Vec<&Lane> = res
            .lanes
            .iter()
            .filter(|l| match l.shape {
                LaneShape::Arc { center, .. } => center.dist(&Point::new(2.05, 2.05)) < 0.06,
                LaneShape::Line | LaneShape::Swerve => false,
            })
            .collect();
        assert!(!round.is_empty());
        // Side brush on the speck's edge: the robot centre half a width and the brush reach out.
        for l in round {
            let LaneShape::Arc { radius, .. } = l.shape else {
                unreachable!()
            };
            let want = 2f64.sqrt() * 0.05 + robot.side_brush_offset();
            assert!((radius - want).abs() < 0.03, "radius {radius}, want {want}");
            assert!(l.length() > 0.5, "length {}", l.length());
        }
    }

    #[test]
    fn brush_hits_by_the_dilated_mask_agree_with_the_scan() {
        let (w, h) = (40usize, 30usize);
        let mut seed = 11u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mask: Vec<bool> = (0..w * h).map(|_| next() < 0.02).collect();
        for tol_px in [1.5, 2.0, 3.2] {
            let r = f64::ceil(tol_px) as isize;
            let mut rem = Remaining {
                near: dilate_square(&mask, w, r as usize),
                mask: mask.clone(),
                width: w,
                near_r: r,
            };
            // Some pixels leave the mask, as wall lanes clean them.
            for k in (0..w * h).step_by(3) {
                rem.mask[k] = false;
            }
            for _ in 0..3000 {
                let tip = (
                    next() * (w as f64 + 4.0) - 2.0,
                    next() * (h as f64 + 4.0) - 2.0,
                );
                let cell = (tip.0.floor() as isize, tip.1.floor() as isize);
                assert_eq!(
                    brush_hits(&rem, h, tip, tol_px),
                    brush_hits_scan(&rem, h, cell, tip, tol_px),
                    "tip {tip:?}"
                );
            }
        }
    }

    #[test]
    fn masked_surface_lanes_skip_only_what_is_outside_the_mask() {
        let (mut bm, robot) = box_room(12.0, 8.0);
        // An L-shaped patch of allowed centres and a lone pixel far from it.
        let mut mask = vec![false; bm.width * bm.height];
        for j in 0..bm.height {
            for i in 0..bm.width {
                let (x, y) = (i as f64 * bm.res, j as f64 * bm.res);
                let l = (2.0..7.0).contains(&x) && (1.5..3.5).contains(&y)
                    || (5.0..7.0).contains(&x) && (1.5..6.5).contains(&y);
                mask[bm.idx(i, j)] = l || (i, j) == (200, 140);
            }
        }
        assert_eq!(mask_window(&[false; 12], 4, 0.05), None);
        for dir in [0.0, 0.3, PI / 2.0, 2.2] {
            let fast = surface_lanes_in(&mut bm, &robot, dir, Some(&mask), false, true);
            let slow = surface_lanes_in(&mut bm, &robot, dir, Some(&mask), false, false);
            assert!(!fast.is_empty(), "direction {dir}");
            assert_eq!(format!("{fast:?}"), format!("{slow:?}"), "direction {dir}");
        }
    }

    /// A `w` × `h` grid of 5 cm pixels, obstacle where `occ(i, j)` (column, row from the
    /// bottom), with its fields and the reachability of `robot` from `start`.
    fn labelled_room(
        w: usize,
        h: usize,
        occ: impl Fn(usize, usize) -> bool,
        robot: RobotConfig,
        start: Pose,
    ) -> (Bitmap, RobotConfig) {
        let rows: Vec<Vec<bool>> = (0..h)
            .map(|r| (0..w).map(|i| occ(i, h - 1 - r)).collect())
            .collect();
        let mut bm = Bitmap::from_occupancy_rows(&rows, 0.05).unwrap();
        bm.compute_fields();
        bm.compute_reachable(&start, &robot).unwrap();
        (bm, robot)
    }

    /// A 10 m × 6 m room of 5 cm pixels (walls two pixels thick) with the obstacle pixels `extra`
    /// gives inside, labelled for the scrubber started at (1, 1).
    fn scrubber_room(extra: impl Fn(usize, usize) -> bool) -> (Bitmap, RobotConfig) {
        let (w, h) = (200usize, 120usize);
        let occ = |i, j| i < 2 || j < 2 || i >= w - 2 || j >= h - 2 || extra(i, j);
        labelled_room(w, h, occ, RobotConfig::default(), pose(1.0, 1.0, 0.0))
    }

    #[test]
    fn a_speck_beside_a_wall_is_swept_round_where_the_body_is_free() {
        // A pixel 0.6 m from the bottom wall: the scrubber's circle round it (radius 0.57 m,
        // the body's outer corners a metre out) crosses the wall, so the arcs are the stretches
        // where the body is free, their stations CAR_ARC_END_MARGIN off the wall.
        let (bm, robot) = scrubber_room(|i, j| i == 100 && j == 14);
        let speck = Point::new(5.025, 0.725);
        let res = wall_lanes(&bm, &robot, &[], &mut |_| {}, &crate::budget::Unlimited);
        let round: Vec<&Lane> = res
            .lanes
            .iter()
            .filter(|l| match l.shape {
                LaneShape::Arc { center, .. } => center.dist(&speck) < 0.06,
                _ => false,
            })
            .collect();
        assert!(!round.is_empty(), "{:?}", res.stats);
        assert!(specks(&bm, SPECK_MAX_PIXELS, ROUND_MAX_RADIUS)
            .iter()
            .all(|&(c, r)| isolated(&bm, c, r)));
        let LaneShape::Arc { radius, .. } = round[0].shape else {
            unreachable!()
        };
        let arc: f64 = round.iter().map(|l| l.length()).sum();
        let whole = 2.0 * PI * radius;
        assert!(arc > 0.25 * whole && arc < 0.95 * whole, "{arc} of {whole}");
        for l in &round {
            assert!(l.poses.iter().all(|q| bm.footprint_free_with_margin(
                q,
                &robot,
                CAR_ARC_END_MARGIN
            )));
        }
        // Two such pixels 10 cm apart are dots of one obstacle (a wall seen by a laser): each is
        // a speck but neither is isolated, and with no whole circle free, neither is swept round.
        let (bm, robot) = scrubber_room(|i, j| (i == 100 || i == 102) && j == 14);
        let found = specks(&bm, SPECK_MAX_PIXELS, ROUND_MAX_RADIUS);
        assert_eq!(found.len(), 2, "{found:?}");
        assert!(found.iter().all(|&(c, r)| !isolated(&bm, c, r)));
        let res = wall_lanes(&bm, &robot, &[], &mut |_| {}, &crate::budget::Unlimited);
        assert_eq!(res.stats.specks_swept, 0, "{:?}", res.stats);
    }

    #[test]
    fn surface_lanes_swerve_round_a_speck() {
        // One pixel at (5.025, 3.275) m, between the lines at y = 3.025 and 3.575 m and within half
        // a body of both: each would stop a body length before it and start again after it.
        let (mut bm, robot) = scrubber_room(|i, j| i == 100 && j == 65);
        let lanes = surface_lanes(&mut bm, &robot, 0.0, None, false);
        let speck = Point::new(5.025, 3.275);
        let near: Vec<&Lane> = lanes
            .iter()
            .filter(|l| (l.start().y - speck.y).abs() < robot.width / 2.0 + bm.res)
            .collect();
        assert_eq!(near.len(), 2, "one lane on each of the two lines");
        let spacing = robot.main_brush_width - bm.res;
        let step = bm.res / 2.0;
        for lane in near {
            // One lane past the speck, ending on its line.
            assert_eq!(lane.shape, LaneShape::Swerve);
            let (a, b) = (
                lane.start().x.min(lane.end().x),
                lane.start().x.max(lane.end().x),
            );
            assert!(a < speck.x - 2.0 && b > speck.x + 2.0, "{a}..{b}");
            let line_y = lane.start().y;
            assert!((lane.end().y - line_y).abs() < 1e-9);
            let mut max_offset: f64 = 0.0;
            for w in lane.poses.windows(2) {
                assert!(bm.footprint_free(&w[1], &robot), "{:?}", w[1]);
                // Stations a step apart along the line, a little more on the ramps.
                let d = w[0].point().dist(&w[1].point());
                assert!(d <= 1.3 * step, "{d} m between poses");
                // Curvature within the turning radius's.
                let turn = crate::geom::wrap_angle(w[1].heading - w[0].heading).abs();
                assert!(
                    turn <= 1.05 * d / robot.turning_radius,
                    "{turn} rad over {d} m"
                );
                max_offset = max_offset.max((w[1].y - line_y).abs());
            }
            // Off the line by enough for the body to clear the pixel, away from it, within the
            // spacing.
            let clear = robot.width / 2.0 + bm.res / 2.0 - (speck.y - line_y).abs();
            assert!(max_offset >= clear - 1e-9, "{max_offset} m off the line");
            assert!(max_offset <= spacing / 2.0, "{max_offset} m off the line");
        }
        // A pixel on a line: swerving round it would leave more of the lane's strip (the ramps')
        // than stopping before it does, and the lane stops.
        let (mut bm, robot) = scrubber_room(|i, j| i == 100 && j == 60);
        let lanes = surface_lanes(&mut bm, &robot, 0.0, None, false);
        assert!(lanes.iter().all(|l| l.shape == LaneShape::Line));
        let on_line = lanes
            .iter()
            .filter(|l| (l.start().y - 3.025).abs() < 1e-6)
            .count();
        assert_eq!(on_line, 2);
    }

    #[test]
    fn surface_lanes_do_not_swerve_through_a_doorway() {
        // A wall across the room at x = 5 m (two pixels) with a 1.2 m doorway from y = 2.4 m: a
        // line beside the doorway is blocked by the jamb, and swerving through the doorway would
        // make one lane of two rooms.
        let (mut bm, robot) =
            scrubber_room(|i, j| (i == 100 || i == 101) && !(48..72).contains(&j));
        let lanes = surface_lanes(&mut bm, &robot, 0.0, None, false);
        let through: Vec<&Lane> = lanes
            .iter()
            .filter(|l| l.start().x.min(l.end().x) < 4.5 && l.start().x.max(l.end().x) > 5.5)
            .collect();
        assert!(
            !through.is_empty(),
            "a lane through the middle of the doorway"
        );
        assert!(lanes.iter().all(|l| l.shape == LaneShape::Line));
    }

    #[test]
    fn surface_lanes_cover_a_box() {
        let (mut bm, robot) = box_room(12.0, 8.0);
        let lanes = surface_lanes(&mut bm, &robot, 0.0, None, true);
        assert!(
            lanes.len() >= 11 && lanes.len() <= 16,
            "{} lanes",
            lanes.len()
        );
        for l in &lanes {
            assert!(l.reversible);
            assert!(l.length() > 8.0, "length {}", l.length());
            let r = l.reversed();
            assert_eq!(r.start().point(), l.end().point());
        }
        let share = bm.count(CLEANED | REACHABLE) as f64 / bm.count(REACHABLE) as f64;
        assert!(share > 0.8, "main brush share {share}");
    }
}
