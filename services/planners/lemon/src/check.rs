//! An independent checker of plans: `lemon check plan.json --map ...`.
//!
//! It reads the plan document as JSON (the sampled `path`, the robot's geometry and `start`) and the
//! map again, and shares none of the planner's coverage code: its own grid (axis-aligned for point
//! clouds), its own distance transform (a two-pass chamfer, not the planner's exact Euclidean one),
//! its own reachability (the floor under the brushes of the body's collision-free poses — pixel
//! centres at 32 headings — joined to the start's pose), its own painting of the brush strips between
//! consecutive samples (pixel centres inside the strip's quadrilateral) and its own collision test
//! (a pixel that is not floor whose centre lies inside the body rectangle at a sample).
//!
//! What it counts as reachable is a property of the map and the robot, not of the plan, so a planner
//! that leaves floor out cannot lower the denominator.

use serde::Serialize;
use serde_json::Value;

use crate::error::{LemonError, Result};
use crate::geom::Point;
use crate::MapSource;

/// The map as the checker sees it: floor or not, row 0 at the bottom.
#[derive(Debug, Clone)]
pub struct CheckGrid {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Metres per pixel.
    pub res: f64,
    /// Map-frame position of the corner of pixel (0, 0).
    pub origin: Point,
    /// Rotation of the grid's x axis in the map frame (rad).
    pub yaw: f64,
    /// `true` = floor.
    pub free: Vec<bool>,
}

impl CheckGrid {
    /// Builds the grid from a map source (point clouds: an axis-aligned grid with a two-pixel
    /// margin, a pixel holding a point is not floor; images: as given, origin and yaw applied).
    pub fn from_source(source: &MapSource) -> Result<CheckGrid> {
        match source {
            MapSource::Occupancy {
                rows,
                scale,
                origin,
                yaw,
            } => {
                let height = rows.len();
                let width = rows.first().map_or(0, Vec::len);
                if width == 0 || height == 0 {
                    return Err(LemonError::EmptyMap("the image has no pixel".into()));
                }
                let mut free = vec![false; width * height];
                for (r, row) in rows.iter().enumerate() {
                    let j = height - 1 - r;
                    for (i, &blocked) in row.iter().enumerate().take(width) {
                        free[j * width + i] = !blocked;
                    }
                }
                let mut g = CheckGrid {
                    width,
                    height,
                    res: *scale,
                    origin: *origin,
                    yaw: *yaw,
                    free,
                };
                g.close_border();
                Ok(g)
            }
            MapSource::Points { points, resolution } => {
                let res = *resolution;
                if points.is_empty() || !(res.is_finite() && res > 0.0) {
                    return Err(LemonError::EmptyMap("no obstacle point".into()));
                }
                let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
                for p in points {
                    x0 = x0.min(p.x);
                    y0 = y0.min(p.y);
                    x1 = x1.max(p.x);
                    y1 = y1.max(p.y);
                }
                let origin = Point::new(x0 - 2.0 * res, y0 - 2.0 * res);
                let width = ((x1 - x0) / res).ceil() as usize + 5;
                let height = ((y1 - y0) / res).ceil() as usize + 5;
                if width.saturating_mul(height) > crate::bitmap::MAX_PIXELS {
                    return Err(LemonError::MapTooLarge {
                        width,
                        height,
                        limit: crate::bitmap::MAX_PIXELS,
                    });
                }
                let mut g = CheckGrid {
                    width,
                    height,
                    res,
                    origin,
                    yaw: 0.0,
                    free: vec![true; width * height],
                };
                for p in points {
                    if let Some(k) = g.pixel_of(p.x, p.y) {
                        g.free[k] = false;
                    }
                }
                g.close_border();
                Ok(g)
            }
        }
    }

    fn close_border(&mut self) {
        let (w, h) = (self.width, self.height);
        for i in 0..w {
            self.free[i] = false;
            self.free[(h - 1) * w + i] = false;
        }
        for j in 0..h {
            self.free[j * w] = false;
            self.free[j * w + w - 1] = false;
        }
    }

    /// Grid coordinates (pixels, continuous) of a map-frame point.
    fn local(&self, x: f64, y: f64) -> (f64, f64) {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (x - self.origin.x, y - self.origin.y);
        ((c * dx + s * dy) / self.res, (-s * dx + c * dy) / self.res)
    }

    fn pixel_of(&self, x: f64, y: f64) -> Option<usize> {
        let (u, v) = self.local(x, y);
        if u < 0.0 || v < 0.0 {
            return None;
        }
        let (i, j) = (u as usize, v as usize);
        (i < self.width && j < self.height).then(|| j * self.width + i)
    }
}

