//! Hough transforms over BOUNDARY pixels (thesis algorithm C-1 and section C.3.2).
//!
//! The discretisation is derived from the robot and the map instead of being asked from
//! the user: rho steps by one pixel, theta by the angle under which one pixel is seen over a
//! wall worth following (four robot lengths); each peak is then refined by a total least
//! squares fit over the pixels within the side-brush tolerance, so the final line angle is
//! not limited by the accumulator resolution.

use std::f64::consts::PI;

/// A line in grid pixel coordinates: points p with p.x cos(theta) + p.y sin(theta) = rho.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoughLine {
    /// Signed distance from the grid origin (pixels).
    pub rho: f64,
    /// Normal angle in [0, pi) (rad).
    pub theta: f64,
    /// Number of pixels that voted for the accumulator cell (before refinement).
    pub votes: u32,
}

/// Incremental line accumulator: pixels can be removed, which withdraws their votes.
#[derive(Debug, Clone)]
pub struct LineAccumulator {
    n_theta: usize,
    n_rho: usize,
    rho_offset: f64,
    cos_t: Vec<f64>,
    sin_t: Vec<f64>,
    acc: Vec<u32>,
    dead: Vec<bool>,
    /// Most votes of a live cell in each block of `BLOCK` cells (0 when none): [`Self::best`]
    /// scans the blocks, not every cell (the wall stage asks for a peak a thousand times).
    block_max: Vec<u32>,
    /// Blocks whose maximum may have dropped (a vote withdrawn from or a kill of a cell at it).
    stale: Vec<bool>,
}

/// Cells per block of [`LineAccumulator::best`]'s index.
const BLOCK: usize = 512;

impl LineAccumulator {
    /// New empty accumulator for a `width` x `height` grid with `n_theta` angle bins.
    pub fn new(width: usize, height: usize, n_theta: usize) -> Self {
        let diag = ((width * width + height * height) as f64).sqrt().ceil();
        let n_rho = 2 * diag as usize + 3;
        let mut cos_t = Vec::with_capacity(n_theta);
        let mut sin_t = Vec::with_capacity(n_theta);
        for k in 0..n_theta {
            let t = PI * k as f64 / n_theta as f64;
            cos_t.push(t.cos());
            sin_t.push(t.sin());
        }
        Self {
            n_theta,
            n_rho,
            rho_offset: diag + 1.0,
            cos_t,
            sin_t,
            acc: vec![0; n_theta * n_rho],
            dead: vec![false; n_theta * n_rho],
            block_max: vec![0; (n_theta * n_rho).div_ceil(BLOCK)],
            stale: vec![false; (n_theta * n_rho).div_ceil(BLOCK)],
        }
    }

    /// Number of theta bins derived from a reference segment length in pixels: the angular
    /// step is the angle under which two pixels are seen from that length.
    pub fn theta_bins_for(reference_len_px: f64) -> usize {
        let step = (2.0 / reference_len_px.max(4.0))
            .atan()
            .clamp(0.25f64.to_radians(), 2f64.to_radians());
        (PI / step).ceil() as usize
    }

    #[inline]
    fn rho_index(&self, x: f64, y: f64, t: usize) -> usize {
        ((x * self.cos_t[t] + y * self.sin_t[t]) + self.rho_offset).round() as usize
    }

    /// Adds (`sign` = 1) or withdraws (`sign` = -1) the votes of the pixel centre (x, y).
    pub fn vote(&mut self, x: f64, y: f64, sign: i32) {
        for t in 0..self.n_theta {
            let r = self.rho_index(x, y, t);
            let k = r * self.n_theta + t;
            let old = self.acc[k];
            let new = if sign > 0 {
                old + 1
            } else {
                old.saturating_sub(1)
            };
            self.acc[k] = new;
            if self.dead[k] {
                continue;
            }
            let b = k / BLOCK;
            if new > self.block_max[b] {
                self.block_max[b] = new;
            } else if new < old && old == self.block_max[b] {
                self.stale[b] = true;
            }
        }
    }

