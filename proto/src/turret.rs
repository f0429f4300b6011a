//! What the AGV side does with the trajectory's turret targets (thesis D.4.3, "a similar component is
//! implemented on the AGV at each turret"): a bounded slew rate, wheel reversal instead of large turns,
//! and the operator commands `stop`, `back` and `boost`.
//!
//! Used by the simulator and by the AGV driver, so both order the wheels the same way.

use std::f64::consts::{PI, TAU};

use serde::{Deserialize, Serialize};

use crate::geometry::{wrap_2pi, wrap_pi};
use crate::kinematics::STILL_SPEED;

/// A wheel reverses when reaching its target would take a turn larger than this (2π/3, D.4.3).
pub const REVERSAL_THRESHOLD: f64 = 2.0 * PI / 3.0;

/// Turret motion limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlewLimits {
    /// Gentle slew rate used while smoothing, rad/s: no rut in wet gravel, no squeal on concrete.
    #[serde(default = "SlewLimits::default_smooth")]
    pub smooth: f64,
    /// Mechanical slew rate of the turrets, rad/s (also the boost/calibration rate).
    #[serde(default = "SlewLimits::default_max")]
    pub max: f64,
}

impl SlewLimits {
    fn default_smooth() -> f64 {
        0.05
    }
    fn default_max() -> f64 {
        0.5
    }
}

impl Default for SlewLimits {
    fn default() -> Self {
        SlewLimits {
            smooth: Self::default_smooth(),
            max: Self::default_max(),
        }
    }
}

/// The operator commands that change how orders are formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct OrderFlags {
    /// Stop: no traction, wheels held where they are.
    pub stop: bool,
    /// Smoothing on: slew-rate limit and wheel reversal.
    pub smoothe: bool,
    /// Reversal allowed (only with smoothing).
    pub reverse: bool,
    /// Back out: traction reversed, wheels kept.
    pub back: bool,
    /// Calibration mode: the mechanical slew rate instead of the gentle one.
    pub boost: bool,
}

impl OrderFlags {
    /// The operator flags as an AGV's published state carries them.
    pub fn from_state(state: &crate::wire::AgvState) -> OrderFlags {
        OrderFlags {
            stop: state.stop,
            smoothe: state.smoothe,
            reverse: state.reverse,
            back: state.back,
            boost: state.boost,
        }
    }
}

/// Orders for the three turrets, as sent to the AGV.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TurretOrders {
    /// Traction speed of each wheel, mm/s; negative when the wheel drives reversed.
    pub speed: [f64; 3],
    /// Orientation of each wheel, radians, [0, 2π).
    pub orientation: [f64; 3],
    /// Which wheels drive reversed (pointing at target + π).
    pub reversed: [bool; 3],
}

/// Forms the orders for one control step.
///
/// `target_*` are the trajectory's `vt`/`tt`; `measured` the wheels' current orientations (`tm`);
/// `reversed` which wheels drove reversed at the previous step; `dt` the step in seconds (simulated time).
/// With smoothing, each ordered orientation is at most `slew·dt` from the measured one, and all wheels'
/// traction is scaled by the same factor, the cosine of the worst wheel's misalignment, so the centre of
/// rotation stays unique while the wheels turn (D.4.3).
pub fn orders(
    target_speed: [f64; 3],
    target_orientation: [f64; 3],
    measured: [f64; 3],
    reversed: [bool; 3],
    flags: OrderFlags,
    limits: &SlewLimits,
    dt: f64,
) -> TurretOrders {
    let mut out = TurretOrders {
        reversed,
        ..TurretOrders::default()
    };
    if flags.stop {
        out.orientation = measured.map(wrap_2pi);
        return out;
    }
    let slew = if flags.boost {
        limits.max
    } else {
        limits.smooth
    };
    let mut alignment: f64 = 1.0;
    for i in 0..3 {
        let moving = target_speed[i] > STILL_SPEED;
        let mut rev = reversed[i] && flags.smoothe && flags.reverse;
        if flags.smoothe && flags.reverse && moving {
            let wanted = if rev {
                target_orientation[i] + PI
            } else {
                target_orientation[i]
            };
            if wrap_pi(wanted - measured[i]).abs() > REVERSAL_THRESHOLD {
                rev = !rev;
            }
        }
        let wanted = wrap_2pi(if rev {
            target_orientation[i] + PI
        } else {
            target_orientation[i]
        });
        let error = wrap_pi(wanted - measured[i]);
        let ordered = if flags.smoothe {
            measured[i] + error.clamp(-slew * dt, slew * dt)
        } else {
            wanted
        };
        out.orientation[i] = wrap_2pi(ordered);
        out.reversed[i] = rev;
        out.speed[i] = if rev {
            -target_speed[i]
        } else {
            target_speed[i]
        };
        if moving {
            let residual = (error.abs() - slew * dt).max(0.0);
            alignment = alignment.min(residual.cos().max(0.0));
        }
    }
    let traction_scale = if flags.smoothe { alignment } else { 1.0 };
    for speed in &mut out.speed {
        *speed *= traction_scale;
        if flags.back {
            *speed = -*speed;
        }
    }
    out
}