/// What the checker found.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CheckReport {
    /// Swept reachable pixels / reachable pixels.
    pub coverage: f64,
    /// Reachable floor (m²), from the map, the robot and the start.
    pub reachable_area_m2: f64,
    /// Reachable floor swept by a brush along the path (m²).
    pub cleaned_area_m2: f64,
    /// Path samples read.
    pub samples: usize,
    /// Samples where the body covers a pixel centre that is not floor.
    pub collision_samples: usize,
    /// Indices in `path` of the first (at most 20) of those samples.
    pub first_collisions: Vec<usize>,
    /// Largest gap between consecutive samples (m).
    pub max_sample_gap_m: f64,
}

struct Geometry {
    half_length: f64,
    half_width: f64,
    main: (f64, f64),
    side: (f64, f64),
}

fn num(v: &Value, what: &str) -> Result<f64> {
    v.as_f64()
        .filter(|x| x.is_finite())
        .ok_or_else(|| LemonError::MapFile {
            field: what.to_string(),
            reason: "must be a finite number in the plan document".into(),
        })
}

fn geometry(doc: &Value) -> Result<Geometry> {
    let r = &doc["robot"];
    let width = num(&r["config"]["width"], "robot.config.width")?;
    let length = num(&r["config"]["length"], "robot.config.length")?;
    let band = |b: &Value, what: &str| -> Result<(f64, f64)> {
        Ok((num(&b["lateral_min"], what)?, num(&b["lateral_max"], what)?))
    };
    Ok(Geometry {
        half_length: length / 2.0,
        half_width: width / 2.0,
        main: band(&r["main_brush"], "robot.main_brush")?,
        side: band(&r["side_brush"], "robot.side_brush")?,
    })
}

/// Pixel distances to the nearest source (two-pass chamfer, weights 1 and √2), through pixels
/// where `pass` holds (others are never entered).
fn chamfer(grid: &CheckGrid, sources: &[bool], pass: &[bool]) -> Vec<f32> {
    let (w, h) = (grid.width, grid.height);
    let mut d: Vec<f32> = sources
        .iter()
        .map(|&s| if s { 0.0 } else { f32::INFINITY })
        .collect();
    let diag = std::f32::consts::SQRT_2;
    for _ in 0..2 {
        for j in 0..h {
            for i in 0..w {
                let k = j * w + i;
                if !pass[k] && !sources[k] {
                    continue;
                }
                let mut best = d[k];
                if i > 0 {
                    best = best.min(d[k - 1] + 1.0);
                }
                if j > 0 {
                    best = best.min(d[k - w] + 1.0);
                    if i > 0 {
                        best = best.min(d[k - w - 1] + diag);
                    }
                    if i + 1 < w {
                        best = best.min(d[k - w + 1] + diag);
                    }
                }
                d[k] = best;
            }
        }
        for j in (0..h).rev() {
            for i in (0..w).rev() {
                let k = j * w + i;
                if !pass[k] && !sources[k] {
                    continue;
                }
                let mut best = d[k];
                if i + 1 < w {
                    best = best.min(d[k + 1] + 1.0);
                }
                if j + 1 < h {
                    best = best.min(d[k + w] + 1.0);
                    if i + 1 < w {
                        best = best.min(d[k + w + 1] + diag);
                    }
                    if i > 0 {
                        best = best.min(d[k + w - 1] + diag);
                    }
                }
                d[k] = best;
            }
        }
    }
    d
}

/// Headings of the body tried in [0, π), every 5.625° (the rectangle is the same after a half turn;
/// the brushes are not, so they are tried over the full turn).
const HEADINGS: usize = 32;

/// The body's footprint at each of the [`HEADINGS`], centred on a pixel centre, as rows of pixel
/// offsets: `(row offset, first column offset, last column offset)` (a convex shape meets a row in
/// one span). A pixel is in it when its centre lies strictly inside the rectangle grown by half a
/// pixel on every side, that is (exactly along the grid's axes, nearly at other headings) when the
/// body overlaps the pixel's square: the body may not overlap a cell that is not floor.
fn footprints(grid: &CheckGrid, g: &Geometry) -> Vec<Vec<(i64, i64, i64)>> {
    let (hl, hw) = (
        g.half_length / grid.res + 0.5,
        g.half_width / grid.res + 0.5,
    );
    let r = hl.hypot(hw).ceil() as i64 + 1;
    (0..HEADINGS)
        .map(|k| {
            let (s, c) = (k as f64 * std::f64::consts::PI / HEADINGS as f64).sin_cos();
            let mut rows = Vec::new();
            for dj in -r..=r {
                let inside: Vec<i64> = (-r..=r)
                    .filter(|&di| {
                        let (du, dv) = (di as f64, dj as f64);
                        let (f, l) = (c * du + s * dv, -s * du + c * dv);
                        f.abs() < hl && l.abs() < hw
                    })
                    .collect();
                if let (Some(&a), Some(&b)) = (inside.first(), inside.last()) {
                    rows.push((dj, a, b));
                }
            }
            rows
        })
        .collect()
}

