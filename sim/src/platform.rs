//! One simulated platform: three steerable, driven turrets under a rigid octagonal tub.
//!
//! Pure: the caller passes the command and the simulated time step; nothing here reads a clock.

use std::fmt;

use transhumus_proto::geometry::Pose;
use transhumus_proto::geometry::{wrap_2pi, wrap_pi};
use transhumus_proto::kinematics::{body_twist, SpeedLimits, TurretGeometry, TurretLayout, Twist};
use transhumus_proto::site::{AgvConfig, Motion};
use transhumus_proto::turret::{
    coordinated_orders_of, split_turns, MeasuredWheels, OrderFlags, TurretOrders, TwistTarget,
};
use transhumus_proto::{AgvState, HostId};

/// Longest simulated time integrated in one go, seconds; longer steps are cut into equal sub-steps.
///
/// It is the trajectory's period, so a run at `--speed 1` integrates exactly once per published state.
pub const MAX_SUBSTEP: f64 = 0.1;

/// What the AGV software of one platform is told to do: the trajectory's latest targets and flags.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgvCommand {
    /// Target traction speed of each turret (`vt`), mm/s, ≥ 0.
    pub vt: [f64; 3],
    /// Target orientation of each turret (`tt`), radians, platform frame.
    pub tt: [f64; 3],
    /// Operator flags `stop`, `smoothe`, `reverse`, `back`, `boost`.
    pub flags: OrderFlags,
    /// True when no fresh targets arrived recently: the AGV-side watchdog orders the wheels to stop.
    pub stale: bool,
}

impl AgvCommand {
    /// The command of a platform that never heard from the trajectory: nothing to do, watchdog tripped.
    pub fn none() -> AgvCommand {
        AgvCommand::from_state(&AgvState::new(0), true)
    }

    /// Reads targets and flags from a published AGV state.
    pub fn from_state(state: &AgvState, stale: bool) -> AgvCommand {
        AgvCommand {
            vt: state.vt,
            tt: state.tt,
            flags: OrderFlags::from_state(state),
            stale,
        }
    }

    /// The same targets and flags with the watchdog state replaced.
    pub fn with_stale(self, stale: bool) -> AgvCommand {
        AgvCommand { stale, ..self }
    }
}

impl Default for AgvCommand {
    fn default() -> Self {
        AgvCommand::none()
    }
}

/// What the AGV reports as its status line, decided by the last command it executed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AgvStatus {
    /// Executing fresh targets.
    Running,
    /// The operator's `stop` flag is set.
    Stopped,
    /// No fresh targets for a while: the watchdog holds the wheels.
    WaitingForOrders,
}

impl AgvStatus {
    /// The text written in the `status` field.
    pub fn as_str(self) -> &'static str {
        match self {
            AgvStatus::Running => "Running (simulated)",
            AgvStatus::Stopped => "Stopped (operator)",
            AgvStatus::WaitingForOrders => "Waiting for orders",
        }
    }

    fn of(command: &AgvCommand) -> AgvStatus {
        if command.stale {
            AgvStatus::WaitingForOrders
        } else if command.flags.stop {
            AgvStatus::Stopped
        } else {
            AgvStatus::Running
        }
    }
}

impl fmt::Display for AgvStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The true physical state of one platform and the last orders its software formed.
#[derive(Debug, Clone, PartialEq)]
pub struct Platform {
    /// Its id on the bus.
    pub host: HostId,
    /// Where its turrets are (from the site file).
    pub layout: TurretLayout,
    /// Its speed limits; ordered traction is saturated at `limits.wheel`.
    pub limits: SpeedLimits,
    /// True pose of the centre, site frame (metres, metres, radians, heading unwrapped).
    pub pose: Pose,
    /// Cumulative orientation of each turret since power-on, radians, platform frame (unwrapped, so
    /// whole turns can be counted).
    pub orientation: [f64; 3],
    /// Actual traction speed of each wheel, mm/s; negative when it rolls backwards along its orientation.
    pub speed: [f64; 3],
    /// Which turrets currently drive reversed (pointing at target + π).
    pub reversed: [bool; 3],
    /// The orders formed at the last step (`vc`, `tc`).
    pub ordered: TurretOrders,
    /// Status implied by the last command executed.
    pub status: AgvStatus,
    /// The geometry of `layout`, with the layout it was computed for (`layout` is public: it is
    /// recomputed when the layout changed).
    geometry: (TurretLayout, TurretGeometry),
    /// The wheels' state at the end of the last call, with the orientations, speeds and layout it
    /// was computed from: the next call starts from it when nothing changed them in between.
    wheels: Memo<(TurretLayout, [f64; 3], [f64; 3], WheelState)>,
}

