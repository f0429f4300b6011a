//! The `Bitmap`: a labelled occupancy grid over an oriented rectangle (thesis section C.2).

use crate::error::{LemonError, Result};
use crate::geom::PoseExt;
use crate::geom::{min_area_rect, point_in_polygon, HeadingTrig, Point, Pose};
use crate::robot::RobotConfig;
use serde::{Deserialize, Serialize};

/// Label flag: at least one obstacle point lies in the pixel (or a forbidden zone covers it).
pub const OBSTACLE: u8 = 1;
/// Label flag: free pixel next to an obstacle pixel.
pub const BOUNDARY: u8 = 2;
/// Label flag: free pixel that the robot can clean from its start pose.
pub const REACHABLE: u8 = 4;
/// Label flag: pixel swept by a brush along the final path.
pub const CLEANED: u8 = 8;
/// Label flag: pixel where the robot centre can stand (the body free at some heading, joined
/// to the start pose through free poses: [`Bitmap::compute_reachable`]).
pub const CENTER_OK: u8 = 16;

/// Margin (m) round the body of [`Bitmap::footprint_free`]: the poses of a plan keep 2 mm off
/// every obstacle pixel centre.
pub const FOOTPRINT_MARGIN: f64 = 0.002;

/// Offsets (column, row) of a pixel's eight neighbours, for the floods over 8-connected
/// obstacle components.
pub const NEIGHBOURS_8: [(isize, isize); 8] = [
    (-1, -1),
    (0, -1),
    (1, -1),
    (-1, 0),
    (1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

/// Headings (of half a turn) at which [`Bitmap::compute_reachable`] stands the body on each pixel
/// centre; the checker's number.
pub const BODY_HEADINGS: usize = 32;

/// The headings of `mask` joined to those of `seed` through neighbouring free headings, the
/// heading after the last being the first (half a turn later, the same body).
fn heading_closure(seed: u32, mask: u32) -> u32 {
    let all: u32 = u32::MAX >> (32 - BODY_HEADINGS);
    let n = BODY_HEADINGS as u32;
    let mut x = seed & mask;
    loop {
        let next = ((x << 1) | (x >> (n - 1)) | (x >> 1) | (x << (n - 1))) & all;
        let grown = x | (next & mask);
        if grown == x {
            return x;
        }
        x = grown;
    }
}

/// Margin (m) round the body of the stances by which [`Bitmap::compute_reachable`] judges what
/// the robot reaches: the margin of the pieces of the links' configuration-space routes
/// ([`crate::cspace`]), so that a room the body enters with less to spare, which no link would
/// reach, is not planned.
pub const STANCE_MARGIN: f64 = crate::cspace::PIECE_MARGIN;

/// Pixels round a stance of the body that [`Bitmap::compute_reachable`] keeps CENTER_OK (where
/// the disc of the body's width stands): enough for the stances of lanes that run 2 mm off a wall
/// and for the corners of rooms, so that the wall lanes of a room the body enters are those of
/// the disc's reachability (one pixel changed the lanes of every corner: floor 22 lost 0.03).
pub const STANCE_SLACK_PX: usize = 3;

/// The body's stances for [`Bitmap::compute_reachable`]: the body grown by [`STANCE_MARGIN`], as row
/// spans of pixel offsets at each of [`BODY_HEADINGS`] headings, and the clearances that decide
/// a pixel without them.
struct BodyStances {
    /// Per heading, `(row offset, first column offset, last column offset)`: the pixels whose
    /// centre is strictly inside the grown body centred on a pixel centre.
    spans: Vec<Vec<(i64, i64, i64)>>,
    /// Below this clearance (m) no heading is free.
    inner: f64,
    /// From this clearance (m) every heading is free.
    outer: f64,
}

impl BodyStances {
    fn new(res: f64, robot: &RobotConfig) -> Self {
        let (hl, hw) = (
            robot.length / 2.0 + STANCE_MARGIN,
            robot.width / 2.0 + STANCE_MARGIN,
        );
        let (pl, pw) = (hl / res, hw / res);
        let r = pl.hypot(pw).ceil() as i64 + 1;
        let spans = (0..BODY_HEADINGS)
            .map(|b| {
                let (s, c) = (b as f64 * std::f64::consts::PI / BODY_HEADINGS as f64).sin_cos();
                (-r..=r)
                    .filter_map(|dj| {
                        let inside = |di: i64| {
                            let (du, dv) = (di as f64, dj as f64);
                            (c * du + s * dv).abs() < pl && (-s * du + c * dv).abs() < pw
                        };
                        let a = (-r..=r).find(|&di| inside(di))?;
                        let b = (-r..=r).rev().find(|&di| inside(di))?;
                        Some((dj, a, b))
                    })
                    .collect()
            })
            .collect();
        BodyStances {
            spans,
            inner: hl.min(hw),
            outer: hl.hypot(hw),
        }
    }

    /// The free headings (bit `b`: `b` π / [`BODY_HEADINGS`] from the grid's x axis, the body
    /// centred on the pixel centre covering no obstacle pixel centre and staying on the grid) of
    /// every CENTER_OK pixel whose clearance does not decide them (absent: none). Bit-parallel,
    /// 64 pixels of a row at once: a row span of the body is clear where the row's obstacles,
    /// dilated along the row by the span's length (two shifted copies of a power-of-two
    /// dilation), are clear at the span's offset.
    fn tight_masks(&self, bm: &Bitmap) -> rustc_hash::FxHashMap<u32, u32> {
        let (w, h) = (bm.width, bm.height);
        let words = w.div_ceil(64);
        // Rows of candidate pixels, as bits.
        let mut tight = vec![0u64; words * h];
        let mut any_row = vec![false; h];
        for j in 0..h {
            for i in 0..w {
                let k = j * w + i;
                let c = bm.clearance[k] as f64;
                if bm.labels[k] & CENTER_OK != 0 && c >= self.inner && c < self.outer {
                    tight[j * words + i / 64] |= 1 << (i % 64);
                    any_row[j] = true;
                }
            }
        }
        let mut masks = rustc_hash::FxHashMap::default();
        if !any_row.iter().any(|&r| r) {
            return masks;
        }
        // dilated[level][row]: bit x set when an obstacle (or the grid's end) is in columns
        // x .. x + 2^level of that row.
        let longest = self
            .spans
            .iter()
            .flatten()
            .map(|&(_, a, b)| (b - a + 1) as usize)
            .max()
            .unwrap_or(1);
        let levels = (usize::BITS - longest.leading_zeros()) as usize;
        let mut dilated: Vec<Vec<u64>> = Vec::with_capacity(levels);
        let mut base = vec![0u64; words * h];
        for j in 0..h {
            for i in 0..w {
                if bm.labels[j * w + i] & OBSTACLE != 0 {
                    base[j * words + i / 64] |= 1 << (i % 64);
                }
            }
            if w % 64 != 0 {
                base[j * words + words - 1] |= u64::MAX << (w % 64);
            }
        }
        dilated.push(base);
        for level in 1..levels {
            let prev = &dilated[level - 1];
            let shift = 1i64 << (level - 1);
            let mut next = prev.clone();
            for j in 0..h {
                let row = &prev[j * words..(j + 1) * words];
                for t in 0..words {
                    next[j * words + t] |= bits_from(row, t as i64 * 64 + shift);
                }
            }
            dilated.push(next);
        }
        // Only the words that hold candidates: a row's span tests are done for 64 pixels at once.
        for (bit, spans) in self.spans.iter().enumerate() {
            for j in 0..h {
                if !any_row[j] {
                    continue;
                }
                for t in 0..words {
                    let candidates = tight[j * words + t];
                    if candidates == 0 {
                        continue;
                    }
                    let x = t as i64 * 64;
                    let mut blocked = 0u64;
                    for &(dj, a, b) in spans {
                        let jj = j as i64 + dj;
                        if jj < 0 || jj >= h as i64 {
                            blocked = u64::MAX;
                            break;
                        }
                        let len = (b - a + 1) as usize;
                        let level = (usize::BITS - 1 - len.leading_zeros()) as usize;
                        let p = 1i64 << level;
                        let jj = jj as usize;
                        let row = &dilated[level][jj * words..(jj + 1) * words];
                        blocked |= bits_from(row, x + a) | bits_from(row, x + b + 1 - p);
                        if blocked & candidates == candidates {
                            break;
                        }
                    }
                    let mut free = !blocked & candidates;
                    while free != 0 {
                        let i = t * 64 + free.trailing_zeros() as usize;
                        *masks.entry((j * w + i) as u32).or_insert(0) |= 1 << bit;
                        free &= free - 1;
                    }
                }
            }
        }
        masks
    }
}

/// The 64 bits of `row` (bits of a grid row, lowest column first) from bit `start` on; bits before
/// the row or after its words read as set (off the grid is blocked).
fn bits_from(row: &[u64], start: i64) -> u64 {
    let word = |q: i64| -> u64 {
        if q < 0 || q >= row.len() as i64 {
            u64::MAX
        } else {
            row[q as usize]
        }
    };
    let q = start.div_euclid(64);
    let r = start.rem_euclid(64) as u32;
    if r == 0 {
        word(q)
    } else {
        (word(q) >> r) | (word(q + 1) << (64 - r))
    }
}

/// Pixels of `mask` (`width` wide) with a true pixel in the square of half side `r` round them.
pub(crate) fn dilate_square(mask: &[bool], width: usize, r: usize) -> Vec<bool> {
    let height = mask.len() / width.max(1);
    let window = |line: &mut dyn Iterator<Item = bool>, n: usize| -> Vec<bool> {
        // Prefix counts, then a window of 2r + 1 round each index.
        let mut pre = vec![0usize; n + 1];
        for (k, v) in line.enumerate() {
            pre[k + 1] = pre[k] + v as usize;
        }
        (0..n)
            .map(|k| pre[(k + r + 1).min(n)] > pre[k.saturating_sub(r)])
            .collect()
    };
    let mut rows = vec![false; mask.len()];
    for j in 0..height {
        let line = window(&mut mask[j * width..(j + 1) * width].iter().copied(), width);
        rows[j * width..(j + 1) * width].copy_from_slice(&line);
    }
    let mut out = vec![false; mask.len()];
    for i in 0..width {
        let line = window(&mut (0..height).map(|j| rows[j * width + i]), height);
        for (j, v) in line.into_iter().enumerate() {
            out[j * width + i] = v;
        }
    }
    out
}

/// Largest grid accepted, in pixels (the 6.4-million-pixel split map peaks at about 260 MB: some
/// 2.5 GB of working memory at the limit).
pub const MAX_PIXELS: usize = 60_000_000;

/// A zone the robot must not enter, given by the operator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ForbiddenZone {
    /// A disc.
    Circle {
        /// Centre.
        center: Point,
        /// Radius (m).
        radius: f64,
    },
    /// A simple polygon (vertices in order).
    Polygon {
        /// Vertices.
        vertices: Vec<Point>,
    },
}

/// Labelled grid over an oriented rectangle of the map frame.
#[derive(Debug, Clone)]
pub struct Bitmap {
    /// World position of the corner of pixel (0, 0).
    pub origin: Point,
    /// Direction of the grid's x axis in the world frame (rad).
    pub angle: f64,
    /// Pixel size (m).
    pub res: f64,
    /// Number of columns.
    pub width: usize,
    /// Number of rows (row 0 at the bottom).
    pub height: usize,
    labels: Vec<u8>,
    /// Manhattan distance (pixels) from each pixel to the nearest obstacle pixel (figure C-2).
    pub manhattan: Vec<u32>,
    /// Euclidean distance (m) from each pixel centre to the nearest obstacle pixel centre.
    pub clearance: Vec<f32>,
    /// Obstacle pixels before each column of each row (`(width + 1)` entries a row), for the
    /// exact footprint test: a row of the footprint is one subtraction.
    obstacle_prefix: Vec<u32>,
    /// Per block of 2 x 2 pixels (rows of `width.div_ceil(2)` blocks), the eighths of half a turn
    /// in which a stance of the body joined to the start stands there
    /// ([`Bitmap::compute_reachable`]; bit `s`: headings `s` π/8 to `(s + 1)` π/8 from the grid's
    /// x axis); empty before it or where no stance was found round the start. (Blocks: a byte a
    /// pixel was 6 MB on the 200 m x 80 m map, near its 300 MB.)
    stance_sectors: Vec<u8>,
    cos_a: f64,
    sin_a: f64,
}

impl Bitmap {
    fn empty(origin: Point, angle: f64, res: f64, width: usize, height: usize) -> Result<Self> {
        if width == 0 || height == 0 {
            return Err(LemonError::EmptyMap("the map has no extent".into()));
        }
        let n = width.saturating_mul(height);
        if n > MAX_PIXELS {
            return Err(LemonError::MapTooLarge {
                width,
                height,
                limit: MAX_PIXELS,
            });
        }
        let (sin_a, cos_a) = angle.sin_cos();
        Ok(Self {
            origin,
            angle,
            res,
            width,
            height,
            labels: vec![0; n],
            manhattan: Vec::new(),
            clearance: Vec::new(),
            obstacle_prefix: Vec::new(),
            stance_sectors: Vec::new(),
            cos_a,
            sin_a,
        })
    }

    /// Builds the grid from obstacle points: the enclosing rectangle of least area (so of
    /// least memory) is chosen, grown by a margin of two pixels, and every pixel holding a
    /// point becomes OBSTACLE, as do the pixels all around the border.
    pub fn from_points(points: &[Point], res: f64) -> Result<Self> {
        if !(res.is_finite() && res > 0.0) {
            return Err(LemonError::InvalidParameter {
                name: "resolution".into(),
                reason: format!("must be a positive number of metres per pixel, got {res}"),
            });
        }
        if points.len() < 2 {
            return Err(LemonError::EmptyMap(format!(
                "need at least two obstacle points, got {}",
                points.len()
            )));
        }
        let rect = min_area_rect(points);
        let margin = 2.0 * res;
        let (s, c) = rect.angle.sin_cos();
        let origin = Point::new(
            rect.origin.x - margin * c + margin * s,
            rect.origin.y - margin * s - margin * c,
        );
        let width = ((rect.width + 2.0 * margin) / res).ceil() as usize + 1;
        let height = ((rect.height + 2.0 * margin) / res).ceil() as usize + 1;
        let mut bm = Self::empty(origin, rect.angle, res, width, height)?;
        for p in points {
            if let Some((i, j)) = bm.world_to_pixel(p) {
                let k = bm.idx(i, j);
                bm.labels[k] |= OBSTACLE;
            }
        }
        bm.frame_border();
        Ok(bm)
    }

    /// Builds an axis-aligned grid from an occupancy image (`true` = obstacle), row 0 at
    /// the top as in image files; the map origin is the image's bottom-left corner.
    pub fn from_occupancy_rows(rows_top_down: &[Vec<bool>], res: f64) -> Result<Self> {
        Self::from_occupancy_rows_at(rows_top_down, res, Point::new(0.0, 0.0), 0.0)
    }

    /// As [`Bitmap::from_occupancy_rows`], with the image's bottom-left corner at `origin` of the
    /// map frame and its rows turned by `yaw` (rad): a ROS map's `origin: [x, y, yaw]`.
    pub fn from_occupancy_rows_at(
        rows_top_down: &[Vec<bool>],
        res: f64,
        origin: Point,
        yaw: f64,
    ) -> Result<Self> {
        if !(origin.x.is_finite() && origin.y.is_finite() && yaw.is_finite()) {
            return Err(LemonError::InvalidParameter {
                name: "origin".into(),
                reason: "must be three finite numbers".into(),
            });
        }
        if !(res.is_finite() && res > 0.0) {
            return Err(LemonError::InvalidParameter {
                name: "scale".into(),
                reason: format!("must be a positive number of metres per pixel, got {res}"),
            });
        }
        let height = rows_top_down.len();
        let width = rows_top_down.first().map(|r| r.len()).unwrap_or(0);
        let mut bm = Self::empty(origin, yaw, res, width, height)?;
        for (r, row) in rows_top_down.iter().enumerate() {
            let j = height - 1 - r;
            for (i, &occ) in row.iter().enumerate().take(width) {
                if occ {
                    let k = bm.idx(i, j);
                    bm.labels[k] |= OBSTACLE;
                }
            }
        }
        bm.frame_border();
        Ok(bm)
    }

    fn frame_border(&mut self) {
        for i in 0..self.width {
            let a = self.idx(i, 0);
            let b = self.idx(i, self.height - 1);
            self.labels[a] |= OBSTACLE;
            self.labels[b] |= OBSTACLE;
        }
        for j in 0..self.height {
            let a = self.idx(0, j);
            let b = self.idx(self.width - 1, j);
            self.labels[a] |= OBSTACLE;
            self.labels[b] |= OBSTACLE;
        }
    }

    /// Marks every pixel whose centre lies in the zone as OBSTACLE.
    pub fn add_forbidden(&mut self, zone: &ForbiddenZone) -> Result<()> {
        match zone {
            ForbiddenZone::Circle { center, radius } => {
                if !(radius.is_finite()
                    && *radius > 0.0
                    && center.x.is_finite()
                    && center.y.is_finite())
                {
                    return Err(LemonError::InvalidParameter {
                        name: "forbid circle".into(),
                        reason: "centre must be finite and radius positive".into(),
                    });
                }
                self.fill_where(|p| p.dist(center) <= *radius);
            }
            ForbiddenZone::Polygon { vertices } => {
                if vertices.len() < 3
                    || vertices
                        .iter()
                        .any(|v| !v.x.is_finite() || !v.y.is_finite())
                {
                    return Err(LemonError::InvalidParameter {
                        name: "forbid polygon".into(),
                        reason: "needs at least three finite vertices".into(),
                    });
                }
                self.fill_where(|p| point_in_polygon(p, vertices));
            }
        }
        Ok(())
    }

    fn fill_where(&mut self, inside: impl Fn(&Point) -> bool) {
        for j in 0..self.height {
            for i in 0..self.width {
                if inside(&self.pixel_center(i, j)) {
                    let k = self.idx(i, j);
                    self.labels[k] |= OBSTACLE;
                }
            }
        }
    }

    /// Linear index of pixel (i, j).
    #[inline]
    pub fn idx(&self, i: usize, j: usize) -> usize {
        j * self.width + i
    }

    /// Cosine of the grid angle.
    pub fn cos_angle(&self) -> f64 {
        self.cos_a
    }

    /// Sine of the grid angle.
    pub fn sin_angle(&self) -> f64 {
        self.sin_a
    }

    /// Labels of pixel (i, j).
    #[inline]
    pub fn label(&self, i: usize, j: usize) -> u8 {
        self.labels[self.idx(i, j)]
    }

    /// All labels, row-major from the bottom row.
    pub fn labels(&self) -> &[u8] {
        &self.labels
    }

    /// Sets a flag on pixel (i, j).
    #[inline]
    pub fn set_flag(&mut self, i: usize, j: usize, flag: u8) {
        let k = self.idx(i, j);
        self.labels[k] |= flag;
    }

    /// Clears a flag on every pixel.
    pub fn clear_flag_everywhere(&mut self, flag: u8) {
        for l in self.labels.iter_mut() {
            *l &= !flag;
        }
    }

    /// Map-frame coordinates expressed in the grid frame (m).
    #[inline]
    pub fn to_local(&self, p: &Point) -> (f64, f64) {
        let dx = p.x - self.origin.x;
        let dy = p.y - self.origin.y;
        (
            dx * self.cos_a + dy * self.sin_a,
            -dx * self.sin_a + dy * self.cos_a,
        )
    }

    /// Grid-frame coordinates (m) expressed in the map frame.
    #[inline]
    pub fn to_world(&self, u: f64, v: f64) -> Point {
        Point::new(
            self.origin.x + u * self.cos_a - v * self.sin_a,
            self.origin.y + u * self.sin_a + v * self.cos_a,
        )
    }

    /// Pixel holding the point, if inside the grid.
    #[inline]
    pub fn world_to_pixel(&self, p: &Point) -> Option<(usize, usize)> {
        let (u, v) = self.to_local(p);
        if !(u.is_finite() && v.is_finite()) {
            return None;
        }
        // Integers straight away (one conversion each, no float floor then a second conversion).
        let (i, j) = (floor_to_i64(u / self.res), floor_to_i64(v / self.res));
        if i < 0 || j < 0 || i as u64 >= self.width as u64 || j as u64 >= self.height as u64 {
            return None;
        }
        Some((i as usize, j as usize))
    }

    /// Map-frame centre of pixel (i, j).
    #[inline]
    pub fn pixel_center(&self, i: usize, j: usize) -> Point {
        self.to_world((i as f64 + 0.5) * self.res, (j as f64 + 0.5) * self.res)
    }

    /// Corners of the grid in the map frame (counter-clockwise from the origin).
    pub fn corners(&self) -> [Point; 4] {
        let w = self.width as f64 * self.res;
        let h = self.height as f64 * self.res;
        [
            self.to_world(0.0, 0.0),
            self.to_world(w, 0.0),
            self.to_world(w, h),
            self.to_world(0.0, h),
        ]
    }

    /// True when the pixel is not an obstacle.
    #[inline]
    pub fn is_free(&self, i: usize, j: usize) -> bool {
        self.labels[self.idx(i, j)] & OBSTACLE == 0
    }

    /// Counts pixels holding all bits of `flags`.
    pub fn count(&self, flags: u8) -> usize {
        self.labels.iter().filter(|&&l| l & flags == flags).count()
    }

    /// Labels BOUNDARY pixels (free with a 4-neighbour obstacle) and computes the Manhattan
    /// and Euclidean distance transforms to obstacles.
    pub fn compute_fields(&mut self) {
        let (w, h) = (self.width, self.height);
        for j in 0..h {
            for i in 0..w {
                let k = self.idx(i, j);
                if self.labels[k] & OBSTACLE != 0 {
                    continue;
                }
                let obst = |ii: usize, jj: usize| self.labels[jj * w + ii] & OBSTACLE != 0;
                let near = (i > 0 && obst(i - 1, j))
                    || (i + 1 < w && obst(i + 1, j))
                    || (j > 0 && obst(i, j - 1))
                    || (j + 1 < h && obst(i, j + 1));
                if near {
                    self.labels[k] |= BOUNDARY;
                } else {
                    self.labels[k] &= !BOUNDARY;
                }
            }
        }
        let obstacles: Vec<bool> = self.labels.iter().map(|l| l & OBSTACLE != 0).collect();
        self.manhattan = manhattan_transform(&obstacles, w, h);
        let d2 = euclidean_transform_sq(&obstacles, w, h);
        self.clearance = d2.iter().map(|&d| (d.sqrt() * self.res) as f32).collect();
        let mut prefix = vec![0u32; (w + 1) * h];
        for j in 0..h {
            let mut n = 0u32;
            for i in 0..w {
                prefix[j * (w + 1) + i] = n;
                n += u32::from(self.labels[j * w + i] & OBSTACLE != 0);
            }
            prefix[j * (w + 1) + w] = n;
        }
        self.obstacle_prefix = prefix;
    }

    /// Clearance (m) at the pixel holding the point, or 0 outside the grid.
    #[inline]
    pub fn clearance_at(&self, p: &Point) -> f64 {
        match self.world_to_pixel(p) {
            Some((i, j)) => self.clearance[self.idx(i, j)] as f64,
            None => 0.0,
        }
    }

    /// True when the robot footprint at `q`, grown by a 2 mm planning margin, covers no
    /// obstacle pixel centre and lies inside the grid.
    pub fn footprint_free(&self, q: &Pose, robot: &RobotConfig) -> bool {
        self.footprint_free_with_margin(q, robot, FOOTPRINT_MARGIN)
    }

    /// True when the robot footprint at `q`, grown by `margin` metres on every side, covers
    /// no obstacle pixel centre and lies inside the grid. Uses the distance field to decide
    /// most cases without scanning pixels.
    pub fn footprint_free_with_margin(&self, q: &Pose, robot: &RobotConfig, margin: f64) -> bool {
        self.footprint_free_with_trig(q, robot, margin, &mut HeadingTrig::default())
    }

    /// [`Bitmap::footprint_free_with_margin`] for poses tested one after the other, `trig` keeping
    /// the sine and cosine of the last heading relative to the grid (the stations of a lane share
    /// one: its trigonometry was a seventh of a speckled office's planning time).
    pub fn footprint_free_with_trig(
        &self,
        q: &Pose,
        robot: &RobotConfig,
        margin: f64,
        trig: &mut HeadingTrig,
    ) -> bool {
        let Some((ci, cj)) = self.world_to_pixel(&q.point()) else {
            return false;
        };
        let c = self.clearance[self.idx(ci, cj)] as f64;
        let slack = self.res * std::f64::consts::FRAC_1_SQRT_2;
        let half_w = robot.width / 2.0 + margin;
        let half_l = robot.length / 2.0 + margin;
        let circum = (half_w * half_w + half_l * half_l).sqrt();
        if c - slack > circum {
            return true;
        }
        if c + slack < half_w.min(half_l) {
            return false;
        }
        if self.obstacle_prefix.len() != (self.width + 1) * self.height {
            return self.footprint_scan(q, half_l, half_w);
        }
        // Exact test, row by row: the pixel centres of row j inside the rectangle form one
        // interval of columns, found from the two slabs |f| <= half_l and |l| <= half_w, and its
        // obstacle count is a difference of the row's prefix sums.
        let (cu, cv) = self.to_local(&q.point());
        let (s, co) = trig.of(q.heading - self.angle);
        let ext_u = half_l * co.abs() + half_w * s.abs();
        let ext_v = half_l * s.abs() + half_w * co.abs();
        let i0 = floor_fast((cu - ext_u) / self.res - 0.5);
        let i1 = ceil_fast((cu + ext_u) / self.res - 0.5);
        let j0 = floor_fast((cv - ext_v) / self.res - 0.5);
        let j1 = ceil_fast((cv + ext_v) / self.res - 0.5);
        if i0 < 0.0 || j0 < 0.0 || i1 >= self.width as f64 || j1 >= self.height as f64 {
            return false;
        }
        if let Some(free) = self.three_discs(cu, cv, (co, s), half_l, half_w, c, slack) {
            return free;
        }
        let row_len = self.width + 1;
        // Products by inverses instead of divisions in the row loop (the footprint test is a
        // third of the planning time).
        let inv_res = 1.0 / self.res;
        let inv = |k: f64| if k.abs() < 1e-12 { 0.0 } else { 1.0 / k };
        let (inv_co, inv_s) = (inv(co), inv(s));
        for j in j0 as usize..=j1 as usize {
            let dv = (j as f64 + 0.5) * self.res - cv;
            // du * co in [-half_l - dv s, half_l - dv s]; du * s in [dv co - half_w, dv co + half_w].
            let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
            for (k, ik, a, b) in [
                (co, inv_co, -half_l - dv * s, half_l - dv * s),
                (s, inv_s, dv * co - half_w, dv * co + half_w),
            ] {
                if k.abs() < 1e-12 {
                    if a > 0.0 || b < 0.0 {
                        lo = f64::INFINITY;
                    }
                } else {
                    let (x, y) = (a * ik, b * ik);
                    lo = lo.max(x.min(y));
                    hi = hi.min(x.max(y));
                }
            }
            if lo > hi {
                continue;
            }
            let ia = ceil_fast((cu + lo) * inv_res - 0.5).max(i0) as usize;
            let ib = floor_fast((cu + hi) * inv_res - 0.5).min(i1);
            if ib < ia as f64 {
                continue;
            }
            let ib = ib as usize;
            let row = &self.obstacle_prefix[j * row_len..(j + 1) * row_len];
            if row[ib + 1] > row[ia] {
                return false;
            }
        }
        true
    }

    /// The footprint test by three discs along the body's long axis, centred at its middle and
    /// two thirds of the way to each end (half sides `half_l` along the heading `(co, s)` and
    /// `half_w` across, centred at grid-frame `(cu, cv)`; `c` is the clearance at the middle).
    /// Together they cover the rectangle: when the clearance at each centre's pixel, less `slack`,
    /// exceeds their radius, no obstacle pixel centre is inside (`Some(true)`). When an end disc's
    /// clearance plus `slack` is below the distance from its centre to the rectangle's edge, an
    /// obstacle pixel centre is inside (`Some(false)`). Otherwise `None`: the row scan decides. A
    /// body near a wall but clear of it, or with one end in it, is decided without the scan (the
    /// scrubber's 0.7 m × 1 m body has a circumradius of 0.61 m, its discs 0.39 m).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn three_discs(
        &self,
        cu: f64,
        cv: f64,
        (co, s): (f64, f64),
        half_l: f64,
        half_w: f64,
        c: f64,
        slack: f64,
    ) -> Option<bool> {
        let (long, short, au, av) = if half_l >= half_w {
            (half_l, half_w, co, s)
        } else {
            (half_w, half_l, -s, co)
        };
        let radius = (short * short + long * long / 9.0).sqrt();
        // Distance from an end disc's centre to the nearest edge of the rectangle.
        let inner = short.min(long / 3.0);
        let off = 2.0 * long / 3.0;
        let inv_res = 1.0 / self.res;
        let mut all_clear = c - slack > radius;
        for t in [-off, off] {
            let fi = floor_fast((cu + t * au) * inv_res);
            let fj = floor_fast((cv + t * av) * inv_res);
            if fi < 0.0 || fj < 0.0 || fi >= self.width as f64 || fj >= self.height as f64 {
                return None;
            }
            let ct = self.clearance[self.idx(fi as usize, fj as usize)] as f64;
            if ct + slack < inner {
                return Some(false);
            }
            all_clear &= ct - slack > radius;
        }
        all_clear.then_some(true)
    }

    /// The exact footprint test pixel by pixel (before the distance fields exist).
    fn footprint_scan(&self, q: &Pose, half_l: f64, half_w: f64) -> bool {
        let (s, co) = q.heading.sin_cos();
        let ext_x = half_l * co.abs() + half_w * s.abs();
        let ext_y = half_l * s.abs() + half_w * co.abs();
        let corners = [
            Point::new(q.x - ext_x, q.y - ext_y),
            Point::new(q.x + ext_x, q.y - ext_y),
            Point::new(q.x + ext_x, q.y + ext_y),
            Point::new(q.x - ext_x, q.y + ext_y),
        ];
        let (mut umin, mut umax, mut vmin, mut vmax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in &corners {
            let (u, v) = self.to_local(p);
            umin = umin.min(u);
            umax = umax.max(u);
            vmin = vmin.min(v);
            vmax = vmax.max(v);
        }
        let i0 = (umin / self.res - 0.5).floor();
        let i1 = (umax / self.res - 0.5).ceil();
        let j0 = (vmin / self.res - 0.5).floor();
        let j1 = (vmax / self.res - 0.5).ceil();
        if i0 < 0.0 || j0 < 0.0 || i1 >= self.width as f64 || j1 >= self.height as f64 {
            return false;
        }
        for j in j0 as usize..=j1 as usize {
            for i in i0 as usize..=i1 as usize {
                let k = self.idx(i, j);
                if self.labels[k] & OBSTACLE == 0 {
                    continue;
                }
                let p = self.pixel_center(i, j);
                let dx = p.x - q.x;
                let dy = p.y - q.y;
                let f = dx * co + dy * s;
                let l = -dx * s + dy * co;
                if f.abs() <= half_l && l.abs() <= half_w {
                    return false;
                }
            }
        }
        true
    }

    /// Computes CENTER_OK (clearance >= half width, connected to `start`, then narrowed to the
    /// body's reachable poses) and REACHABLE
    /// (free pixels within the brush reach of a CENTER_OK pixel). Fails when the start
    /// footprint collides.
    pub fn compute_reachable(&mut self, start: &Pose, robot: &RobotConfig) -> Result<()> {
        if !self.footprint_free(start, robot) {
            return Err(LemonError::StartInCollision {
                x: start.x,
                y: start.y,
                theta: start.heading,
            });
        }
        self.clear_flag_everywhere(CENTER_OK | REACHABLE);
        let (w, h) = (self.width, self.height);
        let half_w = robot.width / 2.0;
        let Some((si, sj)) = self.world_to_pixel(&start.point()) else {
            return Err(LemonError::StartInCollision {
                x: start.x,
                y: start.y,
                theta: start.heading,
            });
        };
        let ok = |bm: &Bitmap, k: usize| bm.clearance[k] as f64 >= half_w;
        let mut stack = vec![(si, sj)];
        let k0 = self.idx(si, sj);
        self.labels[k0] |= CENTER_OK;
        while let Some((i, j)) = stack.pop() {
            let mut visit = |ii: usize, jj: usize, bm: &mut Bitmap| {
                let k = jj * w + ii;
                if bm.labels[k] & CENTER_OK == 0 && ok(bm, k) {
                    bm.labels[k] |= CENTER_OK;
                    stack.push((ii, jj));
                }
            };
            if i > 0 {
                visit(i - 1, j, self);
            }
            if i + 1 < w {
                visit(i + 1, j, self);
            }
            if j > 0 {
                visit(i, j - 1, self);
            }
            if j + 1 < h {
                visit(i, j + 1, self);
            }
        }
        self.restrict_to_body_poses(start, robot);
        // Free pixels 4-connected to the start: brushes do not reach through walls.
        let mut component = vec![false; w * h];
        let mut stack = vec![(si, sj)];
        component[k0] = true;
        while let Some((i, j)) = stack.pop() {
            let mut visit = |ii: usize, jj: usize| {
                let k = jj * w + ii;
                if !component[k] && self.labels[k] & OBSTACLE == 0 {
                    component[k] = true;
                    stack.push((ii, jj));
                }
            };
            if i > 0 {
                visit(i - 1, j);
            }
            if i + 1 < w {
                visit(i + 1, j);
            }
            if j > 0 {
                visit(i, j - 1);
            }
            if j + 1 < h {
                visit(i, j + 1);
            }
        }
        let sources: Vec<bool> = self.labels.iter().map(|l| l & CENTER_OK != 0).collect();
        let d2 = euclidean_transform_sq(&sources, w, h);
        let reach = (robot.side_brush_offset().max(robot.main_brush_width / 2.0)) / self.res;
        let reach2 = reach * reach;
        for k in 0..w * h {
            if component[k] && d2[k] <= reach2 {
                self.labels[k] |= REACHABLE;
            }
        }
        Ok(())
    }

    /// Narrows CENTER_OK to the pixels within [`STANCE_SLACK_PX`] of a stance of the body itself joined to
    /// the start, not only of its width's disc: a room whose door passes the disc but not the
    /// body (the scrubber's 0.7 m x 1 m body turning into a door off a narrow corridor) is left
    /// out instead of being planned and never linked. Stances are the body at the pixel centres
    /// at [`BODY_HEADINGS`] headings of half a turn (it is symmetric), two joined when they share
    /// a heading and their pixels are 8-neighbours, or share a pixel and their headings are
    /// neighbours; turning radius and cusps do not enter (a car that reverses gets from any
    /// stance to any other of one connected region). The body is grown by [`STANCE_MARGIN`], what
    /// the links keep.
    /// (The checker judges plans by a like reachability of a body grown by half a pixel, on its
    /// own grid: [`crate::check`].)
    fn restrict_to_body_poses(&mut self, start: &Pose, robot: &RobotConfig) {
        let (w, h) = (self.width, self.height);
        let body = BodyStances::new(self.res, robot);
        let all: u32 = u32::MAX >> (32 - BODY_HEADINGS);
        let tight = body.tight_masks(self);
        let free_mask = |bm: &Bitmap, k: usize| -> u32 {
            if bm.labels[k] & CENTER_OK == 0 {
                return 0;
            }
            let c = bm.clearance[k] as f64;
            if c < body.inner {
                0
            } else if c >= body.outer {
                all
            } else {
                tight.get(&(k as u32)).copied().unwrap_or(0)
            }
        };
        // The seed: the pixel nearest the start (within half a metre) with a free heading, at the
        // free heading nearest the start's.
        let (su, sv) = self.to_local(&start.point());
        let (su, sv) = (
            (su / self.res).floor() as i64,
            (sv / self.res).floor() as i64,
        );
        let r = (0.5 / self.res).ceil() as i64;
        let mut seed = None;
        let mut best = i64::MAX;
        for dj in -r..=r {
            for di in -r..=r {
                let (i, j) = (su + di, sv + dj);
                let d = di * di + dj * dj;
                if i < 0 || j < 0 || i >= w as i64 || j >= h as i64 || d >= best {
                    continue;
                }
                let k = j as usize * w + i as usize;
                if free_mask(self, k) != 0 {
                    best = d;
                    seed = Some(k);
                }
            }
        }
        // (None only where the start's own pose is free and no stance within half a metre is:
        // the disc's flood stands.)
        let Some(seed) = seed else {
            return;
        };
        let step = std::f64::consts::PI / BODY_HEADINGS as f64;
        let wanted = ((start.heading - self.angle).rem_euclid(std::f64::consts::PI) / step).round()
            as usize
            % BODY_HEADINGS;
        let free = free_mask(self, seed);
        let bit = (0..BODY_HEADINGS)
            .flat_map(|d| {
                [
                    (wanted + d) % BODY_HEADINGS,
                    (wanted + BODY_HEADINGS - d) % BODY_HEADINGS,
                ]
            })
            .find(|&b| free & (1 << b) != 0)
            .unwrap_or(0);
        let mut reached = vec![0u32; w * h];
        reached[seed] = heading_closure(1 << bit, free);
        // (Indices as u32: MAX_PIXELS is below 2^32; a stack half the size.)
        let mut stack: Vec<u32> = vec![seed as u32];
        let offsets = NEIGHBOURS_8.map(|(di, dj)| dj * w as isize + di);
        while let Some(k) = stack.pop() {
            let k = k as usize;
            let (i, j) = (k % w, k / w);
            let mask = reached[k];
            let inside = i > 0 && j > 0 && i + 1 < w && j + 1 < h;
            for (n, &(di, dj)) in NEIGHBOURS_8.iter().enumerate() {
                if !inside {
                    let (a, b) = (i as isize + di, j as isize + dj);
                    if a < 0 || b < 0 || a >= w as isize || b >= h as isize {
                        continue;
                    }
                }
                let m = (k as isize + offsets[n]) as usize;
                if mask & !reached[m] == 0 {
                    continue;
                }
                let free = free_mask(self, m);
                if mask & free & !reached[m] != 0 {
                    // (Every heading free: the closure is all of them.)
                    reached[m] = if free == all {
                        all
                    } else {
                        heading_closure(reached[m] | (mask & free), free)
                    };
                    stack.push(m as u32);
                }
            }
        }
        let stands: Vec<bool> = reached.iter().map(|&r| r != 0).collect();
        let per_sector = BODY_HEADINGS / 8;
        let sector = (1u32 << per_sector) - 1;
        let bw = w.div_ceil(2);
        let mut sectors = vec![0u8; bw * h.div_ceil(2)];
        for (k, &r) in reached.iter().enumerate() {
            if r != 0 {
                sectors[(k / w / 2) * bw + (k % w) / 2] |= (0..8).fold(0u8, |s, q| {
                    s | u8::from(r & (sector << (q * per_sector)) != 0) << q
                });
            }
        }
        self.stance_sectors = sectors;
        drop(reached);
        let near = dilate_square(&stands, w, STANCE_SLACK_PX);
        for (label, near) in self.labels.iter_mut().zip(near) {
            if !near {
                *label &= !CENTER_OK;
            }
        }
    }

    /// False when no stance of the body joined to the start is near pose `q`: none in its block of
    /// 2 x 2 pixels or the eight round it (two to three pixels) at its heading's eighth of half a
    /// turn or the two beside it. A link to such a pose
    /// cannot be found (it is in a pocket the body enters with less than the links' margin, or
    /// not at that heading), and a search for it would run to its bound: the links stage asks
    /// first. True when the stances were not computed.
    pub fn stance_reachable(&self, q: &Pose) -> bool {
        if self.stance_sectors.is_empty() {
            return true;
        }
        let Some((i, j)) = self.world_to_pixel(&q.point()) else {
            return false;
        };
        let eighth = std::f64::consts::PI / 8.0;
        let s = ((q.heading - self.angle).rem_euclid(std::f64::consts::PI) / eighth) as u32 % 8;
        let around = [(s + 7) % 8, s, (s + 1) % 8]
            .iter()
            .fold(0u8, |m, &t| m | 1 << t);
        let (bw, bh) = (self.width.div_ceil(2), self.height.div_ceil(2));
        let (bi, bj) = (i / 2, j / 2);
        (bj.saturating_sub(1)..(bj + 2).min(bh)).any(|jj| {
            (bi.saturating_sub(1)..(bi + 2).min(bw))
                .any(|ii| self.stance_sectors[jj * bw + ii] & around != 0)
        })
    }

    /// Marks with `flag` the pixels whose centre lies under the lateral band
    /// `[left_min, left_max]` (metres to the left of the centre, negative to the right) along
    /// consecutive poses, which must be at most half a pixel apart: a pixel only grazed by the
    /// band's edge is not swept (the checker's rule). Returns how many pixels holding
    /// `count_mask` were newly flagged.
    pub fn sweep_band(
        &mut self,
        poses: &[Pose],
        left_min: f64,
        left_max: f64,
        flag: u8,
        count_mask: u8,
    ) -> usize {
        let mut newly = 0;
        let lats = band_offsets(left_min, left_max, self.res * 0.5);
        let mut trig = HeadingTrig::default();
        for q in poses {
            let (sin_q, cos_q) = trig.of(q.heading);
            for &lat in &lats {
                // `q.local_to_world(0.0, lat)` with the pose's sine and cosine taken once (the
                // same numbers: they were an eighth of the split map's planning time).
                let p = Point::new(q.x - lat * sin_q, q.y + lat * cos_q);
                if let Some((i, j)) = self.world_to_pixel(&p) {
                    let k = self.idx(i, j);
                    let l = self.labels[k];
                    if l & flag == 0 {
                        let c = self.pixel_center(i, j);
                        let lat_c = -(c.x - q.x) * sin_q + (c.y - q.y) * cos_q;
                        if lat_c < left_min - 1e-9 || lat_c > left_max + 1e-9 {
                            continue;
                        }
                        if l & count_mask == count_mask {
                            newly += 1;
                        }
                        self.labels[k] |= flag;
                    }
                }
            }
        }
        newly
    }

    /// The pixels (indices, sorted, each once) that [`Bitmap::sweep_band`] would flag along
    /// `poses` for the band `[left_min, left_max]` (the same sampling and the same rule for a
    /// pixel's centre), without changing any label.
    pub fn band_pixels(&self, poses: &[Pose], left_min: f64, left_max: f64) -> Vec<usize> {
        let mut out = Vec::new();
        let lats = band_offsets(left_min, left_max, self.res * 0.5);
        let mut trig = HeadingTrig::default();
        for q in poses {
            let (sin_q, cos_q) = trig.of(q.heading);
            for &lat in &lats {
                let p = Point::new(q.x - lat * sin_q, q.y + lat * cos_q);
                if let Some((i, j)) = self.world_to_pixel(&p) {
                    let c = self.pixel_center(i, j);
                    let lat_c = -(c.x - q.x) * sin_q + (c.y - q.y) * cos_q;
                    if lat_c >= left_min - 1e-9 && lat_c <= left_max + 1e-9 {
                        out.push(self.idx(i, j));
                    }
                }
            }
        }
        out.sort_unstable();
        out.dedup();
        out
    }
}

/// The lateral offsets at which [`Bitmap::sweep_band`] samples the band `[left_min, left_max]`:
/// `n + 1` evenly spaced from one edge to the other, `n` the fewest steps of at most `step`.
pub fn band_offsets(left_min: f64, left_max: f64, step: f64) -> Vec<f64> {
    let n = ((left_max - left_min) / step).ceil().max(1.0) as usize;
    (0..=n)
        .map(|t| left_min + (left_max - left_min) * t as f64 / n as f64)
        .collect()
}

/// Manhattan (4-neighbour) distance in pixels to the nearest `true` pixel (two passes).
pub fn manhattan_transform(sources: &[bool], w: usize, h: usize) -> Vec<u32> {
    let inf = (w + h) as u32 + 1;
    let mut d: Vec<u32> = sources.iter().map(|&s| if s { 0 } else { inf }).collect();
    for j in 0..h {
        for i in 0..w {
            let k = j * w + i;
            if i > 0 {
                d[k] = d[k].min(d[k - 1] + 1);
            }
            if j > 0 {
                d[k] = d[k].min(d[k - w] + 1);
            }
        }
    }
    for j in (0..h).rev() {
        for i in (0..w).rev() {
            let k = j * w + i;
            if i + 1 < w {
                d[k] = d[k].min(d[k + 1] + 1);
            }
            if j + 1 < h {
                d[k] = d[k].min(d[k + w] + 1);
            }
        }
    }
    d
}

/// Exact squared Euclidean distance (pixels squared) to the nearest `true` pixel, 1e20 or about
/// where there is none (Felzenszwalb and Huttenlocher's separable lower-envelope algorithm).
pub fn euclidean_transform_sq(sources: &[bool], w: usize, h: usize) -> Vec<f64> {
    let mut g = column_distance_sq(sources, w, h);
    let n = w.max(h);
    let mut f = vec![0.0; n];
    let mut out = vec![0.0; n];
    let mut v = vec![0usize; n];
    let mut z = vec![0.0; n + 1];
    // Rows: the lower envelope of the columns' parabolas.
    for j in 0..h {
        f[..w].copy_from_slice(&g[j * w..(j + 1) * w]);
        edt_1d(&f[..w], &mut out[..w], &mut v, &mut z);
        g[j * w..(j + 1) * w].copy_from_slice(&out[..w]);
    }
    g
}

/// The first pass of [`euclidean_transform_sq`]: the squared distance (pixels squared) to the
/// nearest `true` pixel of the same column, 1e20 in a column without one. The lower envelope of
/// a column of zeros and 1e20s is that distance, so two scans of whole rows (down, then up) give
/// the same numbers as the envelope taken column by column, without striding through memory a
/// row at a time (the column pass was most of the transform's time on the 4000 × 1600 split map).
fn column_distance_sq(sources: &[bool], w: usize, h: usize) -> Vec<f64> {
    let inf = 1e20;
    // Distances in pixels first (1e20 + 1 is 1e20: "none" stays none), squared at the end.
    let mut g: Vec<f64> = sources.iter().map(|&s| if s { 0.0 } else { inf }).collect();
    for j in 1..h {
        let (done, row) = g.split_at_mut(j * w);
        let below = &done[(j - 1) * w..];
        for (d, b) in row[..w].iter_mut().zip(below) {
            *d = d.min(b + 1.0);
        }
    }
    for j in (0..h.saturating_sub(1)).rev() {
        let (row, rest) = g.split_at_mut((j + 1) * w);
        let above = &rest[..w];
        for (d, a) in row[j * w..].iter_mut().zip(above) {
            *d = d.min(a + 1.0);
        }
    }
    for d in &mut g {
        if *d < inf {
            *d *= *d;
        }
    }
    g
}

fn edt_1d(f: &[f64], d: &mut [f64], v: &mut [usize], z: &mut [f64]) {
    let n = f.len();
    if n == 0 {
        return;
    }
    let mut k = 0usize;
    v[0] = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        let fq = f[q] + (q * q) as f64;
        let mut s;
        loop {
            let p = v[k];
            s = (fq - (f[p] + (p * p) as f64)) / (2.0 * q as f64 - 2.0 * p as f64);
            if s <= z[k] {
                k -= 1;
            } else {
                break;
            }
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for (q, dq) in d.iter_mut().enumerate().take(n) {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let p = v[k];
        let dx = q as f64 - p as f64;
        *dq = dx * dx + f[p];
    }
}

/// Helpers shared by the unit tests of several modules.
#[cfg(test)]
pub(crate) mod tests_support {
    use super::*;
    use crate::geom::pose;

    /// Outline of a `w` x `h` box room sampled every 2 cm.
    pub(crate) fn box_points(w: f64, h: f64) -> Vec<Point> {
        let mut pts = Vec::new();
        let n = (w / 0.02) as usize;
        for k in 0..=n {
            let x = k as f64 * 0.02;
            pts.push(Point::new(x, 0.0));
            pts.push(Point::new(x, h));
        }
        let n = (h / 0.02) as usize;
        for k in 0..=n {
            let y = k as f64 * 0.02;
            pts.push(Point::new(0.0, y));
            pts.push(Point::new(w, y));
        }
        pts
    }

    /// Labelled box room with the default robot started at its centre.
    pub(crate) fn box_room(w: f64, h: f64) -> (Bitmap, RobotConfig) {
        let mut bm = Bitmap::from_points(&box_points(w, h), 0.05).unwrap();
        bm.compute_fields();
        let robot = RobotConfig::default();
        bm.compute_reachable(&pose(w / 2.0, h / 2.0, 0.0), &robot)
            .unwrap();
        (bm, robot)
    }
}

/// `x.floor()` without the libm call (the default x86-64 target has no rounding instruction, and
/// `floor`/`ceil` were 9 % of the planning time, most of it in the footprint test); exact for
/// |x| < 2^53.
#[inline]
pub(crate) fn floor_fast(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t > x {
        t - 1.0
    } else {
        t
    }
}

/// `x.floor()` as an integer, saturating beyond the range of `i64` (0 for NaN): the integer of
/// [`floor_fast`], converted once.
#[inline]
pub(crate) fn floor_to_i64(x: f64) -> i64 {
    let t = x as i64;
    if t as f64 > x {
        t.saturating_sub(1)
    } else {
        t
    }
}

/// `x.ceil()` without the libm call; exact for |x| < 2^53.
#[inline]
fn ceil_fast(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t < x {
        t + 1.0
    } else {
        t
    }
}

#[cfg(test)]
mod tests {
    use super::tests_support::box_points;
    use super::*;
    use crate::geom::pose;

    #[test]
    fn labels_of_box_room() {
        let mut bm = Bitmap::from_points(&box_points(10.0, 6.0), 0.05).unwrap();
        bm.compute_fields();
        // The grid is roughly 10 m x 6 m plus margins.
        assert!((bm.width as f64 * 0.05 - 10.2).abs() < 0.2, "{}", bm.width);
        // Border pixels are obstacles.
        assert!(!bm.is_free(0, 0) && !bm.is_free(bm.width - 1, bm.height - 1));
        let centre = bm.world_to_pixel(&Point::new(5.0, 3.0)).unwrap();
        assert!(bm.is_free(centre.0, centre.1));
        assert_eq!(bm.label(centre.0, centre.1) & BOUNDARY, 0);
        let near_wall = bm.world_to_pixel(&Point::new(5.0, 0.06)).unwrap();
        assert_ne!(bm.label(near_wall.0, near_wall.1) & BOUNDARY, 0);
        let robot = RobotConfig::default();
        bm.compute_reachable(&pose(5.0, 3.0, 0.0), &robot).unwrap();
        let reach = bm.count(REACHABLE) as f64 * 0.05 * 0.05;
        // Nearly the whole interior is cleanable (corners lose a little).
        assert!(reach > 57.0 && reach < 60.5, "reachable area {reach}");
    }

    #[test]
    fn grid_follows_a_rotated_room() {
        // A 10 m x 4 m room rotated by 30 degrees: the least-area rectangle is the room's
        // own, far smaller than the axis-aligned box.
        let a = 30f64.to_radians();
        let pts: Vec<Point> = box_points(10.0, 4.0)
            .iter()
            .map(|p| Point::new(p.x * a.cos() - p.y * a.sin(), p.x * a.sin() + p.y * a.cos()))
            .collect();
        let bm = Bitmap::from_points(&pts, 0.05).unwrap();
        let d = (bm.angle - a).rem_euclid(std::f64::consts::FRAC_PI_2);
        assert!(
            d.min(std::f64::consts::FRAC_PI_2 - d) < 1e-6,
            "angle {}",
            bm.angle
        );
        let area = bm.width as f64 * bm.height as f64 * 0.0025;
        // Axis-aligned, it would be 10.7 m x 8.5 m = 90 m².
        assert!(area < 10.5 * 4.5, "grid area {area}");
        // Every point falls in an obstacle pixel.
        for p in pts.iter().step_by(37) {
            let (i, j) = bm.world_to_pixel(p).unwrap();
            assert!(!bm.is_free(i, j));
        }
    }

    #[test]
    fn sweeping_a_band_counts_new_pixels_once() {
        let (mut bm, _) = super::tests_support::box_room(10.0, 6.0);
        let poses: Vec<Pose> = (0..=40)
            .map(|k| pose(3.0 + k as f64 * 0.025, 3.0, 0.0))
            .collect();
        let n = bm.sweep_band(&poses, -0.3, 0.3, CLEANED, REACHABLE);
        // About 1.0 m x 0.6 m of 5 cm pixels.
        assert!((230..=275).contains(&n), "{n} pixels");
        assert_eq!(bm.sweep_band(&poses, -0.3, 0.3, CLEANED, REACHABLE), 0);
        assert_eq!(bm.count(CLEANED), n);
    }

    #[test]
    fn band_offsets_span_the_band_in_half_pixel_steps() {
        let lats = band_offsets(-0.35, 0.2, 0.025);
        assert_eq!(lats.len(), 23);
        assert_eq!(lats[0], -0.35);
        assert!((lats[22] - 0.2).abs() < 1e-12);
        assert!(lats
            .windows(2)
            .all(|w| w[1] > w[0] && w[1] - w[0] <= 0.025 + 1e-12));
        // A band of no width still has its two ends.
        assert_eq!(band_offsets(0.1, 0.1, 0.025), vec![0.1, 0.1]);
    }

    #[test]
    fn band_pixels_are_the_pixels_sweep_band_flags() {
        let (mut bm, _) = super::tests_support::box_room(10.0, 6.0);
        // A curved run of poses, turning, so that samples hit some pixels several times.
        let poses: Vec<Pose> = (0..=80)
            .map(|k| {
                let a = k as f64 * 0.02;
                pose(5.0 + 1.5 * a.sin(), 3.0 - 1.5 * a.cos(), a)
            })
            .collect();
        let listed = bm.band_pixels(&poses, -0.35, 0.2);
        assert!(listed.windows(2).all(|w| w[0] < w[1]), "sorted, each once");
        bm.sweep_band(&poses, -0.35, 0.2, CLEANED, 0);
        let flagged: Vec<usize> = (0..bm.labels().len())
            .filter(|&k| bm.labels()[k] & CLEANED != 0)
            .collect();
        assert!(flagged.len() > 500, "{} pixels", flagged.len());
        assert_eq!(listed, flagged);
    }

    #[test]
    fn start_in_collision_is_an_error() {
        let mut bm = Bitmap::from_points(&box_points(10.0, 6.0), 0.05).unwrap();
        bm.compute_fields();
        let err = bm
            .compute_reachable(&pose(0.1, 3.0, 0.0), &RobotConfig::default())
            .unwrap_err();
        assert!(matches!(err, LemonError::StartInCollision { .. }));
    }

    #[test]
    fn forbidden_circle_and_polygon() {
        let mut bm = Bitmap::from_points(&box_points(10.0, 6.0), 0.05).unwrap();
        bm.add_forbidden(&ForbiddenZone::Circle {
            center: Point::new(3.0, 3.0),
            radius: 0.5,
        })
        .unwrap();
        bm.add_forbidden(&ForbiddenZone::Polygon {
            vertices: vec![
                Point::new(6.0, 1.0),
                Point::new(7.0, 1.0),
                Point::new(7.0, 2.0),
            ],
        })
        .unwrap();
        let (i, j) = bm.world_to_pixel(&Point::new(3.2, 3.1)).unwrap();
        assert!(!bm.is_free(i, j));
        let (i, j) = bm.world_to_pixel(&Point::new(6.9, 1.2)).unwrap();
        assert!(!bm.is_free(i, j));
        let (i, j) = bm.world_to_pixel(&Point::new(6.1, 1.9)).unwrap();
        assert!(bm.is_free(i, j));
        assert!(bm
            .add_forbidden(&ForbiddenZone::Circle {
                center: Point::new(0.0, 0.0),
                radius: f64::NAN
            })
            .is_err());
    }

    #[test]
    fn distance_transforms_match_brute_force() {
        let (w, h) = (23, 17);
        let mut src = vec![false; w * h];
        for &(i, j) in &[(3, 4), (20, 1), (11, 15), (0, 16)] {
            src[j * w + i] = true;
        }
        let man = manhattan_transform(&src, w, h);
        let euc = euclidean_transform_sq(&src, w, h);
        for j in 0..h {
            for i in 0..w {
                let mut bm = u32::MAX;
                let mut be = f64::MAX;
                for jj in 0..h {
                    for ii in 0..w {
                        if src[jj * w + ii] {
                            let di = (i as i64 - ii as i64).abs();
                            let dj = (j as i64 - jj as i64).abs();
                            bm = bm.min((di + dj) as u32);
                            be = be.min((di * di + dj * dj) as f64);
                        }
                    }
                }
                assert_eq!(man[j * w + i], bm);
                assert_eq!(euc[j * w + i], be);
            }
        }
    }

    #[test]
    fn column_distances_match_brute_force() {
        // Columns with no source, with one and with several; the rows' pass then the whole
        // transform, against the nearest source found by search.
        let (w, h) = (9, 31);
        let mut src = vec![false; w * h];
        for &(i, j) in &[
            (1, 0),
            (2, 30),
            (3, 7),
            (3, 8),
            (3, 25),
            (5, 15),
            (8, 3),
            (8, 29),
        ] {
            src[j * w + i] = true;
        }
        let col = column_distance_sq(&src, w, h);
        let euc = euclidean_transform_sq(&src, w, h);
        for i in 0..w {
            for j in 0..h {
                let nearest = (0..h)
                    .filter(|&jj| src[jj * w + i])
                    .map(|jj| ((j as f64) - jj as f64).powi(2))
                    .fold(1e20, f64::min);
                assert_eq!(col[j * w + i], nearest, "column {i}, row {j}");
                let mut best = f64::MAX;
                for jj in 0..h {
                    for ii in 0..w {
                        if src[jj * w + ii] {
                            let (di, dj) = (i as f64 - ii as f64, j as f64 - jj as f64);
                            best = best.min(di * di + dj * dj);
                        }
                    }
                }
                assert_eq!(euc[j * w + i], best);
            }
        }
        let none = euclidean_transform_sq(&[false; 12], 4, 3);
        assert!(none.iter().all(|&d| d >= 1e20));
    }

    #[test]
    fn footprint_check_against_wall() {
        let mut bm = Bitmap::from_points(&box_points(10.0, 6.0), 0.05).unwrap();
        bm.compute_fields();
        let robot = RobotConfig::default();
        // Body 0.35 m half width: at 0.45 m from the wall it fits, at 0.30 m it does not.
        assert!(bm.footprint_free(&pose(5.0, 0.45, 0.0), &robot));
        assert!(!bm.footprint_free(&pose(5.0, 0.30, 0.0), &robot));
        // Turned across the wall, the 0.5 m half length collides at 0.45 m.
        assert!(!bm.footprint_free(&pose(5.0, 0.45, std::f64::consts::FRAC_PI_2), &robot));
        assert!(!bm.footprint_free(&pose(-3.0, 3.0, 0.0), &robot));
    }

    #[test]
    fn fast_floor_and_ceil_agree_with_libm() {
        let mut x = 0.123f64;
        for k in 0..10_000 {
            x = (x * 7.77 + 0.3141).fract();
            let v = (x - 0.5) * 2.0f64.powi(k % 40) + [0.0, 1.0, -1.0][k as usize % 3];
            for v in [v, v.round(), -v.round(), v + 0.5] {
                assert_eq!(floor_fast(v), v.floor(), "{v}");
                assert_eq!(ceil_fast(v), v.ceil(), "{v}");
                assert_eq!(floor_to_i64(v), v.floor() as i64, "{v}");
            }
        }
        for v in [
            -0.0,
            -1e-300,
            1e300,
            -1e300,
            9.3e18,
            -9.3e18,
            f64::NAN,
            f64::INFINITY,
        ] {
            assert_eq!(floor_to_i64(v), v.floor() as i64, "{v}");
        }
    }

    /// A box of `size` (m) at 5 cm, with pseudo-random specks (`seed`, count) 0.2 m inside its
    /// walls and a steep wall of points from `from` stepping `dx` across and 5 cm up: a grid turned
    /// to no axis, for the footprint tests. Distance fields computed.
    fn speckled_box(
        (width, height): (f64, f64),
        (seed, specks): (f64, usize),
        (from, dx, points): (Point, f64, usize),
    ) -> Bitmap {
        let mut pts = box_points(width, height);
        let mut x = seed;
        for k in 0..specks {
            x = (x * 3.7 + 0.113).fract();
            let y = ((k as f64) * 0.618).fract();
            pts.push(Point::new(
                0.2 + (width - 0.4) * x,
                0.2 + (height - 0.4) * y,
            ));
        }
        for k in 0..points {
            pts.push(Point::new(from.x + dx * k as f64, from.y + 0.05 * k as f64));
        }
        let mut bm = Bitmap::from_points(&pts, 0.05).unwrap();
        bm.compute_fields();
        bm
    }

    #[test]
    fn stance_masks_agree_with_a_pixel_by_pixel_test() {
        // Speckle, a wall and a turned grid: the bit-parallel free headings of every pixel the
        // clearance does not decide are those of a test of each obstacle pixel centre against
        // the body grown by STANCE_MARGIN, both robots.
        let mut bm = speckled_box((7.0, 4.0), (0.29, 40), (Point::new(3.0, 0.5), 0.02, 40));
        let (w, h) = (bm.width, bm.height);
        for k in 0..w * h {
            if bm.labels[k] & OBSTACLE == 0 {
                bm.labels[k] |= CENTER_OK;
            }
        }
        for robot in [RobotConfig::default(), RobotConfig::preset("home").unwrap()] {
            let body = BodyStances::new(bm.res, &robot);
            let masks = body.tight_masks(&bm);
            let (pl, pw) = (
                (robot.length / 2.0 + STANCE_MARGIN) / bm.res,
                (robot.width / 2.0 + STANCE_MARGIN) / bm.res,
            );
            let mut tested = 0;
            for k in 0..w * h {
                let mask = masks.get(&(k as u32)).copied().unwrap_or(0);
                let c = bm.clearance[k] as f64;
                if bm.labels[k] & CENTER_OK == 0 || c < body.inner || c >= body.outer {
                    assert_eq!(mask, 0);
                    continue;
                }
                let (i, j) = ((k % w) as i64, (k / w) as i64);
                for b in 0..BODY_HEADINGS {
                    let (sn, cs) =
                        (b as f64 * std::f64::consts::PI / BODY_HEADINGS as f64).sin_cos();
                    let r = pl.hypot(pw).ceil() as i64 + 1;
                    let mut free = true;
                    for dj in -r..=r {
                        for di in -r..=r {
                            let (du, dv) = (di as f64, dj as f64);
                            let inside =
                                (cs * du + sn * dv).abs() < pl && (-sn * du + cs * dv).abs() < pw;
                            let (a, bb) = (i + di, j + dj);
                            let off = a < 0 || bb < 0 || a >= w as i64 || bb >= h as i64;
                            if inside
                                && (off || bm.labels[bb as usize * w + a as usize] & OBSTACLE != 0)
                            {
                                free = false;
                            }
                        }
                    }
                    assert_eq!(mask & (1 << b) != 0, free, "pixel {i},{j} heading {b}");
                }
                tested += 1;
            }
            assert!(tested > 500, "{tested} pixels tested");
        }
    }

    #[test]
    fn a_room_whose_door_passes_the_disc_but_not_the_body_is_not_reachable() {
        // A 0.9 m corridor along y = 0 and a room above it behind a 0.75 m door in the
        // corridor's wall: the scrubber's 0.7 m disc goes through, its 0.7 m x 1 m body would
        // have to turn a right angle inside the corridor to face the door.
        let room = |corridor: f64, door: f64| {
            let mut pts = box_points(10.0, 5.0);
            for k in 0..=200 {
                let x = k as f64 * 0.05;
                if !(5.0..5.0 + door).contains(&x) {
                    pts.push(Point::new(x, corridor));
                }
            }
            let mut bm = Bitmap::from_points(&pts, 0.05).unwrap();
            bm.compute_fields();
            bm.compute_reachable(&pose(1.0, corridor / 2.0, 0.0), &RobotConfig::default())
                .unwrap();
            let inside = bm.world_to_pixel(&Point::new(5.0, 3.0)).unwrap();
            let far = bm.world_to_pixel(&Point::new(8.0, corridor / 2.0)).unwrap();
            // A link's goal in the room is known to be out of reach before any search.
            let in_room = bm.stance_reachable(&pose(5.0, 3.0, 0.0));
            assert_eq!(in_room, bm.label(inside.0, inside.1) & CENTER_OK != 0);
            assert!(bm.stance_reachable(&pose(8.0, corridor / 2.0, 0.0)));
            (
                bm.label(inside.0, inside.1) & (CENTER_OK | REACHABLE),
                bm.label(far.0, far.1) & CENTER_OK,
            )
        };
        assert_eq!(room(0.9, 0.75), (0, CENTER_OK));
        // Where the body can swing its end into the door, or a wider door, it gets in.
        assert_eq!(room(1.0, 0.75), (CENTER_OK | REACHABLE, CENTER_OK));
        assert_eq!(room(0.9, 1.0), (CENTER_OK | REACHABLE, CENTER_OK));
    }

    #[test]
    fn row_interval_footprint_test_agrees_with_the_pixel_scan() {
        // A turned grid with speckle and walls: the fast test and the scan agree everywhere.
        let bm = speckled_box((8.0, 5.0), (0.37, 25), (Point::new(4.0, 1.0), 0.01, 60));
        // The scrubber (long body) and the home robot (square one).
        for robot in [
            RobotConfig::default(),
            RobotConfig::preset("home").expect("the home preset exists"),
        ] {
            footprint_tests_agree(&bm, &robot);
        }
    }

    fn footprint_tests_agree(bm: &Bitmap, robot: &RobotConfig) {
        let (mut free, mut blocked, mut discs_free, mut discs_blocked) = (0, 0, 0, 0);
        let mut r = 0.71f64;
        // One trigonometry cache across poses whose headings change every other pose.
        let mut trig = HeadingTrig::default();
        for _ in 0..20_000 {
            let mut next = || {
                r = (r * 9.31 + 0.377).fract();
                r
            };
            let q = pose(-0.5 + 9.0 * next(), -0.5 + 6.0 * next(), 7.0 * next() - 3.5);
            for margin in [0.0, 0.002, 0.1] {
                let fast = bm.footprint_free_with_margin(&q, robot, margin);
                let again = pose(q.x + 0.01, q.y, q.heading);
                for p in [q, again] {
                    assert_eq!(
                        bm.footprint_free_with_trig(&p, robot, margin, &mut trig),
                        bm.footprint_free_with_margin(&p, robot, margin),
                        "{p:?} margin {margin}, the sine and cosine kept"
                    );
                }
                let (half_l, half_w) = (robot.length / 2.0 + margin, robot.width / 2.0 + margin);
                let slow = bm.footprint_scan(&q, half_l, half_w);
                assert_eq!(fast, slow, "{q:?} margin {margin}");
                if fast {
                    free += 1;
                } else {
                    blocked += 1;
                }
                if let Some((i, j)) = bm.world_to_pixel(&q.point()) {
                    let (cu, cv) = bm.to_local(&q.point());
                    let c = bm.clearance[bm.idx(i, j)] as f64;
                    let slack = bm.res * std::f64::consts::FRAC_1_SQRT_2;
                    let (s, co) = (q.heading - bm.angle).sin_cos();
                    if let Some(d) = bm.three_discs(cu, cv, (co, s), half_l, half_w, c, slack) {
                        // Decided by the discs alone: the scan must agree.
                        assert_eq!(d, slow, "{q:?} margin {margin}: decided by the discs");
                        if d {
                            discs_free += 1;
                        } else {
                            discs_blocked += 1;
                        }
                    }
                }
            }
        }
        assert!(
            free > 1000 && blocked > 1000 && discs_free > 100 && discs_blocked > 100,
            "{free} free, {blocked} blocked; by the discs {discs_free} free, {discs_blocked} blocked"
        );
    }
}
