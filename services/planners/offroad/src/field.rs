//! The potential field: eq. B-2 (the field) and eq. B-3 (the piano's command from its slopes).

use transhumus_proto::diff_drive::BodyVelocity;

use serde::{Deserialize, Serialize};
use transhumus_proto::footprint::Ring;
use transhumus_proto::geometry::Point;
use transhumus_proto::geometry::Pose;
use transhumus_proto::site::offroad::SlopeGains;

/// Whether a potential attracts (s_i = +1) or repels (s_i = −1) the pianos.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Polarity {
    /// s_i = +1: the piano climbs towards it.
    Attractive,
    /// s_i = −1: the piano climbs away from it.
    Repulsive,
}

impl Polarity {
    /// s_i.
    pub fn sign(self) -> f64 {
        match self {
            Polarity::Attractive => 1.0,
            Polarity::Repulsive => -1.0,
        }
    }

    /// The other polarity.
    pub fn flipped(self) -> Polarity {
        match self {
            Polarity::Attractive => Polarity::Repulsive,
            Polarity::Repulsive => Polarity::Attractive,
        }
    }
}

/// Where a potential sits: dist(P_i, p) in eq. B-2 is measured to this shape.
#[derive(Debug, Clone, PartialEq)]
pub enum SourceShape {
    /// A point (a visitor, the wind's target): Euclidean distance.
    Point(Point),
    /// The boundary of a polygon (the room's walls): distance to the nearest wall, from inside.
    Boundary(Ring),
    /// A solid polygon (the staircase, another piano): 0 inside, distance to the boundary outside.
    Area(Ring),
}

impl SourceShape {
    /// dist(P_i, p), metres.
    pub fn distance(&self, p: Point) -> f64 {
        match self {
            SourceShape::Point(q) => (p.x - q.x).hypot(p.y - q.y),
            SourceShape::Boundary(ring) => ring.boundary_distance(p),
            SourceShape::Area(ring) if ring.contains(p) => 0.0,
            SourceShape::Area(ring) => ring.boundary_distance(p),
        }
    }
}

/// One potential P_i of eq. B-2.
#[derive(Debug, Clone, PartialEq)]
pub struct Potential {
    /// Where it sits.
    pub shape: SourceShape,
    /// ‖P_i‖, the source's strength: the value of |C| it contributes at distance 0 (so at distance
    /// d it contributes ‖P_i‖/(d + 1)); dimensionless "field units", only ratios matter once the
    /// gains K_v, K_ω are chosen.
    pub strength: f64,
    /// s_i.
    pub polarity: Polarity,
}

impl Potential {
    /// s_i·‖P_i‖ / (dist(P_i, p) + 1).
    pub fn value_at(&self, p: Point) -> f64 {
        self.polarity.sign() * self.strength / (self.shape.distance(p) + 1.0)
    }
}

/// Eq. B-2: C(p) = Σ_i s_i·‖P_i‖ / (dist(P_i, p) + 1).
pub fn field_value(potentials: &[Potential], p: Point) -> f64 {
    potentials
        .iter()
        .map(|potential| potential.value_at(p))
        .sum()
}

/// Eq. B-3: v = K_v·(C(O + εx) − C(O − εx))/2ε, ω = K_ω·(C(O + εy) − C(O − εy))/2ε, with x and y
/// the piano's own axes and O its reference point (middle of the keyboard).
pub fn slope_command(potentials: &[Potential], pose: &Pose, gains: &SlopeGains) -> BodyVelocity {
    let o = pose.origin();
    let step_x = pose.x_axis() * gains.epsilon_m;
    let step_y = pose.y_axis() * gains.epsilon_m;
    let along = |step: Point| {
        (field_value(potentials, o + step) - field_value(potentials, o - step))
            / (2.0 * gains.epsilon_m)
    };
    BodyVelocity {
        linear: gains.k_v * along(step_x),
        angular: gains.k_omega * along(step_y),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::geometry::{pt, Polygon};

    fn point_source(x: f64, y: f64, strength: f64, polarity: Polarity) -> Potential {
        Potential {
            shape: SourceShape::Point(pt(x, y)),
            strength,
            polarity,
        }
    }

    #[test]
    fn eq_b2_against_hand_computed_values() {
        // +4 at (3, 4) and −2 at (0, 1), seen from the origin: 4/(5+1) − 2/(1+1) = 2/3 − 1.
        let field = [
            point_source(3.0, 4.0, 4.0, Polarity::Attractive),
            point_source(0.0, 1.0, 2.0, Polarity::Repulsive),
        ];
        assert!((field_value(&field, pt(0.0, 0.0)) - (2.0 / 3.0 - 1.0)).abs() < 1e-12);
    }

    #[test]
    fn eq_b3_against_hand_computed_values() {
        // One attractor of strength 6 at (2, 0); piano at the origin heading +x, ε = 0.5:
        // C(0.5, 0) = 6/2.5 = 2.4, C(−0.5, 0) = 6/3.5, v = K_v·(2.4 − 1.714285…)/1 = 2·0.685714…
        // C(0, ±0.5) are equal: ω = 0.
        let field = [point_source(2.0, 0.0, 6.0, Polarity::Attractive)];
        let gains = SlopeGains {
            k_v: 2.0,
            k_omega: 3.0,
            epsilon_m: 0.5,
        };
        let command = slope_command(&field, &Pose::new(0.0, 0.0, 0.0), &gains);
        assert!((command.linear - 2.0 * (2.4 - 6.0 / 3.5)).abs() < 1e-12);
        assert!(command.angular.abs() < 1e-12);
        // Same attractor, piano heading +y: the source is to its right (−y of the piano), so
        // ω = K_ω·(C(O + εy) − C(O − εy))/2ε = 3·(6/3.5 − 2.4) < 0 (turn right), v = 0.
        let command = slope_command(
            &field,
            &Pose::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            &gains,
        );
        assert!(command.linear.abs() < 1e-12);
        assert!((command.angular - 3.0 * (6.0 / 3.5 - 2.4)).abs() < 1e-12);
    }

    #[test]
    fn a_repulsive_wall_pushes_towards_the_middle() {
        let room = Polygon::new(vec![
            pt(0.0, 0.0),
            pt(10.0, 0.0),
            pt(10.0, 10.0),
            pt(0.0, 10.0),
        ])
        .expect("a square");
        let field = [Potential {
            shape: SourceShape::Boundary(Ring::from(&room)),
            strength: 5.0,
            polarity: Polarity::Repulsive,
        }];
        let gains = SlopeGains {
            k_v: 1.0,
            k_omega: 1.0,
            epsilon_m: 0.05,
        };
        // Facing the wall at x = 10 from x = 9: back off.
        let command = slope_command(&field, &Pose::new(9.0, 5.0, 0.0), &gains);
        assert!(command.linear < 0.0);
    }
}
