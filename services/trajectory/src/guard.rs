//! The motion guard: brakes a tree whose motion, as it is, would bring it too close to its zone's
//! border, an obstacle or another tree before it could stop.
//!
//! Goals and their straight paths keep every clearance (algorithm D-3, line 15), but the tree does
//! not drive the straight path: the smoothing of D.4.3 turns the direction of motion at a bounded
//! rate and the turrets follow the ordered twist at a bounded slew, so the trunk lags behind the
//! path, by more when the platform also rotates. The guard does not trust the plan: each period it
//! looks at where the trunk would stop if it began to brake now, along the velocity the wheels
//! measure and along the ordered one, and brakes when that stopping point is inside a clearance band
//! and closer to the limit than the trunk is now (so a tree always may move away from a limit).
//!
//! Two levels: inside the *band* (half the border margin short of the path's clearance) the goal
//! speed drops to zero and the smoothing ramps the tree down; past the *limit* itself (the trunk out
//! of its zone, the footprint on an obstacle, two trees closer than the separation) the speed and
//! the rotation drop to zero at once and the wheels stop at their traction acceleration.

use transhumus_proto::geometry::{pt, Point};
use transhumus_proto::kinematics::TurretGeometry;
use transhumus_proto::AgvState;

use crate::goal::Surroundings;

/// A stopping point must come at least this much closer to a limit than the trunk is now to
/// count as closing in (metres): moving along a border keeps the distance and is not braked.
const CLOSING: f64 = 1e-3;

/// Extra distance kept from another tree's trunk on top of the separation by the soft brake,
/// metres: the other tree moves too.
const TREE_SLACK: f64 = 0.25;

/// Why the guard brakes a tree (published as `restraint`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Restraint {
    /// The trunk would come too close to its zone's border.
    Border,
    /// The footprint would come too close to a permanent obstacle.
    Obstacle,
    /// The trunk would come closer to another tree of its zone than the separation allows.
    Tree,
}

impl Restraint {
    /// The name published in the `restraint` field.
    pub fn as_str(self) -> &'static str {
        match self {
            Restraint::Border => "border",
            Restraint::Obstacle => "obstacle",
            Restraint::Tree => "tree",
        }
    }
}

/// How hard the guard brakes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Brake {
    /// Goal speed to zero: the smoothing ramps the tree down.
    Soft(Restraint),
    /// Speed and rotation to zero at once: the limit itself would be crossed before the ramp could
    /// stop the tree.
    Hard(Restraint),
}

impl Brake {
    /// Why it brakes.
    pub fn restraint(self) -> Restraint {
        match self {
            Brake::Soft(r) | Brake::Hard(r) => r,
        }
    }
}

/// The trunk's velocity the wheels measure, site frame, m/s, and the platform's rotation, rad/s:
/// the least-squares twist of the measured wheel vectors (`vm`, `tm`) turned by the heading `a`.
/// Zero for an AGV that reports no wheel speeds.
pub fn measured_motion(state: &AgvState, geometry: &TurretGeometry) -> (Point, f64) {
    let twist = geometry.twist(state.vm, state.tm);
    let (s, c) = state.a.sin_cos();
    let velocity = pt(c * twist.vx - s * twist.vy, s * twist.vx + c * twist.vy);
    if velocity.x.is_finite() && velocity.y.is_finite() && twist.w.is_finite() {
        (velocity, twist.w)
    } else {
        (pt(0.0, 0.0), 0.0)
    }
}

/// What the guard reads of one tree for one period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Moving {
    /// Trunk position, site frame, metres.
    pub position: Point,
    /// Velocity the wheels measure, site frame, m/s.
    pub measured: Point,
    /// Velocity ordered by the last period (v, a + t), site frame, m/s.
    pub ordered: Point,
    /// Deceleration of the smoothing's speed ramp, m/s² (`ramp_v` × the trunk limit).
    pub deceleration: f64,
    /// The trajectory's period, seconds: one more period passes before a brake takes effect.
    pub period: f64,
    /// The site's border margin, metres: the band is half of it short of each path clearance.
    pub border_margin: f64,
}

/// Where a trunk at `velocity` would stop if it began to brake at the next period.
fn stopping_point(m: &Moving, velocity: Point) -> Point {
    let speed = velocity.norm();
    if !(speed > 0.0 && m.deceleration > 0.0) {
        return m.position;
    }
    let distance = speed * speed / (2.0 * m.deceleration) + speed * m.period;
    m.position + velocity * (distance / speed)
}

