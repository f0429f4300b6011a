//! The driver's decisions, without I/O: which command to send each cycle, what status operators read,
//! what is pushed to the bus. `now` is always passed in.
//!
//! One cycle (every `--period`, two trajectory periods as in the original driver) is:
//! [`Controller::start_cycle`], the measurement ([`Controller::measured`]), [`Controller::plan`] (the
//! order command), the replies ([`Controller::refused`] for every `+N`), then [`Controller::report`].

use std::fmt;
use std::time::{Duration, Instant};

use transhumus_proto::geometry::wrap_pi;
use transhumus_proto::kinematics::{TurretGeometry, TurretLayout, STILL_SPEED};
use transhumus_proto::turret::{
    coordinated_orders, OrderFlags, SlewLimits, TurretOrders, TwistTarget,
};
use transhumus_proto::wire::N_TURRETS;
use transhumus_proto::{AgvState, HostId, Patch, Timestamp};

use transhumus_agv_protocol::{AgvError, Command, ErrorCode, Measurement, Orders};

/// Default time between two cycles: two trajectory periods, as the original driver.
pub const DEFAULT_PERIOD: Duration = Duration::from_millis(200);
/// Default bus silence after which operators read "Disconnected from server".
pub const DEFAULT_SILENCE_WARN: Duration = Duration::from_secs(3);
/// Default bus silence after which the driver stops the AGV.
pub const DEFAULT_SILENCE_STOP: Duration = Duration::from_secs(5);
/// An ordered orientation closer than this to the measured one needs no turret motion, radians.
pub const ORIENTATION_EPSILON: f64 = 1e-3;

/// What the controller needs to know about its AGV and its timing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    /// The AGV's id on the bus.
    pub host: HostId,
    /// Turret slew limits (site `motion.slew`).
    pub slew: SlewLimits,
    /// Where the AGV's turrets are (site `agvs.turrets`): the orders are one twist of this layout.
    pub layout: TurretLayout,
    /// The wheels' traction acceleration, mm/s² (site `motion.traction_accel`): how fast the ordered
    /// speeds may change while the turrets turn together.
    pub traction_accel: f64,
    /// Largest traction speed ordered, mm/s (site `limits.wheel`); larger targets are saturated.
    pub wheel_limit: f64,
    /// Time between two cycles (the `dt` of the slew limit).
    pub period: Duration,
    /// Bus silence after which the status says "Disconnected from server".
    pub silence_warn: Duration,
    /// Bus silence after which the AGV is stopped.
    pub silence_stop: Duration,
}

/// What operators read in `status`, most important first.
#[derive(Debug, Clone, PartialEq)]
pub enum Status {
    /// No TCP connection to the controller; next attempt in `retry_in`.
    LinkDown {
        /// Time until the next connection attempt.
        retry_in: Duration,
    },
    /// The controller reported an error this cycle.
    Fault(ErrorCode),
    /// The controller's last reply could not be read.
    Unreadable,
    /// No state from the trajectory for `silence_warn`; `stopped` once `silence_stop` passed too.
    DisconnectedFromServer {
        /// Whether the driver already stopped the AGV.
        stopped: bool,
    },
    /// Connected, but no state from the trajectory yet.
    WaitingForOrders,
    /// The operator's `stop` flag is set.
    Stopped,
    /// Executing the trajectory's targets (`calibration`: boost mode).
    Running {
        /// Orders go out with `setSpeedAndPositionCalibration`.
        calibration: bool,
    },
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Status::LinkDown { retry_in } => {
                let seconds = retry_in.as_secs_f64().ceil().max(1.0);
                write!(
                    f,
                    "Disconnected from AGV controller (retrying in {seconds} s)"
                )
            }
            Status::Fault(code) => f.write_str(&code.operator_message()),
            Status::Unreadable => f.write_str("AGV controller replies are unreadable"),
            Status::DisconnectedFromServer { stopped: false } => {
                f.write_str("Disconnected from server")
            }
            Status::DisconnectedFromServer { stopped: true } => {
                f.write_str("Disconnected from server: AGV stopped")
            }
            Status::WaitingForOrders => f.write_str("Waiting for orders"),
            Status::Stopped => f.write_str("Stopped (operator)"),
            Status::Running { calibration: false } => f.write_str("Running"),
            Status::Running { calibration: true } => f.write_str("Running (calibration)"),
        }
    }
}

