//! An extended Kalman filter over the platform pose (x, y, a).
//!
//! Prediction integrates the rigid-body twist measured by the wheels (odometry, platform frame) with
//! [`Pose::advance`]; the update takes a pose fitted from the tags, after a Mahalanobis gate that
//! refuses fixes the motion model says are impossible (a 5 m jump of a tree that moves 1 m/min).

use nalgebra::{Matrix3, Vector3};
use transhumus_proto::geometry::wrap_pi;
use transhumus_proto::geometry::Pose;
use transhumus_proto::kinematics::Twist;

pub use transhumus_ubisense_protocol::config::GATE_999;

/// A fix refused by the gate.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("fix refused: Mahalanobis distance² {d2:.1} above the gate {gate:.1}")]
pub struct Gated {
    /// Squared Mahalanobis distance of the fix from the prediction.
    pub d2: f64,
    /// The gate it exceeded.
    pub gate: f64,
}

/// The filter: the pose estimate and its covariance.
#[derive(Debug, Clone, PartialEq)]
pub struct Ekf {
    /// Estimated pose, site frame (heading kept in [-π, π)).
    pub pose: Pose,
    /// Covariance of (x, y, a): m², m², rad².
    pub cov: Matrix3<f64>,
}

impl Ekf {
    /// A filter starting at `pose` with covariance `cov`.
    pub fn new(pose: Pose, cov: Matrix3<f64>) -> Ekf {
        Ekf { pose, cov }
    }

    /// Moves the estimate by `twist` (platform frame) held for `dt` seconds, adding process noise
    /// `noise` = (σ_xy, σ_a) per √s (a random walk on top of the model).
    pub fn predict(&mut self, twist: &Twist, dt: f64, noise: (f64, f64)) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        let mid = self.pose.heading + twist.w * dt / 2.0;
        let (s, c) = mid.sin_cos();
        let mut f = Matrix3::identity();
        f[(0, 2)] = -(s * twist.vx + c * twist.vy) * dt;
        f[(1, 2)] = (c * twist.vx - s * twist.vy) * dt;
        let next = self.pose.advance(twist, dt);
        self.pose = Pose {
            heading: wrap_pi(next.heading),
            ..next
        };
        let q = Matrix3::from_diagonal(&Vector3::new(
            noise.0 * noise.0 * dt,
            noise.0 * noise.0 * dt,
            noise.1 * noise.1 * dt,
        ));
        self.cov = f * self.cov * f.transpose() + q;
    }

    /// The squared Mahalanobis distance of a fix `z` with covariance `r` from the estimate.
    pub fn distance2(&self, z: &Pose, r: &Matrix3<f64>) -> f64 {
        let y = self.innovation(z);
        match (self.cov + r).try_inverse() {
            Some(s_inv) => (y.transpose() * s_inv * y)[(0, 0)],
            None => f64::INFINITY,
        }
    }

    /// Updates with a fix `z` of covariance `r`, unless its squared Mahalanobis distance exceeds
    /// `gate`; returns that distance.
    pub fn update(&mut self, z: &Pose, r: &Matrix3<f64>, gate: f64) -> Result<f64, Gated> {
        let y = self.innovation(z);
        let s = self.cov + r;
        let Some(s_inv) = s.try_inverse() else {
            return Err(Gated {
                d2: f64::INFINITY,
                gate,
            });
        };
        let d2 = (y.transpose() * s_inv * y)[(0, 0)];
        // NaN (a degenerate covariance) is refused too.
        if d2.is_nan() || d2 > gate {
            return Err(Gated { d2, gate });
        }
        let k = self.cov * s_inv;
        let dx = k * y;
        self.pose = Pose {
            x: self.pose.x + dx[0],
            y: self.pose.y + dx[1],
            heading: wrap_pi(self.pose.heading + dx[2]),
        };
        // Joseph form: stays symmetric and positive.
        let i_k = Matrix3::identity() - k;
        self.cov = i_k * self.cov * i_k.transpose() + k * r * k.transpose();
        Ok(d2)
    }

    /// 1-σ position uncertainty, metres: the square root of the largest eigenvalue of the x-y block.
    pub fn position_sigma(&self) -> f64 {
        let (a, b, d) = (self.cov[(0, 0)], self.cov[(0, 1)], self.cov[(1, 1)]);
        let mean = (a + d) / 2.0;
        let radius = (((a - d) / 2.0).powi(2) + b * b).sqrt();
        (mean + radius).max(0.0).sqrt()
    }

    fn innovation(&self, z: &Pose) -> Vector3<f64> {
        Vector3::new(
            z.x - self.pose.x,
            z.y - self.pose.y,
            wrap_pi(z.heading - self.pose.heading),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn diag(x: f64, a: f64) -> Matrix3<f64> {
        Matrix3::from_diagonal(&Vector3::new(x, x, a))
    }

    #[test]
    fn prediction_follows_the_twist_and_grows_the_covariance() {
        let mut ekf = Ekf::new(Pose::default(), diag(0.01, 0.01));
        let twist = Twist {
            vx: 0.0165,
            vy: 0.0,
            w: 0.0,
        };
        for _ in 0..100 {
            ekf.predict(&twist, 0.1, (0.01, 0.001));
        }
        assert!((ekf.pose.x - 0.165).abs() < 1e-9);
        assert!(ekf.cov[(0, 0)] > 0.01 && ekf.cov[(1, 1)] > 0.01);
        // Heading uncertainty leaks into the lateral position while moving.
        assert!(ekf.cov[(1, 1)] > ekf.cov[(0, 0)]);
    }

    #[test]
    fn consistent_fixes_converge_and_jumps_are_gated() {
        let mut ekf = Ekf::new(
            Pose {
                x: 0.3,
                y: -0.3,
                heading: 0.2,
            },
            diag(1.0, 1.0),
        );
        let z = Pose {
            x: 0.0,
            y: 0.0,
            heading: 0.0,
        };
        let r = diag(0.01, 0.01);
        for _ in 0..20 {
            ekf.predict(&Twist::default(), 0.1, (0.01, 0.001));
            ekf.update(&z, &r, GATE_999).expect("consistent fix");
        }
        assert!(ekf.pose.x.abs() < 0.01 && ekf.pose.heading.abs() < 0.01);
        assert!(ekf.position_sigma() < 0.05);
        let jump = Pose { x: 5.0, ..z };
        let before = ekf.clone();
        let err = ekf.update(&jump, &r, GATE_999).expect_err("5 m jump");
        assert!(err.d2 > 100.0);
        assert_eq!(ekf, before);
    }

    #[test]
    fn headings_wrap_across_pi() {
        let mut ekf = Ekf::new(
            Pose {
                x: 0.0,
                y: 0.0,
                heading: 3.1,
            },
            diag(0.1, 0.1),
        );
        let z = Pose {
            x: 0.0,
            y: 0.0,
            heading: -3.1,
        };
        ekf.update(&z, &diag(0.1, 0.1), GATE_999)
            .expect("close across π");
        assert!(ekf.pose.heading.abs() > 3.1, "{}", ekf.pose.heading);
    }

    #[test]
    fn sigma_is_the_largest_axis() {
        let mut cov = diag(0.04, 0.0);
        cov[(1, 1)] = 0.01;
        let ekf = Ekf::new(Pose::default(), cov);
        assert!((ekf.position_sigma() - 0.2).abs() < 1e-12);
    }
}