    /// The live cell with the most votes (the first such cell in the order of the cells).
    pub fn best(&mut self) -> Option<HoughLine> {
        for b in 0..self.block_max.len() {
            if self.stale[b] {
                self.stale[b] = false;
                let cells = b * BLOCK..((b + 1) * BLOCK).min(self.acc.len());
                self.block_max[b] = self.acc[cells.clone()]
                    .iter()
                    .zip(&self.dead[cells])
                    .filter(|(_, &d)| !d)
                    .map(|(&v, _)| v)
                    .max()
                    .unwrap_or(0);
            }
        }
        // The first block with the most votes holds the first cell with them.
        let mut top: Option<(u32, usize)> = None;
        for (b, &m) in self.block_max.iter().enumerate() {
            if m > 0 && top.map(|t| m > t.0).unwrap_or(true) {
                top = Some((m, b));
            }
        }
        let (v, b) = top?;
        let k = (b * BLOCK..((b + 1) * BLOCK).min(self.acc.len()))
            .find(|&k| !self.dead[k] && self.acc[k] == v)?;
        let r = k / self.n_theta;
        let t = k % self.n_theta;
        Some(HoughLine {
            rho: r as f64 - self.rho_offset,
            theta: PI * t as f64 / self.n_theta as f64,
            votes: v,
        })
    }

    /// The live cell with the most votes, by a scan of every cell: [`Self::best`] without its
    /// index, to test it against.
    #[cfg(test)]
    fn best_by_scan(&self) -> Option<HoughLine> {
        let mut best: Option<(u32, usize)> = None;
        for (k, (&v, &d)) in self.acc.iter().zip(&self.dead).enumerate() {
            if !d && v > 0 && best.map(|b| v > b.0).unwrap_or(true) {
                best = Some((v, k));
            }
        }
        best.map(|(v, k)| {
            let r = k / self.n_theta;
            let t = k % self.n_theta;
            HoughLine {
                rho: r as f64 - self.rho_offset,
                theta: PI * t as f64 / self.n_theta as f64,
                votes: v,
            }
        })
    }

    /// Excludes a cell (and its immediate rho neighbours) from later peaks.
    pub fn kill(&mut self, line: &HoughLine) {
        let t = ((line.theta / PI * self.n_theta as f64).round() as usize) % self.n_theta;
        let r = (line.rho + self.rho_offset).round() as usize;
        for rr in r.saturating_sub(1)..=(r + 1).min(self.n_rho - 1) {
            let k = rr * self.n_theta + t;
            self.dead[k] = true;
            self.stale[k / BLOCK] = true;
        }
    }
}

/// Refines a line by total least squares over the points within a band around it, the
/// band narrowing from three times `tol` to `tol` pixels; each round lets the band reach
/// further along a long wall, so rounds go on until the inlier set stops growing (at most
/// twelve). Returns the refined line and the final inlier count.
pub fn refine_line(points: &[(f64, f64)], line: &HoughLine, tol0: f64) -> (HoughLine, usize) {
    let mut cur = *line;
    let mut count = 0;
    let mut prev_count = usize::MAX;
    let bands = [3.0, 3.0, 2.0, 2.0, 1.5, 1.5, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0];
    for (round, f) in bands.iter().enumerate() {
        let tol = f * tol0;
        if round >= 8 && count == prev_count {
            break;
        }
        prev_count = count;
        let (c, s) = (cur.theta.cos(), cur.theta.sin());
        let inl: Vec<&(f64, f64)> = points
            .iter()
            .filter(|p| (p.0 * c + p.1 * s - cur.rho).abs() <= tol)
            .collect();
        count = inl.len();
        if inl.len() < 3 {
            return (cur, count);
        }
        let n = inl.len() as f64;
        let mx = inl.iter().map(|p| p.0).sum::<f64>() / n;
        let my = inl.iter().map(|p| p.1).sum::<f64>() / n;
        let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
        for p in &inl {
            let dx = p.0 - mx;
            let dy = p.1 - my;
            sxx += dx * dx;
            syy += dy * dy;
            sxy += dx * dy;
        }
        // Direction of largest spread; the normal is perpendicular to it.
        let dir = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        let mut theta = dir + PI / 2.0;
        theta = theta.rem_euclid(PI);
        let rho = mx * theta.cos() + my * theta.sin();
        // Do not let the fit wander to another line.
        if (theta - line.theta)
            .abs()
            .min(PI - (theta - line.theta).abs())
            > 5f64.to_radians()
        {
            return (cur, count);
        }
        cur = HoughLine {
            rho,
            theta,
            votes: line.votes,
        };
    }
    (cur, count)
}

/// A circle found by the circular Hough transform, in grid pixel coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoughCircle {
    /// Centre x (pixels).
    pub cx: f64,
    /// Centre y (pixels).
    pub cy: f64,
    /// Radius of the boundary-pixel ring (pixels).
    pub radius: f64,
    /// Fraction of the ring found in the boundary pixels.
    pub support: f64,
}

