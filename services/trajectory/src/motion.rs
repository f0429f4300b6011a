//! Motion generation and smoothing: eq. D-2 (speeds from the probes), eq. D-3 (direction towards the
//! goal) and the speed ramps of D.4.3.

use std::f64::consts::PI;

use transhumus_proto::geometry::{wrap_pi, Point};
use transhumus_proto::site::Motion;

/// The (v, ω, θ) triple of D.4.1: v ∈ [0, 1], ω ∈ [-1, 1], θ radians in the platform frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Velocity {
    /// Linear speed, fraction of the trunk limit.
    pub v: f64,
    /// Angular speed, dimensionless (see `transhumus_proto::kinematics`).
    pub w: f64,
    /// Direction of motion, radians, platform frame.
    pub t: f64,
}

/// Eq. D-2: `v = s1`, `ω = 2·s2 − 1`, from the normalised probes.
pub fn speeds_from_probes(gm: [f64; 3]) -> (f64, f64) {
    (gm[0].clamp(0.0, 1.0), (2.0 * gm[1] - 1.0).clamp(-1.0, 1.0))
}

/// Eq. D-3: direction of the goal in the platform frame, `(atan2(y − y_g, x − x_g) − α) % 2π − π`.
///
/// The result lies in [-π, π); it points from the position towards the goal.
pub fn direction_to_goal(position: Point, heading: f64, goal: Point) -> f64 {
    let away = (position.y - goal.y).atan2(position.x - goal.x);
    (away - heading).rem_euclid(2.0 * PI) - PI
}

/// A direction change larger than this is done by reversing the wheels, not by turning (D.4.3).
pub const CUSP_ANGLE: f64 = 2.0 * PI / 3.0;

/// Below this speed a cusp may be taken at once: the platform is (almost) still.
pub const CUSP_SPEED: f64 = 0.05;

