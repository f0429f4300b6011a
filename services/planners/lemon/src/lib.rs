//! LEMON: coverage path planning for a floor-cleaning robot (thesis chapter C, annex 1).
//!
//! Pipeline: [`bitmap::Bitmap`] labelling and distance transforms, wall lanes from Hough
//! transforms ([`lanes::wall_lanes`]), surface lanes per cell ([`cells`]), ordering and
//! links ([`planner`]), then the sampled path, metrics and pictures ([`output`]).
//! The library does no I/O besides what the caller hands it and reads no clock: the
//! computation time is measured by the caller and passed to [`output::PlanDocument`].

pub mod bitmap;
pub mod budget;
pub mod cells;
pub mod check;
pub mod cspace;
pub mod curves;
pub mod doors;
pub mod error;
pub mod floors;
pub mod geom;
pub mod hough;
pub mod input;
pub mod lanes;
pub mod output;
pub mod planner;
pub mod robot;
pub mod rooms;
pub mod rosmap;

use crate::geom::{pose, PoseExt};
use bitmap::{Bitmap, ForbiddenZone, CENTER_OK, CLEANED, REACHABLE};
use budget::{Budget, Share};
use cells::CellInfo;
use curves::Curve;
pub use error::{LemonError, Result};
use geom::{Point, Pose};
use lanes::{brush_band, Lane, LaneKind, WallStats};
use planner::{order_tasks, plan_link_bounded, CoarseGraph, CostModel, Link, Task};
use robot::RobotConfig;
use std::collections::HashMap;

/// Expansion bound of a link's hybrid A* in the first round (a lane whose link is not found is
/// retried at the end with 60 000, and so is the next link from a place where one failed), also
/// for the search across the floor into another room that the door graph could not plan (before:
/// 60 000 every time, and a failed link took about 4 s).
const FIRST_EXPANSIONS: usize = 20_000;

/// How many times its share of the plan's lanes (by count or by length) a link in the first round
/// may take of the links' time ([`plan`]).
const FIRST_ROUND_SHARES: f64 = 6.0;

/// How many times its share of the plan's lanes (by count or by length) a lane retried at the end
/// of the links stage may take of the links' time ([`plan`]).
const RETRY_SHARES: f64 = 3.0;

/// How many of a room's lanes a link from another room may try to reach, one after the other in
/// the order, before the room is closed for the round (its other lanes wait for the retry round,
/// or are dropped in it). With one try, a room whose first lane starts where no search from the
/// door arrives lost every lane: scrubber floor 18, 40 lanes dropped, the whole room.
const ROOM_ENTRY_TRIES: usize = 3;

/// Share of the time left that one back-out out of a place where links keep failing may use.
const ESCAPE_SHARE: f64 = 0.1;

/// Where the map comes from.
#[derive(Debug, Clone)]
pub enum MapSource {
    /// Laser-style obstacle points (m) and the grid resolution (m per pixel).
    Points {
        /// Obstacle points.
        points: Vec<Point>,
        /// Pixel size (m).
        resolution: f64,
    },
    /// Occupancy rows (top row first, `true` = not floor: obstacle or unknown) and the scale
    /// (m per pixel), placed in the map frame by `origin` and `yaw`.
    Occupancy {
        /// Rows of the image.
        rows: Vec<Vec<bool>>,
        /// Pixel size (m).
        scale: f64,
        /// Map-frame position (m) of the bottom-left corner of the bottom-left pixel (a ROS
        /// map's `origin` x, y; zero for a plain image).
        origin: Point,
        /// Rotation of the image about `origin` (rad; a ROS map's `origin` yaw).
        yaw: f64,
    },
}

impl MapSource {
    /// Pixels of the planner's grid for this map (the least-area rectangle of a point cloud, with
    /// its margin): what a service compares with its pixel budget before building anything.
    pub fn grid_pixels(&self) -> usize {
        match self {
            MapSource::Points { points, resolution } => {
                if points.len() < 2 || !(resolution.is_finite() && *resolution > 0.0) {
                    return 0;
                }
                let rect = geom::min_area_rect(points);
                let side = |l: f64| ((l + 4.0 * resolution) / resolution).ceil() + 1.0;
                let n = side(rect.width) * side(rect.height);
                if n.is_finite() && n < usize::MAX as f64 {
                    n as usize
                } else {
                    usize::MAX
                }
            }
            MapSource::Occupancy { rows, .. } => {
                rows.len().saturating_mul(rows.first().map_or(0, Vec::len))
            }
        }
    }
}

/// What to plan and with which robot.
#[derive(Debug, Clone, Default)]
pub struct PlanRequest {
    /// Robot description.
    pub robot: RobotConfig,
    /// Start pose; when absent, the most open reachable place, heading along +x.
    pub start: Option<Pose>,
    /// Operator-given forbidden zones (discs are also swept around like pillars). They must
    /// already be in the bitmap given to [`plan`] (see [`build_bitmap`]).
    pub forbidden: Vec<ForbiddenZone>,
    /// Operator-given radii (m) of round pillars for the circular Hough transform.
    pub pillar_radii: Vec<f64>,
    /// Sweep the whole surface in the dominant direction (the thesis' behaviour) instead of
    /// choosing a direction per cell.
    pub single_direction: bool,
    /// Order the whole floor at once, every wall lane before the surface lanes (the thesis'
    /// order), instead of room by room.
    pub whole_floor: bool,
    /// Link consecutive wall lanes at a corner with any curve (as before the thesis' C.6), instead
    /// of cutting the corner: truncating both lanes and joining them with a Dubins curve driven
    /// with the side brush out.
    pub no_corner_shortcut: bool,
    /// Turn at inner corners between wall lanes without driving into the corner
    /// ([`corner_poke`]), as before, for comparison.
    pub no_corner_poke: bool,
}

/// Brush state along a piece of path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Brush {
    /// Side brush out (main brush running too).
    Side,
    /// Main brush only.
    Main,
    /// No brush: transit.
    None,
}

/// One piece of the final path.
#[derive(Debug, Clone)]
pub enum Piece {
    /// A cleaning lane, in the direction driven.
    Lane(Lane),
    /// A link between two lanes.
    Link {
        /// Start pose.
        from: Pose,
        /// The link.
        link: Link,
        /// Driven with the side brush out: a C.6 corner shortcut, or the turn between two wall
        /// lanes round a corner (its brush tip sweeps part of the corner square that neither
        /// lane's strip reaches, the lanes stopping half a body before the next wall).
        side_brush: bool,
    },
}

/// Progress report: stage name and fraction done within the stage.
pub type ProgressFn<'a> = &'a mut dyn FnMut(&str, f64);

/// The planner's result.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Labelled bitmap (CLEANED = swept by the final path).
    pub bitmap: Bitmap,
    /// Robot used.
    pub robot: RobotConfig,
    /// Start pose.
    pub start: Pose,
    /// Path pieces in driving order.
    pub pieces: Vec<Piece>,
    /// Lanes that could not be linked and were left out.
    pub dropped_lanes: usize,
    /// Wall stage counters.
    pub wall_stats: WallStats,
    /// Surface cells.
    pub cells: Vec<CellInfo>,
    /// Dominant direction in the map frame (rad, modulo pi).
    pub dominant_direction: f64,
    /// What the time budget cut short, one sentence per stage (empty: nothing was cut).
    pub cut: Vec<String>,
    /// Rooms found at doors (1 with `whole_floor`).
    pub rooms: usize,
    /// Room of each piece's start (empty with `whole_floor`), for counting door crossings.
    pub piece_rooms: Vec<u32>,
    /// Times the sampled path goes from one room into another ([`rooms::door_crossings`]; 0 with
    /// `whole_floor`).
    pub door_crossings: usize,
}