/// For each pixel, the headings (bit `k` = `k · π / HEADINGS` from the grid's x axis) at which the
/// body centred on the pixel centre overlaps no cell that is not floor ([`footprints`]) and stays
/// on the grid.
fn free_headings(grid: &CheckGrid, g: &Geometry) -> Vec<u32> {
    let (w, h) = (grid.width, grid.height);
    let n = w * h;
    let blocked: Vec<bool> = grid.free.iter().map(|f| !f).collect();
    let clearance = chamfer(grid, &blocked, &vec![true; n]);
    // Blocked pixels before each column of each row, to test a row span at once.
    let mut before = vec![0u32; (w + 1) * h];
    for j in 0..h {
        for i in 0..w {
            before[j * (w + 1) + i + 1] = before[j * (w + 1) + i] + u32::from(blocked[j * w + i]);
        }
    }
    let shapes = footprints(grid, g);
    let all = u32::MAX >> (32 - HEADINGS);
    // A chamfer distance is at least the Euclidean one and at most 1.0824 times it: a blocked
    // centre nearer than the half width is inside the body at any heading, and none is inside it
    // at any heading when all are farther than the half diagonal.
    let inner = (g.half_width / grid.res + 0.5) as f32;
    let outer = ((g.half_length / grid.res + 0.5).hypot(g.half_width / grid.res + 0.5) * 1.0824
        + 1e-3) as f32;
    (0..n)
        .map(|k| {
            if blocked[k] || clearance[k] < inner {
                return 0;
            }
            if clearance[k] >= outer {
                return all;
            }
            let (i, j) = ((k % w) as i64, (k / w) as i64);
            let mut mask = 0;
            for (bit, rows) in shapes.iter().enumerate() {
                let clear = rows.iter().all(|&(dj, a, b)| {
                    let (jj, ia, ib) = (j + dj, i + a, i + b);
                    if jj < 0 || jj >= h as i64 || ia < 0 || ib >= w as i64 {
                        return false;
                    }
                    let row = jj as usize * (w + 1);
                    before[row + ib as usize + 1] == before[row + ia as usize]
                });
                if clear {
                    mask |= 1 << bit;
                }
            }
            mask
        })
        .collect()
}

/// The headings of `mask` joined to those of `seed` through neighbouring free headings (the
/// heading after the last is the first, a half turn later).
fn heading_closure(seed: u32, mask: u32) -> u32 {
    let all = u32::MAX >> (32 - HEADINGS);
    let mut x = seed & mask;
    loop {
        let next = ((x << 1) | (x >> (HEADINGS - 1)) | (x >> 1) | (x << (HEADINGS - 1))) & all;
        let grown = x | (next & mask);
        if grown == x {
            return x;
        }
        x = grown;
    }
}

