//! What the AGV side does with the trajectory's turret targets (thesis D.4.3, "a similar component is
//! implemented on the AGV at each turret"): a bounded slew rate, wheel reversal instead of large turns,
//! and the operator commands `stop`, `back` and `boost`.
//!
//! Used by the simulator and by the AGV driver, so both order the wheels the same way.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use serde::{Deserialize, Serialize};

use crate::geometry::{wrap_2pi, wrap_pi};
use crate::kinematics::{TurretGeometry, Twist, STILL_SPEED};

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
        let rev = drives_reversed(
            target_speed[i],
            target_orientation[i],
            measured[i],
            reversed[i],
            flags,
        );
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

/// Whether a wheel drives reversed at this step (D.4.3): with smoothing and reversal on, a moving
/// wheel flips its sense when facing its target (or its opposite, if it drives reversed) would take
/// a turn larger than [`REVERSAL_THRESHOLD`]; otherwise it keeps its sense (none without reversal).
fn drives_reversed(
    target_speed: f64,
    target_orientation: f64,
    measured: f64,
    reversed: bool,
    flags: OrderFlags,
) -> bool {
    let mut rev = reversed && flags.smoothe && flags.reverse;
    if flags.smoothe && flags.reverse && target_speed > STILL_SPEED {
        let wanted = if rev {
            target_orientation + PI
        } else {
            target_orientation
        };
        if wrap_pi(wanted - measured).abs() > REVERSAL_THRESHOLD {
            rev = !rev;
        }
    }
    rev
}

/// The trajectory's targets for the three turrets and the twist they make: what
/// [`coordinated_orders`] moves towards. Built once per command (the twist costs three sines and
/// cosines), then used at every control step while the command holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwistTarget {
    /// Target traction speed of each wheel (`vt`), mm/s, ≥ 0.
    pub speed: [f64; 3],
    /// Target orientation of each wheel (`tt`), radians, platform frame.
    pub orientation: [f64; 3],
    /// The least-squares twist of these wheel vectors ([`TurretGeometry::twist`]).
    pub twist: Twist,
}

impl TwistTarget {
    /// The targets and their twist on `geometry`.
    pub fn new(speed: [f64; 3], orientation: [f64; 3], geometry: &TurretGeometry) -> TwistTarget {
        TwistTarget {
            speed,
            orientation,
            twist: geometry.twist(speed, orientation),
        }
    }
}

/// What [`coordinated_orders`] answers: the orders, and whether they go the whole way to the target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoordinatedOrders {
    /// The orders for this control step.
    pub orders: TurretOrders,
    /// The orders are the target twist's own (the whole way was within the slew and traction
    /// limits, no reversal under way, no turn in place): once the wheels are at them, the next step
    /// under the same target orders the same again, up to rounding. Always false for the one-by-one
    /// orders of stop, calibration or no smoothing.
    pub whole_way: bool,
}

/// The twist a fraction `s` of the way from `from` to `to`.
fn lerp(from: &Twist, to: &Twist, s: f64) -> Twist {
    Twist {
        vx: from.vx + s * (to.vx - from.vx),
        vy: from.vy + s * (to.vy - from.vy),
        w: from.w + s * (to.w - from.w),
    }
}

/// Coordinated reorientation (D.4.3, "the three turrets move together"): orders that keep the three
/// wheel vectors one rigid twist, so the platform has one instantaneous centre of rotation at every tick.
///
/// `current_speed` is each wheel's measured traction speed (mm/s, signed along `measured`). The twist the
/// wheels realise now (least squares, [`crate::kinematics::body_twist`]) is moved towards the target twist by the largest
/// fraction that keeps every moving turret's change within `slew·dt` and every wheel's speed change
/// within `max_accel·dt` (mm/s², the wheels' traction acceleration: orders the wheels can follow in one
/// step keep them one twist), and each turret's order is derived
/// from that one twist by eq. D-1. Reversal is decided per wheel at the request, as in [`orders`]; a wheel
/// whose sense must flip makes the platform go through rest (all wheels slowed together, orientations
/// held), then the turrets turn in place to the new targets, and traction resumes once all are aligned.
/// The centre speed of the ordered twist never exceeds the larger of the current and the target ones.
///
/// Without smoothing, with `stop` or `boost` (calibration), the orders are those of [`orders`].
#[allow(clippy::too_many_arguments)]
pub fn coordinated_orders(
    request: &TwistTarget,
    measured: [f64; 3],
    current_speed: [f64; 3],
    reversed: [bool; 3],
    flags: OrderFlags,
    limits: &SlewLimits,
    geometry: &TurretGeometry,
    max_accel: f64,
    dt: f64,
) -> CoordinatedOrders {
    coordinated_orders_of(
        request,
        &MeasuredWheels::new(measured, current_speed),
        reversed,
        flags,
        limits,
        geometry,
        max_accel,
        dt,
    )
}