/// A value kept only to skip recomputing it: never part of a platform's equality (two platforms
/// in the same state are equal whatever they remember of their last call).
#[derive(Debug, Clone, Default)]
struct Memo<T>(Option<T>);

impl<T> PartialEq for Memo<T> {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl Platform {
    /// A platform at rest at the start pose of its site entry, turrets at 0, no turn counted.
    pub fn new(config: &AgvConfig) -> Platform {
        Platform {
            host: config.host,
            layout: config.turrets,
            limits: config.limits,
            pose: config.start_pose(),
            orientation: [0.0; 3],
            speed: [0.0; 3],
            reversed: [false; 3],
            ordered: TurretOrders::default(),
            status: AgvStatus::WaitingForOrders,
            geometry: (config.turrets, TurretGeometry::new(&config.turrets)),
            wheels: Memo(None),
        }
    }

    /// [`TurretGeometry`] of the current layout, computed once per layout.
    fn geometry(&mut self) -> TurretGeometry {
        if self.geometry.0 != self.layout {
            self.geometry = (self.layout, TurretGeometry::new(&self.layout));
        }
        self.geometry.1
    }

    /// Measured orientation of each turret (`tm`), radians, [0, 2π).
    pub fn measured_orientation(&self) -> [f64; 3] {
        measured_orientation(&self.orientation)
    }

    /// Whole turns of each turret since power-on (`nt`), negative when turned clockwise.
    pub fn turns(&self) -> [i64; 3] {
        self.orientation.map(|a| split_turns(a).0)
    }

    /// The rigid-body twist the wheels produce right now (least squares over the three turrets).
    pub fn twist(&self) -> Twist {
        body_twist(self.speed, self.measured_orientation(), &self.layout)
    }

    /// Runs the platform for `dt` simulated seconds under a constant command.
    ///
    /// Cut into equal sub-steps of at most [`MAX_SUBSTEP`], so one call of 10 s and a hundred calls of
    /// 0.1 s give the same result (to rounding). A `dt` that is not a positive finite number does
    /// nothing. Once the wheels have settled under the command (a sub-step that left the turrets
    /// and the wheels where they were, or that brought them exactly to orders that go the whole way
    /// to the target), they stay there and the tub moves by that one twist, along its exact arc, for
    /// the rest of the call: the controller has nothing left to do until the command changes.
    pub fn advance(&mut self, command: &AgvCommand, motion: &Motion, dt: f64) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        // The tolerance keeps 0.3 / 0.1 = 2.9999999999999996 from becoming 4 sub-steps.
        let n = ((dt / MAX_SUBSTEP) - 1e-9).ceil().max(1.0) as u64;
        let h = dt / n as f64;
        let geometry = self.geometry();
        let mut now = self.remembered_wheels(&geometry);
        // The command holds for the whole call: its targets' twist once.
        let target = TwistTarget::new(
            command.vt.map(|v| v.clamp(0.0, self.limits.wheel)),
            command.tt,
            &geometry,
        );
        for k in 0..n {
            let (after, settled) = self.substep(command, &target, motion, h, &geometry, now);
            now = after;
            if settled {
                let rest = n - k - 1;
                if rest > 0 {
                    self.pose = self.pose.advance_arc(&now.twist, h * rest as f64);
                }
                break;
            }
        }
        self.wheels = Memo(Some((self.layout, self.orientation, self.speed, now)));
    }