/// One limit a tree approaches: its distance now and at the two stopping points (measured and
/// ordered velocity), the band where a soft brake starts and the hard limit.
struct Approach {
    restraint: Restraint,
    at_stop: [f64; 2],
    now: f64,
    band: f64,
    limit: f64,
}

/// How closely the stopping points `stops` approach each limit (the zone's border, each obstacle,
/// each other tree), each distance from the current position computed once.
fn approaches(
    around: &Surroundings<'_>,
    m: &Moving,
    stops: [Point; 2],
    footprint: f64,
) -> Vec<Approach> {
    let half = m.border_margin / 2.0;
    let p = m.position;
    let mut out = Vec::with_capacity(1 + around.obstacles.len() + around.others.len());
    out.push(Approach {
        restraint: Restraint::Border,
        at_stop: stops.map(|q| around.zone.signed_distance(q)),
        now: around.zone.signed_distance(p),
        band: around.margins.zone - half,
        limit: around.margins.zone - m.border_margin,
    });
    for o in around.obstacles {
        out.push(Approach {
            restraint: Restraint::Obstacle,
            at_stop: stops.map(|q| -o.signed_distance(q)),
            now: -o.signed_distance(p),
            band: around.margins.obstacle - half,
            limit: footprint,
        });
    }
    for &(other, _) in around.others {
        out.push(Approach {
            restraint: Restraint::Tree,
            at_stop: stops.map(|q| (q - other).norm()),
            now: (p - other).norm(),
            band: around.separation + TREE_SLACK,
            limit: around.separation,
        });
    }
    out
}

