//! Plan document (JSON), metrics, and pictures (SVG and PNG).

use crate::bitmap::{Bitmap, BOUNDARY, CLEANED, OBSTACLE, REACHABLE};
use crate::cells::CellInfo;
use crate::curves::CurveSeg;
use crate::geom::{pose, PoseExt};
use crate::geom::{Point, Pose};
use crate::lanes::{brush_band, LaneKind, LaneShape};
use crate::planner::LinkMethod;
use crate::robot::RobotConfig;
use crate::{Brush, Piece, Plan};
use serde::Serialize;
use std::fmt::Write as _;

/// Largest spacing between consecutive path samples (m).
pub const PATH_STEP: f64 = 0.05;

/// Grid placement in the map frame.
#[derive(Debug, Clone, Serialize)]
pub struct FrameInfo {
    /// What the coordinates mean.
    pub description: String,
    /// Map-frame position of the grid corner of pixel (0, 0).
    pub grid_origin: Point,
    /// Direction of the grid's x axis (rad).
    pub grid_angle: f64,
    /// Pixel size (m).
    pub resolution: f64,
    /// Grid columns.
    pub width_px: usize,
    /// Grid rows.
    pub height_px: usize,
}

/// Lateral extent of a brush, metres to the left of the robot centre (negative = right).
#[derive(Debug, Clone, Serialize)]
pub struct BrushGeometry {
    /// Rightmost swept offset.
    pub lateral_min: f64,
    /// Leftmost swept offset.
    pub lateral_max: f64,
}

/// Robot geometry as written in the plan.
#[derive(Debug, Clone, Serialize)]
pub struct RobotInfo {
    /// The configuration used.
    pub config: RobotConfig,
    /// Footprint corners in the robot frame (forward, left), metres.
    pub footprint: [[f64; 2]; 4],
    /// Strip cleaned by the main brush.
    pub main_brush: BrushGeometry,
    /// Strip cleaned with the side brush out (right-hand side, includes the main brush).
    pub side_brush: BrushGeometry,
}

/// Kind of a path segment.
#[derive(Debug, Clone, Copy, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SegmentKind {
    /// Wall lane.
    WallLane,
    /// Pillar lane.
    PillarLane,
    /// Surface lane.
    SurfaceLane,
    /// Link between lanes.
    Link,
}

/// One segment of the path.
#[derive(Debug, Clone, Serialize)]
pub struct SegmentDoc {
    /// Kind.
    pub kind: SegmentKind,
    /// Brush state (a link: `main` when its forward motions carry the main brush, the path
    /// samples telling which; `side` for a corner turn; `none` when it cleans nothing).
    pub brush: Brush,
    /// Start configuration.
    pub start: Pose,
    /// End configuration.
    pub end: Pose,
    /// Driven length (m).
    pub length: f64,
    /// Cusps inside the segment.
    pub cusps: usize,
    /// Lane geometry, for lanes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shape: Option<LaneShape>,
    /// Surface cell, for surface lanes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cell: Option<usize>,
    /// How the link was planned, for links.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub method: Option<LinkMethod>,
    /// Elementary motions (arcs of the turning radius and straight lines), for links.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub motions: Option<Vec<CurveSeg>>,
    /// Index of the segment's first sample in `path`.
    pub first_sample: usize,
    /// Index of its last sample in `path`.
    pub last_sample: usize,
}