    /// [`Platform::wheel_state`], taken from the end of the last call when the turrets, the wheels
    /// and the layout are still bit for bit what it was computed from.
    fn remembered_wheels(&self, geometry: &TurretGeometry) -> WheelState {
        match &self.wheels.0 {
            Some((layout, orientation, speed, state))
                if *layout == self.layout
                    && same_bits(orientation, &self.orientation)
                    && same_bits(speed, &self.speed) =>
            {
                *state
            }
            _ => self.wheel_state(geometry),
        }
    }

    /// The measured orientations and the twist they make with the current speeds.
    fn wheel_state(&self, geometry: &TurretGeometry) -> WheelState {
        let wheels = MeasuredWheels::new(self.measured_orientation(), self.speed);
        WheelState {
            wheels,
            twist: wheels.twist(geometry),
        }
    }

    /// One integration step: form the orders as the AGV software does, move the turrets and the wheels
    /// toward them within their mechanical limits, then move the tub by the mean twist over the step.
    /// `now` is [`Platform::wheel_state`] at the start of the step; returns it at the end, and
    /// whether the wheels have settled under this command (see [`Platform::advance`]).
    fn substep(
        &mut self,
        command: &AgvCommand,
        target: &TwistTarget,
        motion: &Motion,
        dt: f64,
        geometry: &TurretGeometry,
        now: WheelState,
    ) -> (WheelState, bool) {
        let mut flags = command.flags;
        flags.stop |= command.stale;
        let coordinated = coordinated_orders_of(
            target,
            &now.wheels,
            self.reversed,
            flags,
            &motion.slew,
            geometry,
            motion.traction_accel,
            dt,
        );
        let actuated = self.actuate(&coordinated.orders, motion, dt, geometry, now);
        self.status = AgvStatus::of(command);
        let settled = !actuated.moved || (actuated.reached && coordinated.whole_way);
        (actuated.after, settled)
    }

    /// Runs the platform for `dt` simulated seconds under raw turret orders, as an AGV controller receiving
    /// them over its own protocol executes them (no trajectory targets, no flags: the orders are final).
    ///
    /// Same sub-stepping and mechanical limits as [`Platform::advance`]; `status` is left untouched.
    pub fn advance_orders(&mut self, ordered: &TurretOrders, motion: &Motion, dt: f64) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        let n = ((dt / MAX_SUBSTEP) - 1e-9).ceil().max(1.0);
        let h = dt / n;
        let geometry = self.geometry();
        let mut now = self.wheel_state(&geometry);
        for _ in 0..n as u64 {
            now = self.actuate(ordered, motion, h, &geometry, now).after;
        }
    }

    /// Moves the turrets and the wheels toward `ordered` within their mechanical limits, then moves the
    /// tub by the mean twist over the step. `before` is [`Platform::wheel_state`] at the start of the
    /// step (the previous step's end: nothing moves the wheels in between).
    fn actuate(
        &mut self,
        ordered: &TurretOrders,
        motion: &Motion,
        dt: f64,
        geometry: &TurretGeometry,
        before: WheelState,
    ) -> Actuated {
        let max_turn = motion.slew.max * dt;
        let max_change = motion.traction_accel * dt;
        let (orientation, speed) = (self.orientation, self.speed);
        let wanted = ordered
            .speed
            .map(|s| s.clamp(-self.limits.wheel, self.limits.wheel));
        let share = traction_share(&self.speed, &wanted, max_change);
        let mut reached = share == 1.0;
        for (i, current) in before.wheels.orientation.iter().enumerate() {
            let turn = wrap_pi(ordered.orientation[i] - current);
            reached &= turn.abs() <= max_turn;
            self.orientation[i] += turn.clamp(-max_turn, max_turn);
            self.speed[i] += (wanted[i] - self.speed[i]) * share;
        }
        // Turrets and wheels where they were (cruising): the same measured orientations and twist.
        let moved = !(same_bits(&self.orientation, &orientation) && same_bits(&self.speed, &speed));
        let after = if moved {
            self.wheel_state(geometry)
        } else {
            before
        };
        self.pose = self.pose.advance(&mean(&before.twist, &after.twist), dt);
        self.reversed = ordered.reversed;
        self.ordered = TurretOrders {
            orientation: ordered.orientation.map(wrap_2pi),
            ..*ordered
        };
        Actuated {
            after,
            moved,
            reached,
        }
    }
}