/// The brake the guard applies this period, if any (see the module's documentation).
///
/// `footprint` is the radius of the platform's footprint (the hard limit to obstacles); the
/// clearances and the other trees are those of the path checks ([`Surroundings`]). The measured
/// velocity's stopping point is judged first, then the ordered one's.
pub fn guard(around: &Surroundings<'_>, moving: &Moving, footprint: f64) -> Option<Brake> {
    let stops = [moving.measured, moving.ordered].map(|v| stopping_point(moving, v));
    let limits = approaches(around, moving, stops, footprint);
    let mut soft = None;
    for k in 0..stops.len() {
        for a in &limits {
            let at_stop = a.at_stop[k];
            if at_stop >= a.now - CLOSING {
                continue;
            }
            if at_stop < a.limit {
                return Some(Brake::Hard(a.restraint));
            }
            if at_stop < a.band && soft.is_none() {
                soft = Some(Brake::Soft(a.restraint));
            }
        }
    }
    soft
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::geometry::Polygon;
    use transhumus_proto::site::Margins;

    fn square() -> Polygon {
        Polygon::new(vec![
            pt(0.0, 0.0),
            pt(20.0, 0.0),
            pt(20.0, 20.0),
            pt(0.0, 20.0),
        ])
        .expect("square")
    }

    fn around<'a>(
        zone: &'a Polygon,
        obstacles: &'a [&'a Polygon],
        others: &'a [(Point, Point)],
    ) -> Surroundings<'a> {
        Surroundings {
            zone,
            obstacles,
            others,
            margins: Margins {
                zone: 1.0,
                obstacle: 2.5,
                translation: 2.5,
            },
            separation: 5.0,
        }
    }

    /// A tree at `position` driving at `velocity` (measured and ordered alike), the Venice ramps:
    /// 0.02 of 16.5 mm/s per second, so 0.41 m to stop from full speed.
    fn moving(position: Point, velocity: Point) -> Moving {
        Moving {
            position,
            measured: velocity,
            ordered: velocity,
            deceleration: 0.02 * 0.0165,
            period: 1.0,
            border_margin: 1.0,
        }
    }

    const FULL: f64 = 0.0165;

    #[test]
    fn a_tree_heading_for_the_border_brakes_before_the_band_and_not_along_it() {
        let zone = square();
        let a = around(&zone, &[], &[]);
        // 1.2 m from the border, full speed straight at it: it stops 0.43 m further, 0.77 m out of
        // the band's 0.5 m: no brake yet.
        assert_eq!(guard(&a, &moving(pt(1.2, 10.0), pt(-FULL, 0.0)), 1.5), None);
        // 0.8 m: the stopping point is 0.37 m from the border, inside the band.
        assert_eq!(
            guard(&a, &moving(pt(0.8, 10.0), pt(-FULL, 0.0)), 1.5),
            Some(Brake::Soft(Restraint::Border))
        );
        // 0.3 m: it would stop outside: at once.
        assert_eq!(
            guard(&a, &moving(pt(0.3, 10.0), pt(-FULL, 0.0)), 1.5),
            Some(Brake::Hard(Restraint::Border))
        );
        // Along the border, or away from it, even inside the band: free to go.
        assert_eq!(guard(&a, &moving(pt(0.3, 10.0), pt(0.0, FULL)), 1.5), None);
        assert_eq!(guard(&a, &moving(pt(0.3, 10.0), pt(FULL, 0.0)), 1.5), None);
        // A trunk already out may come back in.
        assert_eq!(guard(&a, &moving(pt(-0.5, 10.0), pt(FULL, 0.0)), 1.5), None);
        // At rest nothing is braked.
        assert_eq!(guard(&a, &moving(pt(0.3, 10.0), pt(0.0, 0.0)), 1.5), None);
    }

    #[test]
    fn the_measured_motion_counts_even_when_the_order_is_safe() {
        // The order points inwards, but the wheels still carry the trunk outwards (the turrets lag).
        let zone = square();
        let a = around(&zone, &[], &[]);
        let mut m = moving(pt(0.6, 10.0), pt(FULL, 0.0));
        assert_eq!(guard(&a, &m, 1.5), None);
        m.measured = pt(-FULL * 0.7, FULL * 0.7);
        assert_eq!(guard(&a, &m, 1.5), Some(Brake::Soft(Restraint::Border)));
    }

    #[test]
    fn obstacles_by_the_footprint_and_trees_by_the_separation() {
        let zone = square();
        let plinth = Polygon::new(vec![
            pt(10.0, 10.0),
            pt(12.0, 10.0),
            pt(12.0, 12.0),
            pt(10.0, 12.0),
        ])
        .expect("plinth");
        let obstacles = [&plinth];
        let a = around(&zone, &obstacles, &[]);
        // Footprint 1.5 m, clearance 2.5 m, band 2.0 m: 2.3 m from the plinth heading for it.
        assert_eq!(
            guard(&a, &moving(pt(7.7, 11.0), pt(FULL, 0.0)), 1.5),
            Some(Brake::Soft(Restraint::Obstacle))
        );
        assert_eq!(
            guard(&a, &moving(pt(8.3, 11.0), pt(FULL, 0.0)), 1.5),
            Some(Brake::Hard(Restraint::Obstacle))
        );
        assert_eq!(guard(&a, &moving(pt(7.7, 11.0), pt(-FULL, 0.0)), 1.5), None);
        let others = [(pt(10.0, 3.0), pt(10.0, 3.0))];
        let a = around(&zone, &[], &others);
        // 5.5 m from the other tree, closing: stops at 5.07 m, under separation + 0.25.
        assert_eq!(
            guard(&a, &moving(pt(4.5, 3.0), pt(FULL, 0.0)), 1.5),
            Some(Brake::Soft(Restraint::Tree))
        );
        assert_eq!(
            guard(&a, &moving(pt(5.3, 3.0), pt(FULL, 0.0)), 1.5),
            Some(Brake::Hard(Restraint::Tree))
        );
        // Moving off sideways from 5.5 m: the distance grows.
        assert_eq!(guard(&a, &moving(pt(4.5, 3.0), pt(0.0, FULL)), 1.5), None);
    }

    #[test]
    fn measured_motion_turns_the_wheels_twist_into_the_site_frame() {
        let layout = transhumus_proto::kinematics::TurretLayout::default();
        let mut state = AgvState::new(2);
        // All wheels along the platform's x at 10 mm/s, platform heading north: north at 0.01 m/s.
        state.vm = [10.0; 3];
        state.tm = [0.0; 3];
        state.a = std::f64::consts::FRAC_PI_2;
        let (v, w) = measured_motion(&state, &TurretGeometry::new(&layout));
        assert!(v.x.abs() < 1e-12 && (v.y - 0.01).abs() < 1e-12, "{v:?}");
        assert!(w.abs() < 1e-12);
        state.vm = [0.0; 3];
        assert_eq!(
            measured_motion(&state, &TurretGeometry::new(&layout)),
            (pt(0.0, 0.0), 0.0)
        );
    }
}