/// D.4.3 smoothing of one period: `current` moves towards `goal` by at most the ramps × `dt`.
///
/// `rotated` is how far the platform itself turned over the period (radians, measured): θ is in the
/// platform frame, so a rotating platform turns the direction of motion with it. The ramp bounds the
/// change of the direction *in the site frame* (the curvature of the trunk's path a visitor sees):
/// the direction first turns back by `rotated`, then moves towards the goal by at most the ramp.
/// Without this, a tree rotating at full ω (0.0165 rad/s at Venice) spent most of its 0.02 rad/s
/// ramp keeping up with its own rotation and drove up to 50° away from its goal for minutes.
///
/// While the direction is far from the goal direction the speed goal is reduced by the cosine of the
/// difference, so the tree slows down before a sharp turn. A requested change of more than 2π/3 is a
/// cusp, decided when it is requested (D.4.3): the direction is held while the tree slows down (it
/// does not turn part of the way, which would bring the change under 2π/3 and turn the long way
/// round), then, once the tree is almost still, it jumps (the AGV side reverses the wheels instead of
/// turning them by more than π/3).
pub fn smooth(
    current: Velocity,
    goal: Velocity,
    motion: &Motion,
    dt: f64,
    rotated: f64,
) -> Velocity {
    let current = Velocity {
        t: wrap_pi(current.t - rotated),
        ..current
    };
    let mut next = current;
    let turn = wrap_pi(goal.t - current.t);
    if turn.abs() > CUSP_ANGLE {
        if current.v < CUSP_SPEED {
            next.t = goal.t;
        }
    } else {
        next.t = wrap_pi(current.t + turn.clamp(-motion.ramp_t * dt, motion.ramp_t * dt));
    }
    let remaining = wrap_pi(goal.t - next.t);
    let v_goal = goal.v * remaining.cos().max(0.0);
    next.v = (current.v + (v_goal - current.v).clamp(-motion.ramp_v * dt, motion.ramp_v * dt))
        .clamp(0.0, 1.0);
    next.w = (current.w + (goal.w - current.w).clamp(-motion.ramp_w * dt, motion.ramp_w * dt))
        .clamp(-1.0, 1.0);
    next
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;
    use transhumus_proto::geometry::pt;

    #[test]
    fn eq_d2() {
        assert_eq!(speeds_from_probes([0.3, 0.5, 0.0]), (0.3, 0.0));
        assert_eq!(speeds_from_probes([1.0, 1.0, 0.0]), (1.0, 1.0));
        assert_eq!(speeds_from_probes([0.0, 0.0, 0.0]), (0.0, -1.0));
    }

    #[test]
    fn eq_d3_points_at_the_goal_in_the_platform_frame() {
        // Goal straight north of a platform heading east: +π/2 in its frame.
        let t = direction_to_goal(pt(0.0, 0.0), 0.0, pt(0.0, 5.0));
        assert!((t - FRAC_PI_2).abs() < 1e-12);
        // Same goal, platform heading north: straight ahead.
        let t = direction_to_goal(pt(0.0, 0.0), FRAC_PI_2, pt(0.0, 5.0));
        assert!(t.abs() < 1e-12);
        // Goal west, heading east: behind, −π.
        let t = direction_to_goal(pt(0.0, 0.0), 0.0, pt(-3.0, 0.0));
        assert!((t + PI).abs() < 1e-12);
        for k in 0..50 {
            let t = direction_to_goal(pt(1.0, 2.0), k as f64 * 0.4, pt(-7.0, 3.0 + k as f64));
            assert!((-PI..PI).contains(&t));
        }
    }

    #[test]
    fn ramps_bound_the_change_per_period() {
        let motion = Motion::default();
        let goal = Velocity {
            v: 1.0,
            w: -1.0,
            t: 0.3,
        };
        let next = smooth(Velocity::default(), goal, &motion, 1.0, 0.0);
        assert!((next.v - motion.ramp_v).abs() < 1e-12);
        assert!((next.w + motion.ramp_w).abs() < 1e-12);
        assert!((next.t - motion.ramp_t).abs() < 1e-12);
        // Converges.
        let mut state = Velocity::default();
        for _ in 0..1000 {
            state = smooth(state, goal, &motion, 1.0, 0.0);
        }
        assert!(
            (state.v - 1.0).abs() < 1e-9
                && (state.w + 1.0).abs() < 1e-9
                && (state.t - 0.3).abs() < 1e-9
        );
    }

    #[test]
    fn a_change_over_two_thirds_of_pi_at_full_speed_is_reversed_not_turned() {
        // Issue 15: at full speed a 150° change used to be turned the long way while slowing down.
        let motion = Motion::default();
        for degrees in [125.0_f64, 150.0, 170.0] {
            let goal = Velocity {
                v: 1.0,
                w: 0.0,
                t: degrees.to_radians(),
            };
            let mut state = Velocity {
                v: 1.0,
                w: 0.0,
                t: 0.0,
            };
            let mut flipped = false;
            for _ in 0..10_000 {
                let next = smooth(state, goal, &motion, 0.1, 0.0);
                let change = wrap_pi(next.t - state.t).abs();
                if change > 0.0 {
                    assert!(
                        change > CUSP_ANGLE,
                        "{degrees}°: turned by {change} rad instead of reversing"
                    );
                    assert!(
                        state.v < CUSP_SPEED,
                        "{degrees}°: flipped at speed {}",
                        state.v
                    );
                    flipped = true;
                    break;
                }
                state = next;
            }
            assert!(flipped, "{degrees}°: never reversed");
        }
        // Under 2π/3 it turns, by the ramp.
        let goal = Velocity {
            v: 1.0,
            w: 0.0,
            t: 110.0_f64.to_radians(),
        };
        let moving = Velocity {
            v: 1.0,
            w: 0.0,
            t: 0.0,
        };
        let next = smooth(moving, goal, &motion, 0.1, 0.0);
        assert!((next.t - motion.ramp_t * 0.1).abs() < 1e-12);
    }

    #[test]
    fn the_ramp_bounds_the_direction_in_the_site_frame_while_the_platform_rotates() {
        // Venice at full ω: the platform turns 0.0165 rad/s anticlockwise. The tree drives north and
        // its goal is now due east: a quarter turn clockwise in the site frame.
        let motion = Motion::default();
        let spin = 0.0165;
        let (north, east) = (FRAC_PI_2, 0.0);
        // Periods until the site-frame direction is within 0.01 rad of east (or 2000), and the
        // largest change of that direction over one period.
        let drive = |compensated: bool| {
            let mut heading = 0.0_f64;
            let mut state = Velocity {
                v: 1.0,
                w: 1.0,
                t: north,
            };
            let mut before = heading + state.t;
            let mut step = 0.0_f64;
            for period in 1..=2000 {
                // The platform turned over the last period; the goal is seen from where it is now.
                heading += spin;
                let goal = Velocity {
                    v: 1.0,
                    w: 1.0,
                    t: wrap_pi(east - heading),
                };
                let rotated = if compensated { spin } else { 0.0 };
                state = smooth(state, goal, &motion, 1.0, rotated);
                let direction = heading + state.t;
                step = step.max(wrap_pi(direction - before).abs());
                before = direction;
                if wrap_pi(direction - east).abs() < 0.01 {
                    return (period, step);
                }
            }
            (2000, step)
        };
        // π/2 at 0.02 rad/s: 79 periods, never more than the ramp in one.
        let (periods, step) = drive(true);
        assert!(periods <= 80, "compensated: {periods} periods");
        assert!(
            step <= motion.ramp_t + 1e-12,
            "turned {step} rad in one period"
        );
        // Without it the rotation eats 0.0165 of the 0.02 rad/s: about 450 periods.
        let (periods, _) = drive(false);
        assert!(
            periods > 400,
            "uncompensated: {periods} periods (so this test can fail)"
        );
    }

    #[test]
    fn cusps_slow_down_then_flip() {
        let motion = Motion::default();
        let moving = Velocity {
            v: 0.5,
            w: 0.0,
            t: 0.0,
        };
        let reversed_goal = Velocity {
            v: 0.5,
            w: 0.0,
            t: PI - 0.01,
        };
        let next = smooth(moving, reversed_goal, &motion, 1.0, 0.0);
        assert!(next.v < moving.v, "slows down before the cusp");
        assert_eq!(next.t, moving.t, "holds its direction while it slows down");
        let still = Velocity {
            v: 0.01,
            w: 0.0,
            t: 0.0,
        };
        let next = smooth(still, reversed_goal, &motion, 1.0, 0.0);
        assert_eq!(
            next.t, reversed_goal.t,
            "an almost still tree flips direction at once"
        );
    }
}
