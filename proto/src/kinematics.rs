//! Platform kinematics: eq. D-1 from (v, θ, ω) to the three turrets, and back from the turrets to the
//! rigid-body twist the platform actually performs.
//!
//! Units: `v ∈ [0, 1]` is a fraction of the trunk speed limit; `ω ∈ [-1, 1]` is dimensionless too — ω = 1
//! turns the platform so that a point 1 m from its centre moves at the trunk speed limit (the thesis
//! multiplies every v_i of eq. D-1 by the same 17 mm/s). Turret speeds are mm/s, angles radians in the
//! platform frame.

use serde::{Deserialize, Serialize};

use crate::geometry::{wrap_2pi, Pose};

/// Polar position (R_i, α_i) of each turret in the platform frame (figure D-8).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TurretLayout {
    /// Distance of each turret's steering axis from the platform centre, metres.
    pub radius: [f64; 3],
    /// Angle of each turret's position from the platform's x axis, radians.
    pub angle: [f64; 3],
}

impl Default for TurretLayout {
    /// The BA Systèmes platforms of 2015: R = 1.180 m, α = [-π/4, π/4, π].
    fn default() -> Self {
        use std::f64::consts::{FRAC_PI_4, PI};
        TurretLayout {
            radius: [1.180; 3],
            angle: [-FRAC_PI_4, FRAC_PI_4, PI],
        }
    }
}

impl TurretLayout {
    /// Cartesian position of turret `i` in the platform frame, metres.
    pub fn position(&self, i: usize) -> (f64, f64) {
        (
            self.radius[i] * self.angle[i].cos(),
            self.radius[i] * self.angle[i].sin(),
        )
    }
}

/// Speed limits of one platform.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedLimits {
    /// Highest speed of the trunk (platform centre), mm/s: 1 m/min ≈ 16.5 mm/s for the trees.
    #[serde(default = "SpeedLimits::default_trunk")]
    pub trunk: f64,
    /// Highest traction speed of any wheel, mm/s: 2 m/min ≈ 33.3 mm/s.
    #[serde(default = "SpeedLimits::default_wheel")]
    pub wheel: f64,
}

impl SpeedLimits {
    fn default_trunk() -> f64 {
        16.5
    }
    fn default_wheel() -> f64 {
        33.3
    }
}

impl Default for SpeedLimits {
    fn default() -> Self {
        SpeedLimits {
            trunk: Self::default_trunk(),
            wheel: Self::default_wheel(),
        }
    }
}

/// Below this traction speed (mm/s) a turret is considered still and keeps its orientation.
pub const STILL_SPEED: f64 = 1e-3;

/// Targets for the three turrets: traction speed (mm/s, ≥ 0) and orientation (radians, [0, 2π)).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TurretTargets {
    /// Traction speed of each wheel, mm/s.
    pub speed: [f64; 3],
    /// Orientation of each wheel, radians, platform frame, [0, 2π).
    pub orientation: [f64; 3],
}

/// Eq. D-1, scaled to physical units and limits.
///
/// Each turret's velocity is `v·(cos θ, sin θ) + ω·R_i·(−sin α_i, cos α_i)`, times the trunk limit. When a
/// wheel would exceed the wheel limit, all three are scaled down by the same factor, which keeps the
/// instantaneous centre of rotation unique and where eq. D-1 put it. A turret whose speed is negligible
/// keeps its `previous` orientation instead of snapping to `atan2(0, 0)`.
pub fn turret_targets(
    v: f64,
    theta: f64,
    w: f64,
    layout: &TurretLayout,
    limits: &SpeedLimits,
    previous: [f64; 3],
) -> TurretTargets {
    let mut vx = [0.0; 3];
    let mut vy = [0.0; 3];
    let mut norm = [0.0; 3];
    let mut fastest: f64 = 0.0;
    let (sin, cos) = theta.sin_cos();
    for i in 0..3 {
        let (sin_a, cos_a) = layout.angle[i].sin_cos();
        vx[i] = (v * cos - w * layout.radius[i] * sin_a) * limits.trunk;
        vy[i] = (v * sin + w * layout.radius[i] * cos_a) * limits.trunk;
        norm[i] = vx[i].hypot(vy[i]);
        fastest = fastest.max(norm[i]);
    }
    let scale = if fastest > limits.wheel {
        limits.wheel / fastest
    } else {
        1.0
    };
    let mut out = TurretTargets::default();
    for i in 0..3 {
        let speed = norm[i] * scale;
        out.speed[i] = speed;
        out.orientation[i] = if speed > STILL_SPEED {
            wrap_2pi(vy[i].atan2(vx[i]))
        } else {
            wrap_2pi(previous[i])
        };
    }
    out
}