/// Figures of merit of a plan.
#[derive(Debug, Clone, Serialize)]
pub struct Metrics {
    /// Share of the reachable free area swept by a brush (at map resolution).
    pub coverage: f64,
    /// Reachable free area (m²).
    pub reachable_area_m2: f64,
    /// Free area of the whole grid (m²).
    pub free_area_m2: f64,
    /// Reachable area swept (m²).
    pub cleaned_area_m2: f64,
    /// Total path length (m).
    pub path_length_m: f64,
    /// Length of the cleaning lanes (m).
    pub lane_length_m: f64,
    /// Length of the links (m).
    pub link_length_m: f64,
    /// Changes of driving direction over the whole path.
    pub cusps: usize,
    /// Length / speed plus cusp stops (s).
    pub estimated_time_s: f64,
    /// Computation time measured by the caller (s).
    pub computation_time_s: Option<f64>,
    /// Wall lanes in the path.
    pub wall_lanes: usize,
    /// Pillar lanes in the path.
    pub pillar_lanes: usize,
    /// Surface lanes in the path.
    pub surface_lanes: usize,
    /// Lanes left out because no link was found.
    pub dropped_lanes: usize,
    /// Links planned by hybrid A*.
    pub hybrid_a_star_links: usize,
    /// Links along a route through the body's configuration space, where the hybrid A* gave up
    /// (a car-like body only, [`crate::cspace`]).
    pub config_route_links: usize,
    /// Share of reachable BOUNDARY pixels swept by the final path.
    pub boundary_cleaned_share: f64,
    /// Hough peaks examined.
    pub hough_iterations: usize,
    /// Theta bins of the line Hough transform.
    pub hough_theta_bins: usize,
    /// Circles found by the circular Hough transform.
    pub circles_found: usize,
    /// Dominant direction (map frame, degrees modulo 180).
    pub dominant_direction_deg: f64,
    /// What the time limit cut short (empty when the planner finished every stage).
    pub cut: Vec<String>,
    /// Rooms found at doors (the lanes are ordered room by room).
    pub rooms: usize,
    /// Times the path goes from a lane in one room to a lane in another.
    pub room_changes: usize,
    /// Times the sampled path goes from one room into another (through a door).
    pub door_crossings: usize,
    /// What a plan visiting the rooms one by one stays within: `2 × (rooms − 1)`.
    pub door_crossing_bound: usize,
    /// Corners between consecutive wall lanes ([`crate::is_wall_corner`]).
    pub wall_corners: usize,
    /// Cusps of the links at those corners.
    pub wall_corner_cusps: usize,
    /// `wall_corner_cusps / wall_corners` (0 without corners): the C.6 metric.
    pub cusps_per_wall_corner: f64,
    /// Corners cut by the C.6 shortcut (a Dubins curve with the side brush out).
    pub corner_shortcuts: usize,
    /// Inner corners turned by driving into them ([`crate::corner_poke`]).
    pub corner_pokes: usize,
}

/// The JSON plan document.
#[derive(Debug, Clone, Serialize)]
pub struct PlanDocument {
    /// Frame of all coordinates.
    pub frame: FrameInfo,
    /// Robot geometry.
    pub robot: RobotInfo,
    /// Start pose.
    pub start: Pose,
    /// Lane configurations (q_s, q_e) in driving order.
    pub configurations: Vec<[Pose; 2]>,
    /// Segments in driving order.
    pub segments: Vec<SegmentDoc>,
    /// Path samples at most 5 cm apart: [x, y, theta, brush].
    pub path: Vec<(f64, f64, f64, Brush)>,
    /// Surface cells and their sweep directions.
    pub cells: Vec<CellInfo>,
    /// Figures of merit.
    pub metrics: Metrics,
}

fn r4(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}

fn round_pose(p: &Pose) -> Pose {
    pose(r4(p.x), r4(p.y), r4(p.heading))
}

/// The wider of two brush states (no brush, the main brush's strip, the side strip that holds it).
pub fn wider(a: Brush, b: Brush) -> Brush {
    let rank = |x: Brush| match x {
        Brush::None => 0,
        Brush::Main => 1,
        Brush::Side => 2,
    };
    if rank(a) >= rank(b) {
        a
    } else {
        b
    }
}