/// The reachable floor: pixels under a brush of a collision-free pose of the body that is joined
/// to the start's pose through collision-free poses.
///
/// Poses are the pixel centres at [`HEADINGS`] headings; two are joined when they share a heading
/// and their pixels are 8-neighbours, or share a pixel and their headings are neighbours. Turning
/// radius and cusps do not enter: a car that can reverse (and a differential robot) can go from
/// any pose to any other of the same connected region of collision-free poses, so the region is
/// what the robot can reach. A pixel is reachable floor when its centre is under the brushes'
/// lateral span (the union of the main and side brush strips, across the body at mid-length) of
/// a reached pose, the pose's centre rounded to a pixel centre.
fn reachable(grid: &CheckGrid, g: &Geometry, start: (f64, f64, Option<f64>)) -> Result<Vec<bool>> {
    let (w, h) = (grid.width, grid.height);
    let n = w * h;
    let free = free_headings(grid, g);
    // The seed: the pixel nearest the start (within half a metre) where the body fits at some
    // heading, at the fitting heading nearest the start's.
    let (su, sv) = grid.local(start.0, start.1);
    let r = (0.5 / grid.res).ceil() as i64;
    let mut seed = None;
    let mut best = f64::MAX;
    for dj in -r..=r {
        for di in -r..=r {
            let (i, j) = (su.floor() as i64 + di, sv.floor() as i64 + dj);
            if i < 0 || j < 0 || i >= w as i64 || j >= h as i64 {
                continue;
            }
            let k = j as usize * w + i as usize;
            let d = (di * di + dj * dj) as f64;
            if free[k] != 0 && d < best {
                best = d;
                seed = Some(k);
            }
        }
    }
    let seed = seed
        .ok_or_else(|| LemonError::EmptyMap("no room for the robot at the plan's start".into()))?;
    let step = std::f64::consts::PI / HEADINGS as f64;
    let wanted = start.2.map_or(0, |t| {
        ((t - grid.yaw).rem_euclid(std::f64::consts::PI) / step).round() as usize % HEADINGS
    });
    let bit = (0..HEADINGS)
        .map(|d| [(wanted + d) % HEADINGS, (wanted + HEADINGS - d) % HEADINGS])
        .flat_map(|b| b.into_iter())
        .find(|&b| free[seed] & (1 << b) != 0)
        .expect("a pixel with a free heading");
    let mut reached = vec![0u32; n];
    reached[seed] = heading_closure(1 << bit, free[seed]);
    let mut stack = vec![seed];
    while let Some(k) = stack.pop() {
        let (i, j) = ((k % w) as i64, (k / w) as i64);
        let mask = reached[k];
        for (di, dj) in [
            (1, 0),
            (-1, 0),
            (0, 1),
            (0, -1),
            (1, 1),
            (1, -1),
            (-1, 1),
            (-1, -1),
        ] {
            let (a, b) = (i + di, j + dj);
            if a < 0 || b < 0 || a >= w as i64 || b >= h as i64 {
                continue;
            }
            let m = b as usize * w + a as usize;
            let new = mask & free[m] & !reached[m];
            if new != 0 {
                reached[m] = heading_closure(reached[m] | new, free[m]);
                stack.push(m);
            }
        }
    }
    drop(free);
    // Brush span across the body, in pixels (left of the heading positive, as painted).
    let lo = g.main.0.min(g.side.0) / grid.res;
    let hi = g.main.1.max(g.side.1) / grid.res;
    let centres: Vec<bool> = reached.iter().map(|&m| m != 0).collect();
    let near = chamfer(grid, &centres, &grid.free);
    let span = lo.abs().max(hi.abs()) as f32 + 1.5;
    let lateral: Vec<f64> = {
        let steps = ((hi - lo) / 0.5).ceil().max(1.0) as usize;
        (0..=steps)
            .map(|s| lo + (hi - lo) * s as f64 / steps as f64)
            .collect()
    };
    let directions: Vec<(f64, f64)> = (0..2 * HEADINGS)
        .map(|k| (k as f64 * step).sin_cos())
        .collect();
    Ok((0..n)
        .map(|k| {
            if !grid.free[k] || near[k] > span {
                return false;
            }
            if centres[k] && lo <= 0.0 && hi >= 0.0 {
                return true;
            }
            let (x, y) = ((k % w) as f64 + 0.5, (k / w) as f64 + 0.5);
            directions.iter().enumerate().any(|(d, &(s, c))| {
                let bit = 1 << (d % HEADINGS);
                lateral.iter().any(|&l| {
                    // The pose whose brush at lateral offset `l` is over this pixel's centre.
                    let (u, v) = (x + s * l, y - c * l);
                    if u < 0.0 || v < 0.0 || u >= w as f64 || v >= h as f64 {
                        return false;
                    }
                    reached[v as usize * w + u as usize] & bit != 0
                })
            })
        })
        .collect())
}

/// Marks the pixels whose centre lies in the convex quadrilateral `q` (map frame).
fn paint(grid: &CheckGrid, painted: &mut [bool], q: [(f64, f64); 4]) {
    let l: Vec<(f64, f64)> = q.iter().map(|p| grid.local(p.0, p.1)).collect();
    let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in &l {
        u0 = u0.min(p.0);
        v0 = v0.min(p.1);
        u1 = u1.max(p.0);
        v1 = v1.max(p.1);
    }
    let i0 = (u0.floor().max(0.0)) as usize;
    let j0 = (v0.floor().max(0.0)) as usize;
    let i1 = (u1.ceil().max(0.0) as usize).min(grid.width);
    let j1 = (v1.ceil().max(0.0) as usize).min(grid.height);
    // Area sign, so the quadrilateral may come in either orientation.
    let area: f64 = (0..4)
        .map(|a| {
            let (p, r) = (l[a], l[(a + 1) % 4]);
            p.0 * r.1 - r.0 * p.1
        })
        .sum();
    if area.abs() < 1e-12 {
        return;
    }
    for j in j0..j1 {
        for i in i0..i1 {
            let (x, y) = (i as f64 + 0.5, j as f64 + 0.5);
            let inside = (0..4).all(|a| {
                let (p, r) = (l[a], l[(a + 1) % 4]);
                let cross = (r.0 - p.0) * (y - p.1) - (r.1 - p.1) * (x - p.0);
                cross * area.signum() >= -1e-9
            });
            if inside {
                painted[j * grid.width + i] = true;
            }
        }
    }
}