/// Whole turns and wrapped angle of a cumulative turret orientation (the AGV reports it unwrapped).
pub fn split_turns(cumulative: f64) -> (i64, f64) {
    let turns = (cumulative / TAU).floor();
    (turns as i64, wrap_2pi(cumulative - turns * TAU))
}

#[cfg(test)]
mod tests {
    use super::*;

    const ON: OrderFlags = OrderFlags {
        stop: false,
        smoothe: true,
        reverse: true,
        back: false,
        boost: false,
    };

    #[test]
    fn stop_orders_zero_speed_and_holds_wheels() {
        let o = orders(
            [10.0; 3],
            [1.0; 3],
            [0.2, 0.3, 0.4],
            [false; 3],
            OrderFlags { stop: true, ..ON },
            &SlewLimits::default(),
            0.1,
        );
        assert_eq!(o.speed, [0.0; 3]);
        assert_eq!(o.orientation, [0.2, 0.3, 0.4]);
    }

    #[test]
    fn slew_is_bounded_and_traction_waits_for_alignment() {
        let limits = SlewLimits::default();
        let o = orders([10.0; 3], [1.5; 3], [0.0; 3], [false; 3], ON, &limits, 1.0);
        for i in 0..3 {
            assert!((o.orientation[i] - 0.05).abs() < 1e-12);
            assert!(!o.reversed[i]);
        }
        // Misaligned by 1.45 rad: traction scaled by cos(1.45).
        assert!((o.speed[0] - 10.0 * 1.45_f64.cos()).abs() < 1e-9);
    }

    #[test]
    fn large_turn_reverses_the_wheel_instead() {
        // Target is π away from the wheel: reversing needs no turn at all.
        let o = orders(
            [10.0; 3],
            [PI; 3],
            [0.0; 3],
            [false; 3],
            ON,
            &SlewLimits::default(),
            1.0,
        );
        assert_eq!(o.reversed, [true; 3]);
        assert!(o.orientation.iter().all(|a| a.abs() < 1e-12));
        assert!(o.speed.iter().all(|s| (*s + 10.0).abs() < 1e-9));
    }

    #[test]
    fn reversal_has_hysteresis() {
        // Reversed wheel at 0 driving a target at π/2 + π... stays reversed until 2π/3 away.
        let limits = SlewLimits::default();
        let o = orders(
            [10.0; 3],
            [PI + 1.0; 3],
            [0.0; 3],
            [true; 3],
            ON,
            &limits,
            1.0,
        );
        assert_eq!(o.reversed, [true; 3]);
        let o = orders(
            [10.0; 3],
            [PI + 2.2; 3],
            [0.0; 3],
            [true; 3],
            ON,
            &limits,
            1.0,
        );
        assert_eq!(o.reversed, [false; 3]);
    }

    #[test]
    fn boost_uses_the_mechanical_rate_and_back_reverses_traction() {
        let limits = SlewLimits::default();
        let o = orders(
            [10.0; 3],
            [1.0; 3],
            [0.0; 3],
            [false; 3],
            OrderFlags {
                boost: true,
                back: true,
                ..ON
            },
            &limits,
            1.0,
        );
        assert!((o.orientation[0] - 0.5).abs() < 1e-12);
        assert!(o.speed[0] < 0.0);
    }

    #[test]
    fn without_smoothing_orders_are_the_targets() {
        let o = orders(
            [10.0; 3],
            [3.0; 3],
            [0.0; 3],
            [false; 3],
            OrderFlags::default(),
            &SlewLimits::default(),
            0.1,
        );
        assert_eq!(o.orientation, [3.0; 3]);
        assert_eq!(o.speed, [10.0; 3]);
    }

    #[test]
    fn turns_split() {
        assert_eq!(split_turns(0.5), (0, 0.5));
        let (n, a) = split_turns(2.0 * TAU + 1.0);
        assert_eq!(n, 2);
        assert!((a - 1.0).abs() < 1e-12);
        let (n, a) = split_turns(-0.5);
        assert_eq!(n, -1);
        assert!((a - (TAU - 0.5)).abs() < 1e-12);
    }
}