/// A rigid-body velocity of the platform, in its own frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    /// Centre velocity along the platform's x axis, m/s.
    pub vx: f64,
    /// Centre velocity along the platform's y axis, m/s.
    pub vy: f64,
    /// Rotation rate, rad/s (counter-clockwise).
    pub w: f64,
}

impl Twist {
    /// Speed of the platform centre (the trunk), m/s.
    pub fn centre_speed(&self) -> f64 {
        self.vx.hypot(self.vy)
    }
}

/// The rigid-body twist that best explains three wheel velocities (least squares).
///
/// Wheel `i` at (x_i, y_i) moving at `speed[i]` mm/s along `orientation[i]` gives two equations
/// `u_x = vx − ω·y_i`, `u_y = vy + ω·x_i`; the six equations are solved for (vx, vy, ω) in the
/// least-squares sense, so wheels that disagree (slewing, slipping) average out instead of tearing the
/// platform apart. See [`TurretGeometry::twist`] to solve many times for one layout.
pub fn body_twist(speed: [f64; 3], orientation: [f64; 3], layout: &TurretLayout) -> Twist {
    TurretGeometry::new(layout).twist(speed, orientation)
}

/// A layout's turret positions and the sums its least squares needs, computed once: what
/// [`body_twist`] and eq. D-1 at the turrets use, without a sine and a cosine per turret per call
/// (the simulator and the AGV driver solve for every control step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TurretGeometry {
    /// Cartesian position of each turret in the platform frame, metres.
    pub positions: [(f64, f64); 3],
    /// Σx_i and Σy_i, metres.
    sum: (f64, f64),
    /// Σ|p_i − centroid|², m²: 0 when the turrets coincide (no rotation can be told apart).
    spread: f64,
}

impl TurretGeometry {
    /// The positions and sums of `layout`.
    pub fn new(layout: &TurretLayout) -> TurretGeometry {
        let positions: [(f64, f64); 3] = std::array::from_fn(|i| layout.position(i));
        let sum = positions
            .iter()
            .fold((0.0, 0.0), |(sx, sy), &(x, y)| (sx + x, sy + y));
        let squares: f64 = positions.iter().map(|&(x, y)| x * x + y * y).sum();
        TurretGeometry {
            positions,
            sum,
            spread: squares - (sum.0 * sum.0 + sum.1 * sum.1) / 3.0,
        }
    }

    /// [`body_twist`]: the normal equations of the six wheel equations, solved in closed form (the
    /// first two give vx and vy from ω, the third then gives ω alone). Zero when the turrets
    /// coincide, which a site file cannot describe.
    pub fn twist(&self, speed: [f64; 3], orientation: [f64; 3]) -> Twist {
        self.twist_of_velocities(std::array::from_fn(|i| {
            let (sin, cos) = orientation[i].sin_cos();
            (speed[i] * cos, speed[i] * sin)
        }))
    }