/// Samples of a piece at most `step` apart, with reverse flags.
pub fn piece_samples(piece: &Piece, step: f64) -> Vec<(Pose, bool)> {
    match piece {
        Piece::Lane(l) => {
            let mut out = vec![(l.poses[0], false)];
            let mut acc = 0.0;
            for w in l.poses.windows(2) {
                let d = w[0].point().dist(&w[1].point());
                if d > step {
                    // Sparse lane poses (coarse maps): interpolate along the chord.
                    if out.last().map(|o| o.0 != w[0]).unwrap_or(true) {
                        out.push((w[0], false));
                    }
                    let n = (d / step).ceil() as usize;
                    let dth = crate::geom::wrap_angle(w[1].heading - w[0].heading);
                    for k in 1..n {
                        let t = k as f64 / n as f64;
                        out.push((
                            pose(
                                w[0].x + t * (w[1].x - w[0].x),
                                w[0].y + t * (w[1].y - w[0].y),
                                crate::geom::wrap_angle(w[0].heading + t * dth),
                            ),
                            false,
                        ));
                    }
                    out.push((w[1], false));
                    acc = 0.0;
                } else if acc + d > step + 1e-9 {
                    // Keep the previous pose so spacing stays under `step`.
                    if out.last().map(|o| o.0 != w[0]).unwrap_or(true) {
                        out.push((w[0], false));
                    }
                    acc = d;
                } else {
                    acc += d;
                }
            }
            let last = *l.poses.last().unwrap_or(&l.poses[0]);
            if out.last().map(|o| o.0 != last).unwrap_or(true) {
                out.push((last, false));
            }
            out
        }
        Piece::Link { from, link, .. } => link.curve.sample(from, step),
    }
}