/// The trajectory's latest targets and flags for this AGV.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Targets {
    vt: [f64; N_TURRETS],
    tt: [f64; N_TURRETS],
    flags: OrderFlags,
}

/// The driver's state between cycles.
#[derive(Debug, Clone)]
pub struct Controller {
    config: Config,
    started: Instant,
    targets: Option<Targets>,
    last_bus: Option<Instant>,
    reversed: [bool; N_TURRETS],
    measurement: Option<Measurement>,
    measured_this_cycle: bool,
    ordered: TurretOrders,
    last_command: Option<Command>,
    cycle_error: Option<AgvError>,
    unreadable: Option<String>,
    link_down: Option<(String, Instant)>,
}

impl Controller {
    /// A controller started at `now`, not connected, that has heard nothing yet.
    pub fn new(config: Config, now: Instant) -> Controller {
        Controller {
            config,
            started: now,
            targets: None,
            last_bus: None,
            reversed: [false; N_TURRETS],
            measurement: None,
            measured_this_cycle: false,
            ordered: TurretOrders::default(),
            last_command: None,
            cycle_error: None,
            unreadable: None,
            link_down: Some(("not connected yet".into(), now)),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Takes this AGV's targets and flags from a state the trajectory published at `now`.
    pub fn receive(&mut self, state: &AgvState, now: Instant) {
        self.targets = Some(Targets {
            vt: state.vt,
            tt: state.tt,
            flags: OrderFlags::from_state(state),
        });
        self.last_bus = Some(now);
    }

    /// How long no state came from the trajectory (since start when none ever came).
    pub fn bus_silence(&self, now: Instant) -> Duration {
        now.saturating_duration_since(self.last_bus.unwrap_or(self.started))
    }

    /// The TCP connection to the controller is up.
    pub fn link_up(&mut self) {
        self.link_down = None;
        self.unreadable = None;
    }

    /// The TCP connection is down for `reason`; the next attempt is at `retry_at`.
    pub fn link_lost(&mut self, reason: String, retry_at: Instant) {
        self.link_down = Some((reason, retry_at));
        self.measured_this_cycle = false;
    }

    /// A cycle begins: forget the errors of the previous one.
    pub fn start_cycle(&mut self) {
        self.cycle_error = None;
        self.unreadable = None;
        self.measured_this_cycle = false;
    }

    /// The controller answered `getSpeedAndPosition()`.
    pub fn measured(&mut self, m: Measurement) {
        if let Some(code) = m.code {
            self.note_error(AgvError {
                code,
                text: code.controller_text().into(),
            });
        }
        self.measurement = Some(m);
        self.measured_this_cycle = true;
    }

    /// The controller answered a command with `+N, text` (or `getErrors()` with an error text).
    pub fn refused(&mut self, error: AgvError) {
        self.note_error(error);
    }

    fn note_error(&mut self, error: AgvError) {
        // The first error of a cycle wins, but a text beats the bare code a measurement carried.
        match &self.cycle_error {
            Some(e) if e.code == error.code && !error.text.is_empty() => {
                self.cycle_error = Some(error)
            }
            Some(_) => {}
            None => self.cycle_error = Some(error),
        }
    }

    /// A reply could not be read (`reason` for `errors`); the connection is kept.
    pub fn unreadable(&mut self, reason: String) {
        self.unreadable = Some(reason);
    }

    /// Whether the AGV must be stopped at `now`, and why not otherwise: never heard from the trajectory,
    /// silent bus past `silence_stop`, or the operator's `stop`.
    fn must_stop(&self, now: Instant) -> bool {
        match self.targets {
            None => true,
            Some(t) => t.flags.stop || self.bus_silence(now) >= self.config.silence_stop,
        }
    }

    /// The order command of this cycle, from the latest targets and this cycle's measurement.
    ///
    /// The orders are D.4.3's coordinated reorientation ([`coordinated_orders`]): from the wheel vectors
    /// the AGV measured, the three turrets move towards the targets as one twist of the layout, so the
    /// platform keeps one centre of rotation while they turn (each turret within the slew limit, each
    /// wheel within the traction acceleration); at rest the turrets align before traction starts.
    ///
    /// `stop()` when there is no measurement, nothing to execute, the bus is silent for too long, the
    /// operator's `stop` is set, or the orders are negligible (no traction and no turret motion).
    pub fn plan(&mut self, now: Instant) -> Command {
        let command = self.decide(now);
        self.last_command = Some(command);
        command
    }

    fn decide(&mut self, now: Instant) -> Command {
        let (tm, vm) = match self.measurement {
            Some(m) if self.measured_this_cycle => (m.tm(), m.speed),
            _ => {
                self.ordered.speed = [0.0; N_TURRETS];
                return Command::Stop;
            }
        };
        let hold = TurretOrders {
            speed: [0.0; N_TURRETS],
            orientation: tm,
            reversed: self.reversed,
        };
        let Some(targets) = self.targets.filter(|_| !self.must_stop(now)) else {
            self.ordered = hold;
            return Command::Stop;
        };
        let limit = self.config.wheel_limit;
        let vt = targets.vt.map(|v| v.clamp(0.0, limit));
        // D.4.3: the three turrets turn together, as one twist from the measured one.
        let geometry = TurretGeometry::new(&self.config.layout);
        let o = coordinated_orders(
            &TwistTarget::new(vt, targets.tt, &geometry),
            tm,
            vm,
            self.reversed,
            targets.flags,
            &self.config.slew,
            &geometry,
            self.config.traction_accel,
            self.config.period.as_secs_f64(),
        )
        .orders;
        self.reversed = o.reversed;
        let negligible = (0..N_TURRETS).all(|i| {
            o.speed[i].abs() < STILL_SPEED
                && wrap_pi(o.orientation[i] - tm[i]).abs() < ORIENTATION_EPSILON
        });
        if negligible {
            self.ordered = TurretOrders {
                reversed: self.reversed,
                ..hold
            };
            return Command::Stop;
        }
        self.ordered = o;
        let orders = Orders::from(&o);
        if targets.flags.boost {
            Command::SetSpeedAndPositionCalibration(orders)
        } else {
            Command::SetSpeedAndPosition(orders)
        }
    }

    /// The last command [`Controller::plan`] returned.
    pub fn last_command(&self) -> Option<Command> {
        self.last_command
    }

    /// What operators read at `now`.
    pub fn status(&self, now: Instant) -> Status {
        if let Some((_, retry_at)) = &self.link_down {
            return Status::LinkDown {
                retry_in: retry_at.saturating_duration_since(now),
            };
        }
        if let Some(e) = &self.cycle_error {
            return Status::Fault(e.code);
        }
        if self.unreadable.is_some() {
            return Status::Unreadable;
        }
        let silence = self.bus_silence(now);
        if silence >= self.config.silence_warn {
            return Status::DisconnectedFromServer {
                stopped: silence >= self.config.silence_stop,
            };
        }
        match self.targets {
            None => Status::WaitingForOrders,
            Some(t) if t.flags.stop => Status::Stopped,
            Some(t) => Status::Running {
                calibration: t.flags.boost,
            },
        }
    }

    /// The `errors` text: `-` when all is well, otherwise what went wrong, in words.
    pub fn errors(&self) -> String {
        if let Some((reason, _)) = &self.link_down {
            return reason.clone();
        }
        if let Some(e) = &self.cycle_error {
            return e.to_string();
        }
        if let Some(reason) = &self.unreadable {
            return reason.clone();
        }
        "-".to_owned()
    }

    /// The patch pushed at the end of a cycle at `now` (`stamp` is the wall-clock time for
    /// `last_seen_agv`, written only when the controller answered this cycle).
    pub fn report(&self, now: Instant, stamp: Timestamp) -> Patch {
        let mut patch = Patch::new()
            .status(self.status(now).to_string())
            .errors(self.errors());
        if self.link_down.is_some() || !self.measured_this_cycle {
            return patch;
        }
        if let Some(m) = &self.measurement {
            patch = patch.vm(m.speed);
            patch = patch.tm(m.tm());
            patch = patch.nt(m.nt());
        }
        patch = patch.vc(self.ordered.speed);
        patch = patch.tc(self.ordered.orientation);
        patch = patch.reversed(self.reversed);
        patch = patch.last_seen_agv(stamp);
        patch
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn config() -> Config {
        Config {
            host: 2,
            slew: SlewLimits::default(),
            layout: TurretLayout::default(),
            traction_accel: 5.0,
            wheel_limit: 30.0,
            period: DEFAULT_PERIOD,
            silence_warn: DEFAULT_SILENCE_WARN,
            silence_stop: DEFAULT_SILENCE_STOP,
        }
    }

    fn moving_state() -> AgvState {
        let mut s = AgvState::new(2);
        s.vt = [10.0; 3];
        s.tt = [0.5; 3];
        s
    }

    fn measurement(cumulative: f64) -> Measurement {
        Measurement {
            speed: [0.0; 3],
            cumulative: [cumulative; 3],
            code: None,
        }
    }

    fn cycle(c: &mut Controller, m: Measurement, now: Instant) -> Command {
        c.start_cycle();
        c.measured(m);
        c.plan(now)
    }

    #[test]
    fn stops_until_it_hears_from_the_trajectory() {
        let t0 = Instant::now();
        let mut c = Controller::new(config(), t0);
        assert!(matches!(c.status(t0), Status::LinkDown { .. }));
        c.link_up();
        assert_eq!(cycle(&mut c, measurement(0.0), t0), Command::Stop);
        assert_eq!(c.status(t0), Status::WaitingForOrders);
        assert_eq!(c.status(t0).to_string(), "Waiting for orders");
    }

    #[test]
    fn orders_follow_the_shared_coordinated_turret_logic() {
        let t0 = Instant::now();
        let mut c = Controller::new(config(), t0);
        c.link_up();
        c.receive(&moving_state(), t0);
        let m = Measurement {
            speed: [8.0; 3],
            ..measurement(2.0 * PI + 0.1)
        };
        let Command::SetSpeedAndPosition(o) = cycle(&mut c, m, t0) else {
            panic!("expected orders")
        };
        let expected = coordinated_orders(
            &TwistTarget::new(
                [10.0; 3],
                [0.5; 3],
                &TurretGeometry::new(&TurretLayout::default()),
            ),
            [0.1; 3],
            [8.0; 3],
            [false; 3],
            OrderFlags {
                smoothe: true,
                reverse: true,
                ..OrderFlags::default()
            },
            &SlewLimits::default(),
            &TurretGeometry::new(&TurretLayout::default()),
            5.0,
            0.2,
        )
        .orders;
        for i in 0..3 {
            assert!((o.orientation[i] - expected.orientation[i]).abs() < 1e-9);
            assert!((o.speed[i] - expected.speed[i]).abs() < 1e-9);
        }
        assert!(
            o.speed[0] > 0.0,
            "under way, traction continues while the turrets turn"
        );
        assert_eq!(c.status(t0).to_string(), "Running");
        let patch = c.report(t0, Timestamp::EPOCH);
        assert_eq!(patch.0["nt"], serde_json::json!([1, 1, 1]));
        assert_eq!(patch.0["status"], "Running");
        assert_eq!(patch.0["errors"], "-");
        assert!(patch.0.contains_key("last_seen_agv"));
    }

    /// Drives a controller whose wheels follow its orders exactly, from cruising straight ahead to
    /// the targets `(v, θ, ω)` (eq. D-1), and returns the largest twist residual of the orders (%).
    fn largest_residual_while_turning(
        plan: impl Fn(&mut Controller, Measurement, Instant) -> Command,
    ) -> f64 {
        use transhumus_proto::kinematics::{turret_targets, twist_residual, SpeedLimits};
        let layout = TurretLayout::default();
        let limits = SpeedLimits::default();
        let t0 = Instant::now();
        let mut c = Controller::new(config(), t0);
        c.link_up();
        let cruise = turret_targets(1.0, 0.0, 0.0, &layout, &limits, [0.0; 3]);
        let turn = turret_targets(0.6, 1.2, 0.4, &layout, &limits, cruise.orientation);
        let mut state = AgvState::new(2);
        state.vt = turn.speed;
        state.tt = turn.orientation;
        c.receive(&state, t0);
        let mut m = Measurement {
            speed: cruise.speed,
            cumulative: cruise.orientation,
            code: None,
        };
        let mut worst: f64 = 0.0;
        for k in 0..600 {
            let now = t0 + Duration::from_millis(200 * k);
            c.receive(&state, now);
            match plan(&mut c, m, now) {
                Command::SetSpeedAndPosition(o) => {
                    worst = worst.max(twist_residual(o.speed, o.orientation, &layout));
                    m.speed = o.speed;
                    m.cumulative = o.orientation;
                }
                other => panic!("cycle {k}: expected orders, got {other:?}"),
            }
        }
        // The wheels reached the targets.
        for i in 0..3 {
            assert!(
                (m.speed[i] - turn.speed[i]).abs() < 0.05,
                "{m:?} vs {turn:?}"
            );
            assert!(wrap_pi(m.cumulative[i] - turn.orientation[i]).abs() < 1e-3);
        }
        worst * 100.0
    }

    #[test]
    fn turrets_turn_together_as_one_twist() {
        // D.4.3: one centre of rotation at every cycle (residual below 1 %).
        let coordinated = largest_residual_while_turning(cycle);
        assert!(coordinated < 1.0, "residual {coordinated} %");
        // The per-turret slew the driver used before breaks the rigid twist on the same manoeuvre,
        // so the check above can fail.
        let one_by_one = largest_residual_while_turning(|c, m, now| {
            assert!(!c.must_stop(now));
            let t = c.targets.expect("targets");
            let o = transhumus_proto::turret::orders(
                t.vt,
                t.tt,
                m.tm(),
                c.reversed,
                t.flags,
                &c.config.slew,
                0.2,
            );
            Command::SetSpeedAndPosition(Orders::from(&o))
        });
        assert!(one_by_one > 1.0, "residual {one_by_one} %");
    }

    #[test]
    fn at_rest_the_turrets_align_before_traction() {
        let t0 = Instant::now();
        let mut c = Controller::new(config(), t0);
        c.link_up();
        c.receive(&moving_state(), t0);
        let mut m = measurement(0.1);
        let mut cycles = 0;
        loop {
            let Command::SetSpeedAndPosition(o) = cycle(&mut c, m, t0) else {
                panic!("expected orders")
            };
            if o.speed[0] > 0.0 {
                break;
            }
            for i in 0..3 {
                let turned = wrap_pi(o.orientation[i] - m.tm()[i]).abs();
                assert!(turned <= 0.05 * 0.2 + 1e-9, "turret {i} turned {turned}");
            }
            m.cumulative = o.orientation;
            cycles += 1;
            assert!(cycles < 100, "never started");
        }
        // 0.4 rad at 0.01 rad per cycle, then traction.
        assert!((39..=41).contains(&cycles), "{cycles} cycles");
    }

    #[test]
    fn boost_uses_calibration_and_rogue_speeds_are_saturated() {
        let t0 = Instant::now();
        let mut c = Controller::new(config(), t0);
        c.link_up();
        let mut s = moving_state();
        s.boost = true;
        s.smoothe = false;
        s.vt = [1e6; 3];
        c.receive(&s, t0);
        let Command::SetSpeedAndPositionCalibration(o) = cycle(&mut c, measurement(0.5), t0) else {
            panic!("expected calibration orders")
        };
        assert_eq!(o.speed, [30.0; 3]);
        assert_eq!(c.status(t0).to_string(), "Running (calibration)");
    }

    #[test]
    fn operator_stop_and_negligible_orders_send_stop() {
        let t0 = Instant::now();
        let mut c = Controller::new(config(), t0);
        c.link_up();
        let mut s = moving_state();
        s.stop = true;
        c.receive(&s, t0);
        assert_eq!(cycle(&mut c, measurement(0.5), t0), Command::Stop);
        assert_eq!(c.status(t0).to_string(), "Stopped (operator)");
        let patch = c.report(t0, Timestamp::EPOCH);
        assert_eq!(patch.0["vc"], serde_json::json!([0.0, 0.0, 0.0]));

        let mut s = AgvState::new(2);
        s.tt = [0.5; 3];
        c.receive(&s, t0);
        assert_eq!(cycle(&mut c, measurement(0.5), t0), Command::Stop);
        // Not negligible when the wheels must still turn, even without traction.
        s.tt = [1.5; 3];
        s.vt = [0.5; 3];
        c.receive(&s, t0);
        assert!(matches!(
            cycle(&mut c, measurement(0.5), t0),
            Command::SetSpeedAndPosition(_)
        ));
    }

    #[test]
    fn bus_silence_warns_then_stops() {
        let t0 = Instant::now();
        let mut c = Controller::new(config(), t0);
        c.link_up();
        c.receive(&moving_state(), t0);
        let at = |s: f64| t0 + Duration::from_secs_f64(s);
        assert!(matches!(
            cycle(&mut c, measurement(0.5), at(2.9)),
            Command::SetSpeedAndPosition(_)
        ));
        assert!(matches!(
            cycle(&mut c, measurement(0.5), at(3.0)),
            Command::SetSpeedAndPosition(_)
        ));
        assert_eq!(c.status(at(3.0)).to_string(), "Disconnected from server");
        assert!(matches!(
            cycle(&mut c, measurement(0.5), at(4.9)),
            Command::SetSpeedAndPosition(_)
        ));
        assert_eq!(cycle(&mut c, measurement(0.5), at(5.0)), Command::Stop);
        assert_eq!(
            c.status(at(5.0)).to_string(),
            "Disconnected from server: AGV stopped"
        );
        // The trajectory is back: orders again.
        c.receive(&moving_state(), at(6.0));
        assert!(matches!(
            cycle(&mut c, measurement(0.5), at(6.0)),
            Command::SetSpeedAndPosition(_)
        ));
        assert_eq!(c.status(at(6.0)).to_string(), "Running");
    }

    #[test]
    fn errors_become_operator_messages_and_clear_next_cycle() {
        let t0 = Instant::now();
        let mut c = Controller::new(config(), t0);
        c.link_up();
        c.receive(&moving_state(), t0);
        for n in 2..=7 {
            let code = ErrorCode::from_number(n);
            c.start_cycle();
            c.measured(measurement(0.5));
            c.plan(t0);
            c.refused(AgvError {
                code,
                text: code.controller_text().into(),
            });
            assert_eq!(c.status(t0), Status::Fault(code));
            assert_eq!(c.status(t0).to_string(), code.operator_message());
            assert_eq!(
                c.errors(),
                format!("AGV error {n}: {}", code.controller_text())
            );
        }
        // A bare code on the measurement is replaced by getErrors()'s text.
        c.start_cycle();
        c.measured(Measurement {
            code: Some(ErrorCode::KillSwitch),
            ..measurement(0.5)
        });
        c.refused(AgvError {
            code: ErrorCode::KillSwitch,
            text: "kill switch armed since 10:02".into(),
        });
        assert_eq!(c.errors(), "AGV error 4: kill switch armed since 10:02");
        assert_eq!(
            c.status(t0).to_string(),
            "Kill switch armed: disarm it and push the green button"
        );
        cycle(&mut c, measurement(0.5), t0);
        assert_eq!(c.status(t0).to_string(), "Running");
        assert_eq!(c.errors(), "-");
    }

    #[test]
    fn a_lost_link_reports_the_countdown_without_measurements() {
        let t0 = Instant::now();
        let mut c = Controller::new(config(), t0);
        c.link_up();
        c.receive(&moving_state(), t0);
        cycle(&mut c, measurement(0.5), t0);
        c.link_lost(
            "cannot reach the AGV controller at 127.0.0.1:1: connection refused".into(),
            t0 + Duration::from_millis(1500),
        );
        assert_eq!(
            c.status(t0).to_string(),
            "Disconnected from AGV controller (retrying in 2 s)"
        );
        let patch = c.report(t0, Timestamp::EPOCH);
        assert!(!patch.0.contains_key("last_seen_agv"));
        assert!(!patch.0.contains_key("vm"));
        assert!(patch.0["errors"]
            .as_str()
            .is_some_and(|e| e.contains("connection refused")));
        // Without a measurement this cycle there is nothing to order from.
        c.link_up();
        c.start_cycle();
        assert_eq!(c.plan(t0), Command::Stop);
    }
}