/// Builds and labels the bitmap (obstacles, forbidden zones, BOUNDARY, distance fields).
pub fn build_bitmap(source: &MapSource, forbidden: &[ForbiddenZone]) -> Result<Bitmap> {
    let mut bm = match source {
        MapSource::Points { points, resolution } => Bitmap::from_points(points, *resolution)?,
        MapSource::Occupancy {
            rows,
            scale,
            origin,
            yaw,
        } => Bitmap::from_occupancy_rows_at(rows, *scale, *origin, *yaw)?,
    };
    for z in forbidden {
        bm.add_forbidden(z)?;
    }
    bm.compute_fields();
    if bm.count(0) == bm.count(bitmap::OBSTACLE) {
        return Err(LemonError::EmptyMap("no free pixel in the map".into()));
    }
    Ok(bm)
}

/// True when `next` follows the wall lane `prev` round a corner: both straight wall lanes, the
/// heading turning by at least 20°, and the next start within two robot lengths and two turning
/// radii of the previous end.
pub fn is_wall_corner(prev: &Lane, next: &Lane, robot: &RobotConfig) -> bool {
    let straight_wall = |l: &Lane| l.kind == LaneKind::Wall && l.shape == lanes::LaneShape::Line;
    if !(straight_wall(prev) && straight_wall(next)) || prev.poses.len() < 2 || next.poses.len() < 2
    {
        return false;
    }
    let (a, b) = (prev.end(), next.start());
    a.point().dist(&b.point()) <= 2.0 * (robot.length + robot.turning_radius)
        && geom::wrap_angle(b.heading - a.heading).abs() >= 20f64.to_radians()
}

/// Reachable floor (m²) a corner shortcut may leave unswept for a robot whose cusps cost no time
/// (a differential robot turns on the spot): such a robot gains nothing from the C.6 shortcut and
/// takes it only where the floor that the cut lane ends swept and the curve does not is at most
/// this. The shortest Dubins curve between lane ends cut back by a metre runs nearly straight across
/// the corner: for the home robot it leaves 0.47 m² of the lanes' strips (unit test below), floor
/// that the surface lanes, planned before the links, left to the wall lanes; before this bound
/// such wall-side misses were 43 % of what the checker found missed on floor 7. A robot whose
/// cusps cost time keeps the thesis' shortcut (any collision-free curve, [`corner_shortcut`]).
pub const CORNER_LOSS_M2: f64 = 0.01;

/// Longest link (in robot lengths plus turning radii) between two wall lanes round a corner that
/// is driven with the side brush out ([`Piece::Link::side_brush`]): the turn itself, not a detour.
pub const CORNER_TURN_LENGTHS: f64 = 3.0;

/// Reachable pixels swept by the wall band along `prev.poses[k1..]` and `next.poses[..=k2]` (the
/// lane ends a shortcut cuts) that neither the band along `curve` (from `prev.poses[k1]`) nor the
/// band along the two metres of each lane kept beside the cut sweeps.
pub fn shortcut_loss_px(
    bm: &Bitmap,
    robot: &RobotConfig,
    prev: &Lane,
    next: &Lane,
    (k1, curve, k2): (usize, &Curve, usize),
) -> usize {
    LossCache::new(bm, robot, prev, next).loss(k1, curve, k2)
}

/// [`shortcut_loss_px`] for the candidate truncations of one corner: the bands that depend on one
/// lane end only (what the cut sweeps of it, what its two metres beside the cut sweep) are listed
/// once per end, not once per pair of ends.
struct LossCache<'a> {
    bm: &'a Bitmap,
    band: Option<(f64, f64)>,
    prev: &'a Lane,
    next: &'a Lane,
    /// End pose index → (reachable pixels the cut sweeps, pixels the kept stretch sweeps).
    prev_ends: HashMap<usize, (Vec<usize>, Vec<usize>)>,
    next_ends: HashMap<usize, (Vec<usize>, Vec<usize>)>,
}

impl<'a> LossCache<'a> {
    fn new(bm: &'a Bitmap, robot: &RobotConfig, prev: &'a Lane, next: &'a Lane) -> Self {
        Self {
            bm,
            band: brush_band(Some(LaneKind::Wall), robot, bm.res),
            prev,
            next,
            prev_ends: HashMap::new(),
            next_ends: HashMap::new(),
        }
    }

    fn loss(&mut self, k1: usize, curve: &Curve, k2: usize) -> usize {
        let Some((a, b)) = self.band else {
            return 0;
        };
        let bm = self.bm;
        let near = (2.0 / (0.5 * bm.res)).ceil() as usize;
        let reachable = |v: Vec<usize>| -> Vec<usize> {
            v.into_iter()
                .filter(|&k| bm.labels()[k] & REACHABLE != 0)
                .collect()
        };
        let (prev, next) = (self.prev, self.next);
        let (cut_p, kept_p) = self.prev_ends.entry(k1).or_insert_with(|| {
            (
                reachable(bm.band_pixels(&prev.poses[k1..], a, b)),
                bm.band_pixels(&prev.poses[k1.saturating_sub(near)..=k1], a, b),
            )
        });
        let (cut_n, kept_n) = self.next_ends.entry(k2).or_insert_with(|| {
            (
                reachable(bm.band_pixels(&next.poses[..=k2], a, b)),
                bm.band_pixels(&next.poses[k2..(k2 + near + 1).min(next.poses.len())], a, b),
            )
        });
        if cut_p.is_empty() && cut_n.is_empty() {
            return 0;
        }
        let along: Vec<Pose> = curve
            .sample(&prev.poses[k1], bm.res / 2.0)
            .into_iter()
            .map(|(q, _)| q)
            .collect();
        let mut kept = bm.band_pixels(&along, a, b);
        kept.extend_from_slice(kept_p);
        kept.extend_from_slice(kept_n);
        kept.sort_unstable();
        let mut lost: Vec<usize> = cut_p.iter().chain(cut_n.iter()).copied().collect();
        lost.sort_unstable();
        lost.dedup();
        lost.retain(|k| kept.binary_search(k).is_err());
        lost.len()
    }
}

/// The C.6 corner shortcut between wall lanes `prev` and `next`: the least total truncation (end
/// of `prev`, start of `next`, each at most half the lane) whose shortest Dubins curve is
/// collision-free, makes no detour and, for a robot whose cusps cost no time, leaves at most
/// [`CORNER_LOSS_M2`] of reachable floor unswept ([`shortcut_loss_px`]). Returns the index of the last pose of `prev` kept, the curve
/// from it, and the index of the pose of `next` where it lands.
pub fn corner_shortcut(
    bm: &Bitmap,
    robot: &RobotConfig,
    prev: &Lane,
    next: &Lane,
) -> Option<(usize, Curve, usize)> {
    const CUTS: [f64; 9] = [0.0, 0.1, 0.2, 0.3, 0.45, 0.6, 0.8, 1.0, 1.3];
    let r = robot.turning_radius;
    let max_loss = (robot.effective_cusp_time() == 0.0)
        .then(|| (CORNER_LOSS_M2 / (bm.res * bm.res)).floor() as usize);
    // Pose index `d` metres back from the end of `prev` / into `next` (poses are evenly spaced).
    let back = |l: &Lane, d: f64| -> Option<usize> {
        let len = l.length();
        if d > 0.5 * len {
            return None;
        }
        let n = l.poses.len() - 1;
        Some(n - ((d / len) * n as f64).round() as usize)
    };
    let into = |l: &Lane, d: f64| -> Option<usize> {
        let len = l.length();
        if d > 0.5 * len {
            return None;
        }
        Some(((d / len) * (l.poses.len() - 1) as f64).round() as usize)
    };
    let mut pairs: Vec<(f64, f64)> = CUTS
        .iter()
        .flat_map(|&a| CUTS.iter().map(move |&b| (a, b)))
        .collect();
    pairs.sort_by(|x, y| {
        (x.0 + x.1)
            .total_cmp(&(y.0 + y.1))
            .then((x.0 - x.1).abs().total_cmp(&(y.0 - y.1).abs()))
            .then(x.0.total_cmp(&y.0))
    });
    let mut loss = LossCache::new(bm, robot, prev, next);
    for (d1, d2) in pairs {
        let (Some(k1), Some(k2)) = (back(prev, d1), into(next, d2)) else {
            continue;
        };
        let (a, b) = (prev.poses[k1], next.poses[k2]);
        let c = curves::dubins(&a, &b, r);
        let turn = geom::wrap_angle(b.heading - a.heading).abs();
        if c.segs.is_empty()
            || c.length() > d1 + d2 + a.point().dist(&b.point()) + turn * r + 0.5
            || !planner::curve_free(bm, robot, &a, &c)
            || max_loss.is_some_and(|max| loss.loss(k1, &c, k2) > max)
        {
            continue;
        }
        return Some((k1, c, k2));
    }
    None
}