impl PlanDocument {
    /// Builds the document; `computation_time_s` is measured by the caller.
    pub fn new(plan: &Plan, computation_time_s: Option<f64>) -> Self {
        let bm = &plan.bitmap;
        let robot = &plan.robot;
        let mut segments = Vec::new();
        let mut path: Vec<(f64, f64, f64, Brush)> = Vec::new();
        let mut configurations = Vec::new();
        let mut dirs: Vec<bool> = Vec::new();
        let (mut lane_len, mut link_len) = (0.0, 0.0);
        let (mut n_wall, mut n_pillar, mut n_surf, mut n_astar) = (0, 0, 0, 0);
        let mut n_route = 0;
        for piece in &plan.pieces {
            let samples = piece_samples(piece, PATH_STEP);
            // A link's forward motions carry the main brush (`RobotConfig::link_brush`).
            let flags = match piece {
                Piece::Link {
                    side_brush: false, ..
                } if robot.link_brush => Some(crate::forward_brush(&samples)),
                _ => None,
            };
            let brush = match &flags {
                Some(f) if f.iter().any(|&b| b) => Brush::Main,
                _ => Plan::brush_of(piece),
            };
            let first = if path.is_empty() { 0 } else { path.len() - 1 };
            for (k, (q, rev)) in samples.iter().enumerate() {
                let brush = match &flags {
                    Some(f) if !f[k] => Brush::None,
                    _ => brush,
                };
                if k == 0 && !path.is_empty() {
                    // Shared joint with the previous piece: keep one sample, with the wider of
                    // the two pieces' brushes there. A step is swept with the narrower brush of
                    // its two ends (the checker's rule), so each step beside the joint is swept
                    // with its own piece's brush: before, the joint took the next piece's, and a
                    // lane followed by a link starting in reverse lost its last step (on home
                    // floor 19, 0.5 % of the floor the checker found missed and the planner swept).
                    let last = path.len() - 1;
                    let joint = wider(path[last].3, brush);
                    path[last] = (r4(q.x), r4(q.y), r4(q.heading), joint);
                } else {
                    path.push((r4(q.x), r4(q.y), r4(q.heading), brush));
                }
                if k > 0 {
                    dirs.push(*rev);
                }
            }
            let last = path.len() - 1;
            let doc = match piece {
                Piece::Lane(l) => {
                    let len = l.length();
                    lane_len += len;
                    configurations.push([round_pose(&l.start()), round_pose(&l.end())]);
                    let kind = match l.kind {
                        LaneKind::Wall => {
                            n_wall += 1;
                            SegmentKind::WallLane
                        }
                        LaneKind::Pillar => {
                            n_pillar += 1;
                            SegmentKind::PillarLane
                        }
                        LaneKind::Surface => {
                            n_surf += 1;
                            SegmentKind::SurfaceLane
                        }
                    };
                    SegmentDoc {
                        kind,
                        brush,
                        start: round_pose(&l.start()),
                        end: round_pose(&l.end()),
                        length: r4(len),
                        cusps: 0,
                        shape: Some(l.shape),
                        cell: l.cell,
                        method: None,
                        motions: None,
                        first_sample: first,
                        last_sample: last,
                    }
                }
                Piece::Link { from, link, .. } => {
                    let len = link.curve.length();
                    link_len += len;
                    match link.method {
                        LinkMethod::HybridAStar => n_astar += 1,
                        LinkMethod::ConfigRoute => n_route += 1,
                        _ => {}
                    }
                    SegmentDoc {
                        kind: SegmentKind::Link,
                        brush,
                        start: round_pose(from),
                        end: round_pose(&link.curve.end(from)),
                        length: r4(len),
                        cusps: link.curve.cusps(),
                        shape: None,
                        cell: None,
                        method: Some(link.method),
                        motions: Some(link.curve.segs.clone()),
                        first_sample: first,
                        last_sample: last,
                    }
                }
            };
            segments.push(doc);
        }
        let cusps = dirs.windows(2).filter(|w| w[0] != w[1]).count();
        let (mut wall_corners, mut wall_corner_cusps, mut corner_shortcuts) = (0, 0, 0);
        let mut corner_pokes = 0;
        let mut last_lane: Option<&crate::lanes::Lane> = None;
        let mut cusps_since = 0;
        for piece in &plan.pieces {
            match piece {
                Piece::Lane(l) => {
                    if last_lane.is_some_and(|p| crate::is_wall_corner(p, l, robot)) {
                        wall_corners += 1;
                        wall_corner_cusps += cusps_since;
                    }
                    last_lane = Some(l);
                    cusps_since = 0;
                }
                Piece::Link { link, .. } => {
                    cusps_since += link.curve.cusps();
                    match link.method {
                        LinkMethod::CornerShortcut => corner_shortcuts += 1,
                        LinkMethod::CornerPoke => corner_pokes += 1,
                        _ => {}
                    }
                }
            }
        }
        let px = bm.res * bm.res;
        let reach = bm.count(REACHABLE);
        let cleaned = bm.count(REACHABLE | CLEANED);
        let free = bm.labels().iter().filter(|&&l| l & OBSTACLE == 0).count();
        let total_len = lane_len + link_len;
        let metrics = Metrics {
            coverage: if reach > 0 {
                cleaned as f64 / reach as f64
            } else {
                0.0
            },
            reachable_area_m2: reach as f64 * px,
            free_area_m2: free as f64 * px,
            cleaned_area_m2: cleaned as f64 * px,
            path_length_m: total_len,
            lane_length_m: lane_len,
            link_length_m: link_len,
            cusps,
            estimated_time_s: total_len / robot.speed + cusps as f64 * robot.effective_cusp_time(),
            computation_time_s,
            wall_lanes: n_wall,
            pillar_lanes: n_pillar,
            surface_lanes: n_surf,
            dropped_lanes: plan.dropped_lanes,
            hybrid_a_star_links: n_astar,
            config_route_links: n_route,
            boundary_cleaned_share: {
                let all = bm.count(BOUNDARY | REACHABLE);
                if all > 0 {
                    bm.count(BOUNDARY | REACHABLE | CLEANED) as f64 / all as f64
                } else {
                    0.0
                }
            },
            hough_iterations: plan.wall_stats.hough_iterations,
            hough_theta_bins: plan.wall_stats.theta_bins,
            circles_found: plan.wall_stats.circles_found,
            dominant_direction_deg: plan.dominant_direction.to_degrees(),
            cut: plan.cut.clone(),
            rooms: plan.rooms,
            room_changes: plan.piece_rooms.windows(2).filter(|w| w[0] != w[1]).count(),
            door_crossings: plan.door_crossings,
            door_crossing_bound: crate::rooms::door_crossing_bound(plan.rooms),
            wall_corners,
            wall_corner_cusps,
            cusps_per_wall_corner: if wall_corners > 0 {
                wall_corner_cusps as f64 / wall_corners as f64
            } else {
                0.0
            },
            corner_shortcuts,
            corner_pokes,
        };
        let side = brush_band(Some(LaneKind::Wall), robot, 0.0).unwrap_or((0.0, 0.0));
        let main = brush_band(Some(LaneKind::Surface), robot, 0.0).unwrap_or((0.0, 0.0));
        let (hl, hw) = (robot.length / 2.0, robot.width / 2.0);
        PlanDocument {
            frame: FrameInfo {
                description: "map frame, metres and radians; for image input the grid origin is the image's bottom-left corner (a ROS map's origin), y up".into(),
                grid_origin: bm.origin,
                grid_angle: bm.angle,
                resolution: bm.res,
                width_px: bm.width,
                height_px: bm.height,
            },
            robot: RobotInfo {
                config: robot.clone(),
                footprint: [[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]],
                main_brush: BrushGeometry { lateral_min: main.0, lateral_max: main.1 },
                side_brush: BrushGeometry { lateral_min: side.0, lateral_max: side.1 },
            },
            start: round_pose(&plan.start),
            configurations,
            segments,
            path,
            cells: plan.cells.clone(),
            metrics,
        }
    }
}

