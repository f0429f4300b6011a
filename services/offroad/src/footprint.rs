//! The piano's outline (a grand piano approximated by a polygon) and polygon clearances.

use crate::drive::Pose;
use transhumus_proto::geometry::{pt, Point, Polygon};

/// A grand piano's outline in its own frame, metres: O = (0, 0) at the middle of the keyboard on
/// the wheel axle, +x from the keyboard towards the tail, +y towards the bass side. The keyboard
/// side is straight (x = −0.25), the bass side straight (y = +0.75), the treble side bends in
/// (the "bentside") to a rounded tail. About 1.5 m × 2.33 m, a plausible 2.1 m grand plus keys.
pub const GRAND_PIANO_OUTLINE: [[f64; 2]; 14] = [
    [-0.25, -0.75],
    [0.35, -0.75],
    [0.70, -0.70],
    [1.00, -0.56],
    [1.30, -0.36],
    [1.60, -0.16],
    [1.85, 0.04],
    [2.00, 0.24],
    [2.08, 0.45],
    [2.05, 0.62],
    [1.95, 0.72],
    [1.80, 0.75],
    [0.40, 0.75],
    [-0.25, 0.75],
];

/// A piano's footprint in its own frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Footprint {
    local: Vec<Point>,
    tail_tip_distance: f64,
    /// Centre of a circle holding the whole outline, piano frame.
    circle_centre: Point,
    /// Its radius, metres.
    circle_radius: f64,
}

/// A placed outline with a circle that holds it (for cheap far-away tests).
#[derive(Debug, Clone, PartialEq)]
pub struct Outline {
    /// Vertices, site frame.
    pub vertices: Vec<Point>,
    /// Centre of the enclosing circle, site frame.
    pub centre: Point,
    /// Radius of the enclosing circle, metres.
    pub radius: f64,
}

impl Footprint {
    /// Builds a footprint from local vertices (at least 3).
    pub fn new(local: Vec<Point>) -> Footprint {
        let tail_tip_distance = local.iter().map(|p| p.norm()).fold(0.0, f64::max);
        let (mut low, mut high) = (
            pt(f64::INFINITY, f64::INFINITY),
            pt(f64::NEG_INFINITY, f64::NEG_INFINITY),
        );
        for p in &local {
            low = pt(low.x.min(p.x), low.y.min(p.y));
            high = pt(high.x.max(p.x), high.y.max(p.y));
        }
        let circle_centre = (low + high) / 2.0;
        let circle_radius = local
            .iter()
            .map(|p| (p - circle_centre).norm())
            .fold(0.0, f64::max);
        Footprint {
            local,
            tail_tip_distance,
            circle_centre,
            circle_radius,
        }
    }

    /// The default grand piano.
    pub fn grand_piano() -> Footprint {
        Footprint::new(
            GRAND_PIANO_OUTLINE
                .iter()
                .map(|[x, y]| pt(*x, *y))
                .collect(),
        )
    }

    /// max ‖OP‖ over the outline, metres: the tail tip, the fastest point when the piano turns.
    pub fn tail_tip_distance(&self) -> f64 {
        self.tail_tip_distance
    }

    /// The local vertex farthest from O.
    pub fn tail_tip(&self) -> Point {
        self.local.iter().copied().fold(
            pt(0.0, 0.0),
            |best, p| if p.norm() > best.norm() { p } else { best },
        )
    }

    /// The outline's vertices in the site frame for `pose`.
    pub fn placed(&self, pose: &Pose) -> Vec<Point> {
        let (c, s) = (pose.heading.cos(), pose.heading.sin());
        self.local
            .iter()
            .map(|p| pt(pose.x + c * p.x - s * p.y, pose.y + s * p.x + c * p.y))
            .collect()
    }

    /// The outline and its enclosing circle in the site frame for `pose`.
    pub fn outline(&self, pose: &Pose) -> Outline {
        Outline {
            vertices: self.placed(pose),
            centre: pose.to_site(self.circle_centre),
            radius: self.circle_radius,
        }
    }

    /// The outline as a site-frame polygon for `pose`.
    pub fn polygon(&self, pose: &Pose) -> Polygon {
        // The local outline has area (checked by the tests) and a rigid motion keeps it.
        Polygon::new(self.placed(pose)).expect("a rigid motion of a valid outline is valid")
    }
}

// The helpers below use plain f64 arithmetic: they run millions of times in a simulation and the
// workspace's tests run in debug builds, where nalgebra's generic operations are slow.