/// How far the body turns at each of a corner poke's two visits to the corner ([`corner_poke`]),
/// tried in this order.
const POKE_TURNS_DEG: [f64; 5] = [30.0, 25.0, 35.0, 20.0, 40.0];

/// The corner turn that sweeps an inner corner, for a robot whose brushes sit at mid-length.
///
/// A wall lane ends where the body's front meets the next wall, and the next lane starts where
/// its rear leaves the first one, so the square between their brushes' ends and the corner
/// (half a body length a side: 0.25 m² for the scrubber) is swept by neither; the checker finds
/// half of it reachable, by a body turned towards the corner whose side brush reaches into it.
/// This drives there twice: from the end of `prev` back and forward into the corner with the
/// body turned away from the first wall (its front-right corner on the next wall, its right side
/// clear of the first), back out, into the corner again backwards with the body turned the
/// other way in `next`'s frame, and on to `next`'s start. Each leg is the shortest collision-free
/// Reeds–Shepp curve, and the whole turn is checked as driven; `None` when the lanes do not meet
/// at an inner corner turned by 45° to 135° ([`planner::CORNER_TURN_DEG`]) or none of the turns tried (`POKE_TURNS_DEG`: 20° to 40°)
/// gives a free turn.
pub fn corner_poke(bm: &Bitmap, robot: &RobotConfig, prev: &Lane, next: &Lane) -> Option<Curve> {
    let (a, b) = (prev.end(), next.start());
    if !planner::turn_on_the_spot(&a, &b, robot.length / 2.0).is_some_and(|turn| turn > 0.0) {
        return None;
    }
    let (hl, hw) = (robot.length / 2.0, robot.width / 2.0);
    let r = robot.turning_radius;
    let leg = |from: &Pose, to: &Pose| {
        curves::reeds_shepp_all(from, to, r)
            .into_iter()
            .find(|c| planner::curve_free(bm, robot, from, c))
    };
    for deg in POKE_TURNS_DEG {
        let d = deg.to_radians();
        let (s, c) = d.sin_cos();
        // Back from the front wall by what the turned front-right corner gains; off the side wall
        // (the lanes' side brush tip is on it) by what the turned rear-right (front-right) corner
        // loses, then a centimetre at a time until the body is free.
        let back = hl * c + hw * s - hl;
        let off0 = (hl * s + hw * c - robot.side_brush_offset()).max(0.0);
        let visit = |lane_end: &Pose, forward: f64, heading: f64| {
            (0..=12).find_map(|k| {
                let p = lane_end.local_to_world(forward, off0 + 0.01 * k as f64);
                let q = pose(p.x, p.y, geom::wrap_angle(heading));
                bm.footprint_free(&q, robot).then_some(q)
            })
        };
        let (Some(p1), Some(p2)) = (
            visit(&a, -back, a.heading + d),
            visit(&b, back, b.heading - d),
        ) else {
            continue;
        };
        // Each leg searched only when the one before it was found.
        let legs = leg(&a, &p1)
            .and_then(|l1| leg(&p1, &p2).map(|l2| (l1, l2)))
            .and_then(|(l1, l2)| leg(&p2, &b).map(|l3| (l1, l2, l3)));
        let Some((l1, l2, l3)) = legs else {
            continue;
        };
        let mut segs = l1.segs;
        segs.extend(l2.segs);
        segs.extend(l3.segs);
        let curve = Curve {
            segs: planner::merge_segs(segs),
            radius: r,
        };
        // Checked as driven from `a` (each leg was checked from its own start).
        if planner::curve_free(bm, robot, &a, &curve) {
            return Some(curve);
        }
    }
    None
}

/// The motions (arcs of the turning radius `r` and straight steps) that drive `poses` one step at
/// a time: each step turns by its heading change on an arc of radius `r` and goes straight for the
/// rest of its length. Exact in heading and length, within a millimetre or so in position over a
/// swerve's ramp or an arc wider than `r` (a step's chord is neither its arc nor its straight):
/// the driven history of a lane that is not straight ([`lanes::LaneShape::Swerve`], the arcs round
/// pillars, specks and wall ends), so that a back-out can retrace it (checked for collisions, as
/// every back-out is). Without it a lane that swerved and ended where no link leaves could not be
/// backed out of (floor 10, scrubber: 98 lanes dropped), nor a partial arc round a wall end that
/// ended beside the wall (floor 1, home robot: 380 lanes dropped).
fn motions_of(poses: &[Pose], r: f64) -> Vec<curves::CurveSeg> {
    let mut segs = Vec::with_capacity(2 * poses.len());
    for w in poses.windows(2) {
        let ds = w[0].point().dist(&w[1].point());
        let dh = geom::wrap_angle(w[1].heading - w[0].heading);
        let arc = (dh.abs() * r).min(ds);
        if arc > 0.0 {
            segs.push(curves::CurveSeg {
                kind: if dh > 0.0 {
                    curves::SegKind::Left
                } else {
                    curves::SegKind::Right
                },
                length: arc,
            });
        }
        segs.push(curves::CurveSeg {
            kind: curves::SegKind::Straight,
            length: ds - arc,
        });
    }
    planner::merge_segs(segs)
}

/// A link from `a` (in room `ra`) to the start of `lane` (in room `rb`): door by door when the rooms
/// differ and the door graph has a route (a bounded search in each room), else one search bounded
/// by `expansions`.
#[allow(clippy::too_many_arguments)]
fn link_between(
    bm: &Bitmap,
    robot: &RobotConfig,
    graph: &mut CoarseGraph,
    door_graph: Option<&mut doors::DoorGraph>,
    (a, ra): (&Pose, u32),
    (lane, rb): (&Lane, u32),
    history: &[curves::CurveSeg],
    budget: &dyn Budget,
    expansions: usize,
) -> Option<Link> {
    let straight = (lane.shape == lanes::LaneShape::Line).then(|| lane.length());
    let via_doors = match door_graph {
        Some(dg) if ra != rb => dg.link(
            bm,
            robot,
            graph,
            (a, ra),
            (&lane.start(), rb),
            history,
            straight,
            budget,
            if expansions > FIRST_EXPANSIONS {
                expansions
            } else {
                doors::LEG_EXPANSIONS
            },
        ),
        _ => None,
    };
    match via_doors {
        Some(Some(found)) => Some(found),
        Some(None) | None => plan_link_bounded(
            bm,
            robot,
            graph,
            a,
            &lane.start(),
            history,
            straight,
            budget,
            expansions,
        ),
    }
}

/// The motions that drive the last `lanes` lanes of `pieces` and the links between and before them
/// backwards (from the history of driven motions, which ends with them); `None` when the path
/// has no lane yet.
fn back_out_link(
    pieces: &[Piece],
    history: &[curves::CurveSeg],
    lanes: usize,
) -> Option<Vec<curves::CurveSeg>> {
    let mut d = 0.0;
    let mut counted = 0;
    for p in pieces.iter().rev() {
        match p {
            // Every lane's motions are in the history (straight, swerving or arc).
            Piece::Lane(l) => {
                if counted == lanes {
                    break;
                }
                d += l.length();
                counted += 1;
            }
            Piece::Link { link, .. } => {
                d += link.curve.segs.iter().map(|s| s.length.abs()).sum::<f64>();
            }
        }
    }
    let driven: f64 = history.iter().map(|s| s.length.abs()).sum();
    (counted > 0).then(|| planner::retrace(history, d.min(driven)))
}

/// True when the last piece is a corner shortcut that ends where `lane` starts.
fn shortcut_taken(pieces: &[Piece], cur: &Pose, lane: &Lane) -> bool {
    match pieces.last() {
        Some(Piece::Link { from, link, .. })
            if link.method == planner::LinkMethod::CornerShortcut =>
        {
            link.curve.end(from).point().dist(&lane.start().point()) < 1e-6
                && cur.point().dist(&lane.start().point()) < 1e-9
        }
        _ => false,
    }
}

