//! Plane geometry in the site frame (metres): points, segments and simple polygons.

use serde::{Deserialize, Serialize};

/// A point or vector of the plane, metres.
pub type Point = nalgebra::Vector2<f64>;

/// Builds a [`Point`].
pub fn pt(x: f64, y: f64) -> Point {
    Point::new(x, y)
}

/// Where a platform is and which way it faces, site frame: the one pose of every robot of the
/// mesh (a tree's AGV, a piano).
///
/// `x`, `y` locate the platform's reference point (a tree's trunk, the middle of a piano's
/// keyboard), `heading` is the direction of the platform's own x axis, radians counter-clockwise
/// from the site's +x.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// Reference point abscissa, metres.
    pub x: f64,
    /// Reference point ordinate, metres.
    pub y: f64,
    /// Direction of the platform's x axis, radians.
    pub heading: f64,
}

impl Pose {
    /// Builds a pose; the heading is wrapped into [−π, π).
    pub fn new(x: f64, y: f64, heading: f64) -> Pose {
        Pose {
            x,
            y,
            heading: wrap_pi(heading),
        }
    }

    /// The reference point.
    pub fn origin(&self) -> Point {
        pt(self.x, self.y)
    }

    /// The platform's own x axis (unit vector, site frame).
    pub fn x_axis(&self) -> Point {
        pt(self.heading.cos(), self.heading.sin())
    }

    /// The platform's own y axis (unit vector, site frame, to the left of x).
    pub fn y_axis(&self) -> Point {
        pt(-self.heading.sin(), self.heading.cos())
    }

    /// A point given in the platform frame, expressed in the site frame.
    pub fn to_site(&self, local: Point) -> Point {
        self.origin() + self.x_axis() * local.x + self.y_axis() * local.y
    }
}

/// A simple polygon given by its vertices in order (either orientation), implicitly closed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Vec<[f64; 2]>", into = "Vec<[f64; 2]>")]
pub struct Polygon {
    vertices: Vec<Point>,
}

/// Why a list of vertices is not a usable polygon.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolygonError {
    /// Fewer than three vertices.
    #[error("a polygon needs at least 3 vertices, got {0}")]
    TooFewVertices(usize),
    /// A coordinate is NaN or infinite.
    #[error("vertex {0} has a non-finite coordinate")]
    NonFinite(usize),
    /// The vertices enclose no area.
    #[error("the polygon has zero area")]
    Degenerate,
}

impl TryFrom<Vec<[f64; 2]>> for Polygon {
    type Error = PolygonError;
    fn try_from(raw: Vec<[f64; 2]>) -> Result<Self, Self::Error> {
        Polygon::new(raw.into_iter().map(|[x, y]| pt(x, y)).collect())
    }
}

impl From<Polygon> for Vec<[f64; 2]> {
    fn from(polygon: Polygon) -> Self {
        polygon.vertices.iter().map(|p| [p.x, p.y]).collect()
    }
}

impl Polygon {
    /// Builds a polygon, refusing fewer than 3 vertices, non-finite ones, or zero area.
    pub fn new(vertices: Vec<Point>) -> Result<Polygon, PolygonError> {
        if vertices.len() < 3 {
            return Err(PolygonError::TooFewVertices(vertices.len()));
        }
        if let Some(i) = vertices
            .iter()
            .position(|p| !p.x.is_finite() || !p.y.is_finite())
        {
            return Err(PolygonError::NonFinite(i));
        }
        let polygon = Polygon { vertices };
        if polygon.area() < 1e-12 {
            return Err(PolygonError::Degenerate);
        }
        Ok(polygon)
    }

    /// The vertices in order.
    pub fn vertices(&self) -> &[Point] {
        &self.vertices
    }