fn label_color(bm: &Bitmap, i: usize, j: usize) -> [u8; 3] {
    let l = bm.label(i, j);
    if l & OBSTACLE != 0 {
        return [170, 30, 30];
    }
    if l & BOUNDARY != 0 {
        return if l & CLEANED != 0 {
            [110, 140, 255]
        } else {
            [30, 50, 200]
        };
    }
    if l & REACHABLE == 0 {
        return [205, 205, 205];
    }
    // Green whose intensity follows the Manhattan distance to obstacles (figure C-2).
    let d = bm.manhattan.get(bm.idx(i, j)).copied().unwrap_or(0) as f64;
    let t = (d / 40.0).min(1.0);
    if l & CLEANED != 0 {
        [
            (200.0 - 120.0 * t) as u8,
            (250.0 - 60.0 * t) as u8,
            (200.0 - 120.0 * t) as u8,
        ]
    } else {
        [255, 165, 40]
    }
}

/// Label picture in the grid frame (row 0 at the top), one pixel per grid pixel.
pub fn label_image(bm: &Bitmap) -> image::RgbImage {
    let mut img = image::RgbImage::new(bm.width as u32, bm.height as u32);
    for j in 0..bm.height {
        for i in 0..bm.width {
            img.put_pixel(
                i as u32,
                (bm.height - 1 - j) as u32,
                image::Rgb(label_color(bm, i, j)),
            );
        }
    }
    img
}

/// Label picture with the path drawn over it (walls blue, surface dark green, links grey).
pub fn plan_image(plan: &Plan) -> image::RgbImage {
    let bm = &plan.bitmap;
    let mut img = label_image(bm);
    for piece in &plan.pieces {
        let color = match Plan::brush_of(piece) {
            Brush::Side => [0, 0, 140],
            Brush::Main => [0, 90, 0],
            Brush::None => [90, 90, 90],
        };
        for (q, _) in piece_samples(piece, bm.res / 2.0) {
            if let Some((i, j)) = bm.world_to_pixel(&q.point()) {
                img.put_pixel(i as u32, (bm.height - 1 - j) as u32, image::Rgb(color));
            }
        }
    }
    img
}

/// Encodes an image as PNG bytes.
pub fn png_bytes(img: &image::RgbImage) -> Vec<u8> {
    let mut buf = std::io::Cursor::new(Vec::new());
    // Writing to memory cannot fail for a well-formed RGB image.
    if img.write_to(&mut buf, image::ImageFormat::Png).is_err() {
        return Vec::new();
    }
    buf.into_inner()
}