/// Most open place of the map, heading along +x of the map frame, preferring places the
/// robot cannot reach from the grid's border: with a point cloud, the enclosing rectangle
/// also holds the outside of a non-convex area (the inner corner of an L, say).
pub fn default_start(bm: &Bitmap) -> Pose {
    let (w, h) = (bm.width, bm.height);
    let margin = 0.3f32.max(2.0 * bm.res as f32);
    let open = |k: usize| bm.clearance[k] >= margin;
    let mut outside = vec![false; w * h];
    let mut stack = Vec::new();
    // Seeds: open pixels near the frame whose nearest obstacle is the frame itself.
    for j in 0..h {
        for i in 0..w {
            let k = j * w + i;
            let to_frame = (i.min(j).min(w - 1 - i).min(h - 1 - j)) as f64 * bm.res;
            let c = bm.clearance[k] as f64;
            if open(k)
                && to_frame <= margin as f64 + 2.0 * bm.res
                && (c - to_frame).abs() < 0.5 * bm.res
            {
                outside[k] = true;
                stack.push(k);
            }
        }
    }
    while let Some(k) = stack.pop() {
        let (i, j) = (k % w, k / w);
        let mut nb = Vec::with_capacity(4);
        if i > 0 {
            nb.push(k - 1);
        }
        if i + 1 < w {
            nb.push(k + 1);
        }
        if j > 0 {
            nb.push(k - w);
        }
        if j + 1 < h {
            nb.push(k + w);
        }
        for m in nb {
            if !outside[m] && open(m) {
                outside[m] = true;
                stack.push(m);
            }
        }
    }
    let best = |inside_only: bool| {
        bm.clearance
            .iter()
            .enumerate()
            .filter(|(k, _)| !inside_only || !outside[*k])
            .fold(None, |b: Option<(usize, f32)>, (k, &c)| {
                if b.map(|b| c > b.1).unwrap_or(true) {
                    Some((k, c))
                } else {
                    b
                }
            })
    };
    let k = match best(true) {
        Some((k, c)) if c as f64 >= 0.5 => k,
        _ => best(false).map(|b| b.0).unwrap_or(0),
    };
    let c = bm.pixel_center(k % w, k / w);
    pose(c.x, c.y, 0.0)
}