    /// The edges as (start, end) pairs, closing edge included.
    pub fn edges(&self) -> impl Iterator<Item = (Point, Point)> + '_ {
        let n = self.vertices.len();
        (0..n).map(move |i| (self.vertices[i], self.vertices[(i + 1) % n]))
    }

    /// Unsigned area, m² (shoelace formula).
    pub fn area(&self) -> f64 {
        self.signed_area().abs()
    }

    fn signed_area(&self) -> f64 {
        self.edges()
            .map(|(a, b)| a.x * b.y - b.x * a.y)
            .sum::<f64>()
            / 2.0
    }

    /// Centroid of the enclosed area.
    pub fn centroid(&self) -> Point {
        let area = self.signed_area();
        let mut c = pt(0.0, 0.0);
        for (a, b) in self.edges() {
            let cross = a.x * b.y - b.x * a.y;
            c += (a + b) * cross;
        }
        c / (6.0 * area)
    }

    /// Axis-aligned bounding box as (min corner, max corner).
    pub fn bounds(&self) -> (Point, Point) {
        let mut lo = self.vertices[0];
        let mut hi = self.vertices[0];
        for p in &self.vertices {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        (lo, hi)
    }

    /// Winding number of the polygon around `p` (non-zero means inside).
    pub fn winding_number(&self, p: Point) -> i32 {
        let mut winding = 0;
        for (a, b) in self.edges() {
            let side = (b - a).perp(&(p - a));
            if a.y <= p.y {
                if b.y > p.y && side > 0.0 {
                    winding += 1;
                }
            } else if b.y <= p.y && side < 0.0 {
                winding -= 1;
            }
        }
        winding
    }

    /// Whether `p` lies inside (winding-number test; points on the boundary may go either way).
    pub fn contains(&self, p: Point) -> bool {
        self.winding_number(p) != 0
    }

    /// Distance from `p` to the polygon's boundary.
    pub fn boundary_distance(&self, p: Point) -> f64 {
        // The square root of the least square (the same number: the root is monotonic).
        self.edges()
            .map(|(a, b)| point_segment_distance_squared(p, a, b))
            .fold(f64::INFINITY, f64::min)
            .sqrt()
    }

    /// Signed distance from `p` to the boundary: positive inside, negative outside (how far in, or
    /// how far out, a point is). One pass over the edges for the distance and the winding number
    /// (the same numbers as [`Polygon::boundary_distance`] and [`Polygon::contains`]).
    pub fn signed_distance(&self, p: Point) -> f64 {
        let mut winding = 0;
        let mut closest = f64::INFINITY;
        for (a, b) in self.edges() {
            closest = closest.min(point_segment_distance_squared(p, a, b));
            let side = (b - a).perp(&(p - a));
            if a.y <= p.y {
                if b.y > p.y && side > 0.0 {
                    winding += 1;
                }
            } else if b.y <= p.y && side < 0.0 {
                winding -= 1;
            }
        }
        let d = closest.sqrt();
        if winding != 0 {
            d
        } else {
            -d
        }
    }

    /// Whether `p` is inside and at least `margin` away from the boundary.
    pub fn contains_with_margin(&self, p: Point, margin: f64) -> bool {
        self.contains(p) && self.boundary_distance(p) >= margin
    }

    /// Shortest distance between the segment [p, q] and the polygon's boundary.
    pub fn segment_boundary_distance(&self, p: Point, q: Point) -> f64 {
        self.edges()
            .map(|(a, b)| segment_segment_distance(p, q, a, b))
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether the whole segment [p, q] stays inside, more than `margin` from the boundary.
    pub fn contains_segment(&self, p: Point, q: Point, margin: f64) -> bool {
        self.contains(p) && self.contains(q) && self.segment_boundary_distance(p, q) > margin
    }

    /// Whether the segment [p, q] comes within `margin` of the polygon (touches, crosses or enters it).
    pub fn segment_near(&self, p: Point, q: Point, margin: f64) -> bool {
        self.contains(p) || self.contains(q) || self.segment_boundary_distance(p, q) < margin
    }
}

/// Distance from `p` to the segment [a, b].
pub fn point_segment_distance(p: Point, a: Point, b: Point) -> f64 {
    point_segment_distance_squared(p, a, b).sqrt()
}

/// The square of [`point_segment_distance`] (for a caller that takes the least of several).
fn point_segment_distance_squared(p: Point, a: Point, b: Point) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    if len2 == 0.0 {
        return (p - a).norm_squared();
    }
    let t = ((p - a).dot(&ab) / len2).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm_squared()
}

/// Whether the segments [p1, q1] and [p2, q2] intersect (touching counts).
pub fn segments_intersect(p1: Point, q1: Point, p2: Point, q2: Point) -> bool {
    let d1 = (q2 - p2).perp(&(p1 - p2));
    let d2 = (q2 - p2).perp(&(q1 - p2));
    let d3 = (q1 - p1).perp(&(p2 - p1));
    let d4 = (q1 - p1).perp(&(q2 - p1));
    if ((d1 > 0.0 && d2 < 0.0) || (d1 < 0.0 && d2 > 0.0))
        && ((d3 > 0.0 && d4 < 0.0) || (d3 < 0.0 && d4 > 0.0))
    {
        return true;
    }
    let on = |p: Point, a: Point, b: Point| point_segment_distance(p, a, b) < 1e-12;
    on(p1, p2, q2) || on(q1, p2, q2) || on(p2, p1, q1) || on(q2, p1, q1)
}