/// What the turrets' encoders report (`tm`) for cumulative orientations: each within [0, 2π)
/// ([`Platform::measured_orientation`], for copies of a platform's `orientation`).
pub fn measured_orientation(orientation: &[f64; 3]) -> [f64; 3] {
    orientation.map(|a| split_turns(a).1)
}

/// The mean of the twists at the start and the end of a step: body_twist is linear in the wheel
/// velocity vectors, so it is the twist of the mean wheel velocities over the step (trapezoidal rule).
fn mean(b: &Twist, a: &Twist) -> Twist {
    Twist {
        vx: (b.vx + a.vx) / 2.0,
        vy: (b.vy + a.vy) / 2.0,
        w: (b.w + a.w) / 2.0,
    }
}

/// The fraction of their speed changes the three wheels make in one step: the largest one allowed
/// by `max_change` (mm/s), the same for all three, so wheels that realise one twist before and after
/// realise one twist in between (one instantaneous centre of rotation while the wheels accelerate).
fn traction_share(speed: &[f64; 3], wanted: &[f64; 3], max_change: f64) -> f64 {
    let largest = (0..3).fold(0.0_f64, |m, i| m.max((wanted[i] - speed[i]).abs()));
    if largest > max_change {
        max_change / largest
    } else {
        1.0
    }
}