/// Runs the whole planner on a labelled bitmap. When `budget` is exhausted each stage stops its
/// search and keeps what it has, so the result is always a complete plan (every lane kept is
/// linked); [`Plan::cut`] says what was cut. Without a budget the stages still have fixed bounds.
pub fn plan(
    mut bm: Bitmap,
    req: &PlanRequest,
    progress: ProgressFn,
    budget: &dyn Budget,
) -> Result<Plan> {
    let mut cut: Vec<String> = Vec::new();
    let robot = req.robot.clone();
    robot.validate()?;
    for (k, r) in req.pillar_radii.iter().enumerate() {
        if !(r.is_finite() && *r > 0.0) {
            return Err(LemonError::InvalidParameter {
                name: format!("pillar radius #{}", k + 1),
                reason: format!("must be a positive number of metres, got {r}"),
            });
        }
    }
    let start = req.start.unwrap_or_else(|| default_start(&bm));
    if !(start.x.is_finite() && start.y.is_finite() && start.heading.is_finite()) {
        return Err(LemonError::InvalidParameter {
            name: "start".into(),
            reason: "must be three finite numbers".into(),
        });
    }
    progress("reachability", 0.0);
    bm.compute_reachable(&start, &robot)?;
    if bm.count(REACHABLE) == 0 {
        return Err(LemonError::EmptyMap(
            "nothing reachable from the start pose".into(),
        ));
    }
    // Wall lanes.
    // Forbidden discs are swept around like pillars: their radius is known exactly.
    let mut radii = req.pillar_radii.clone();
    for z in &req.forbidden {
        if let ForbiddenZone::Circle { radius, .. } = z {
            if !radii.iter().any(|r| (r - radius).abs() < bm.res) {
                radii.push(*radius);
            }
        }
    }
    // Each stage before the links has a share of the budget, so the links always have half.
    let walls = lanes::wall_lanes(
        &bm,
        &robot,
        &radii,
        &mut |f| progress("wall lanes", f),
        &Share {
            inner: budget,
            until: 0.25,
        },
    );
    if walls.cut_by_budget {
        cut.push(format!(
            "wall lanes: the Hough search stopped after {} peaks ({} wall lanes kept)",
            walls.stats.hough_iterations,
            walls.lanes.len()
        ));
    }
    for l in &walls.lanes {
        if let Some((a, b)) = brush_band(Some(l.kind), &robot, bm.res) {
            bm.sweep_band(&l.poses, a, b, CLEANED, 0);
        }
    }
    // Surface lanes. After them CLEANED may be incomplete (the per-cell sweep marks its lanes only
    // where a later cell's trial reads it); nothing reads it until the final path's sweep below.
    progress("surface lanes", 0.0);
    let (surface, cells) = if req.single_direction {
        (
            lanes::surface_lanes(&mut bm, &robot, walls.dominant_local, None, true),
            Vec::new(),
        )
    } else {
        let (surface, cells, cells_cut) = cells::cellular_surface_lanes(
            &mut bm,
            &robot,
            walls.dominant_local,
            &walls.directions_local,
            &Share {
                inner: budget,
                until: 0.35,
            },
        );
        if cells_cut {
            cut.push(
                "surface lanes: some cells kept the dominant direction without trying others"
                    .into(),
            );
        }
        (surface, cells)
    };
    progress("surface lanes", 1.0);
    // Ordering: room by room (wall lanes first in each room, then its surface lanes), or over the
    // whole floor with every wall lane before the surface lanes (thesis C.5).
    let mut graph = CoarseGraph::new(&bm, &robot);
    let (room_labels, n_rooms) = if req.whole_floor {
        (Vec::new(), 1)
    } else {
        rooms::segment_rooms(&bm)
    };
    let room_of = |bm: &Bitmap, p: &Pose| {
        if room_labels.is_empty() {
            0
        } else {
            rooms::room_at(bm, &room_labels, &p.point())
        }
    };
    let mut door_graph =
        (!room_labels.is_empty()).then(|| doors::DoorGraph::new(&bm, &robot, &room_labels));
    if let Some(dg) = &door_graph {
        tracing::debug!(
            rooms = n_rooms,
            doors = dg.doors,
            crossings = dg.crossings.len(),
            "room/door graph"
        );
    }
    let room_graph = door_graph
        .as_ref()
        .map_or_else(rooms::RoomGraph::default, |dg| {
            rooms::RoomGraph::new(n_rooms, dg.crossings.iter().map(|c| (c.from, c.to)))
                .starting_in(room_of(&bm, &start))
        });
    let n_wall = walls.lanes.len();
    let tasks: Vec<Task> = walls
        .lanes
        .iter()
        .map(|l| (l, false, 0))
        .chain(surface.iter().map(|l| (l, true, 1)))
        .map(|(l, reversible, rank)| Task {
            start: l.start(),
            end: l.end(),
            reversible,
            room: room_of(&bm, &l.poses[l.poses.len() / 2]),
            rank,
        })
        .collect();
    let order: Vec<(usize, bool)> = {
        let mut model = CostModel::new(&bm, &mut graph, &robot);
        let ordering_budget = Share {
            inner: budget,
            until: 0.5,
        };
        let (order, ordering_cut) = if req.whole_floor {
            let (wo, wall_cut) = order_tasks(
                &mut model,
                &start,
                &tasks[..n_wall],
                &rooms::RoomGraph::default(),
                &mut |f| progress("ordering wall lanes", f),
                &Share {
                    inner: budget,
                    until: 0.42,
                },
            );
            let last = wo.last().map(|&(k, _)| tasks[k].end).unwrap_or(start);
            let (so, surf_cut) = order_tasks(
                &mut model,
                &last,
                &tasks[n_wall..],
                &rooms::RoomGraph::default(),
                &mut |f| progress("ordering surface lanes", f),
                &ordering_budget,
            );
            let order = wo
                .into_iter()
                .chain(so.into_iter().map(|(k, r)| (k + n_wall, r)))
                .collect();
            (order, wall_cut || surf_cut)
        } else {
            order_tasks(
                &mut model,
                &start,
                &tasks,
                &room_graph,
                &mut |f| progress("ordering", f),
                &ordering_budget,
            )
        };
        if ordering_cut {
            cut.push(
                "ordering: the tour search stopped early (the rest in straight-distance order)"
                    .into(),
            );
        }
        order
    };
    let mut sequence: Vec<Lane> = Vec::new();
    for &(k, rev) in &order {
        let lane = if k < n_wall {
            walls.lanes[k].clone()
        } else {
            surface[k - n_wall].clone()
        };
        sequence.push(if rev { lane.reversed() } else { lane });
    }
    // Links.
    let mut pieces = Vec::new();
    let mut cur = start;
    let mut dropped = 0;
    // Motions driven so far that can be retraced.
    let mut history: Vec<curves::CurveSeg> = Vec::new();
    let n = sequence.len();
    let straight_len = |l: &Lane| {
        if l.shape == lanes::LaneShape::Line {
            Some(l.length())
        } else {
            None
        }
    };
    // Lanes that could not be linked are retried once from where the path ends later.
    // Each with its length, measured once (summing the lengths of the lanes left for every lane
    // was quadratic in their poses).
    let mut deferred: Vec<(f64, Lane)> = Vec::new();
    let mut queue: std::collections::VecDeque<(f64, Lane)> =
        sequence.into_iter().map(|l| (l.length(), l)).collect();
    // The lanes' whole length and count, by which a link's time is bounded (FIRST_ROUND_SHARES,
    // RETRY_SHARES).
    let all_lanes_len = queue.iter().map(|l| l.0).sum::<f64>().max(1e-9);
    let all_lanes = queue.len().max(1) as f64;
    let mut retry_round = false;
    // Where the last link search started, when it failed.
    let mut stuck_at: Option<Pose> = None;
    // How many lanes back the robot backs out when stuck there (doubled at each failure).
    let mut back_depth = 0usize;
    let mut k = 0;
    let mut dropped_by_budget = 0;
    // Failed entries into each room from another one in this round (the room is closed after
    // ROOM_ENTRY_TRIES of them).
    let mut closed_rooms: std::collections::BTreeMap<u32, usize> =
        std::collections::BTreeMap::new();
    while let Some((lane_len, lane)) = queue.pop_front() {
        k += 1;
        // A fair slice of what is left for each lane, so that one hard lane cannot take the
        // time of all the others: three times its share of the lanes left, by count or by
        // length, whichever is larger (a long lane is worth more time than a short one).
        let left = (queue.len() + 1 + if retry_round { 0 } else { deferred.len() }) as f64;
        let left_len: f64 = lane_len
            + queue.iter().map(|l| l.0).sum::<f64>()
            + if retry_round {
                0.0
            } else {
                deferred.iter().map(|l| l.0).sum::<f64>()
            };
        let mut share = (1.0 / left).max(lane_len / left_len.max(1e-9));
        // A room that could not be entered from another one is not searched again from outside
        // in this round (its lanes follow one another in the order).
        let (from_room, to_room) = (room_of(&bm, &cur), room_of(&bm, &lane.start()));
        let (mut count, mut len) = (1.0, lane_len);
        if from_room != to_room {
            // Going through a door opens the whole room: the link is worth the lanes of the room
            // that follow in the order, by count or by length.
            for (l, _) in queue
                .iter()
                .take_while(|l| room_of(&bm, &l.1.start()) == to_room)
            {
                count += 1.0;
                len += l;
            }
            share = share
                .max(count / left)
                .max(len / left_len.max(1e-9))
                .min(1.0);
        }
        let used = budget.used();
        let mut until = used + (1.0 - used) * (3.0 * share).min(1.0);
        let fair = until;
        // In the first round a link has at most FIRST_ROUND_SHARES times its share of the whole
        // plan's lanes: towards the end of the round few lanes are left and a link's fair share
        // of what is left grows, which a failing search uses up (0.2-0.6 s each on the slow
        // offices; twelve of them 22.2 -> 20.4 s with it, 0.0001 of coverage).
        let mut cap = FIRST_ROUND_SHARES * (len / all_lanes_len).max(count / all_lanes);
        if retry_round {
            // A lane retried has at most RETRY_SHARES times its share of the whole plan's lanes,
            // by count or by length: with few lanes left, its share of what is left would be most
            // of the time, and most retries fail (a lane that no link reached from one place
            // usually ends where none reaches it): on twelve floors with the scrubber, 22 failed
            // retries took 27 s and 11 found ones 6 s, of 50 s.
            // (The back-out from a place where links keep failing too: floor 3 stuck at one
            // place took 0.6-0.9 s a retry in its back-outs.)
            cap = RETRY_SHARES * (len / all_lanes_len).max(count / all_lanes);
        }
        until = until.min(used + cap);
        let slice = Share {
            inner: budget,
            until,
        };
        let entry_fails = if from_room != to_room {
            closed_rooms.get(&to_room).copied().unwrap_or(0)
        } else {
            0
        };
        let closed = entry_fails >= ROOM_ENTRY_TRIES;
        // A further try into a room whose entry failed: another of its lanes, searched as the
        // first try was (no longer search, no back-out: the place is not a slot, the room may be
        // closed to this robot).
        let entry_retry = entry_fails > 0;
        // Thesis C.6: at a corner between two wall lanes, cut the end of the one and the start of
        // the other and join them with a Dubins curve, brushing, so the corner needs no manoeuvre.
        let mut lane = lane;
        let corner = match pieces.last() {
            Some(Piece::Lane(prev)) => is_wall_corner(prev, &lane, &robot) && !budget.exhausted(),
            _ => false,
        };
        // The corner poke first (it sweeps the corner; with the home robot, which takes only
        // shortcuts that lose no floor, trying the shortcut first reached 0.98 on 28 corpus maps
        // instead of 34), else the thesis' shortcut.
        let poke = match pieces.last() {
            Some(Piece::Lane(prev)) if corner && !req.no_corner_poke => {
                corner_poke(&bm, &robot, prev, &lane)
            }
            _ => None,
        };
        let shortcut = match pieces.last() {
            Some(Piece::Lane(prev)) if corner && poke.is_none() && !req.no_corner_shortcut => {
                corner_shortcut(&bm, &robot, prev, &lane)
            }
            _ => None,
        };
        if let Some((keep, curve, resume)) = shortcut {
            let Some(Piece::Lane(mut prev)) = pieces.pop() else {
                unreachable!("the last piece is the previous lane")
            };
            prev.poses.truncate(keep + 1);
            if let Some(h) = history.last_mut() {
                h.length = prev.length();
            }
            let from = prev.end();
            pieces.push(Piece::Lane(prev));
            history.extend(curve.segs.iter().copied());
            pieces.push(Piece::Link {
                from,
                link: Link {
                    curve,
                    method: planner::LinkMethod::CornerShortcut,
                },
                side_brush: true,
            });
            lane.poses.drain(..resume);
            cur = lane.start();
        }
        let mut found = if let Some(curve) = poke {
            Some(Link {
                curve,
                method: planner::LinkMethod::CornerPoke,
            })
        } else if shortcut_taken(&pieces, &cur, &lane) {
            Some(Link {
                curve: Curve {
                    segs: Vec::new(),
                    radius: robot.turning_radius,
                },
                method: planner::LinkMethod::CornerShortcut,
            })
        } else if closed {
            None
        } else {
            link_between(
                &bm,
                &robot,
                &mut graph,
                door_graph.as_mut(),
                (&cur, from_room),
                (&lane, to_room),
                &history,
                &slice,
                // The full search in the retry round, or when the last link from here failed too
                // (the lane may end in a slot that takes a long search to leave).
                if !entry_retry && (retry_round || stuck_at == Some(cur)) {
                    60_000
                } else {
                    FIRST_EXPANSIONS
                },
            )
        };
        if found.is_none() && from_room != to_room && !room_labels.is_empty() {
            *closed_rooms.entry(to_room).or_insert(0) += 1;
        }
        // Stuck: the second link in a row that cannot leave this place (a lane can end in a slot
        // too tight to turn in or to search out of). Back out the way the robot came in (its last
        // lanes and the links before them, driven backwards: free) and search from there.
        //
        // The back-out has a slice of its own (a tenth of the time left), not what is left of the
        // lane's: the search that just failed from this place has usually used the lane's slice
        // up (a pocket takes a long search to leave), and a robot that stays stuck loses every
        // later lane (floor 25 with the scrubber: 315 lanes dropped from one pose, no back-out
        // tried, because each failure had exhausted its slice).
        let stuck = stuck_at == Some(cur);
        let escape = Share {
            inner: budget,
            // (Capped in the retry round only: in the first, a back-out out of a pocket may need
            // more than a lane's worth, or every later lane is lost with it.)
            until: budget.used()
                + ((1.0 - budget.used()) * ESCAPE_SHARE).min(if retry_round {
                    cap
                } else {
                    f64::INFINITY
                }),
        };
        let stuck = stuck && !entry_retry;
        if found.is_none() && stuck && !closed && !escape.exhausted() {
            // Further back at each failure from here: 1, 2, 4, ... lanes, up to 32.
            back_depth = (back_depth * 2).clamp(1, 64);
        }
        let mut backed_out = false;
        if found.is_none() && stuck && !closed && !escape.exhausted() && back_depth <= 32 {
            backed_out = true;
            found = back_out_link(&pieces, &history, back_depth)
                .filter(|back| !back.is_empty())
                .and_then(|back| {
                    let out = Curve {
                        segs: back.clone(),
                        radius: robot.turning_radius,
                    };
                    let from = out.end(&cur);
                    let from_room = room_of(&bm, &from);
                    let link = link_between(
                        &bm,
                        &robot,
                        &mut graph,
                        door_graph.as_mut(),
                        (&from, from_room),
                        (&lane, to_room),
                        &[],
                        &escape,
                        60_000,
                    )?;
                    let mut segs = back;
                    segs.extend(link.curve.segs);
                    let curve = Curve {
                        segs: planner::merge_segs(segs),
                        radius: robot.turning_radius,
                    };
                    planner::curve_free(&bm, &robot, &cur, &curve).then_some(Link {
                        curve,
                        method: link.method,
                    })
                });
        }
        tracing::trace!(
            k,
            from = ?cur,
            to = ?lane.start(),
            from_room,
            to_room,
            closed,
            retry_round,
            stuck,
            back_depth,
            found = found.is_some(),
            used = budget.used(),
            "link"
        );
        if backed_out && found.is_some() {
            // Backed out of a place where links kept failing: the rooms that could not be entered
            // from there may well be entered from here. (Not after any link found following a
            // failed one: that is common, and reopening the closed rooms then costs their failed
            // searches again.)
            closed_rooms.clear();
        }
        stuck_at = found.is_none().then_some(cur);
        if stuck_at.is_none() {
            back_depth = 0;
        }
        match found {
            Some(link) => {
                if !link.curve.segs.is_empty() {
                    history.extend(link.curve.segs.iter().copied());
                    let side_brush = match pieces.last() {
                        Some(Piece::Lane(prev)) => {
                            prev.kind == LaneKind::Wall
                                && lane.kind == LaneKind::Wall
                                && is_wall_corner(prev, &lane, &robot)
                                && link.curve.length()
                                    <= CORNER_TURN_LENGTHS * (robot.length + robot.turning_radius)
                        }
                        _ => false,
                    };
                    pieces.push(Piece::Link {
                        from: cur,
                        link,
                        side_brush,
                    });
                }
                cur = lane.end();
                match straight_len(&lane) {
                    Some(l) => history.push(curves::CurveSeg {
                        kind: curves::SegKind::Straight,
                        length: l,
                    }),
                    // Swerves and arcs, step by step.
                    None => history.extend(motions_of(&lane.poses, robot.turning_radius)),
                }
                pieces.push(Piece::Lane(lane));
            }
            // Measured again: a corner shortcut may have cut its start.
            None if !retry_round => deferred.push((lane.length(), lane)),
            None => {
                tracing::debug!(from = ?cur, to = ?lane.start(), kind = ?lane.kind, "no link found, lane dropped");
                dropped += 1;
                // (Left out by the time limit when its fair share ran out, not a retry's cap.)
                if budget.exhausted() || budget.used() >= fair {
                    dropped_by_budget += 1;
                }
            }
        }
        if queue.is_empty() && !retry_round {
            retry_round = true;
            closed_rooms.clear();
            if budget.exhausted() {
                // No time for the retry round: its lanes are dropped.
                dropped += deferred.len();
                dropped_by_budget += deferred.len();
                deferred.clear();
            }
            queue.extend(deferred.drain(..));
        }
        if k % 8 == 0 {
            progress("links", k as f64 / n.max(1) as f64);
        }
    }
    progress("links", 1.0);
    if dropped_by_budget > 0 {
        cut.push(format!(
            "links: {dropped_by_budget} lanes left out when their share of the time ran out before a link was found"
        ));
    }
    // Coverage of the final path only.
    bm.clear_flag_everywhere(CLEANED);
    for p in &pieces {
        match p {
            Piece::Lane(l) => {
                if let Some((a, b)) = brush_band(Some(l.kind), &robot, bm.res) {
                    bm.sweep_band(&l.poses, a, b, CLEANED, 0);
                }
            }
            Piece::Link {
                from,
                link,
                side_brush: true,
            } => {
                if let Some((a, b)) = brush_band(Some(LaneKind::Wall), &robot, bm.res) {
                    let poses: Vec<Pose> = link
                        .curve
                        .sample(from, bm.res / 2.0)
                        .into_iter()
                        .map(|(q, _)| q)
                        .collect();
                    bm.sweep_band(&poses, a, b, CLEANED, 0);
                }
            }
            Piece::Link { from, link, .. } => {
                if !robot.link_brush {
                    continue;
                }
                if let Some((a, b)) = brush_band(Some(LaneKind::Surface), &robot, bm.res) {
                    let samples = link.curve.sample(from, bm.res / 2.0);
                    let flags = forward_brush(&samples);
                    let mut run: Vec<Pose> = Vec::new();
                    for ((q, _), on) in samples.iter().zip(&flags) {
                        if *on {
                            run.push(*q);
                        } else {
                            if run.len() > 1 {
                                bm.sweep_band(&run, a, b, CLEANED, 0);
                            }
                            run.clear();
                        }
                    }
                    if run.len() > 1 {
                        bm.sweep_band(&run, a, b, CLEANED, 0);
                    }
                }
            }
        }
    }
    let _ = CENTER_OK;
    let piece_rooms: Vec<u32> = if room_labels.is_empty() {
        Vec::new()
    } else {
        pieces
            .iter()
            .filter_map(|p| match p {
                Piece::Lane(l) => Some(room_of(&bm, &l.start())),
                Piece::Link { .. } => None,
            })
            .collect()
    };
    // The path as the document samples it, room by room.
    let door_crossings = if room_labels.is_empty() {
        0
    } else {
        rooms::door_crossings(
            pieces.iter().flat_map(|piece| {
                output::piece_samples(piece, output::PATH_STEP)
                    .into_iter()
                    .map(|(p, _)| rooms::room_at(&bm, &room_labels, &p.point()))
            }),
            (rooms::DOOR_DWELL / output::PATH_STEP).ceil() as usize,
        )
    };
    if !room_labels.is_empty() && tracing::enabled!(tracing::Level::DEBUG) {
        log_door_crossings(&bm, &room_labels, &pieces, door_crossings);
    }
    Ok(Plan {
        dominant_direction: (walls.dominant_local + bm.angle).rem_euclid(std::f64::consts::PI),
        bitmap: bm,
        robot,
        start,
        pieces,
        dropped_lanes: dropped,
        wall_stats: walls.stats,
        cells,
        cut,
        rooms: n_rooms,
        piece_rooms,
        door_crossings,
    })
}