/// Shortest distance between the segments [p1, q1] and [p2, q2] (0 when they intersect).
pub fn segment_segment_distance(p1: Point, q1: Point, p2: Point, q2: Point) -> f64 {
    if segments_intersect(p1, q1, p2, q2) {
        return 0.0;
    }
    point_segment_distance(p1, p2, q2)
        .min(point_segment_distance(q1, p2, q2))
        .min(point_segment_distance(p2, p1, q1))
        .min(point_segment_distance(q2, p1, q1))
}

/// Wraps an angle into [0, 2π).
///
/// Angles within one turn of the range (nearly every call) are wrapped by one addition or
/// subtraction instead of a floating-point remainder, with the same result bit for bit: the
/// remainder of such an angle is the angle itself or its difference with 2π, and that difference is
/// exact (Sterbenz), as is the remainder.
pub fn wrap_2pi(angle: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let wrapped = if (0.0..tau).contains(&angle) {
        angle
    } else if (tau..2.0 * tau).contains(&angle) {
        angle - tau
    } else if angle > -tau && angle < 0.0 {
        // `rem_euclid` of a negative angle within one turn: the angle itself, plus 2π (−2π itself
        // is left to `rem_euclid`, whose remainder is −0).
        angle + tau
    } else {
        angle.rem_euclid(tau)
    };
    if wrapped >= tau {
        0.0
    } else {
        wrapped
    }
}

