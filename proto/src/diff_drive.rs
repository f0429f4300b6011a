//! Differential drive of class (2, 0), the *offroad* pianos (thesis chapter B): eq. B-1 between
//! the two wheels and the body's (v, ω), the speed bound of any point, and exact arc integration
//! of a [`Pose`], shared by the planner, its bus service and the simulator.

use serde::{Deserialize, Serialize};

use crate::geometry::Pose;

/// Differential-drive motion (the pianos of chapter B).
impl Pose {
    /// The pose reached after `dt` seconds at constant `command` (exact arc integration).
    pub fn advanced(&self, command: BodyVelocity, dt: f64) -> Pose {
        let dtheta = command.angular * dt;
        let (dx, dy) = if dtheta.abs() < 1e-9 {
            let mid = self.heading + dtheta / 2.0;
            (
                command.linear * dt * mid.cos(),
                command.linear * dt * mid.sin(),
            )
        } else {
            let radius = command.linear / command.angular;
            (
                radius * ((self.heading + dtheta).sin() - self.heading.sin()),
                -radius * ((self.heading + dtheta).cos() - self.heading.cos()),
            )
        };
        Pose::new(self.x + dx, self.y + dy, self.heading + dtheta)
    }
}

/// The velocity of the reference point O: what eq. B-3 computes and eq. B-1 turns into wheels.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct BodyVelocity {
    /// v, m/s along the piano's x axis.
    pub linear: f64,
    /// ω, rad/s, counter-clockwise positive.
    pub angular: f64,
}

impl BodyVelocity {
    /// Standing still.
    pub const ZERO: BodyVelocity = BodyVelocity {
        linear: 0.0,
        angular: 0.0,
    };

    /// Builds a velocity.
    pub fn new(linear: f64, angular: f64) -> BodyVelocity {
        BodyVelocity { linear, angular }
    }

    /// Upper bound of the speed of a point at `distance` metres from O: |v| + |ω|·‖OP‖ (thesis
    /// B.2.2, with absolute values so that it holds when v and ω have any sign).
    pub fn point_speed_bound(&self, distance: f64) -> f64 {
        self.linear.abs() + self.angular.abs() * distance
    }

    /// Both components multiplied by `factor` (the path keeps its curvature).
    pub fn scaled(&self, factor: f64) -> BodyVelocity {
        BodyVelocity::new(self.linear * factor, self.angular * factor)
    }
}

/// Angular speeds of the two driven wheels, rad/s (positive drives the piano along +x).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct WheelSpeeds {
    /// ω_l, rad/s.
    pub left: f64,
    /// ω_r, rad/s.
    pub right: f64,
}

/// The geometry eq. B-1 needs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveGeometry {
    /// r, metres.
    pub wheel_radius_m: f64,
    /// l, metres between the two driven wheels.
    pub axle_length_m: f64,
}

impl DriveGeometry {
    /// Eq. B-1: v = r(ω_r + ω_l)/2, ω = r(ω_r − ω_l)/l.
    pub fn body_velocity(&self, wheels: WheelSpeeds) -> BodyVelocity {
        BodyVelocity {
            linear: self.wheel_radius_m * (wheels.right + wheels.left) / 2.0,
            angular: self.wheel_radius_m * (wheels.right - wheels.left) / self.axle_length_m,
        }
    }

    /// Eq. B-1 inverted: ω_r = (v + ωl/2)/r, ω_l = (v − ωl/2)/r.
    pub fn wheel_speeds(&self, body: BodyVelocity) -> WheelSpeeds {
        let half_turn = body.angular * self.axle_length_m / 2.0;
        WheelSpeeds {
            left: (body.linear - half_turn) / self.wheel_radius_m,
            right: (body.linear + half_turn) / self.wheel_radius_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    const GEOMETRY: DriveGeometry = DriveGeometry {
        wheel_radius_m: 0.1,
        axle_length_m: 1.5,
    };

    #[test]
    fn eq_b1_against_hand_computed_values() {
        // r = 0.1, l = 1.5, ω_r = 3, ω_l = 1: v = 0.1·4/2 = 0.2, ω = 0.1·2/1.5 = 0.1333…
        let body = GEOMETRY.body_velocity(WheelSpeeds {
            left: 1.0,
            right: 3.0,
        });
        assert!((body.linear - 0.2).abs() < 1e-12);
        assert!((body.angular - 0.2 / 1.5).abs() < 1e-12);
        let wheels = GEOMETRY.wheel_speeds(body);
        assert!((wheels.left - 1.0).abs() < 1e-12);
        assert!((wheels.right - 3.0).abs() < 1e-12);
    }

    #[test]
    fn point_speed_bound_counts_rotation_at_the_tail() {
        // v = 0.1 m/s, ω = −0.2 rad/s, tail tip at 2 m: 0.1 + 0.2·2 = 0.5 m/s.
        let body = BodyVelocity::new(0.1, -0.2);
        assert!((body.point_speed_bound(2.0) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn arc_integration_quarter_turn() {
        // v = π/2 m/s, ω = π/2 rad/s for 1 s: a quarter circle of radius 1 from (0,0) heading +x.
        let end = Pose::new(0.0, 0.0, 0.0).advanced(BodyVelocity::new(FRAC_PI_2, FRAC_PI_2), 1.0);
        assert!((end.x - 1.0).abs() < 1e-9 && (end.y - 1.0).abs() < 1e-9);
        assert!((end.heading - FRAC_PI_2).abs() < 1e-9);
        let straight = Pose::new(1.0, 2.0, FRAC_PI_2).advanced(BodyVelocity::new(0.5, 0.0), 2.0);
        assert!((straight.x - 1.0).abs() < 1e-9 && (straight.y - 3.0).abs() < 1e-9);
    }
}