/// The debug log of where the door crossings are (inside lanes, inside links; at a piece's
/// boundary the rest), and at trace level every piece that goes from one room into another, with
/// the rooms it goes through.
fn log_door_crossings(bm: &Bitmap, labels: &[u32], pieces: &[Piece], total: usize) {
    let dwell = (rooms::DOOR_DWELL / output::PATH_STEP).ceil() as usize;
    let (mut in_lanes, mut in_links) = (0, 0);
    for piece in pieces {
        let seq: Vec<u32> = output::piece_samples(piece, output::PATH_STEP)
            .into_iter()
            .map(|(p, _)| rooms::room_at(bm, labels, &p.point()))
            .filter(|&r| r != rooms::NO_ROOM)
            .collect();
        let n = rooms::door_crossings(seq.iter().copied(), dwell);
        let mut through = seq.clone();
        through.dedup();
        match piece {
            Piece::Lane(l) => {
                in_lanes += n;
                if through.len() > 1 {
                    let (a, b) = (l.start(), l.end());
                    tracing::trace!(
                        kind = ?l.kind, crossings = n, rooms = ?through,
                        "lane ({:.2}, {:.2}) -> ({:.2}, {:.2}) in more than one room",
                        a.x, a.y, b.x, b.y
                    );
                }
            }
            Piece::Link { link, .. } => {
                in_links += n;
                if through.len() > 1 {
                    tracing::trace!(method = ?link.method, crossings = n, rooms = ?through, "link between rooms");
                }
            }
        }
    }
    tracing::debug!(door_crossings = total, in_lanes, in_links, "door crossings");
}