/// The wheels as measured: orientations, the sines and cosines of those, traction speeds. Built
/// once, it serves the orders ([`coordinated_orders_of`]) and the twist the wheels make
/// ([`MeasuredWheels::twist`]) without taking the sines again.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasuredWheels {
    /// Measured orientation of each turret (`tm`), radians.
    pub orientation: [f64; 3],
    /// `orientation[i].sin_cos()`.
    pub directions: [(f64, f64); 3],
    /// Traction speed of each wheel (`vm`), mm/s, signed along its orientation.
    pub speed: [f64; 3],
}

impl MeasuredWheels {
    /// The readout of wheels at `orientation` rolling at `speed`.
    pub fn new(orientation: [f64; 3], speed: [f64; 3]) -> MeasuredWheels {
        MeasuredWheels {
            orientation,
            directions: orientation.map(f64::sin_cos),
            speed,
        }
    }

    /// The least-squares twist of the wheels ([`TurretGeometry::twist`], the same numbers).
    pub fn twist(&self, geometry: &TurretGeometry) -> crate::kinematics::Twist {
        geometry.twist_of_velocities(std::array::from_fn(|i| {
            let (sin, cos) = self.directions[i];
            (self.speed[i] * cos, self.speed[i] * sin)
        }))
    }
}

/// [`coordinated_orders`] for wheels whose readout is built already.
#[allow(clippy::too_many_arguments)]
pub fn coordinated_orders_of(
    request: &TwistTarget,
    wheels: &MeasuredWheels,
    reversed: [bool; 3],
    flags: OrderFlags,
    limits: &SlewLimits,
    geometry: &TurretGeometry,
    max_accel: f64,
    dt: f64,
) -> CoordinatedOrders {
    let (measured, current_speed) = (wheels.orientation, wheels.speed);
    let (target_speed, target_orientation) = (request.speed, request.orientation);
    let single = || {
        orders(
            target_speed,
            target_orientation,
            measured,
            reversed,
            flags,
            limits,
            dt,
        )
    };
    if flags.stop || !flags.smoothe || flags.boost {
        return CoordinatedOrders {
            orders: single(),
            whole_way: false,
        };
    }
    let step = limits.smooth * dt;
    let change = max_accel * dt;
    let sense: [bool; 3] = std::array::from_fn(|i| {
        drives_reversed(
            target_speed[i],
            target_orientation[i],
            measured[i],
            reversed[i],
            flags,
        )
    });
    let target = request.twist;
    // Backing out negates the traction: the twist to move on from is the one before the negation.
    let unbacked = current_speed.map(|s| if flags.back { -s } else { s });
    // The measured orientations' sines and cosines, once: for the current twist and for the
    // directions the wheels face.
    let directions = wheels.directions;
    let current = geometry.twist_of_velocities(std::array::from_fn(|i| {
        let (sin, cos) = directions[i];
        (unbacked[i] * cos, unbacked[i] * sin)
    }));
    let moving = current_speed.iter().any(|s| s.abs() > STILL_SPEED);
    let flipping = (0..3).any(|i| sense[i] != reversed[i]);
    let path = TwistPath::new(&current, &target, geometry, sense, directions, unbacked);
    // The orders for the twist `s` of the way to the target (each turret clamped to one step).
    let at = |s: f64| -> TurretOrders {
        // The whole way is the target itself, not `current` plus the difference (which differs by a
        // rounding): under a constant target the orders then repeat bit for bit once the wheels are
        // there, and the platform model's settled fast path applies.
        let twist = if s >= 1.0 {
            target
        } else {
            lerp(&current, &target, s)
        };
        let mut out = TurretOrders {
            reversed: sense,
            ..TurretOrders::default()
        };
        for i in 0..3 {
            let (ux, uy) = geometry.wheel_velocity(&twist, i);
            let speed = ux.hypot(uy);
            let signed = if sense[i] { -speed } else { speed };
            if speed <= STILL_SPEED {
                out.orientation[i] = wrap_2pi(measured[i]);
                continue;
            }
            let heading = uy.atan2(ux) + if sense[i] { PI } else { 0.0 };
            let error = wrap_pi(heading - measured[i]);
            out.orientation[i] = wrap_2pi(measured[i] + error.clamp(-step, step));
            out.speed[i] = signed;
        }
        out
    };
    let bound = AngleBound::new(step);
    let largest = || path.largest_fraction(&bound, change);
    let (mut out, whole_way) = if moving && flipping {
        // Through rest: slow all wheels together, orientations held.
        let held = TurretOrders {
            speed: [0.0; 3],
            orientation: measured.map(wrap_2pi),
            reversed,
        };
        (held, false)
    } else if !moving {
        // At rest: turn in place towards the targets; drive once every turret is aligned.
        let aligned = (0..3).all(|i| {
            let wanted = target_orientation[i] + if sense[i] { PI } else { 0.0 };
            target_speed[i] <= STILL_SPEED || wrap_pi(wanted - measured[i]).abs() <= step
        });
        if aligned {
            let s = largest();
            (at(s), s >= 1.0)
        } else {
            let turning = TurretOrders {
                speed: [0.0; 3],
                ..single()
            };
            (turning, false)
        }
    } else {
        let s = largest();
        (at(s), s >= 1.0)
    };
    if flags.back {
        for speed in &mut out.speed {
            *speed = -*speed;
        }
    }
    CoordinatedOrders {
        orders: out,
        whole_way,
    }
}