fn body_hits(grid: &CheckGrid, g: &Geometry, x: f64, y: f64, t: f64) -> bool {
    let (s, c) = t.sin_cos();
    let (hl, hw) = (g.half_length, g.half_width);
    let corners = [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)]
        .map(|(f, l)| grid.local(x + c * f - s * l, y + s * f + c * l));
    let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in &corners {
        u0 = u0.min(p.0);
        v0 = v0.min(p.1);
        u1 = u1.max(p.0);
        v1 = v1.max(p.1);
    }
    if u0 < 0.0 || v0 < 0.0 || u1 > grid.width as f64 || v1 > grid.height as f64 {
        return true;
    }
    let (cu, cv) = grid.local(x, y);
    let rel = t - grid.yaw;
    let (rs, rc) = rel.sin_cos();
    let (hlp, hwp) = (hl / grid.res, hw / grid.res);
    for j in (v0.floor() as usize)..(v1.ceil() as usize).min(grid.height) {
        for i in (u0.floor() as usize)..(u1.ceil() as usize).min(grid.width) {
            if grid.free[j * grid.width + i] {
                continue;
            }
            let (du, dv) = (i as f64 + 0.5 - cu, j as f64 + 0.5 - cv);
            let (f, l) = (rc * du + rs * dv, -rs * du + rc * dv);
            if f.abs() < hlp && l.abs() < hwp {
                return true;
            }
        }
    }
    false
}

/// Checks a plan document against the map.
pub fn check_plan(doc: &Value, grid: &CheckGrid) -> Result<CheckReport> {
    check_plan_pixels(doc, grid).map(|(r, _)| r)
}

/// What the checker decided for each pixel of the grid (row 0 at the bottom).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PixelVerdict {
    /// Not floor.
    Blocked,
    /// Floor the robot cannot reach.
    Unreachable,
    /// Reachable floor no brush swept.
    Missed,
    /// Reachable floor swept.
    Cleaned,
}

/// As [`check_plan`], with the verdict of every pixel (for a picture of what was missed).
pub fn check_plan_pixels(
    doc: &Value,
    grid: &CheckGrid,
) -> Result<(CheckReport, Vec<PixelVerdict>)> {
    let g = geometry(doc)?;
    let path = doc["path"].as_array().ok_or_else(|| LemonError::MapFile {
        field: "path".into(),
        reason: "must be an array of [x, y, theta, brush] samples".into(),
    })?;
    let mut samples = Vec::with_capacity(path.len());
    for (k, s) in path.iter().enumerate() {
        let what = format!("path[{k}]");
        let brush = match s[3].as_str() {
            Some("side") => BrushText::Side,
            Some("main") => BrushText::Main,
            Some("none") => BrushText::None,
            _ => {
                return Err(LemonError::MapFile {
                    field: what,
                    reason: "brush must be side, main or none".into(),
                })
            }
        };
        samples.push((
            num(&s[0], &what)?,
            num(&s[1], &what)?,
            num(&s[2], &what)?,
            brush,
        ));
    }
    let start = start_of(&doc["start"])?;
    judge(grid, &g, start, &samples)
}

/// The fields of a plan document that the checker reads, parsed from its text without a JSON
/// tree of the whole path (a tree node per number of every sample: 175 MB for the home robot's
/// 58 km path on the 200 m × 80 m map, against 48 bytes a sample here).
#[derive(serde::Deserialize)]
struct DocText {
    robot: Value,
    start: Value,
    path: Vec<(f64, f64, f64, BrushText)>,
}

#[derive(serde::Deserialize, Clone, Copy)]
#[serde(rename_all = "snake_case")]
enum BrushText {
    Side,
    Main,
    None,
}