/// Which samples of a link (as [`Curve::sample`] gives them, each with the reverse flag of the
/// step that ends on it, the first with its first motion's) carry the main brush when it runs on
/// the forward motions only ([`RobotConfig::link_brush`]): a step between two samples is swept
/// when both carry it, so a sample carries it when the step ending on it is driven forward, or the
/// step leaving it is and the one ending on it is not a lone reversing step after a forward one.
/// No reversing step is swept, and every forward step is but the one right after a lone
/// reversing step (a reversing motion shorter than the sampling step) that follows a forward one.
pub fn forward_brush(samples: &[(Pose, bool)]) -> Vec<bool> {
    let rev: Vec<bool> = samples.iter().map(|s| s.1).collect();
    (0..rev.len())
        .map(|k| !rev[k] || (k + 1 < rev.len() && !rev[k + 1] && (k == 0 || rev[k - 1])))
        .collect()
}

impl Plan {
    /// Brush state of a piece.
    pub fn brush_of(piece: &Piece) -> Brush {
        match piece {
            Piece::Lane(l) => match l.kind {
                LaneKind::Wall | LaneKind::Pillar => Brush::Side,
                LaneKind::Surface => Brush::Main,
            },
            // A corner shortcut is driven along the walls with the side brush out (C.6), and so
            // is the turn between two wall lanes round a corner.
            Piece::Link {
                side_brush: true, ..
            } => Brush::Side,
            Piece::Link { .. } => Brush::None,
        }
    }

    /// Share of REACHABLE pixels swept by a brush along the path.
    pub fn coverage(&self) -> f64 {
        let r = self.bitmap.count(REACHABLE);
        if r == 0 {
            return 0.0;
        }
        self.bitmap.count(REACHABLE | CLEANED) as f64 / r as f64
    }

