//! A platform's outline in its own frame (the grand piano approximated by a polygon), placed at a
//! pose, and the clearances between outlines, rooms and areas that the planner, its service and
//! the simulator all measure the same way.

use crate::geometry::{pt, Point, Polygon, Pose};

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
    /// The outline, site frame.
    pub ring: Ring,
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
        let (c, s) = (pose.heading.cos(), pose.heading.sin());
        Outline {
            ring: Ring {
                xy: self
                    .local
                    .iter()
                    .map(|p| [pose.x + c * p.x - s * p.y, pose.y + s * p.x + c * p.y])
                    .collect(),
            },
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

// The helpers below use plain `[f64; 2]` arithmetic: they run millions of times in a simulation
// and the workspace's tests run in debug builds, where nalgebra's accessors are slow.

type Xy = [f64; 2];

fn xy(p: Point) -> Xy {
    [p.x, p.y]
}

/// A closed outline as plain coordinates, metres, site frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Ring {
    xy: Vec<Xy>,
}

impl Ring {
    /// The outline through `points`, in order.
    pub fn from_points(points: &[Point]) -> Ring {
        Ring {
            xy: points.iter().map(|p| xy(*p)).collect(),
        }
    }

    /// The vertices as points.
    pub fn points(&self) -> Vec<Point> {
        self.xy.iter().map(|[x, y]| pt(*x, *y)).collect()
    }

    /// Whether `p` is inside (winding number).
    pub fn contains(&self, p: Point) -> bool {
        winding_contains(&self.xy, xy(p))
    }

    /// Distance from `p` to the boundary, metres.
    pub fn boundary_distance(&self, p: Point) -> f64 {
        boundary_distance(&self.xy, xy(p))
    }
}

impl From<&Polygon> for Ring {
    fn from(polygon: &Polygon) -> Ring {
        Ring::from_points(polygon.vertices())
    }
}

