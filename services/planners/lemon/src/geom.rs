//! Small 2-D geometry helpers: poses, angles, hulls, oriented rectangles, polygons.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// A planar point in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Point {
    /// x coordinate (m).
    pub x: f64,
    /// y coordinate (m).
    pub y: f64,
}

impl Point {
    /// Creates a point.
    pub fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }
    /// Euclidean distance to another point.
    pub fn dist(&self, o: &Point) -> f64 {
        // Not `hypot`: its overflow guard costs a libm call, and it was 10 % of the planning time.
        let (dx, dy) = (self.x - o.x, self.y - o.y);
        (dx * dx + dy * dy).sqrt()
    }
}

/// A robot configuration: position (m) and heading (rad), the one pose of every platform of the
/// mesh (`transhumus_proto::geometry::Pose`; `heading` is the thesis's θ).
pub use transhumus_proto::geometry::Pose;

/// A pose from its coordinates, the heading kept as given (not wrapped: the planner's searches
/// compare headings themselves).
pub fn pose(x: f64, y: f64, heading: f64) -> Pose {
    Pose { x, y, heading }
}

/// What the planner asks of a pose beyond the shared type, in its own [`Point`].
pub trait PoseExt {
    /// The same place with the heading turned by half a turn.
    fn flipped(&self) -> Pose;
    /// Position of the pose.
    fn point(&self) -> Point;
    /// Point at `forward` metres ahead and `left` metres to the left, in the world frame.
    fn local_to_world(&self, forward: f64, left: f64) -> Point;
}

impl PoseExt for Pose {
    fn flipped(&self) -> Pose {
        pose(self.x, self.y, wrap_angle(self.heading + PI))
    }
    fn point(&self) -> Point {
        Point::new(self.x, self.y)
    }
    fn local_to_world(&self, forward: f64, left: f64) -> Point {
        let (s, c) = self.heading.sin_cos();
        Point::new(
            self.x + forward * c - left * s,
            self.y + forward * s + left * c,
        )
    }
}

/// The sine and cosine of successive headings, taken again only when the heading changes (the
/// poses of a lane share one): the same numbers as `heading.sin_cos()` each time.
#[derive(Debug, Clone, Copy, Default)]
pub struct HeadingTrig {
    /// The last heading (its bits) with its sine and cosine.
    last: Option<(u64, (f64, f64))>,
}

impl HeadingTrig {
    /// `heading.sin_cos()`.
    #[inline]
    pub fn of(&mut self, heading: f64) -> (f64, f64) {
        // Compared bit for bit: -0.0 and 0.0 have sines of opposite signs.
        match self.last {
            Some((bits, sc)) if bits == heading.to_bits() => sc,
            _ => {
                let sc = heading.sin_cos();
                self.last = Some((heading.to_bits(), sc));
                sc
            }
        }
    }
}

/// Wraps an angle into (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let mut v = a.rem_euclid(2.0 * PI);
    if v > PI {
        v -= 2.0 * PI;
    }
    v
}

/// Convex hull (Andrew's monotone chain), counter-clockwise, without collinear points.
pub fn convex_hull(points: &[Point]) -> Vec<Point> {
    let mut p: Vec<Point> = points.to_vec();
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross =
        |o: &Point, a: &Point, b: &Point| (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
    let mut hull: Vec<Point> = Vec::with_capacity(2 * p.len());
    for pt in p.iter() {
        while hull.len() >= 2 && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], pt) <= 0.0 {
            hull.pop();
        }
        hull.push(*pt);
    }
    let lower = hull.len() + 1;
    for pt in p.iter().rev().skip(1) {
        while hull.len() >= lower && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], pt) <= 0.0
        {
            hull.pop();
        }
        hull.push(*pt);
    }
    hull.pop();
    hull
}

/// An oriented rectangle: `origin` is its corner of least local coordinates, `angle` the
/// direction of its local x axis, and `width` x `height` its size along the local axes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OrientedRect {
    /// World position of the local (0, 0) corner.
    pub origin: Point,
    /// Direction of the local x axis (rad).
    pub angle: f64,
    /// Extent along the local x axis (m).
    pub width: f64,
    /// Extent along the local y axis (m).
    pub height: f64,
}