/// Distance from (px, py) to the segment [(ax, ay), (bx, by)].
fn segment_distance(px: f64, py: f64, a: Point, b: Point) -> f64 {
    let (abx, aby) = (b.x - a.x, b.y - a.y);
    let (apx, apy) = (px - a.x, py - a.y);
    let len2 = abx * abx + aby * aby;
    let t = if len2 > 0.0 {
        ((apx * abx + apy * aby) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (dx, dy) = (apx - abx * t, apy - aby * t);
    (dx * dx + dy * dy).sqrt()
}

/// Distance from `p` to the closed outline `vertices`' boundary.
pub fn boundary_distance(vertices: &[Point], p: Point) -> f64 {
    let n = vertices.len();
    let mut best = f64::INFINITY;
    for i in 0..n {
        best = best.min(segment_distance(
            p.x,
            p.y,
            vertices[i],
            vertices[(i + 1) % n],
        ));
    }
    best
}

/// Whether `p` is inside the closed outline `vertices` (winding number).
pub fn winding_contains(vertices: &[Point], p: Point) -> bool {
    let n = vertices.len();
    let mut winding = 0i32;
    for i in 0..n {
        let (a, b) = (vertices[i], vertices[(i + 1) % n]);
        let side = (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
        if a.y <= p.y && b.y > p.y && side > 0.0 {
            winding += 1;
        } else if a.y > p.y && b.y <= p.y && side < 0.0 {
            winding -= 1;
        }
    }
    winding != 0
}

/// Smallest vertex-to-edge distance between two outlines, both ways (equal to their distance when
/// they do not cross; cheap: no segment–segment tests).
fn vertex_edge_distance(a: &[Point], b: &[Point]) -> f64 {
    let one_way = |from: &[Point], to: &[Point]| {
        from.iter()
            .map(|p| boundary_distance(to, *p))
            .fold(f64::INFINITY, f64::min)
    };
    one_way(a, b).min(one_way(b, a))
}

/// How far the outline `vertices` (site frame) stays inside `outer`, metres: 0 when a vertex is
/// outside or a corner of `outer` pokes into the outline (the room and its walls).
pub fn inside_clearance(outer: &Polygon, vertices: &[Point]) -> f64 {
    if vertices
        .iter()
        .any(|p| !winding_contains(outer.vertices(), *p))
        || outer
            .vertices()
            .iter()
            .any(|q| winding_contains(vertices, *q))
    {
        return 0.0;
    }
    vertex_edge_distance(vertices, outer.vertices())
}

/// Distance between the outline `a` and the polygon `b`, metres, 0 when one has a vertex in the
/// other (they overlap or touch).
pub fn polygon_clearance(a: &[Point], b: &[Point]) -> f64 {
    if a.iter().any(|p| winding_contains(b, *p)) || b.iter().any(|q| winding_contains(a, *q)) {
        return 0.0;
    }
    vertex_edge_distance(a, b)
}

/// Distance from the point `p` to the outline `a`, metres, 0 inside.
pub fn point_clearance(a: &[Point], p: Point) -> f64 {
    if winding_contains(a, p) {
        return 0.0;
    }
    boundary_distance(a, p)
}

/// Like [`inside_clearance`], but any value at or above `exact_below` may be replaced by a cheaper
/// lower bound (still ≥ `exact_below`).
pub fn inside_clearance_near(outer: &Polygon, outline: &Outline, exact_below: f64) -> f64 {
    let far = boundary_distance(outer.vertices(), outline.centre) - outline.radius;
    if far >= exact_below && winding_contains(outer.vertices(), outline.centre) {
        return far;
    }
    inside_clearance(outer, &outline.vertices)
}

/// Like [`polygon_clearance`] for a fixed polygon, with the same far-away shortcut.
pub fn polygon_clearance_near(outline: &Outline, area: &[Point], exact_below: f64) -> f64 {
    let far = boundary_distance(area, outline.centre) - outline.radius;
    if far >= exact_below && !winding_contains(area, outline.centre) {
        return far;
    }
    polygon_clearance(&outline.vertices, area)
}

/// Like [`polygon_clearance`] between two outlines, with the far-away shortcut.
pub fn outline_clearance_near(a: &Outline, b: &Outline, exact_below: f64) -> f64 {
    let far = (a.centre - b.centre).norm() - a.radius - b.radius;
    if far >= exact_below {
        return far;
    }
    polygon_clearance(&a.vertices, &b.vertices)
}

/// Like [`point_clearance`], with the far-away shortcut.
pub fn point_clearance_near(outline: &Outline, p: Point, exact_below: f64) -> f64 {
    let far = (p - outline.centre).norm() - outline.radius;
    if far >= exact_below {
        return far;
    }
    point_clearance(&outline.vertices, p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grand_piano_is_a_valid_outline_with_its_tail_tip_far_away() {
        let piano = Footprint::grand_piano();
        let polygon = piano.polygon(&Pose::new(0.0, 0.0, 0.0));
        assert!(
            polygon.area() > 2.0 && polygon.area() < 3.5,
            "{}",
            polygon.area()
        );
        assert!(polygon.contains(pt(0.0, 0.0)), "O is under the piano");
        let tip = piano.tail_tip();
        assert_eq!(tip, pt(2.05, 0.62), "the rounded tail's far corner");
        assert!((piano.tail_tip_distance() - 2.05f64.hypot(0.62)).abs() < 1e-12);
    }

    #[test]
    fn clearances() {
        let room = Polygon::new(vec![
            pt(0.0, 0.0),
            pt(10.0, 0.0),
            pt(10.0, 10.0),
            pt(0.0, 10.0),
        ])
        .expect("square");
        let piano = Footprint::grand_piano();
        let middle = piano.placed(&Pose::new(5.0, 5.0, 0.0));
        assert!((inside_clearance(&room, &middle) - (10.0 - 5.0 - 2.08)).abs() < 1e-9);
        let outside = piano.placed(&Pose::new(9.0, 5.0, 0.0));
        assert_eq!(inside_clearance(&room, &outside), 0.0);
        let stairs = Polygon::new(vec![pt(8.0, 4.0), pt(9.0, 4.0), pt(9.0, 6.0), pt(8.0, 6.0)])
            .expect("square");
        assert!((polygon_clearance(&middle, stairs.vertices()) - (8.0 - 7.08)).abs() < 1e-9);
        assert_eq!(polygon_clearance(&outside, stairs.vertices()), 0.0);
        let placed = piano.outline(&Pose::new(5.0, 5.0, 0.0));
        assert!(placed
            .vertices
            .iter()
            .all(|p| (p - placed.centre).norm() <= placed.radius + 1e-12));
        assert_eq!(
            inside_clearance_near(&room, &placed, 10.0),
            inside_clearance(&room, &middle)
        );
        assert!(inside_clearance_near(&room, &placed, 0.5) >= 0.5);
        assert_eq!(
            polygon_clearance_near(&placed, stairs.vertices(), 10.0),
            8.0 - 7.08
        );
    }
}