fn segment_distance(p: Xy, a: Xy, b: Xy) -> f64 {
    let (abx, aby) = (b[0] - a[0], b[1] - a[1]);
    let (apx, apy) = (p[0] - a[0], p[1] - a[1]);
    let len2 = abx * abx + aby * aby;
    let t = if len2 > 0.0 {
        ((apx * abx + apy * aby) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (dx, dy) = (apx - abx * t, apy - aby * t);
    (dx * dx + dy * dy).sqrt()
}

fn boundary_distance(vertices: &[Xy], p: Xy) -> f64 {
    let mut best = f64::INFINITY;
    let mut previous = vertices[vertices.len() - 1];
    for &vertex in vertices {
        let d = segment_distance(p, previous, vertex);
        if d < best {
            best = d;
        }
        previous = vertex;
    }
    best
}

fn winding_contains(vertices: &[Xy], p: Xy) -> bool {
    let mut winding = 0i32;
    let mut a = vertices[vertices.len() - 1];
    for &b in vertices {
        if a[1] <= p[1] {
            if b[1] > p[1] && (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) > 0.0 {
                winding += 1;
            }
        } else if b[1] <= p[1]
            && (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) < 0.0
        {
            winding -= 1;
        }
        a = b;
    }
    winding != 0
}

/// Smallest vertex-to-edge distance between two outlines, both ways (equal to their distance when
/// they do not cross; cheap: no segment–segment tests).
fn vertex_edge_distance(a: &[Xy], b: &[Xy]) -> f64 {
    let one_way = |from: &[Xy], to: &[Xy]| {
        from.iter()
            .map(|p| boundary_distance(to, *p))
            .fold(f64::INFINITY, f64::min)
    };
    one_way(a, b).min(one_way(b, a))
}

/// How far the outline `inner` stays inside `outer`, metres: 0 when a vertex is outside or a
/// corner of `outer` pokes into `inner` (the room and its walls).
pub fn inside_clearance(outer: &Ring, inner: &Ring) -> f64 {
    if inner.xy.iter().any(|p| !winding_contains(&outer.xy, *p))
        || outer.xy.iter().any(|q| winding_contains(&inner.xy, *q))
    {
        return 0.0;
    }
    vertex_edge_distance(&inner.xy, &outer.xy)
}

/// Distance between two outlines, metres, 0 when one has a vertex in the other (overlap, touch).
pub fn polygon_clearance(a: &Ring, b: &Ring) -> f64 {
    if a.xy.iter().any(|p| winding_contains(&b.xy, *p))
        || b.xy.iter().any(|q| winding_contains(&a.xy, *q))
    {
        return 0.0;
    }
    vertex_edge_distance(&a.xy, &b.xy)
}

/// Distance from the point `p` to the outline `a`, metres, 0 inside.
pub fn point_clearance(a: &Ring, p: Point) -> f64 {
    if a.contains(p) {
        return 0.0;
    }
    a.boundary_distance(p)
}

/// Like [`inside_clearance`], but any value at or above `exact_below` may be replaced by a cheaper
/// lower bound (still ≥ `exact_below`).
pub fn inside_clearance_near(outer: &Ring, outline: &Outline, exact_below: f64) -> f64 {
    let far = outer.boundary_distance(outline.centre) - outline.radius;
    if far >= exact_below && outer.contains(outline.centre) {
        return far;
    }
    inside_clearance(outer, &outline.ring)
}

/// Like [`polygon_clearance`] for a fixed area, with the same far-away shortcut.
pub fn polygon_clearance_near(outline: &Outline, area: &Ring, exact_below: f64) -> f64 {
    let far = area.boundary_distance(outline.centre) - outline.radius;
    if far >= exact_below && !area.contains(outline.centre) {
        return far;
    }
    polygon_clearance(&outline.ring, area)
}

/// Like [`polygon_clearance`] between two outlines, with the far-away shortcut.
pub fn outline_clearance_near(a: &Outline, b: &Outline, exact_below: f64) -> f64 {
    let far = (a.centre - b.centre).norm() - a.radius - b.radius;
    if far >= exact_below {
        return far;
    }
    polygon_clearance(&a.ring, &b.ring)
}

/// Like [`point_clearance`], with the far-away shortcut.
pub fn point_clearance_near(outline: &Outline, p: Point, exact_below: f64) -> f64 {
    let far = (p - outline.centre).norm() - outline.radius;
    if far >= exact_below {
        return far;
    }
    point_clearance(&outline.ring, p)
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
        let room = Ring::from_points(&[pt(0.0, 0.0), pt(10.0, 0.0), pt(10.0, 10.0), pt(0.0, 10.0)]);
        let piano = Footprint::grand_piano();
        let middle = piano.outline(&Pose::new(5.0, 5.0, 0.0)).ring;
        assert!((inside_clearance(&room, &middle) - (10.0 - 5.0 - 2.08)).abs() < 1e-9);
        let outside = piano.outline(&Pose::new(9.0, 5.0, 0.0)).ring;
        assert_eq!(inside_clearance(&room, &outside), 0.0);
        let stairs = Ring::from_points(&[pt(8.0, 4.0), pt(9.0, 4.0), pt(9.0, 6.0), pt(8.0, 6.0)]);
        assert!((polygon_clearance(&middle, &stairs) - (8.0 - 7.08)).abs() < 1e-9);
        assert_eq!(polygon_clearance(&outside, &stairs), 0.0);
        let placed = piano.outline(&Pose::new(5.0, 5.0, 0.0));
        assert!(placed
            .ring
            .points()
            .iter()
            .all(|p| (p - placed.centre).norm() <= placed.radius + 1e-12));
        assert_eq!(
            inside_clearance_near(&room, &placed, 10.0),
            inside_clearance(&room, &middle)
        );
        assert!(inside_clearance_near(&room, &placed, 0.5) >= 0.5);
        assert_eq!(polygon_clearance_near(&placed, &stairs, 10.0), 8.0 - 7.08);
    }
}