    /// [`TurretGeometry::twist`] from the three wheel velocity vectors (mm/s, platform frame), for
    /// a caller that has the sines and cosines of the orientations already.
    pub fn twist_of_velocities(&self, velocities: [(f64, f64); 3]) -> Twist {
        if self.spread.is_nan() || self.spread <= 0.0 {
            return Twist::default();
        }
        let (mut rx, mut ry, mut rw) = (0.0, 0.0, 0.0);
        for (i, &(x, y)) in self.positions.iter().enumerate() {
            let (bx, by) = (velocities[i].0 / 1000.0, velocities[i].1 / 1000.0);
            rx += bx;
            ry += by;
            rw += x * by - y * bx;
        }
        let (sx, sy) = self.sum;
        let w = (rw + (sy * rx - sx * ry) / 3.0) / self.spread;
        Twist {
            vx: (rx + sy * w) / 3.0,
            vy: (ry - sx * w) / 3.0,
            w,
        }
    }

    /// Velocity of turret `i` under `twist` (eq. D-1 at the turret), mm/s, platform frame.
    pub fn wheel_velocity(&self, twist: &Twist, i: usize) -> (f64, f64) {
        let (x, y) = self.positions[i];
        (
            (twist.vx - twist.w * y) * 1000.0,
            (twist.vy + twist.w * x) * 1000.0,
        )
    }
}

/// The smallest wheel speed the one-ICR residual is measured against, mm/s: a disagreement between
/// wheels creeping at a thousandth of a mm/s as they come to rest (a ratio of two rounding errors)
/// is not a platform fighting itself; against 1 mm/s (6 % of the trees' trunk limit) it counts as
/// what it drags, a few thousandths of a percent.
pub const RESIDUAL_FLOOR: f64 = 1.0;

/// How far three wheel velocities are from one rigid twist (one instantaneous centre of rotation).
///
/// The norm of the least-squares residual of [`body_twist`] over the norm of the six wheel velocity
/// components, that norm taken as at least [`RESIDUAL_FLOOR`]: 0 when the wheels realise one twist
/// exactly (one ICR), up to 1 when moving wheels fight each other entirely. 0 when every wheel is
/// still.
pub fn twist_residual(speed: [f64; 3], orientation: [f64; 3], layout: &TurretLayout) -> f64 {
    TurretGeometry::new(layout).residual(speed, orientation)
}

impl TurretGeometry {
    /// [`twist_residual`] on this geometry (for a caller that measures it at every step).
    pub fn residual(&self, speed: [f64; 3], orientation: [f64; 3]) -> f64 {
        let directions = orientation.map(f64::sin_cos);
        let twist = self.twist_of_velocities(std::array::from_fn(|i| {
            let (sin, cos) = directions[i];
            (speed[i] * cos, speed[i] * sin)
        }));
        let (mut error, mut norm) = (0.0, 0.0);
        for (i, &(x, y)) in self.positions.iter().enumerate() {
            let s = speed[i] / 1000.0;
            let (sin, cos) = directions[i];
            let (ux, uy) = (s * cos, s * sin);
            let (rx, ry) = (twist.vx - twist.w * y, twist.vy + twist.w * x);
            error += (ux - rx).powi(2) + (uy - ry).powi(2);
            norm += ux * ux + uy * uy;
        }
        let floor = RESIDUAL_FLOOR / 1000.0;
        (error / norm.max(floor * floor)).sqrt()
    }
}

/// Omnidirectional motion (eq. D-1's platforms): a tree's AGV moves by a twist and carries its turrets.
impl Pose {
    /// Moves the pose by a platform-frame twist held for `dt` seconds (midpoint heading).
    pub fn advance(&self, twist: &Twist, dt: f64) -> Pose {
        let mid = self.heading + twist.w * dt / 2.0;
        let (s, c) = mid.sin_cos();
        Pose {
            x: self.x + (c * twist.vx - s * twist.vy) * dt,
            y: self.y + (s * twist.vx + c * twist.vy) * dt,
            heading: self.heading + twist.w * dt,
        }
    }