/// Whether two triples are the same numbers bit for bit (so any function of them gives the same).
fn same_bits(a: &[f64; 3], b: &[f64; 3]) -> bool {
    a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// What one actuation did.
#[derive(Debug, Clone, Copy)]
struct Actuated {
    /// [`Platform::wheel_state`] at the end of the step.
    after: WheelState,
    /// Whether a turret or a wheel moved at all (bit for bit).
    moved: bool,
    /// Whether every turret and wheel reached its order within the step (no limit clamped).
    reached: bool,
}

/// The wheels' measured orientations and the twist they make, carried from one sub-step to the next.
#[derive(Debug, Clone, Copy)]
struct WheelState {
    /// The measured orientations (`tm`), their sines and cosines, the traction speeds.
    wheels: MeasuredWheels,
    twist: Twist,
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI, TAU};
    use transhumus_proto::kinematics::{turret_targets, twist_residual};
    use transhumus_proto::site::Site;
    use transhumus_proto::turret::coordinated_orders;
    use transhumus_proto::turret::orders;

    fn venice() -> Site {
        Site::load("venice-2015").expect("built-in site")
    }

    fn platform(site: &Site) -> Platform {
        Platform::new(site.agv(2).expect("host 2 in venice"))
    }

    /// A command for (v, θ, ω) computed with eq. D-1, smoothing on.
    fn command(p: &Platform, v: f64, theta: f64, w: f64) -> AgvCommand {
        let t = turret_targets(v, theta, w, &p.layout, &p.limits, p.measured_orientation());
        AgvCommand {
            vt: t.speed,
            tt: t.orientation,
            stale: false,
            ..AgvCommand::none()
        }
    }

    fn run(p: &mut Platform, c: &AgvCommand, motion: &Motion, seconds: f64) {
        let steps = (seconds / 0.1).round() as usize;
        for _ in 0..steps {
            p.advance(c, motion, 0.1);
        }
    }

    #[test]
    fn pure_translation_moves_straight_at_the_ordered_speed() {
        let site = venice();
        let mut p = platform(&site);
        let c = command(&p, 1.0, FRAC_PI_2, 0.0);
        // π/2 at 0.05 rad/s takes about 31 s; then the wheels accelerate to 16.5 mm/s.
        run(&mut p, &c, &site.motion, 60.0);
        let start = p.pose;
        run(&mut p, &c, &site.motion, 100.0);
        let (dx, dy) = (p.pose.x - start.x, p.pose.y - start.y);
        // Heading 0, θ = π/2 in the platform frame: due north in the site frame.
        assert!(dx.abs() < 1e-6, "drifted sideways by {dx}");
        assert!((dy - 1.65).abs() < 1e-6, "moved {dy} m in 100 s");
        assert!((p.pose.heading - start.heading).abs() < 1e-9);
        assert!(p.speed.iter().all(|s| (s - 16.5).abs() < 1e-9));
        assert_eq!(p.status, AgvStatus::Running);
    }

    #[test]
    fn pure_rotation_turns_in_place() {
        let site = venice();
        let mut p = platform(&site);
        let c = command(&p, 0.0, 0.0, 0.5);
        run(&mut p, &c, &site.motion, 200.0);
        let start = p.pose;
        run(&mut p, &c, &site.motion, 100.0);
        // ω = 0.5: a point 1 m away moves at half the trunk limit, so 0.5 · 16.5 mm/s per metre.
        assert!((p.pose.heading - start.heading - 0.5 * 0.0165 * 100.0).abs() < 1e-6);
        assert!((p.pose.x - start.x).hypot(p.pose.y - start.y) < 1e-6);
        let from_site_start = (p.pose.x - 5.0).hypot(p.pose.y - 5.0);
        assert!(
            from_site_start < 0.05,
            "centre wandered {from_site_start} m while aligning"
        );
    }

    #[test]
    fn one_long_step_equals_many_short_ones() {
        let site = venice();
        let mut once = platform(&site);
        let c = command(&once, 0.8, 2.0, 0.3);
        let mut often = once.clone();
        once.advance(&c, &site.motion, 10.0);
        for _ in 0..100 {
            often.advance(&c, &site.motion, 0.1);
        }
        assert!((once.pose.x - often.pose.x).abs() < 1e-9);
        assert!((once.pose.y - often.pose.y).abs() < 1e-9);
        assert!((once.pose.heading - often.pose.heading).abs() < 1e-9);
        assert_eq!(once.reversed, often.reversed);
        // A step that is not a multiple of the sub-step stays close to the fine integration.
        let mut odd = platform(&site);
        for _ in 0..40 {
            odd.advance(&c, &site.motion, 0.25);
        }
        assert!((odd.pose.x - once.pose.x).hypot(odd.pose.y - once.pose.y) < 1e-3);
    }

    #[test]
    fn slew_never_exceeds_the_mechanical_limit() {
        let site = venice();
        let mut p = platform(&site);
        let limit = site.motion.slew.max;
        for (k, flags) in [
            OrderFlags {
                smoothe: false,
                ..OrderFlags::default()
            },
            OrderFlags {
                smoothe: true,
                boost: true,
                reverse: true,
                ..OrderFlags::default()
            },
        ]
        .into_iter()
        .enumerate()
        {
            for step in 0..300 {
                let c = AgvCommand {
                    vt: [10.0; 3],
                    tt: [(step / 30 + k) as f64 * 2.5 % TAU; 3],
                    flags,
                    stale: false,
                };
                let before = p.orientation;
                let dt = if step % 2 == 0 { 0.1 } else { 0.37 };
                p.advance(&c, &site.motion, dt);
                for (i, (now, then)) in p.orientation.iter().zip(before).enumerate() {
                    let rate = (now - then).abs() / dt;
                    assert!(rate <= limit + 1e-9, "turret {i} slewed at {rate} rad/s");
                }
            }
        }
    }

    /// A trajectory command (v, θ, ω).
    type Vtw = (f64, f64, f64);

    /// Changes of course: from (v, θ, ω) to another, at full trunk speed.
    const COURSE_CHANGES: [(Vtw, Vtw); 7] = [
        // From rest, and through a reversal of every wheel.
        ((0.0, 0.0, 0.0), (1.0, 2.0, 0.4)),
        ((1.0, 0.0, 0.0), (1.0, 3.0, 0.3)),
        ((1.0, 0.0, 0.3), (1.0, 1.0, 0.3)),
        ((1.0, 0.0, 0.0), (1.0, 1.2, 0.4)),
        ((0.9, 2.0, -0.4), (1.0, 0.5, 0.2)),
        ((1.0, 0.0, 0.5), (1.0, -1.0, -0.5)),
        ((1.0, 0.3, 0.0), (0.6, 0.3, 0.8)),
    ];

    /// Largest trunk speed (mm/s) and twist residual while the platform changes course, with the
    /// orders formed by `form` from the command and the platform.
    fn change_course(form: impl Fn(&AgvCommand, &Platform, &Motion) -> TurretOrders) -> (f64, f64) {
        let site = venice();
        let (mut fastest, mut residual): (f64, f64) = (0.0, 0.0);
        for (from, to) in COURSE_CHANGES {
            let mut p = platform(&site);
            let c = command(&p, from.0, from.1, from.2);
            run(&mut p, &c, &site.motion, 120.0);
            let c = command(&p, to.0, to.1, to.2);
            for _ in 0..1200 {
                let o = form(&c, &p, &site.motion);
                p.advance_orders(&o, &site.motion, 0.1);
                fastest = fastest.max(p.twist().centre_speed() * 1000.0);
                residual =
                    residual.max(twist_residual(p.speed, p.measured_orientation(), &p.layout));
            }
        }
        (fastest, residual)
    }

    #[test]
    fn turrets_slewed_one_by_one_overshoot_the_trunk_limit() {
        // The orders of the turrets taken one by one (`orders`): the wheels are not one twist while
        // they turn, and the least-squares twist they push the tub with goes faster than any of them.
        let (fastest, residual) = change_course(|c, p, m| {
            orders(
                c.vt,
                c.tt,
                p.measured_orientation(),
                p.reversed,
                c.flags,
                &m.slew,
                0.1,
            )
        });
        assert!(fastest > 16.5 * 1.001, "{fastest} {residual}");
        assert!(residual > 0.01, "{residual}");
    }

    #[test]
    fn coordinated_turrets_keep_one_icr_and_the_trunk_limit() {
        let (fastest, residual) = change_course(|c, p, m| {
            coordinated_orders(
                &TwistTarget::new(c.vt, c.tt, &TurretGeometry::new(&p.layout)),
                p.measured_orientation(),
                p.speed,
                p.reversed,
                c.flags,
                &m.slew,
                &TurretGeometry::new(&p.layout),
                m.traction_accel,
                0.1,
            )
            .orders
        });
        assert!(fastest <= 16.5 + 1e-9, "{fastest}");
        assert!(residual < 0.01, "{fastest} {residual}");
    }

    #[test]
    fn stop_halts_and_back_moves_backwards() {
        let site = venice();
        let mut p = platform(&site);
        let c = command(&p, 1.0, 0.0, 0.0);
        run(&mut p, &c, &site.motion, 20.0);
        assert!(p.twist().vx > 0.015);
        let mut stop = c;
        stop.flags.stop = true;
        run(&mut p, &stop, &site.motion, 10.0);
        assert_eq!(p.speed, [0.0; 3]);
        assert_eq!(p.status, AgvStatus::Stopped);
        let held = p.pose;
        run(&mut p, &stop, &site.motion, 10.0);
        assert_eq!(p.pose, held);

        let mut back = c;
        back.flags.back = true;
        run(&mut p, &back, &site.motion, 20.0);
        let t = p.twist();
        assert!(t.vx < -0.015 && t.vy.abs() < 1e-9, "{t:?}");
        assert!(p.pose.x < held.x - 0.2);
    }

    #[test]
    fn stale_watchdog_stops_the_wheels() {
        let site = venice();
        let mut p = platform(&site);
        let c = command(&p, 1.0, 0.0, 0.0);
        run(&mut p, &c, &site.motion, 20.0);
        run(&mut p, &c.with_stale(true), &site.motion, 10.0);
        assert_eq!(p.speed, [0.0; 3]);
        assert_eq!(p.ordered.speed, [0.0; 3]);
        assert_eq!(p.status, AgvStatus::WaitingForOrders);
    }

    #[test]
    fn whole_rotations_are_counted() {
        let site = venice();
        let mut p = platform(&site);
        // Boost without reversal: every turret chases a target turning counter-clockwise at 0.2 rad/s.
        let flags = OrderFlags {
            smoothe: true,
            boost: true,
            ..OrderFlags::default()
        };
        let mut target = 0.0;
        for _ in 0..1000 {
            target += 0.2 * 0.1;
            let c = AgvCommand {
                vt: [1.0; 3],
                tt: [wrap_2pi(target); 3],
                flags,
                stale: false,
            };
            p.advance(&c, &site.motion, 0.1);
        }
        // 20 rad = 3 whole turns and 1.15 rad.
        for i in 0..3 {
            assert!(
                (p.orientation[i] - 20.0).abs() < 0.05,
                "{}",
                p.orientation[i]
            );
        }
        assert_eq!(p.turns(), [3; 3]);
        assert!(p
            .measured_orientation()
            .iter()
            .all(|a| (a - (20.0 - 3.0 * TAU)).abs() < 0.05));
        assert!(p.reversed.iter().all(|r| !r));
    }

    #[test]
    fn reversal_drives_backwards_instead_of_turning_far() {
        let site = venice();
        let mut p = platform(&site);
        let c = command(&p, 1.0, PI, 0.0);
        run(&mut p, &c, &site.motion, 10.0);
        assert_eq!(p.reversed, [true; 3]);
        assert!(p.orientation.iter().all(|a| a.abs() < 1e-9));
        assert!(p.twist().vx < -0.015);
    }

    #[test]
    fn raw_orders_drive_the_wheels_including_negative_traction() {
        let site = venice();
        let mut p = platform(&site);
        let ordered = TurretOrders {
            speed: [-10.0; 3],
            orientation: [0.0; 3],
            reversed: [true; 3],
        };
        for _ in 0..100 {
            p.advance_orders(&ordered, &site.motion, 0.1);
        }
        assert!(p.speed.iter().all(|s| (s + 10.0).abs() < 1e-9));
        assert!(p.twist().vx < -0.009, "{:?}", p.twist());
        assert_eq!(p.reversed, [true; 3]);
    }

    #[test]
    fn rogue_targets_are_saturated() {
        let site = venice();
        let mut p = platform(&site);
        let c = AgvCommand {
            vt: [1e9, -5.0, 1e9],
            tt: [0.0; 3],
            stale: false,
            ..AgvCommand::none()
        };
        run(&mut p, &c, &site.motion, 60.0);
        assert!(p.speed.iter().all(|s| s.abs() <= p.limits.wheel + 1e-9));
        p.advance(&c, &site.motion, f64::NAN);
        p.advance(&c, &site.motion, -1.0);
        assert!(p.pose.x.is_finite());
    }

    /// The platform model written plainly: every sub-step recomputes its target's twist and both
    /// wheel twists with [`body_twist`], and tests whether the wheels settled by comparing the
    /// platform before and after. The model must stay bit for bit the same.
    fn advance_reference(p: &mut Platform, command: &AgvCommand, motion: &Motion, dt: f64) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        let n = ((dt / MAX_SUBSTEP) - 1e-9).ceil().max(1.0);
        let h = dt / n;
        for k in 0..n as u64 {
            let measured = p.measured_orientation();
            let mut flags = command.flags;
            flags.stop |= command.stale;
            let targets = command.vt.map(|v| v.clamp(0.0, p.limits.wheel));
            let coordinated = coordinated_orders(
                &TwistTarget::new(targets, command.tt, &TurretGeometry::new(&p.layout)),
                measured,
                p.speed,
                p.reversed,
                flags,
                &motion.slew,
                &TurretGeometry::new(&p.layout),
                motion.traction_accel,
                h,
            );
            let ordered = coordinated.orders;
            let start = p.clone();
            let before = p.twist();
            let max_turn = motion.slew.max * h;
            let max_change = motion.traction_accel * h;
            let wanted = ordered
                .speed
                .map(|s| s.clamp(-p.limits.wheel, p.limits.wheel));
            let share = traction_share(&p.speed, &wanted, max_change);
            let mut clamped = share != 1.0;
            for (i, current) in measured.iter().enumerate() {
                let turn = wrap_pi(ordered.orientation[i] - current);
                clamped |= turn.abs() > max_turn;
                p.orientation[i] += turn.clamp(-max_turn, max_turn);
                p.speed[i] += (wanted[i] - p.speed[i]) * share;
            }
            let after = p.twist();
            let mean = Twist {
                vx: (before.vx + after.vx) / 2.0,
                vy: (before.vy + after.vy) / 2.0,
                w: (before.w + after.w) / 2.0,
            };
            p.pose = p.pose.advance(&mean, h);
            p.reversed = ordered.reversed;
            p.ordered = TurretOrders {
                orientation: ordered.orientation.map(wrap_2pi),
                ..ordered
            };
            p.status = AgvStatus::of(command);
            let unmoved =
                same_bits(&p.orientation, &start.orientation) && same_bits(&p.speed, &start.speed);
            if unmoved || (!clamped && coordinated.whole_way) {
                let rest = n as u64 - k - 1;
                if rest > 0 {
                    p.pose = p.pose.advance_arc(&p.twist(), h * rest as f64);
                }
                return;
            }
        }
    }

    fn any_command() -> impl proptest::strategy::Strategy<Value = AgvCommand> {
        use proptest::prelude::*;
        (
            proptest::array::uniform3(-10.0f64..60.0),
            proptest::array::uniform3(-10.0f64..10.0),
            proptest::array::uniform5(any::<bool>()),
            any::<bool>(),
        )
            .prop_map(|(vt, tt, f, stale)| AgvCommand {
                vt,
                tt,
                flags: OrderFlags {
                    stop: f[0],
                    smoothe: f[1],
                    reverse: f[2],
                    back: f[3],
                    boost: f[4],
                },
                stale,
            })
    }

    proptest::proptest! {
        #[test]
        fn any_command_respects_the_mechanical_limits(
            commands in proptest::collection::vec(any_command(), 1..20),
            dt in 0.01f64..3.0,
        ) {
            let site = venice();
            let mut p = platform(&site);
            for c in &commands {
                let before = p.clone();
                p.advance(c, &site.motion, dt);
                for i in 0..3 {
                    let turn = (p.orientation[i] - before.orientation[i]).abs();
                    proptest::prop_assert!(turn <= site.motion.slew.max * dt + 1e-9);
                    let accel = (p.speed[i] - before.speed[i]).abs();
                    proptest::prop_assert!(accel <= site.motion.traction_accel * dt + 1e-9);
                    proptest::prop_assert!(p.speed[i].abs() <= p.limits.wheel + 1e-9);
                    if c.stale || c.flags.stop {
                        proptest::prop_assert_eq!(p.ordered.speed[i], 0.0);
                    }
                }
                proptest::prop_assert!(p.pose.x.is_finite() && p.pose.y.is_finite() && p.pose.heading.is_finite());
            }
        }

        #[test]
        fn the_model_is_bit_for_bit_the_reference_one(
            commands in proptest::collection::vec(any_command(), 1..30),
            dt in 0.01f64..3.0,
        ) {
            let site = venice();
            let mut fast = platform(&site);
            let mut reference = fast.clone();
            for c in &commands {
                fast.advance(c, &site.motion, dt);
                advance_reference(&mut reference, c, &site.motion, dt);
                proptest::prop_assert_eq!(&fast, &reference);
            }
        }

        #[test]
        fn stepping_is_independent_of_how_time_is_cut(c in any_command(), n in 1u32..60) {
            let site = venice();
            let mut once = platform(&site);
            let mut often = once.clone();
            once.advance(&c, &site.motion, f64::from(n) * MAX_SUBSTEP);
            for _ in 0..n {
                often.advance(&c, &site.motion, MAX_SUBSTEP);
            }
            proptest::prop_assert!((once.pose.x - often.pose.x).abs() < 1e-9);
            proptest::prop_assert!((once.pose.y - often.pose.y).abs() < 1e-9);
            proptest::prop_assert!((once.pose.heading - often.pose.heading).abs() < 1e-9);
        }
    }
}