/// Smallest-area rectangle enclosing the points, among the orientations of the hull edges
/// (the optimum is always aligned with one of them), with the local x axis along the
/// longer side. Falls back to an axis-aligned box for fewer than three distinct points.
pub fn min_area_rect(points: &[Point]) -> OrientedRect {
    let hull = convex_hull(points);
    let mut best: Option<(f64, OrientedRect)> = None;
    let mut angles: Vec<f64> = vec![0.0];
    if hull.len() >= 3 {
        for i in 0..hull.len() {
            let a = hull[i];
            let b = hull[(i + 1) % hull.len()];
            angles.push((b.y - a.y).atan2(b.x - a.x).rem_euclid(PI / 2.0));
        }
    }
    let src: &[Point] = if hull.len() >= 3 { &hull } else { points };
    for &ang in &angles {
        let (s, c) = ang.sin_cos();
        let (mut minu, mut maxu, mut minv, mut maxv) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in src {
            let u = p.x * c + p.y * s;
            let v = -p.x * s + p.y * c;
            minu = minu.min(u);
            maxu = maxu.max(u);
            minv = minv.min(v);
            maxv = maxv.max(v);
        }
        let area = (maxu - minu) * (maxv - minv);
        let rect = OrientedRect {
            origin: Point::new(minu * c - minv * s, minu * s + minv * c),
            angle: ang,
            width: maxu - minu,
            height: maxv - minv,
        };
        // Prefer the axis-aligned candidate when areas tie (within 0.1 %).
        let better = match &best {
            None => true,
            Some((ba, _)) => area < ba * 0.999,
        };
        if better {
            best = Some((area, rect));
        }
    }
    let mut r = best.map(|b| b.1).unwrap_or(OrientedRect {
        origin: Point::default(),
        angle: 0.0,
        width: 0.0,
        height: 0.0,
    });
    if r.height > r.width {
        // Rotate the local frame by +90 degrees: new x = old y, new y = -old x.
        let (s, c) = r.angle.sin_cos();
        let new_origin = Point::new(r.origin.x + r.width * c, r.origin.y + r.width * s);
        r = OrientedRect {
            origin: new_origin,
            angle: r.angle + PI / 2.0,
            width: r.height,
            height: r.width,
        };
    }
    r
}

/// True when the point is inside the polygon (even-odd rule).
pub fn point_in_polygon(p: &Point, poly: &[Point]) -> bool {
    let mut inside = false;
    let n = poly.len();
    if n < 3 {
        return false;
    }
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (poly[i], poly[j]);
        if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
            inside = !inside;
        }
        j = i;
    }
    inside
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_trig_is_sin_cos() {
        let mut trig = HeadingTrig::default();
        for h in [0.0, 0.0, -0.0, 1.0, 1.0, PI, -PI, PI, 0.5, 0.5] {
            let (s, c) = trig.of(h);
            let (es, ec) = f64::sin_cos(h);
            assert!(
                s.to_bits() == es.to_bits() && c.to_bits() == ec.to_bits(),
                "{h}"
            );
        }
        assert!(trig.of(f64::NAN).0.is_nan());
    }

    #[test]
    fn hull_of_square_with_inner_points() {
        let pts = vec![
            Point::new(0.0, 0.0),
            Point::new(1.0, 0.0),
            Point::new(1.0, 1.0),
            Point::new(0.0, 1.0),
            Point::new(0.5, 0.5),
            Point::new(0.2, 0.7),
        ];
        let h = convex_hull(&pts);
        assert_eq!(h.len(), 4);
    }

    #[test]
    fn min_rect_finds_rotated_rectangle() {
        // A 10 x 2 rectangle rotated by 30 degrees.
        let a: f64 = 30f64.to_radians();
        let mut pts = Vec::new();
        for i in 0..=100 {
            for &v in &[0.0, 2.0] {
                let u = i as f64 * 0.1;
                pts.push(Point::new(
                    u * a.cos() - v * a.sin() + 5.0,
                    u * a.sin() + v * a.cos() - 3.0,
                ));
            }
        }
        let r = min_area_rect(&pts);
        assert!((r.width - 10.0).abs() < 1e-9, "width {}", r.width);
        assert!((r.height - 2.0).abs() < 1e-9, "height {}", r.height);
        assert!(
            (wrap_angle(r.angle - a)).abs() < 1e-9 || (wrap_angle(r.angle - a - PI)).abs() < 1e-9
        );
        // Every point is inside the rectangle.
        let (s, c) = r.angle.sin_cos();
        for p in &pts {
            let dx = p.x - r.origin.x;
            let dy = p.y - r.origin.y;
            let u = dx * c + dy * s;
            let v = -dx * s + dy * c;
            assert!(u > -1e-9 && u < r.width + 1e-9 && v > -1e-9 && v < r.height + 1e-9);
        }
    }

    #[test]
    fn polygon_membership() {
        let sq = [
            Point::new(0.0, 0.0),
            Point::new(2.0, 0.0),
            Point::new(2.0, 2.0),
            Point::new(0.0, 2.0),
        ];
        assert!(point_in_polygon(&Point::new(1.0, 1.0), &sq));
        assert!(!point_in_polygon(&Point::new(3.0, 1.0), &sq));
    }

    #[test]
    fn wrap_angle_range() {
        assert!((wrap_angle(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(-PI / 2.0 - 2.0 * PI) + PI / 2.0).abs() < 1e-12);
    }
}