    /// Moves the pose along the exact arc of a platform-frame twist held for `dt` seconds: the
    /// midpoint step of [`Pose::advance`] scaled by sinc(ω·dt/2), the chord of the circle over its
    /// arc. Used for long stretches of one twist, where many midpoint steps would cost a sine and a
    /// cosine each; over a 0.1 s step the two differ by sub-micrometre amounts.
    pub fn advance_arc(&self, twist: &Twist, dt: f64) -> Pose {
        let half = twist.w * dt / 2.0;
        // sin(x)/x, by its series where the quotient would lose digits.
        let chord = if half.abs() < 1e-3 {
            let x2 = half * half;
            1.0 - x2 / 6.0 + x2 * x2 / 120.0
        } else {
            half.sin() / half
        };
        let (s, c) = (self.heading + half).sin_cos();
        Pose {
            x: self.x + (c * twist.vx - s * twist.vy) * dt * chord,
            y: self.y + (s * twist.vx + c * twist.vy) * dt * chord,
            heading: self.heading + twist.w * dt,
        }
    }

    /// Position of turret `i` in the site frame, metres.
    pub fn turret_position(&self, layout: &TurretLayout, i: usize) -> (f64, f64) {
        let (tx, ty) = layout.position(i);
        let (s, c) = self.heading.sin_cos();
        (self.x + c * tx - s * ty, self.y + s * tx + c * ty)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_arc_is_the_limit_of_many_midpoint_steps() {
        let start = Pose {
            x: 1.0,
            y: -2.0,
            heading: 0.7,
        };
        for twist in [
            Twist {
                vx: 0.016,
                vy: -0.004,
                w: 0.02,
            },
            Twist {
                vx: 0.01,
                vy: 0.0,
                w: -1.5,
            },
            Twist {
                vx: 0.0,
                vy: 0.01,
                w: 1e-6,
            },
            Twist {
                vx: 0.01,
                vy: 0.01,
                w: 0.0,
            },
        ] {
            let arc = start.advance_arc(&twist, 3.0);
            let mut steps = start;
            for _ in 0..30_000 {
                steps = steps.advance(&twist, 1e-4);
            }
            assert!(
                (arc.x - steps.x).abs() < 1e-10,
                "{twist:?}: {arc:?} {steps:?}"
            );
            assert!(
                (arc.y - steps.y).abs() < 1e-10,
                "{twist:?}: {arc:?} {steps:?}"
            );
            assert!((arc.heading - steps.heading).abs() < 1e-9);
            // A circle: turning in place by a full turn comes back.
            let round = start.advance_arc(
                &Twist {
                    vx: 0.1,
                    vy: 0.0,
                    w: 1.0,
                },
                std::f64::consts::TAU,
            );
            assert!((round.x - start.x).abs() < 1e-12 && (round.y - start.y).abs() < 1e-12);
        }
    }

    #[test]
    fn wheels_coming_to_rest_do_not_count_as_fighting() {
        let layout = TurretLayout::default();
        // Two wheels stopped, one creeping at 0.001 mm/s: once 60 % of its own (tiny) norm.
        assert!(twist_residual([0.0, 0.0, 0.001], [0.0, 1.0, 2.0], &layout) < 1e-3);
        // The same disagreement at a walking tree's speeds is a real one.
        assert!(twist_residual([0.0, 0.0, 10.0], [0.0, 1.0, 2.0], &layout) > 0.5);
        assert_eq!(twist_residual([0.0; 3], [0.0; 3], &layout), 0.0);
    }

    #[test]
    fn the_closed_form_twist_is_the_least_squares_one() {
        // Against the normal equations solved by nalgebra, on layouts off-centre and not.
        let least_squares = |speed: [f64; 3], orientation: [f64; 3], layout: &TurretLayout| {
            let mut a = nalgebra::Matrix6x3::<f64>::zeros();
            let mut b = nalgebra::Vector6::<f64>::zeros();
            for i in 0..3 {
                let (x, y) = layout.position(i);
                let s = speed[i] / 1000.0;
                a[(2 * i, 0)] = 1.0;
                a[(2 * i, 2)] = -y;
                b[2 * i] = s * orientation[i].cos();
                a[(2 * i + 1, 1)] = 1.0;
                a[(2 * i + 1, 2)] = x;
                b[2 * i + 1] = s * orientation[i].sin();
            }
            let x = (a.transpose() * a)
                .cholesky()
                .expect("turrets apart")
                .solve(&(a.transpose() * b));
            (x[0], x[1], x[2])
        };
        let layouts = [
            TurretLayout::default(),
            TurretLayout {
                radius: [0.9, 1.4, 0.6],
                angle: [0.3, 2.0, 4.1],
            },
        ];
        for layout in &layouts {
            for k in 0..50 {
                let f = k as f64;
                let speed = [10.0 + f, -3.0 * f, 33.0 - f];
                let orientation = [0.1 * f, 1.0 + 0.37 * f, 5.0 - 0.21 * f];
                let t = body_twist(speed, orientation, layout);
                let (vx, vy, w) = least_squares(speed, orientation, layout);
                assert!(
                    (t.vx - vx).abs() < 1e-12
                        && (t.vy - vy).abs() < 1e-12
                        && (t.w - w).abs() < 1e-12,
                    "{t:?} against ({vx}, {vy}, {w})"
                );
            }
        }
        let together = TurretLayout {
            radius: [0.0; 3],
            angle: [0.0; 3],
        };
        assert_eq!(body_twist([10.0; 3], [0.0; 3], &together), Twist::default());
    }
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn pure_translation_drives_every_wheel_alike() {
        let t = turret_targets(
            1.0,
            FRAC_PI_2,
            0.0,
            &TurretLayout::default(),
            &SpeedLimits::default(),
            [0.0; 3],
        );
        for i in 0..3 {
            assert!(close(t.speed[i], 16.5));
            assert!(close(t.orientation[i], FRAC_PI_2));
        }
    }

    #[test]
    fn pure_rotation_is_tangent_to_the_circle() {
        // ω = 0.5, R = 1.18: each wheel at 0.5·1.18·16.5 mm/s, perpendicular to its radius.
        let layout = TurretLayout::default();
        let t = turret_targets(0.0, 0.0, 0.5, &layout, &SpeedLimits::default(), [0.0; 3]);
        for i in 0..3 {
            assert!(close(t.speed[i], 0.5 * 1.18 * 16.5));
            assert!(close(
                t.orientation[i],
                wrap_2pi(layout.angle[i] + FRAC_PI_2)
            ));
        }
    }

    #[test]
    fn hand_computed_combined_motion() {
        // v = 1, θ = 0, ω = 1, turret 0 at α = -π/4: vx = 1 + 1.18·sin(π/4), vy = 1.18·cos(π/4).
        let layout = TurretLayout::default();
        let limits = SpeedLimits {
            trunk: 1.0,
            wheel: 100.0,
        };
        let t = turret_targets(1.0, 0.0, 1.0, &layout, &limits, [0.0; 3]);
        let vx = 1.0 + 1.18 * FRAC_PI_4.sin();
        let vy = 1.18 * FRAC_PI_4.cos();
        assert!(close(t.speed[0], vx.hypot(vy)));
        assert!(close(t.orientation[0], vy.atan2(vx)));
        // Turret 2 at α = π: vx = 1 - 0, vy = -1.18.
        assert!(close(t.speed[2], 1.0_f64.hypot(1.18)));
        assert!(close(t.orientation[2], wrap_2pi((-1.18_f64).atan2(1.0))));
    }

    #[test]
    fn wheel_limit_scales_all_wheels_and_keeps_the_icr() {
        let layout = TurretLayout::default();
        let limits = SpeedLimits::default();
        let t = turret_targets(1.0, 0.3, 1.0, &layout, &limits, [0.0; 3]);
        let fastest = t.speed.iter().cloned().fold(0.0, f64::max);
        assert!(close(fastest, limits.wheel));
        // The twist recovered from the scaled wheels is the requested one, scaled.
        let twist = body_twist(t.speed, t.orientation, &layout);
        let unscaled = turret_targets(
            1.0,
            0.3,
            1.0,
            &layout,
            &SpeedLimits {
                trunk: 16.5,
                wheel: 1e9,
            },
            [0.0; 3],
        );
        let full = body_twist(unscaled.speed, unscaled.orientation, &layout);
        let k = twist.w / full.w;
        assert!(k < 1.0);
        assert!(close(twist.vx, full.vx * k) && close(twist.vy, full.vy * k));
        assert!(twist.centre_speed() * 1000.0 <= limits.trunk + 1e-9);
    }

    #[test]
    fn still_turrets_keep_their_orientation() {
        let t = turret_targets(
            0.0,
            1.0,
            0.0,
            &TurretLayout::default(),
            &SpeedLimits::default(),
            [0.5, 1.0, 7.0],
        );
        assert_eq!(t.speed, [0.0; 3]);
        assert!(close(t.orientation[0], 0.5));
        assert!(close(t.orientation[2], 7.0 - 2.0 * PI));
    }

    #[test]
    fn twist_inverts_eq_d1() {
        let layout = TurretLayout::default();
        let limits = SpeedLimits {
            trunk: 10.0,
            wheel: 1e9,
        };
        for &(v, th, w) in &[(0.7, 0.4, -0.3), (0.0, 0.0, 1.0), (1.0, -2.0, 0.0)] {
            let t = turret_targets(v, th, w, &layout, &limits, [0.0; 3]);
            let tw = body_twist(t.speed, t.orientation, &layout);
            assert!(close(tw.vx, v * th.cos() * 0.01), "{tw:?}");
            assert!(close(tw.vy, v * th.sin() * 0.01));
            assert!(close(tw.w, w * 0.01));
        }
    }

    #[test]
    fn one_twist_has_no_residual_and_fighting_wheels_do() {
        let layout = TurretLayout::default();
        let limits = SpeedLimits::default();
        for &(v, th, w) in &[(0.7, 0.4, -0.3), (0.0, 0.0, 1.0), (1.0, -2.0, 0.0)] {
            let t = turret_targets(v, th, w, &layout, &limits, [0.0; 3]);
            assert!(twist_residual(t.speed, t.orientation, &layout) < 1e-12);
        }
        assert_eq!(twist_residual([0.0; 3], [1.0, 2.0, 3.0], &layout), 0.0);
        // Same speed, all wheels along x except turret 2 along y: no rigid twist does that.
        let r = twist_residual([10.0; 3], [0.0, 0.0, FRAC_PI_2], &layout);
        assert!(r > 0.1 && r < 1.0, "{r}");
        // Wheels 0 and 1 push +x, wheel 2 pushes −x: a rotation would move wheels 0 and 1 apart along x
        // (they sit at y = ∓0.83 m), a translation would move all three alike, so no twist fits.
        let r = twist_residual([10.0; 3], [0.0, 0.0, PI], &layout);
        assert!(r > 0.01 && r < 1.0, "{r}");
    }

    #[test]
    fn pose_advance_turns_and_moves() {
        let p = Pose {
            x: 0.0,
            y: 0.0,
            heading: FRAC_PI_2,
        };
        let q = p.advance(
            &Twist {
                vx: 1.0,
                vy: 0.0,
                w: 0.0,
            },
            2.0,
        );
        assert!(close(q.x, 0.0) && close(q.y, 2.0));
        let r = p.advance(
            &Twist {
                vx: 0.0,
                vy: 0.0,
                w: 0.5,
            },
            2.0,
        );
        assert!(close(r.heading, FRAC_PI_2 + 1.0) && close(r.x, 0.0));
    }
}