/// Wraps an angle into [-π, π).
pub fn wrap_pi(angle: f64) -> f64 {
    let pi = std::f64::consts::PI;
    wrap_2pi(angle + pi) - pi
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, PI, TAU};

    /// The wrapping as it was written first: the remainder alone.
    fn wrap_2pi_by_remainder(angle: f64) -> f64 {
        let wrapped = angle.rem_euclid(TAU);
        if wrapped >= TAU {
            0.0
        } else {
            wrapped
        }
    }

    proptest! {
        #[test]
        fn wrapping_is_the_remainder_bit_for_bit(angle in -40.0f64..40.0) {
            prop_assert_eq!(wrap_2pi(angle).to_bits(), wrap_2pi_by_remainder(angle).to_bits());
            prop_assert_eq!(
                wrap_pi(angle).to_bits(),
                (wrap_2pi_by_remainder(angle + PI) - PI).to_bits()
            );
        }
    }

    #[test]
    fn wrapping_at_the_edges_is_the_remainder_bit_for_bit() {
        let edges = [
            0.0,
            -0.0,
            TAU,
            -TAU,
            2.0 * TAU,
            -2.0 * TAU,
            PI,
            -PI,
            1e-300,
            -1e-300,
            TAU - 1e-15,
            -TAU + 1e-15,
            2.0 * TAU - 1e-15,
            f64::MAX,
            f64::MIN,
        ];
        for angle in edges {
            for a in [
                angle,
                f64::from_bits(angle.to_bits() + 1),
                f64::from_bits(angle.to_bits().saturating_sub(1)),
            ] {
                assert_eq!(
                    wrap_2pi(a).to_bits(),
                    wrap_2pi_by_remainder(a).to_bits(),
                    "{a:e}"
                );
            }
        }
        assert!(wrap_2pi(f64::NAN).is_nan());
    }

    #[test]
    fn platform_frame_to_site_frame() {
        let pose = Pose::new(1.0, 1.0, FRAC_PI_2);
        let p = pose.to_site(pt(2.0, 0.5));
        assert!((p.x - 0.5).abs() < 1e-12 && (p.y - 3.0).abs() < 1e-12);
        assert!((Pose::new(0.0, 0.0, 3.0 * PI).heading + PI).abs() < 1e-12);
    }

    #[test]
    fn signed_distance_is_positive_inside_and_negative_outside() {
        let sq = square();
        assert!((sq.signed_distance(pt(2.0, 5.0)) - 2.0).abs() < 1e-12);
        assert!((sq.signed_distance(pt(-0.5, 5.0)) + 0.5).abs() < 1e-12);
        assert!((sq.signed_distance(pt(13.0, 14.0)) + 5.0).abs() < 1e-12);
    }

    fn square() -> Polygon {
        Polygon::new(vec![
            pt(0.0, 0.0),
            pt(10.0, 0.0),
            pt(10.0, 10.0),
            pt(0.0, 10.0),
        ])
        .expect("square")
    }

    #[test]
    fn winding_number_inside_outside_both_orientations() {
        let sq = square();
        assert!(sq.contains(pt(5.0, 5.0)));
        assert!(!sq.contains(pt(-1.0, 5.0)));
        assert!(!sq.contains(pt(5.0, 10.5)));
        let mut reversed: Vec<[f64; 2]> = sq.clone().into();
        reversed.reverse();
        let rev = Polygon::try_from(reversed).expect("reversed square");
        assert!(rev.contains(pt(5.0, 5.0)));
        assert_eq!(
            rev.winding_number(pt(5.0, 5.0)),
            -sq.winding_number(pt(5.0, 5.0))
        );
    }

    #[test]
    fn concave_polygon_notch_is_outside() {
        // A U shape: the notch between the arms is outside.
        let u = Polygon::new(vec![
            pt(0.0, 0.0),
            pt(9.0, 0.0),
            pt(9.0, 9.0),
            pt(6.0, 9.0),
            pt(6.0, 3.0),
            pt(3.0, 3.0),
            pt(3.0, 9.0),
            pt(0.0, 9.0),
        ])
        .expect("u");
        assert!(!u.contains(pt(4.5, 6.0)));
        assert!(u.contains(pt(1.5, 6.0)));
        assert!(u.contains(pt(4.5, 1.5)));
        // The straight segment between the arms leaves the polygon.
        assert!(!u.contains_segment(pt(1.5, 6.0), pt(7.5, 6.0), 0.0));
        assert!(u.contains_segment(pt(1.5, 1.0), pt(7.5, 1.0), 0.5));
        assert!(!u.contains_segment(pt(1.5, 1.0), pt(7.5, 1.0), 1.5));
    }

    #[test]
    fn area_and_centroid() {
        let sq = square();
        assert!((sq.area() - 100.0).abs() < 1e-12);
        assert!((sq.centroid() - pt(5.0, 5.0)).norm() < 1e-12);
        assert_eq!(sq.bounds(), (pt(0.0, 0.0), pt(10.0, 10.0)));
    }

    #[test]
    fn bad_polygons_are_refused() {
        assert_eq!(
            Polygon::new(vec![pt(0.0, 0.0), pt(1.0, 1.0)]),
            Err(PolygonError::TooFewVertices(2))
        );
        assert_eq!(
            Polygon::new(vec![pt(0.0, 0.0), pt(1.0, 1.0), pt(2.0, 2.0)]),
            Err(PolygonError::Degenerate)
        );
        assert_eq!(
            Polygon::new(vec![pt(0.0, 0.0), pt(f64::NAN, 1.0), pt(2.0, 0.0)]),
            Err(PolygonError::NonFinite(1))
        );
    }

    #[test]
    fn segment_distances() {
        assert_eq!(
            segment_segment_distance(pt(0.0, 0.0), pt(2.0, 2.0), pt(0.0, 2.0), pt(2.0, 0.0)),
            0.0
        );
        let d = segment_segment_distance(pt(0.0, 0.0), pt(10.0, 0.0), pt(3.0, 4.0), pt(7.0, 5.0));
        assert!((d - 4.0).abs() < 1e-12);
        let d = segment_segment_distance(pt(0.0, 0.0), pt(1.0, 0.0), pt(4.0, 4.0), pt(5.0, 5.0));
        assert!((d - 5.0).abs() < 1e-12);
        assert!(
            (point_segment_distance(pt(0.0, 0.0), pt(3.0, 4.0), pt(3.0, 4.0)) - 5.0).abs() < 1e-12
        );
    }

    #[test]
    fn angle_wrapping() {
        assert!((wrap_2pi(-PI / 2.0) - 1.5 * PI).abs() < 1e-12);
        assert!((wrap_2pi(5.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(PI) + PI).abs() < 1e-12);
        assert!((wrap_pi(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        for k in -20..20 {
            let a = wrap_2pi(k as f64 * 0.7);
            assert!((0.0..std::f64::consts::TAU).contains(&a));
            let b = wrap_pi(k as f64 * 0.7);
            assert!((-PI..PI).contains(&b));
        }
    }
}