/// Circular Hough transform for one operator-given radius (pixels): every point votes once
/// for each centre at that distance give or take one pixel (drawn or scanned pillars come
/// out a pixel larger or smaller); peaks whose ring, at the best-fitting radius of that
/// band, is at least 60 % present are kept.
pub fn find_circles(
    points: &[(f64, f64)],
    width: usize,
    height: usize,
    radius: f64,
) -> Vec<HoughCircle> {
    if radius < 1.0 || points.is_empty() {
        return Vec::new();
    }
    let mut acc = vec![0u16; width * height];
    let n_ang = (2.0 * PI * radius).ceil().max(8.0) as usize * 2;
    let ring: Vec<(f64, f64)> = (0..n_ang)
        .map(|k| {
            let a = 2.0 * PI * k as f64 / n_ang as f64;
            (radius * a.cos(), radius * a.sin())
        })
        .collect();
    let mut stamp = vec![u32::MAX; width * height];
    let rings: Vec<Vec<(f64, f64)>> = [-1.0, -0.5, 0.0, 0.5, 1.0]
        .iter()
        .map(|dr| {
            ring.iter()
                .map(|(x, y)| (x * (radius + dr) / radius, y * (radius + dr) / radius))
                .collect()
        })
        .collect();
    for (pi, p) in points.iter().enumerate() {
        for (dx, dy) in rings.iter().flatten() {
            let x = (p.0 + dx).floor();
            let y = (p.1 + dy).floor();
            if x < 0.0 || y < 0.0 || x >= width as f64 || y >= height as f64 {
                continue;
            }
            let k = y as usize * width + x as usize;
            // One vote per point and centre cell.
            if stamp[k] != pi as u32 {
                stamp[k] = pi as u32;
                acc[k] = acc[k].saturating_add(1);
            }
        }
    }
    // Expected votes of a perfect ring: its perimeter in pixels.
    let expected = 2.0 * PI * radius;
    let threshold = (0.5 * expected).max(6.0) as u16;
    let mut out = Vec::new();
    // Presence grid of points to measure ring support.
    let mut present = vec![false; width * height];
    for p in points {
        let (x, y) = (p.0.floor(), p.1.floor());
        if x >= 0.0 && y >= 0.0 && (x as usize) < width && (y as usize) < height {
            present[y as usize * width + x as usize] = true;
        }
    }
    while let Some((k, &v)) = acc.iter().enumerate().max_by_key(|(_, &v)| v) {
        if v < threshold {
            break;
        }
        let (ci, cj) = (k % width, k / width);
        // Sub-pixel centre: vote-weighted mean over the 3x3 neighbourhood.
        let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
        for jj in cj.saturating_sub(1)..=(cj + 1).min(height - 1) {
            for ii in ci.saturating_sub(1)..=(ci + 1).min(width - 1) {
                let w = acc[jj * width + ii] as f64;
                sx += w * (ii as f64 + 0.5);
                sy += w * (jj as f64 + 0.5);
                sw += w;
            }
        }
        let (cx, cy) = (sx / sw, sy / sw);
        // Suppress the neighbourhood of this peak.
        let rr = radius.ceil() as isize;
        for dj in -rr..=rr {
            for di in -rr..=rr {
                let ii = ci as isize + di;
                let jj = cj as isize + dj;
                if ii >= 0 && jj >= 0 && (ii as usize) < width && (jj as usize) < height {
                    acc[jj as usize * width + ii as usize] = 0;
                }
            }
        }
        // Ring support: share of ring samples with a point within one pixel, at the best
        // radius of the band.
        let mut best = (0.0, radius);
        for (k, dr) in [-1.0, -0.5, 0.0, 0.5, 1.0].iter().enumerate() {
            let mut hit = 0;
            for (dx, dy) in &rings[k] {
                let x = cx + dx;
                let y = cy + dy;
                let mut found = false;
                'n: for oy in [-1.0, 0.0, 1.0] {
                    for ox in [-1.0, 0.0, 1.0] {
                        let (xx, yy) = ((x + ox).floor(), (y + oy).floor());
                        if xx >= 0.0
                            && yy >= 0.0
                            && (xx as usize) < width
                            && (yy as usize) < height
                            && present[yy as usize * width + xx as usize]
                        {
                            found = true;
                            break 'n;
                        }
                    }
                }
                if found {
                    hit += 1;
                }
            }
            let support = hit as f64 / ring.len() as f64;
            if support > best.0 + 1e-9 {
                best = (support, radius + dr);
            }
        }
        if best.0 >= 0.6 {
            out.push(HoughCircle {
                cx,
                cy,
                radius: best.1,
                support: best.0,
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_indexed_peak_is_the_scanned_peak() {
        // Votes added, withdrawn and cells killed in a pseudo-random order: after each step the
        // block index gives the cell a scan of every cell gives.
        let mut acc = LineAccumulator::new(90, 60, 40);
        let mut r = 0.37f64;
        let mut next = || {
            r = (r * 7.31 + 0.173).fract();
            r
        };
        let mut voted: Vec<(f64, f64)> = Vec::new();
        for step in 0..3000 {
            let roll = next();
            if roll < 0.6 || voted.is_empty() {
                // Pixels on a few lines, so that peaks tie and move.
                let (x, y) = if next() < 0.5 {
                    ((90.0 * next()).floor() + 0.5, 20.5)
                } else {
                    (30.5, (60.0 * next()).floor() + 0.5)
                };
                acc.vote(x, y, 1);
                voted.push((x, y));
            } else if roll < 0.95 {
                let k = (next() * voted.len() as f64) as usize % voted.len();
                let (x, y) = voted.swap_remove(k);
                acc.vote(x, y, -1);
            } else if let Some(line) = acc.best_by_scan() {
                acc.kill(&line);
            }
            assert_eq!(acc.best(), acc.best_by_scan(), "step {step}");
        }
    }

    #[test]
    fn finds_the_walls_of_a_synthetic_room() {
        // Boundary of a 120 x 80 pixel room rotated by 20 degrees.
        let a = 20f64.to_radians();
        let mut pts = Vec::new();
        let rot = |u: f64, v: f64| {
            (
                60.0 + u * a.cos() - v * a.sin(),
                20.0 + u * a.sin() + v * a.cos(),
            )
        };
        for k in 0..120 {
            pts.push(rot(k as f64, 0.0));
            pts.push(rot(k as f64, 80.0));
        }
        for k in 0..80 {
            pts.push(rot(0.0, k as f64));
            pts.push(rot(120.0, k as f64));
        }
        let pts: Vec<(f64, f64)> = pts
            .iter()
            .map(|p| (p.0.floor() + 0.5, p.1.floor() + 0.5))
            .collect();
        let mut acc = LineAccumulator::new(220, 200, LineAccumulator::theta_bins_for(80.0));
        for p in &pts {
            acc.vote(p.0, p.1, 1);
        }
        let best = acc.best().unwrap();
        let (refined, n) = refine_line(&pts, &best, 1.5);
        // The strongest line is one of the long walls, whose normal is at 110 degrees.
        let expect = (a + PI / 2.0).rem_euclid(PI);
        assert!(
            (refined.theta - expect).abs() < 0.3f64.to_radians(),
            "theta {} vs {}",
            refined.theta,
            expect
        );
        assert!(n >= 110, "inliers {n}");
        // Withdrawing that wall's pixels leaves the other long wall on top.
        let (c, s) = (refined.theta.cos(), refined.theta.sin());
        for p in pts
            .iter()
            .filter(|p| (p.0 * c + p.1 * s - refined.rho).abs() <= 1.5)
        {
            acc.vote(p.0, p.1, -1);
        }
        let second = acc.best().unwrap();
        let (second, _) = refine_line(&pts, &second, 1.5);
        assert!((second.theta - expect).abs() < 0.5f64.to_radians());
        assert!(
            (second.rho - refined.rho).abs() > 70.0,
            "other wall is 80 px away"
        );
    }

    #[test]
    fn finds_a_pillar_but_not_a_wall() {
        let mut pts = Vec::new();
        for k in 0..60 {
            let a = 2.0 * PI * k as f64 / 60.0;
            pts.push((
                (40.0 + 7.0 * a.cos()).floor() + 0.5,
                (30.0 + 7.0 * a.sin()).floor() + 0.5,
            ));
        }
        for k in 0..100 {
            pts.push((k as f64 + 0.5, 5.5));
        }
        let circles = find_circles(&pts, 100, 60, 7.0);
        assert_eq!(circles.len(), 1, "{circles:?}");
        assert!((circles[0].cx - 40.0).abs() < 1.0 && (circles[0].cy - 30.0).abs() < 1.0);
        // A pillar drawn a pixel larger than the operator's radius is still found.
        let circles = find_circles(&pts, 100, 60, 6.0);
        assert_eq!(circles.len(), 1, "{circles:?}");
        assert!((circles[0].radius - 7.0).abs() <= 0.5, "{circles:?}");
        // A radius far from the real one finds nothing.
        assert!(find_circles(&pts, 100, 60, 12.0).is_empty());
    }
}