/// As [`check_plan`], from the document's JSON text (dropped once parsed): the same verdicts,
/// with less memory for a long path. A document that does not parse is refused with serde's message (naming the line and
/// column); a non-finite number cannot be written in JSON.
pub fn check_plan_text(text: String, grid: &CheckGrid) -> Result<CheckReport> {
    let doc: DocText = serde_json::from_str(&text).map_err(|e| LemonError::MapFile {
        field: "plan document".into(),
        reason: e.to_string(),
    })?;
    drop(text);
    let g = geometry(&serde_json::json!({ "robot": doc.robot }))?;
    let start = start_of(&doc.start)?;
    judge(grid, &g, start, &doc.path).map(|(r, _)| r)
}

/// The plan's start: x, y and, when the document gives it, the heading.
fn start_of(start: &Value) -> Result<(f64, f64, Option<f64>)> {
    let heading = match &start["heading"] {
        Value::Null => None,
        t => Some(num(t, "start.heading")?),
    };
    Ok((
        num(&start["x"], "start.x")?,
        num(&start["y"], "start.y")?,
        heading,
    ))
}

/// One path sample: x, y, heading, brush.
type Sample = (f64, f64, f64, BrushText);

/// The verdicts of a path of `samples` from `start` for a robot of geometry `g`.
fn judge(
    grid: &CheckGrid,
    g: &Geometry,
    start: (f64, f64, Option<f64>),
    samples: &[Sample],
) -> Result<(CheckReport, Vec<PixelVerdict>)> {
    // The body's footprints and the brushes' span are walked pixel by pixel: a body or a brush
    // larger than the map (a hostile or broken document) is refused instead of walked for hours.
    let diagonal = (grid.width as f64).hypot(grid.height as f64) * grid.res;
    let size = |value: f64, field: &str, positive: bool| -> Result<()> {
        if (positive && value <= 0.0) || value.abs() > diagonal {
            return Err(LemonError::MapFile {
                field: field.to_string(),
                reason: format!(
                    "{value} m: must be {}at most the map's diagonal ({diagonal:.1} m)",
                    if positive { "positive and " } else { "" }
                ),
            });
        }
        Ok(())
    };
    size(2.0 * g.half_width, "robot.config.width", true)?;
    size(2.0 * g.half_length, "robot.config.length", true)?;
    for (b, field) in [(g.main, "robot.main_brush"), (g.side, "robot.side_brush")] {
        size(b.0, field, false)?;
        size(b.1, field, false)?;
    }
    let reach = reachable(grid, g, start)?;
    let mut painted = vec![false; grid.free.len()];
    let mut collisions = 0;
    let mut first_collisions = Vec::new();
    let mut max_gap: f64 = 0.0;
    for (k, &(x, y, t, _)) in samples.iter().enumerate() {
        if body_hits(grid, g, x, y, t) {
            collisions += 1;
            if first_collisions.len() < 20 {
                first_collisions.push(k);
            }
        }
        if k == 0 {
            continue;
        }
        let band_of = |b: BrushText| match b {
            BrushText::Side => Some(g.side),
            BrushText::Main => Some(g.main),
            BrushText::None => None,
        };
        let (px, py, pt, pb) = samples[k - 1];
        let (pb, b) = (band_of(pb), band_of(samples[k].3));
        max_gap = max_gap.max((x - px).hypot(y - py));
        // A joint sample carries the next piece's brush: a step is painted only when both of its
        // ends brush, with the narrower of the two strips.
        let band = match (pb, b) {
            (Some(a), Some(b)) => {
                if a.1 - a.0 <= b.1 - b.0 {
                    a
                } else {
                    b
                }
            }
            _ => continue,
        };
        let left = |x: f64, y: f64, t: f64, off: f64| (x - t.sin() * off, y + t.cos() * off);
        paint(
            grid,
            &mut painted,
            [
                left(px, py, pt, band.0),
                left(px, py, pt, band.1),
                left(x, y, t, band.1),
                left(x, y, t, band.0),
            ],
        );
    }
    let reachable_px = reach.iter().filter(|r| **r).count();
    let cleaned_px = reach
        .iter()
        .zip(&painted)
        .filter(|(r, p)| **r && **p)
        .count();
    let px_area = grid.res * grid.res;
    let verdicts = (0..grid.free.len())
        .map(|k| match (grid.free[k], reach[k], painted[k]) {
            (false, _, _) => PixelVerdict::Blocked,
            (true, false, _) => PixelVerdict::Unreachable,
            (true, true, false) => PixelVerdict::Missed,
            (true, true, true) => PixelVerdict::Cleaned,
        })
        .collect();
    let report = CheckReport {
        coverage: if reachable_px == 0 {
            0.0
        } else {
            cleaned_px as f64 / reachable_px as f64
        },
        reachable_area_m2: reachable_px as f64 * px_area,
        cleaned_area_m2: cleaned_px as f64 * px_area,
        samples: samples.len(),
        collision_samples: collisions,
        first_collisions,
        max_sample_gap_m: max_gap,
    };
    Ok((report, verdicts))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn room(w: usize, h: usize) -> CheckGrid {
        let rows = vec![vec![false; w]; h];
        CheckGrid::from_source(&MapSource::Occupancy {
            rows,
            scale: 0.1,
            origin: Point::new(0.0, 0.0),
            yaw: 0.0,
        })
        .expect("grid")
    }

    fn doc(path: Vec<Value>) -> Value {
        json!({
            "robot": {"config": {"width": 0.6, "length": 0.8, "side_brush_reach": 0.0},
                      "main_brush": {"lateral_min": -0.3, "lateral_max": 0.3},
                      "side_brush": {"lateral_min": -0.3, "lateral_max": 0.3}},
            "start": {"x": 1.0, "y": 1.0, "heading": 0.0},
            "path": path,
        })
    }

    #[test]
    fn a_boustrophedon_covers_an_empty_room_and_a_wall_hit_is_counted() {
        // 4 m x 3 m inside a one-pixel border: lanes every 0.5 m cover most of it.
        let grid = room(42, 32);
        let mut path = Vec::new();
        for lane in 0..6 {
            let y = 0.4 + 0.46 * lane as f64;
            for k in 0..=62 {
                let x = if lane % 2 == 0 {
                    0.5 + 0.05 * k as f64
                } else {
                    3.6 - 0.05 * k as f64
                };
                let t = if lane % 2 == 0 {
                    0.0
                } else {
                    std::f64::consts::PI
                };
                path.push(json!([x, y, t, "main"]));
            }
        }
        let r = check_plan(&doc(path.clone()), &grid).expect("check");
        assert_eq!(r.collision_samples, 0, "{r:?}");
        assert!(r.coverage > 0.7 && r.coverage < 1.0, "{r:?}");
        // Half of the samples without brush: less coverage.
        let half: Vec<Value> = path
            .iter()
            .enumerate()
            .map(|(k, s)| {
                if k < path.len() / 2 {
                    s.clone()
                } else {
                    json!([s[0], s[1], s[2], "none"])
                }
            })
            .collect();
        let r2 = check_plan(&doc(half.clone()), &grid).expect("check");
        assert!(r2.coverage < 0.6 * r.coverage, "{r2:?}");
        // From the document's text: the same report, fields it does not read ignored.
        for p in [&path, &half] {
            let mut d = doc(p.clone());
            d["segments"] = json!([{"kind": "link", "brush": "main"}]);
            let text = serde_json::to_string(&d).unwrap();
            let (a, b) = (
                check_plan(&d, &grid).expect("check"),
                check_plan_text(text, &grid).expect("check"),
            );
            assert_eq!(format!("{a:?}"), format!("{b:?}"));
        }
        // A sample driven into the wall.
        path.push(json!([4.1, 1.5, 0.0, "none"]));
        let r3 = check_plan(&doc(path), &grid).expect("check");
        assert_eq!(r3.collision_samples, 1);
        assert!(r3.max_sample_gap_m > 0.5);
    }

    #[test]
    fn reachability_ignores_a_closed_room_and_malformed_documents_are_refused() {
        // A wall at x = 2 m splits the room: the far half is not reachable from the start.
        let mut rows = vec![vec![false; 42]; 32];
        for row in rows.iter_mut() {
            row[20] = true;
        }
        let grid = CheckGrid::from_source(&MapSource::Occupancy {
            rows,
            scale: 0.1,
            origin: Point::new(0.0, 0.0),
            yaw: 0.0,
        })
        .expect("grid");
        let r = check_plan(&doc(vec![]), &grid).expect("check");
        assert!(
            r.reachable_area_m2 > 4.0 && r.reachable_area_m2 < 6.5,
            "{r:?}"
        );
        assert_eq!(r.coverage, 0.0);
        let mut bad = doc(vec![json!([1, 1, 0, "mop"])]);
        assert!(check_plan(&bad, &grid).is_err());
        assert!(check_plan_text(bad.to_string(), &grid).is_err());
        assert!(check_plan_text("{\"path\": [".into(), &grid).is_err());
        // A body or a brush larger than the map, or no body at all, is refused by name.
        for (path, value, field) in [
            (["config", "width"], json!(1e9), "robot.config.width"),
            (["config", "length"], json!(-0.5), "robot.config.length"),
            (
                ["main_brush", "lateral_max"],
                json!(5e8),
                "robot.main_brush",
            ),
        ] {
            let mut d = doc(vec![]);
            d["robot"][path[0]][path[1]] = value;
            let err = check_plan(&d, &grid).unwrap_err().to_string();
            assert!(err.contains(field), "{err}");
        }
        bad["robot"]["config"]["width"] = json!("wide");
        assert!(check_plan(&bad, &grid)
            .unwrap_err()
            .to_string()
            .contains("robot.config.width"));
    }

    /// A corridor with a dead-end branch at its far end, at 5 cm: `branch` pixels wide.
    fn corridor_with_branch(branch: usize) -> CheckGrid {
        let (w, h) = (100, 60);
        // Row 0 of `rows` is the top of the map.
        let mut rows = vec![vec![true; w]; h];
        for j in 1..14 {
            rows[h - 1 - j][1..90].fill(false);
        }
        for j in 14..58 {
            rows[h - 1 - j][(90 - branch)..90].fill(false);
        }
        CheckGrid::from_source(&MapSource::Occupancy {
            rows,
            scale: 0.05,
            origin: Point::new(0.0, 0.0),
            yaw: 0.0,
        })
        .expect("grid")
    }

    #[test]
    fn the_body_does_not_turn_where_a_disc_would() {
        // A 0.6 m x 0.8 m body drives along a corridor 0.65 m wide (13 pixels). A branch as
        // narrow cannot be entered: a rectangle of width a and length l turns a right-angled
        // corner between corridors of width c only if l <= 2 (c sqrt 2 - a), here 0.64 m. A disc
        // of the body width would enter it. A branch 1.2 m wide is entered.
        let verdict_at = |grid: &CheckGrid, x: f64, y: f64| {
            let mut d = doc(vec![]);
            d["start"] = json!({"x": 1.0, "y": 0.375, "heading": 0.0});
            let (_, v) = check_plan_pixels(&d, grid).expect("check");
            let (i, j) = ((x / grid.res) as usize, (y / grid.res) as usize);
            v[j * grid.width + i]
        };
        let narrow = corridor_with_branch(13);
        let wide = corridor_with_branch(24);
        let end = 4.5 - 0.325;
        assert_eq!(verdict_at(&narrow, 1.0, 0.35), PixelVerdict::Missed);
        assert_eq!(verdict_at(&narrow, end, 2.5), PixelVerdict::Unreachable);
        assert_eq!(verdict_at(&wide, 4.5 - 0.6, 2.5), PixelVerdict::Missed);
        // The start is found from its heading, or without one.
        let mut d = doc(vec![]);
        d["start"] = json!({"x": 1.0, "y": 0.375});
        let a = check_plan(&d, &wide).expect("check");
        d["start"]["heading"] = json!(1.0);
        let b = check_plan(&d, &wide).expect("check");
        assert_eq!(a, b);
        assert!(a.reachable_area_m2 > 4.0, "{a:?}");
        d["start"]["heading"] = json!("north");
        let err = check_plan(&d, &wide).unwrap_err().to_string();
        assert!(err.contains("start.heading"), "{err}");
    }

    #[test]
    fn footprints_are_the_pixel_centres_inside_the_body() {
        let grid = room(42, 32);
        let g = geometry(&doc(vec![])).expect("geometry");
        let shapes = footprints(&grid, &g);
        assert_eq!(shapes.len(), HEADINGS);
        // Heading 0: 0.8 m along x, 0.6 m across: the squares it overlaps, |di| < 4.5, |dj| < 3.5.
        assert_eq!(
            shapes[0],
            (-3..=3).map(|dj| (dj, -4, 4)).collect::<Vec<_>>()
        );
        // A quarter turn: the same body across.
        assert_eq!(
            shapes[HEADINGS / 2],
            (-4..=4).map(|dj| (dj, -3, 3)).collect::<Vec<_>>()
        );
        // Every heading covers about the body grown by half a pixel (0.9 m x 0.7 m, 63 pixels).
        for s in &shapes {
            let px: i64 = s.iter().map(|&(_, a, b)| b - a + 1).sum();
            assert!((55..=75).contains(&px), "{px}");
        }
        assert_eq!(heading_closure(1, 0b1011), 0b11);
        let top = 1u32 << (HEADINGS - 1);
        assert_eq!(heading_closure(top, top | 1 | 4), top | 1);
        assert_eq!(heading_closure(1, 0), 0);
    }
}