    /// The link curves in order, with their start poses.
    pub fn links(&self) -> impl Iterator<Item = (&Pose, &Curve)> {
        self.pieces.iter().filter_map(|p| match p {
            Piece::Link { from, link, .. } => Some((from, &link.curve)),
            _ => None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 6 m × 4 m room of 5 cm pixels (walls two pixels thick, inner faces at x = 0.1, 5.9 and
    /// y = 0.1, 3.9), labelled for `robot` started at (1, 1); and the wall lanes of its
    /// bottom-right corner as the wall stage lays them, the side brush's tip on the wall face:
    /// east along the bottom wall up to where the body meets the right wall, then north along it.
    fn corner(robot: &RobotConfig) -> (Bitmap, Lane, Lane) {
        let (w, h) = (120usize, 80usize);
        let rows: Vec<Vec<bool>> = (0..h)
            .map(|_| (0..w).map(|_| false).collect())
            .enumerate()
            .map(|(r, row): (usize, Vec<bool>)| {
                let j = h - 1 - r;
                row.iter()
                    .enumerate()
                    .map(|(i, _)| i < 2 || j < 2 || i >= w - 2 || j >= h - 2)
                    .collect()
            })
            .collect();
        let mut bm = Bitmap::from_occupancy_rows(&rows, 0.05).unwrap();
        bm.compute_fields();
        bm.compute_reachable(&pose(1.0, 1.0, 0.0), robot).unwrap();
        let off = robot.side_brush_offset();
        let half = robot.length / 2.0;
        let lane = |from: Point, to: Point, heading: f64| {
            let n = (from.dist(&to) / 0.025).ceil() as usize;
            Lane {
                kind: LaneKind::Wall,
                shape: lanes::LaneShape::Line,
                poses: (0..=n)
                    .map(|k| {
                        let t = k as f64 / n as f64;
                        pose(
                            from.x + t * (to.x - from.x),
                            from.y + t * (to.y - from.y),
                            heading,
                        )
                    })
                    .collect(),
                reversible: false,
                cell: None,
            }
        };
        let east = lane(
            Point::new(1.0, 0.1 + off),
            Point::new(5.9 - half, 0.1 + off),
            0.0,
        );
        let north = lane(
            Point::new(5.9 - off, 0.1 + half),
            Point::new(5.9 - off, 3.0),
            std::f64::consts::FRAC_PI_2,
        );
        (bm, east, north)
    }

    /// Loss of the shortcut cutting `cut` metres off the end of `prev` and the start of `next`.
    fn loss(bm: &Bitmap, robot: &RobotConfig, prev: &Lane, next: &Lane, cut: f64) -> usize {
        let k1 = prev.poses.len() - 1 - (cut / 0.025).round() as usize;
        let k2 = (cut / 0.025).round() as usize;
        let c = curves::dubins(&prev.poses[k1], &next.poses[k2], robot.turning_radius);
        assert!(!c.segs.is_empty());
        shortcut_loss_px(bm, robot, prev, next, (k1, &c, k2))
    }

    /// Steps of `curve` from the origin swept under [`forward_brush`]: (swept, reversing) per step.
    fn swept_steps(segs: &[(curves::SegKind, f64)], step: f64) -> Vec<(bool, bool)> {
        let curve = Curve {
            segs: segs
                .iter()
                .map(|&(kind, length)| curves::CurveSeg { kind, length })
                .collect(),
            radius: 0.5,
        };
        let samples = curve.sample(&pose(0.0, 0.0, 0.0), step);
        let flags = forward_brush(&samples);
        assert_eq!(flags.len(), samples.len());
        (1..samples.len())
            .map(|k| (flags[k - 1] && flags[k], samples[k].1))
            .collect()
    }

    #[test]
    fn links_brush_their_forward_steps_only() {
        use curves::SegKind::{Left, Right, Straight};
        // Forward, reverse, forward, reverse, reverse, forward: every forward step swept, no
        // reversing one, whichever way the link starts.
        for segs in [
            vec![
                (Straight, 0.4),
                (Left, -0.3),
                (Right, 0.5),
                (Straight, -0.2),
                (Left, -0.3),
                (Straight, 0.25),
            ],
            vec![(Left, -0.3), (Straight, 0.5), (Right, -0.2)],
            vec![(Straight, 1.0)],
            vec![(Straight, -1.0)],
        ] {
            let steps = swept_steps(&segs, 0.05);
            assert!(steps.iter().any(|s| !s.1) == segs.iter().any(|s| s.1 > 0.0));
            for (k, (swept, rev)) in steps.iter().enumerate() {
                assert_eq!(*swept, !rev, "step {k} of {segs:?}");
            }
        }
        // A reversing motion shorter than the step, between forward ones: not swept, and the
        // forward step after it is lost with it (the rule keeps no reversing step); the others
        // are swept.
        let steps = swept_steps(&[(Straight, 0.2), (Left, -0.03), (Straight, 0.2)], 0.05);
        let lone = steps.iter().position(|s| s.1).unwrap();
        assert_eq!(steps.iter().filter(|s| s.1).count(), 1);
        assert!(!steps[lone].0 && !steps[lone + 1].0);
        assert!(steps
            .iter()
            .enumerate()
            .all(|(k, s)| k == lone || k == lone + 1 || s.0));
    }

    #[test]
    fn a_corner_poke_reaches_into_the_corner() {
        let scrubber = RobotConfig::default();
        let (mut bm, east, north) = corner(&scrubber);
        let curve = corner_poke(&bm, &scrubber, &east, &north).expect("a poke");
        let a = east.end();
        assert!(planner::curve_free(&bm, &scrubber, &a, &curve));
        let end = curve.end(&a);
        assert!(end.point().dist(&north.start().point()) < 1e-6, "{end:?}");
        assert!(geom::wrap_angle(end.heading - north.start().heading).abs() < 1e-6);
        // The corner's square beyond the lanes' ends (x > 5.9 - 0.5, y < 0.1 + 0.5): the lanes'
        // strips sweep a fifth of it along its sides, the poke's a tenth more (of the half of the
        // square a body reaches, by the checker's reachability).
        let (lo, hi) = brush_band(Some(LaneKind::Wall), &scrubber, bm.res).unwrap();
        bm.sweep_band(&east.poses, lo, hi, CLEANED, 0);
        bm.sweep_band(&north.poses, lo, hi, CLEANED, 0);
        let in_square = |bm: &Bitmap| {
            let mut n = 0;
            for j in 0..bm.height {
                for i in 0..bm.width {
                    let p = bm.pixel_center(i, j);
                    if p.x > 5.4 && p.x < 5.9 && p.y > 0.1 && p.y < 0.6 {
                        n += usize::from(bm.label(i, j) & CLEANED != 0);
                    }
                }
            }
            n
        };
        let by_lanes = in_square(&bm);
        let samples: Vec<Pose> = curve.sample(&a, 0.025).into_iter().map(|s| s.0).collect();
        bm.sweep_band(&samples, lo, hi, CLEANED, 0);
        let with_poke = in_square(&bm);
        // 100 pixels in the square (19 and 31 when this was written).
        assert!(by_lanes <= 25, "{by_lanes} pixels swept by the lanes");
        assert!(
            with_poke >= by_lanes + 10,
            "{by_lanes} -> {with_poke} pixels"
        );
        // Lanes that do not meet at an inner corner get no poke: the next lane turned by 40°, or
        // starting a metre away.
        let mut turned = north.clone();
        for q in &mut turned.poses {
            q.heading = 40f64.to_radians();
        }
        assert!(corner_poke(&bm, &scrubber, &east, &turned).is_none());
        let mut far = north.clone();
        far.poses.drain(..40);
        assert!(corner_poke(&bm, &scrubber, &east, &far).is_none());
    }

    #[test]
    fn the_motions_of_a_swerve_drive_its_poses() {
        // Straight, a half-cosine ramp of 0.3 m over 1 m, held 1 m, back over 1 m, straight; poses
        // 2.5 cm apart. The motions from the first pose end within 2 mm of the last pose, with its
        // heading, over the same length, and retraced they come back to the first.
        use std::f64::consts::PI;
        let (d, step) = (0.3, 0.025);
        let offset = |x: f64| -> (f64, f64) {
            let ramp = |t: f64| {
                (
                    d * (1.0 - (PI * t).cos()) / 2.0,
                    d * PI * (PI * t).sin() / 2.0,
                )
            };
            match x {
                x if (1.0..2.0).contains(&x) => ramp(x - 1.0),
                x if (2.0..3.0).contains(&x) => (d, 0.0),
                x if (3.0..4.0).contains(&x) => {
                    let (y, dy) = ramp(4.0 - x);
                    (y, -dy)
                }
                _ => (0.0, 0.0),
            }
        };
        let n = (5.0 / step) as usize;
        let poses: Vec<Pose> = (0..=n)
            .map(|k| {
                let x = k as f64 * step;
                let (y, dy) = offset(x);
                pose(x, y, dy.atan())
            })
            .collect();
        let curve = Curve {
            segs: motions_of(&poses, 0.5),
            radius: 0.5,
        };
        let length: f64 = poses
            .windows(2)
            .map(|w| w[0].point().dist(&w[1].point()))
            .sum();
        assert!((curve.length() - length).abs() < 1e-9);
        let end = curve.end(&poses[0]);
        assert!(end.point().dist(&poses[n].point()) < 0.002, "{end:?}");
        assert!(geom::wrap_angle(end.heading - poses[n].heading).abs() < 1e-9);
        let back = Curve {
            segs: planner::retrace(&curve.segs, length),
            radius: 0.5,
        };
        let home = back.end(&end);
        assert!(home.point().dist(&poses[0].point()) < 1e-6, "{home:?}");
        assert!(home.heading.abs() < 1e-9);
    }

    #[test]
    fn one_loss_cache_per_corner_gives_the_losses_of_fresh_ones() {
        let home = RobotConfig::preset("home").unwrap();
        let (bm, east, north) = corner(&home);
        let mut cache = LossCache::new(&bm, &home, &east, &north);
        // Pairs of cuts sharing ends, in an order that revisits them.
        for (d1, d2) in [
            (0.0, 0.0),
            (1.0, 0.0),
            (1.0, 1.0),
            (0.3, 1.0),
            (0.0, 0.3),
            (1.0, 0.3),
        ] {
            let k1 = east.poses.len() - 1 - (d1 / 0.025f64).round() as usize;
            let k2 = (d2 / 0.025f64).round() as usize;
            let c = curves::dubins(&east.poses[k1], &north.poses[k2], home.turning_radius);
            assert_eq!(
                cache.loss(k1, &c, k2),
                shortcut_loss_px(&bm, &home, &east, &north, (k1, &c, k2)),
                "cuts {d1}, {d2}"
            );
        }
    }

    #[test]
    fn shortcut_loss_is_the_corner_the_curve_leaves() {
        let home = RobotConfig::preset("home").unwrap();
        let (bm, east, north) = corner(&home);
        // Nothing cut, nothing lost.
        assert_eq!(loss(&bm, &home, &east, &north, 0.0), 0);
        // A metre cut off each lane: the shortest Dubins curve of a 0.1 m radius runs nearly
        // straight across the corner, and its strip's outer edge (0.225 m beyond the diagonal from
        // (4.725, 0.325) to (5.675, 1.275)) leaves the two lane strips' floor beyond it:
        // 0.28 m² in the bottom strip and 0.20 m² above it in the right one, 0.47 m² or 190
        // pixels (less the pixels of the very corner that neither lane reached).
        let lost = loss(&bm, &home, &east, &north, 1.0);
        assert!((150..=230).contains(&lost), "{lost} pixels");
        // Every collision-free curve round this corner leaves more than CORNER_LOSS_M2: the home
        // robot (which turns on the spot at no cost) takes no shortcut here.
        assert!(corner_shortcut(&bm, &home, &east, &north).is_none());
        let max = (CORNER_LOSS_M2 / (bm.res * bm.res)).floor() as usize;
        assert!(lost > max);
        // The scrubber, whose cusps cost time, keeps the thesis' shortcut: the shortest cut whose
        // curve is free (0.6 m off each lane here), though it leaves 38 pixels of the strips.
        let scrubber = RobotConfig::default();
        let (bm, east, north) = corner(&scrubber);
        let (k1, c, k2) = corner_shortcut(&bm, &scrubber, &east, &north).expect("a shortcut");
        assert_eq!((east.poses.len() - 1 - k1, k2), (24, 24));
        assert!(shortcut_loss_px(&bm, &scrubber, &east, &north, (k1, &c, k2)) > max);
    }
}