fn base64(data: &[u8]) -> String {
    const T: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(data.len().div_ceil(3) * 4);
    for c in data.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = ((b[0] as u32) << 16) | ((b[1] as u32) << 8) | b[2] as u32;
        s.push(T[(n >> 18) as usize & 63] as char);
        s.push(T[(n >> 12) as usize & 63] as char);
        s.push(if c.len() > 1 {
            T[(n >> 6) as usize & 63] as char
        } else {
            '='
        });
        s.push(if c.len() > 2 {
            T[n as usize & 63] as char
        } else {
            '='
        });
    }
    s
}

/// SVG picture in the map frame: labels (embedded PNG), lanes and links.
pub fn plan_svg(plan: &Plan) -> String {
    let bm = &plan.bitmap;
    let corners = bm.corners();
    let minx = corners.iter().map(|p| p.x).fold(f64::MAX, f64::min);
    let maxx = corners.iter().map(|p| p.x).fold(f64::MIN, f64::max);
    let miny = corners.iter().map(|p| p.y).fold(f64::MAX, f64::min);
    let maxy = corners.iter().map(|p| p.y).fold(f64::MIN, f64::max);
    let (w, h) = (maxx - minx, maxy - miny);
    let scale = (1600.0 / w.max(h)).max(1.0);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{:.0}" height="{:.0}" viewBox="{minx:.3} {:.3} {w:.3} {h:.3}">"#,
        w * scale,
        h * scale,
        -maxy
    );
    let _ = writeln!(s, r#"<g transform="scale(1,-1)">"#);
    let png = png_bytes(&label_image(bm));
    let (gw, gh) = (bm.width as f64 * bm.res, bm.height as f64 * bm.res);
    let _ = writeln!(
        s,
        r#"<g transform="translate({:.4},{:.4}) rotate({:.6})"><image x="0" y="0" width="{gw:.4}" height="{gh:.4}" transform="translate(0,{gh:.4}) scale(1,-1)" preserveAspectRatio="none" style="image-rendering:pixelated" href="data:image/png;base64,{}"/></g>"#,
        bm.origin.x,
        bm.origin.y,
        bm.angle.to_degrees(),
        base64(&png)
    );
    let stroke = |brush: Brush| match brush {
        Brush::Side => ("#1030c0", 0.06, ""),
        Brush::Main => ("#1a7a1a", 0.04, ""),
        Brush::None => ("#505050", 0.03, r#" stroke-dasharray="0.15,0.1""#),
    };
    for piece in &plan.pieces {
        let (color, width, dash) = stroke(Plan::brush_of(piece));
        let pts: Vec<Pose> = match piece {
            Piece::Lane(l) if l.shape == LaneShape::Line => vec![l.start(), l.end()],
            _ => piece_samples(piece, 0.1).into_iter().map(|q| q.0).collect(),
        };
        let mut d = String::new();
        for (k, q) in pts.iter().enumerate() {
            let _ = write!(
                d,
                "{}{:.3},{:.3}",
                if k == 0 { "M" } else { " L" },
                q.x,
                q.y
            );
        }
        let _ = writeln!(
            s,
            r#"<path d="{d}" fill="none" stroke="{color}" stroke-width="{width}"{dash}/>"#
        );
    }
    let st = plan.start;
    let tip = st.local_to_world(0.6, 0.0);
    let _ = writeln!(
        s,
        r#"<circle cx="{:.3}" cy="{:.3}" r="0.25" fill="gold" stroke="black" stroke-width="0.04"/><path d="M{:.3},{:.3} L{:.3},{:.3}" stroke="black" stroke-width="0.06"/>"#,
        st.x, st.y, st.x, st.y, tip.x, tip.y
    );
    let _ = writeln!(s, "</g>\n</svg>");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_known_values() {
        assert_eq!(base64(b"Man"), "TWFu");
        assert_eq!(base64(b"Ma"), "TWE=");
        assert_eq!(base64(b"M"), "TQ==");
    }
}