/// The largest fraction `s` in [0, 1] for which `within(s)` holds (found by bisection; 0 when none
/// does).
fn largest_within(within: &impl Fn(f64) -> bool) -> f64 {
    if within(1.0) {
        return 1.0;
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..40 {
        let mid = (lo + hi) / 2.0;
        if within(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// The three wheel velocities along the way from the current twist to the target one, set up once
/// per call so that each bisection step is a few multiplications: a wheel's velocity is linear in
/// the twist (eq. D-1), so at fraction `s` it is `from + s·delta`; its heading is compared with its
/// measured orientation by the dot and cross products (no `atan2`), its speed by its square (no
/// square root).
struct TwistPath {
    /// Each wheel's velocity under the current twist, mm/s, platform frame.
    from: [(f64, f64); 3],
    /// Its change from the current to the target twist, mm/s.
    delta: [(f64, f64); 3],
    /// Unit vector of each measured orientation, turned by π for a wheel driving reversed: the
    /// direction the wheel's velocity must stay within one step of.
    facing: [(f64, f64); 3],
    /// Which wheels drive reversed (their traction is the negated speed).
    sense: [bool; 3],
    /// Each wheel's traction speed now, mm/s, signed along its orientation.
    speed_now: [f64; 3],
}

impl TwistPath {
    fn new(
        current: &Twist,
        target: &Twist,
        geometry: &TurretGeometry,
        sense: [bool; 3],
        directions: [(f64, f64); 3],
        speed_now: [f64; 3],
    ) -> TwistPath {
        let from: [(f64, f64); 3] = std::array::from_fn(|i| geometry.wheel_velocity(current, i));
        let delta = std::array::from_fn(|i| {
            let (tx, ty) = geometry.wheel_velocity(target, i);
            (tx - from[i].0, ty - from[i].1)
        });
        let facing = std::array::from_fn(|i| {
            let (sin, cos) = directions[i];
            if sense[i] {
                (-cos, -sin)
            } else {
                (cos, sin)
            }
        });
        TwistPath {
            from,
            delta,
            facing,
            sense,
            speed_now,
        }
    }

    /// The largest fraction in [0, 1] within the limits ([`TwistPath::within`]): 1 when the whole
    /// way is; otherwise where the first limit is met, found in closed form ([`TwistPath::first_exit`])
    /// and checked, or by bisection ([`largest_within`]) where the closed form does not apply.
    fn largest_fraction(&self, bound: &AngleBound, change: f64) -> f64 {
        let within = |s: f64| self.within(s, bound, change);
        if within(1.0) {
            return 1.0;
        }
        if let Some(exit) = self.first_exit(bound, change) {
            // The root itself may round to just past the limit: the closest fractions below it.
            let mut candidate = exit;
            for _ in 0..4 {
                if within(candidate) {
                    return candidate;
                }
                candidate -= 1e-12_f64.max(candidate * 1e-12);
                if candidate < 0.0 {
                    break;
                }
            }
        }
        largest_within(&within)
    }

    /// Where, moving from the current twist (fraction 0, within the limits) towards the target, the
    /// first limit is met: each wheel's speed bounds are quadratic in the fraction (its velocity is
    /// linear in it), its heading bound is two linear ones in the components along and across its
    /// orientation. `None` where this does not settle it and the caller bisects: fraction 0 outside
    /// the limits, a wheel still at 0 (its heading is not tested until it moves) or at the exit (it
    /// may stay within beyond), a bound of a quarter turn or more, or no exit before 1.
    fn first_exit(&self, bound: &AngleBound, change: f64) -> Option<f64> {
        if bound.step >= FRAC_PI_2 || !self.within(0.0, bound, change) {
            return None;
        }
        let still = STILL_SPEED * STILL_SPEED;
        let mut exit = f64::INFINITY;
        for i in 0..3 {
            let ((fx, fy), (dx, dy)) = (self.from[i], self.delta[i]);
            // |u(s)|² = a·s² + b·s + c.
            let (a, b, c) = (
                dx * dx + dy * dy,
                2.0 * (fx * dx + fy * dy),
                fx * fx + fy * fy,
            );
            let now = if self.sense[i] {
                -self.speed_now[i]
            } else {
                self.speed_now[i]
            };
            let (low, high) = (now - change, now + change);
            exit = exit.min(first_rise(a, b, c - high * high)?);
            if low > 0.0 {
                exit = exit.min(first_rise(-a, -b, low * low - c)?);
            }
            if c <= still {
                return None;
            }
            let (ux, uy) = self.facing[i];
            let (along0, along1) = (fx * ux + fy * uy, dx * ux + dy * uy);
            let (across0, across1) = (ux * fy - uy * fx, ux * dy - uy * dx);
            let t = bound.tan;
            let heading = first_rise(0.0, -along1, -along0)?
                .min(first_rise(0.0, across1 - t * along1, across0 - t * along0)?)
                .min(first_rise(
                    0.0,
                    -across1 - t * along1,
                    -across0 - t * along0,
                )?);
            if heading < exit {
                let at = (a * heading + b) * heading + c;
                if at <= still * (1.0 + 1e-6) {
                    return None;
                }
                exit = heading;
            }
        }
        (exit < 1.0).then_some(exit)
    }

    /// Whether, at fraction `s`, every wheel's speed is within `change` of its speed now and every
    /// moving wheel's velocity within `bound` of its measured orientation.
    fn within(&self, s: f64, bound: &AngleBound, change: f64) -> bool {
        (0..3).all(|i| {
            let ux = self.from[i].0 + s * self.delta[i].0;
            let uy = self.from[i].1 + s * self.delta[i].1;
            let squared = ux * ux + uy * uy;
            // |signed − now| ≤ change with signed = ±|u|: |u| between the bounds.
            let now = if self.sense[i] {
                -self.speed_now[i]
            } else {
                self.speed_now[i]
            };
            let (low, high) = (now - change, now + change);
            if high < 0.0 || (low > 0.0 && squared < low * low) || squared > high * high {
                return false;
            }
            if squared <= STILL_SPEED * STILL_SPEED {
                return true;
            }
            let (fx, fy) = self.facing[i];
            let along = ux * fx + uy * fy;
            let across = fx * uy - fy * ux;
            bound.admits(along, across, squared)
        })
    }
}

/// The smallest `s > 0` where `g(s) = a·s² + b·s + c`, not positive at 0, becomes positive
/// (infinity when it never does). `None` when `g(0)` is positive after all (a rounding at a limit).
fn first_rise(a: f64, b: f64, c: f64) -> Option<f64> {
    if !(c <= 0.0 && a.is_finite() && b.is_finite()) {
        return None;
    }
    if c == f64::NEG_INFINITY {
        // An unbounded limit (no traction acceleration given).
        return Some(f64::INFINITY);
    }
    if a.abs() < 1e-300 {
        return Some(if b > 0.0 { -c / b } else { f64::INFINITY });
    }
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        // One sign everywhere: that of g(0), not positive (a < 0); a > 0 would contradict it.
        return if a < 0.0 { Some(f64::INFINITY) } else { None };
    }
    // The two roots without cancellation.
    let q = -(b + b.signum() * disc.sqrt()) / 2.0;
    let (r1, r2) = if q == 0.0 {
        (0.0, 0.0)
    } else {
        let (x, y) = (q / a, c / q);
        (x.min(y), x.max(y))
    };
    if a > 0.0 {
        // Not positive between the roots, 0 among them: out at the larger one.
        Some(r2.max(0.0))
    } else if r2 <= 0.0 {
        // Positive between the roots only, both behind.
        Some(f64::INFINITY)
    } else {
        Some(r1.max(0.0))
    }
}

/// "At most `step` radians from a direction", tested on a vector's components along and across
/// it, with the trigonometry done once.
struct AngleBound {
    step: f64,
    tan: f64,
    cos: f64,
}

impl AngleBound {
    fn new(step: f64) -> AngleBound {
        AngleBound {
            step,
            tan: step.tan(),
            cos: step.cos(),
        }
    }

    /// Whether a vector with components `along` and `across` the direction (and squared norm
    /// `squared`) is within the bound.
    fn admits(&self, along: f64, across: f64, squared: f64) -> bool {
        if self.step < FRAC_PI_2 {
            along > 0.0 && across.abs() <= along * self.tan
        } else {
            along >= self.cos * squared.sqrt()
        }
    }
}

/// Whole turns and wrapped angle of a cumulative turret orientation (the AGV reports it unwrapped).
pub fn split_turns(cumulative: f64) -> (i64, f64) {
    let turns = (cumulative / TAU).floor();
    (turns as i64, wrap_2pi(cumulative - turns * TAU))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::TurretLayout;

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

    /// Wheels realising (v, θ, ω) exactly: speeds and orientations of eq. D-1.
    fn wheels(v: f64, theta: f64, w: f64) -> crate::kinematics::TurretTargets {
        crate::kinematics::turret_targets(
            v,
            theta,
            w,
            &TurretLayout::default(),
            &crate::kinematics::SpeedLimits::default(),
            [0.0; 3],
        )
    }

    #[test]
    fn coordinated_orders_are_one_twist_within_the_slew() {
        use crate::kinematics::twist_residual;
        let layout = TurretLayout::default();
        let limits = SlewLimits::default();
        let now = wheels(1.0, 0.0, 0.3);
        let target = wheels(1.0, 1.0, -0.2);
        let o = coordinated_orders(
            &TwistTarget::new(
                target.speed,
                target.orientation,
                &TurretGeometry::new(&layout),
            ),
            now.orientation,
            now.speed,
            [false; 3],
            ON,
            &limits,
            &TurretGeometry::new(&layout),
            f64::INFINITY,
            0.1,
        )
        .orders;
        assert!(twist_residual(o.speed, o.orientation, &layout) < 1e-9);
        let mut widest: f64 = 0.0;
        for i in 0..3 {
            let turn = wrap_pi(o.orientation[i] - now.orientation[i]).abs();
            assert!(turn <= 0.05 * 0.1 + 1e-12, "turret {i} turned {turn}");
            widest = widest.max(turn);
        }
        // The fraction is the largest allowed: the most constrained turret uses its whole step.
        assert!((widest - 0.005).abs() < 1e-6, "{widest}");
        let ordered = crate::kinematics::body_twist(o.speed, o.orientation, &layout);
        assert!(ordered.centre_speed() <= 0.0165 + 1e-12);
        // Already there: the target itself.
        let o = coordinated_orders(
            &TwistTarget::new(now.speed, now.orientation, &TurretGeometry::new(&layout)),
            now.orientation,
            now.speed,
            [false; 3],
            ON,
            &limits,
            &TurretGeometry::new(&layout),
            f64::INFINITY,
            0.1,
        )
        .orders;
        for i in 0..3 {
            assert!((o.speed[i] - now.speed[i]).abs() < 1e-9);
            assert!(wrap_pi(o.orientation[i] - now.orientation[i]).abs() < 1e-9);
        }
    }

    #[test]
    fn coordinated_orders_stay_within_the_traction_acceleration() {
        // Under way at half speed, asked for full speed: the wheels are ordered what they can reach in
        // one step (2 mm/s² for 0.5 s: 1 mm/s more), all by the same fraction of the way.
        let layout = TurretLayout::default();
        let now = wheels(0.5, 0.0, 0.0);
        let target = wheels(1.0, 0.0, 0.0);
        let o = coordinated_orders(
            &TwistTarget::new(
                target.speed,
                target.orientation,
                &TurretGeometry::new(&layout),
            ),
            now.orientation,
            now.speed,
            [false; 3],
            ON,
            &SlewLimits::default(),
            &TurretGeometry::new(&layout),
            2.0,
            0.5,
        )
        .orders;
        for i in 0..3 {
            assert!((o.speed[i] - now.speed[i] - 1.0).abs() < 1e-6, "{o:?}");
        }
    }

    #[test]
    fn coordinated_orders_at_rest_turn_in_place_before_driving() {
        let layout = TurretLayout::default();
        let limits = SlewLimits::default();
        let target = wheels(1.0, 1.0, 0.0);
        let o = coordinated_orders(
            &TwistTarget::new(
                target.speed,
                target.orientation,
                &TurretGeometry::new(&layout),
            ),
            [0.0; 3],
            [0.0; 3],
            [false; 3],
            ON,
            &limits,
            &TurretGeometry::new(&layout),
            f64::INFINITY,
            1.0,
        )
        .orders;
        assert_eq!(o.speed, [0.0; 3]);
        assert!(o.orientation.iter().all(|a| (a - 0.05).abs() < 1e-12));
        // Aligned to within one step: traction at the target speed.
        let o = coordinated_orders(
            &TwistTarget::new(
                target.speed,
                target.orientation,
                &TurretGeometry::new(&layout),
            ),
            [0.98; 3],
            [0.0; 3],
            [false; 3],
            ON,
            &limits,
            &TurretGeometry::new(&layout),
            f64::INFINITY,
            1.0,
        )
        .orders;
        assert!(o.speed.iter().all(|s| (s - 16.5).abs() < 1e-9), "{o:?}");
        assert!(o.orientation.iter().all(|a| (a - 1.0).abs() < 1e-9));
    }

    #[test]
    fn coordinated_reversal_goes_through_rest() {
        // Under way along 0, asked for π: every wheel reverses (D.4.3), so the platform first stops
        // with its wheels held, instead of turning them under load.
        let layout = TurretLayout::default();
        let now = wheels(1.0, 0.0, 0.0);
        let target = wheels(1.0, PI, 0.0);
        let o = coordinated_orders(
            &TwistTarget::new(
                target.speed,
                target.orientation,
                &TurretGeometry::new(&layout),
            ),
            now.orientation,
            now.speed,
            [false; 3],
            ON,
            &SlewLimits::default(),
            &TurretGeometry::new(&layout),
            f64::INFINITY,
            0.1,
        )
        .orders;
        assert_eq!(o.speed, [0.0; 3]);
        assert_eq!(o.orientation, now.orientation);
        // At rest, reversed wheels already point the right way: drive backwards at once.
        let o = coordinated_orders(
            &TwistTarget::new(
                target.speed,
                target.orientation,
                &TurretGeometry::new(&layout),
            ),
            now.orientation,
            [0.0; 3],
            [false; 3],
            ON,
            &SlewLimits::default(),
            &TurretGeometry::new(&layout),
            f64::INFINITY,
            0.1,
        )
        .orders;
        assert_eq!(o.reversed, [true; 3]);
        assert!(o.speed.iter().all(|s| (s + 16.5).abs() < 1e-9), "{o:?}");
    }

    #[test]
    fn coordinated_orders_defer_to_orders_without_smoothing_or_in_calibration() {
        let layout = TurretLayout::default();
        let limits = SlewLimits::default();
        for flags in [
            OrderFlags::default(),
            OrderFlags { boost: true, ..ON },
            OrderFlags { stop: true, ..ON },
        ] {
            let a = coordinated_orders(
                &TwistTarget::new([10.0; 3], [1.0, 2.0, 3.0], &TurretGeometry::new(&layout)),
                [0.0; 3],
                [5.0; 3],
                [false; 3],
                flags,
                &limits,
                &TurretGeometry::new(&layout),
                f64::INFINITY,
                0.1,
            )
            .orders;
            let b = orders(
                [10.0; 3],
                [1.0, 2.0, 3.0],
                [0.0; 3],
                [false; 3],
                flags,
                &limits,
                0.1,
            );
            assert_eq!(a, b);
        }
    }

    /// A wheel's velocities now and at the target, its speed now, as proptest draws them.
    fn any_wheel() -> impl proptest::strategy::Strategy<Value = ((f64, f64), (f64, f64), f64)> {
        (
            (-20.0f64..20.0, -20.0f64..20.0),
            (-20.0f64..20.0, -20.0f64..20.0),
            -2.0f64..2.0,
        )
    }

    proptest::proptest! {
        #[test]
        fn the_closed_form_fraction_is_the_first_limit_met(
            wheels in proptest::array::uniform3(any_wheel()),
            sense in proptest::array::uniform3(proptest::bool::ANY),
            step in 0.001f64..0.2,
            change in 0.01f64..5.0,
        ) {
            let geometry = TurretGeometry::new(&TurretLayout::default());
            // Wheels facing their current velocity (within a small error), as they do under way.
            let mut from = [(0.0, 0.0); 3];
            let mut delta = [(0.0, 0.0); 3];
            let mut directions = [(0.0, 1.0); 3];
            let mut speed_now = [0.0; 3];
            for i in 0..3 {
                let ((fx, fy), (tx, ty), skew) = wheels[i];
                from[i] = (fx, fy);
                delta[i] = (tx - fx, ty - fy);
                let heading = fy.atan2(fx) + skew * step / 4.0 + if sense[i] { PI } else { 0.0 };
                directions[i] = heading.sin_cos();
                let speed = fx.hypot(fy) + skew * change / 4.0;
                speed_now[i] = if sense[i] { -speed } else { speed };
            }
            let mut path = TwistPath::new(
                &Twist::default(),
                &Twist::default(),
                &geometry,
                sense,
                directions,
                speed_now,
            );
            path.from = from;
            path.delta = delta;
            let bound = AngleBound::new(step);
            let largest = path.largest_fraction(&bound, change);
            proptest::prop_assert!((0.0..=1.0).contains(&largest));
            if path.within(0.0, &bound, change) {
                proptest::prop_assert!(path.within(largest, &bound, change), "{largest}");
            }
            if let Some(exit) = path.first_exit(&bound, change) {
                // The whole way up to it is within the limits, and just past it is not.
                for k in 0..=50 {
                    // The last point is the limit itself: `largest * 50 / 50` may round a unit in
                    // the last place below it, where the limits' own rounding may say either
                    // (a case saved in proptest-regressions: out one ulp below the limit, within
                    // at it and 1e-15 below it).
                    let s = if k == 50 {
                        largest
                    } else {
                        largest * f64::from(k) / 50.0
                    };
                    proptest::prop_assert!(path.within(s, &bound, change), "{s} of {largest}");
                }
                proptest::prop_assert!((largest - exit).abs() < 1e-9);
                proptest::prop_assert!(!path.within((exit + 1e-7).min(1.0), &bound, change) || exit + 1e-7 >= 1.0);
                // Bisection from the same start finds the same limit when the way is one stretch.
                let bisected = largest_within(&|s| path.within(s, &bound, change));
                proptest::prop_assert!(bisected <= exit + 1e-9 || !path.within(exit + 1e-9, &bound, change));
            }
        }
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
