//! The emulated AGV controller, without I/O: commands in, reply bytes out, the platform stepped in
//! simulated time. `now` (wall clock, for the order watchdog) is passed in.

use std::collections::BTreeSet;
use std::fmt;
use std::str::FromStr;
use std::time::{Duration, Instant};

use transhumus_agv_protocol::{
    encode_error, encode_measurement, Command, ErrorCode, Measurement, Orders,
};
use transhumus_proto::geometry::wrap_2pi;
use transhumus_proto::site::{AgvConfig, Motion};
use transhumus_proto::turret::TurretOrders;
use transhumus_sim::Platform;

/// The controller stops the wheels when no order arrived for this long (wall clock).
pub const ORDER_WATCHDOG: Duration = Duration::from_secs(1);

/// A controller fault that makes it refuse orders (and stop the wheels) while it lasts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Fault {
    /// Initialisation ongoing (code 6).
    Initialising,
    /// Kill switch armed (code 4).
    KillSwitch,
    /// Joystick connected (code 3).
    Joystick,
    /// Too many turns of the turrets (code 7).
    TooManyTurns,
    /// Every order refused as wrongly formatted (code 2).
    BadArguments,
    /// Every order refused as too fast (code 5).
    TooHigh,
}

impl Fault {
    /// Every fault, in priority order.
    pub const ALL: [Fault; 6] = [
        Fault::Initialising,
        Fault::KillSwitch,
        Fault::Joystick,
        Fault::TooManyTurns,
        Fault::BadArguments,
        Fault::TooHigh,
    ];

    /// The error code the controller answers with.
    pub fn code(self) -> ErrorCode {
        match self {
            Fault::Initialising => ErrorCode::Initialising,
            Fault::KillSwitch => ErrorCode::KillSwitch,
            Fault::Joystick => ErrorCode::JoystickConnected,
            Fault::TooManyTurns => ErrorCode::TooManyTurns,
            Fault::BadArguments => ErrorCode::WrongArguments,
            Fault::TooHigh => ErrorCode::TooHigh,
        }
    }

    /// The name used by `--fault` and the control channel.
    pub fn name(self) -> &'static str {
        match self {
            Fault::Initialising => "initialising",
            Fault::KillSwitch => "kill-switch",
            Fault::Joystick => "joystick",
            Fault::TooManyTurns => "too-many-turns",
            Fault::BadArguments => "bad-arguments",
            Fault::TooHigh => "too-high",
        }
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Fault {
    type Err = String;
    fn from_str(text: &str) -> Result<Fault, String> {
        Fault::ALL
            .into_iter()
            .find(|f| f.name() == text.trim())
            .ok_or_else(|| {
                let names: Vec<_> = Fault::ALL.iter().map(|f| f.name()).collect();
                format!("unknown fault {text:?} (known: {})", names.join(", "))
            })
    }
}

/// Counters and the last command, for tests and the control channel's `state`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Counters {
    /// Orders accepted (`setSpeedAndPosition[Calibration]`).
    pub orders: u64,
    /// `stop()` received.
    pub stops: u64,
    /// Commands refused with an error code.
    pub refused: u64,
    /// Name of the last valid command received.
    pub last_command: Option<&'static str>,
    /// Name of the last order obeyed (`setSpeedAndPosition`, `setSpeedAndPositionCalibration` or
    /// `stop`): what the wheels are doing.
    pub last_order: Option<&'static str>,
}

/// One emulated controller and its platform.
#[derive(Debug, Clone)]
pub struct Emulator {
    platform: Platform,
    motion: Motion,
    orders: TurretOrders,
    last_order: Option<Instant>,
    faults: BTreeSet<Fault>,
    initialising_until: Option<Instant>,
    last_refusal: Option<ErrorCode>,
    counters: Counters,
}

impl Emulator {
    /// A controller at rest at the AGV's start pose, initialising until `initialising_until`.
    pub fn new(
        config: &AgvConfig,
        motion: &Motion,
        initialising_until: Option<Instant>,
    ) -> Emulator {
        Emulator {
            platform: Platform::new(config),
            motion: motion.clone(),
            orders: TurretOrders::default(),
            last_order: None,
            faults: BTreeSet::new(),
            initialising_until,
            last_refusal: None,
            counters: Counters::default(),
        }
    }

    /// The platform's true state.
    pub fn platform(&self) -> &Platform {
        &self.platform
    }

    /// The orders being executed (zero traction once the watchdog tripped or a fault holds).
    pub fn orders(&self) -> &TurretOrders {
        &self.orders
    }

    /// Counters and the last command.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// Turns a fault on or off.
    pub fn set_fault(&mut self, fault: Fault, on: bool) {
        if on {
            self.faults.insert(fault);
        } else {
            self.faults.remove(&fault);
            if fault == Fault::Initialising {
                self.initialising_until = None;
            }
        }
    }

    /// The faults active at `now`.
    pub fn faults(&self, now: Instant) -> Vec<Fault> {
        let mut out: BTreeSet<Fault> = self.faults.clone();
        if self.initialising_until.is_some_and(|t| now < t) {
            out.insert(Fault::Initialising);
        }
        out.into_iter().collect()
    }

    fn blocking(&self, now: Instant) -> Option<ErrorCode> {
        self.faults(now).first().map(|f| f.code())
    }

    /// Whether the order watchdog holds the wheels at `now`.
    pub fn watchdog_tripped(&self, now: Instant) -> bool {
        self.last_order
            .is_none_or(|t| now.saturating_duration_since(t) > ORDER_WATCHDOG)
    }

    fn hold(&mut self) {
        self.orders = TurretOrders {
            speed: [0.0; 3],
            orientation: self.platform.measured_orientation(),
            reversed: self.platform.reversed,
        };
    }

    fn refuse(&mut self, code: ErrorCode) -> Vec<u8> {
        self.counters.refused += 1;
        self.last_refusal = Some(code);
        encode_error(code)
    }

    /// Executes one command received at `now` and returns the reply bytes.
    pub fn handle(&mut self, command: &Command, now: Instant) -> Vec<u8> {
        self.counters.last_command = Some(command.name());
        match command {
            Command::GetSpeedAndPosition => encode_measurement(&Measurement {
                speed: self.platform.speed,
                cumulative: self.platform.orientation,
                code: self.blocking(now),
            }),
            Command::GetErrors => match self.blocking(now).or(self.last_refusal.take()) {
                Some(code) => encode_error(code),
                None => b"-".to_vec(),
            },
            Command::Stop => {
                self.counters.stops += 1;
                self.counters.last_order = Some(command.name());
                self.last_order = Some(now);
                self.hold();
                b"-".to_vec()
            }
            Command::SetSpeedAndPosition(o) | Command::SetSpeedAndPositionCalibration(o) => {
                if let Some(code) = self.blocking(now) {
                    self.hold();
                    return self.refuse(code);
                }
                if !self.acceptable(o) {
                    return self.refuse(ErrorCode::TooHigh);
                }
                self.counters.orders += 1;
                self.counters.last_order = Some(command.name());
                self.last_order = Some(now);
                self.orders = TurretOrders {
                    speed: o.speed,
                    orientation: o.orientation.map(wrap_2pi),
                    reversed: o.speed.map(|s| s < 0.0),
                };
                b"-".to_vec()
            }
        }
    }

    /// Answer to bytes that are not a command.
    pub fn invalid(&mut self) -> Vec<u8> {
        self.refuse(ErrorCode::WrongArguments)
    }

    fn acceptable(&self, o: &Orders) -> bool {
        let wheel = self.platform.limits.wheel;
        o.speed.iter().all(|s| s.abs() <= wheel * 1.001 + 0.01)
            && o.orientation
                .iter()
                .all(|a| (-std::f64::consts::TAU..=2.0 * std::f64::consts::TAU).contains(a))
    }

    /// Moves the platform by `dt` simulated seconds at wall time `now`: the orders, unless the watchdog
    /// tripped or a fault holds the wheels.
    pub fn step(&mut self, now: Instant, dt: f64) {
        if self.watchdog_tripped(now) || self.blocking(now).is_some() {
            self.orders.speed = [0.0; 3];
        }
        let orders = self.orders;
        self.platform.advance_orders(&orders, &self.motion, dt);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_agv_protocol::{parse_reply, Expect, Reply};
    use transhumus_proto::site::Site;

    fn emulator() -> (Emulator, Site) {
        let site = Site::load("venice-2015").expect("built-in");
        let e = Emulator::new(site.agv(2).expect("host 2"), &site.motion, None);
        (e, site)
    }

    fn go() -> Command {
        Command::SetSpeedAndPosition(Orders {
            speed: [10.0; 3],
            orientation: [0.0; 3],
        })
    }

    #[test]
    fn orders_move_the_platform_and_the_watchdog_stops_it() {
        let (mut e, _) = emulator();
        let t0 = Instant::now();
        assert_eq!(e.handle(&go(), t0), b"-");
        for k in 0..9 {
            e.step(t0 + Duration::from_millis(100 * k), 0.1);
        }
        assert!(e.platform().speed[0] > 0.0);
        let x = e.platform().pose.x;
        // 1 s without orders: the wheels decelerate to zero.
        for k in 11..100 {
            e.step(t0 + Duration::from_millis(100 * k), 0.1);
        }
        assert!(e.watchdog_tripped(t0 + Duration::from_secs(2)));
        assert_eq!(e.platform().speed, [0.0; 3]);
        assert!(e.platform().pose.x > x);
        let reply = e.handle(&Command::GetSpeedAndPosition, t0);
        assert!(matches!(
            parse_reply(Expect::Measurement, &reply),
            Ok(Reply::Measured(Measurement { code: None, .. }))
        ));
    }

    #[test]
    fn every_fault_refuses_orders_and_is_reported() {
        let (mut e, _) = emulator();
        let t0 = Instant::now();
        for fault in Fault::ALL {
            e.set_fault(fault, true);
            let reply = e.handle(&go(), t0);
            let expected = Reply::Refused(transhumus_agv_protocol::AgvError {
                code: fault.code(),
                text: fault.code().controller_text().into(),
            });
            assert_eq!(parse_reply(Expect::Ack, &reply), Ok(expected.clone()));
            assert_eq!(
                parse_reply(Expect::Errors, &e.handle(&Command::GetErrors, t0)),
                Ok(expected)
            );
            // Stopping is always accepted.
            assert_eq!(e.handle(&Command::Stop, t0), b"-");
            e.set_fault(fault, false);
        }
        assert_eq!(e.handle(&Command::GetErrors, t0), b"-");
        assert_eq!(e.handle(&go(), t0), b"-");
        assert_eq!("kill-switch".parse::<Fault>(), Ok(Fault::KillSwitch));
        assert!("fire".parse::<Fault>().is_err());
    }

    #[test]
    fn too_fast_orders_and_garbage_are_refused_once() {
        let (mut e, _) = emulator();
        let t0 = Instant::now();
        let fast = Command::SetSpeedAndPosition(Orders {
            speed: [1e4, 0.0, 0.0],
            orientation: [0.0; 3],
        });
        assert!(e.handle(&fast, t0).starts_with(b"+5,"));
        assert!(e.handle(&Command::GetErrors, t0).starts_with(b"+5,"));
        assert_eq!(e.handle(&Command::GetErrors, t0), b"-");
        assert!(e.invalid().starts_with(b"+2,"));
    }

    #[test]
    fn initialising_lasts_until_its_time() {
        let site = Site::load("venice-2015").expect("built-in");
        let t0 = Instant::now();
        let mut e = Emulator::new(
            site.agv(2).expect("host 2"),
            &site.motion,
            Some(t0 + Duration::from_secs(2)),
        );
        assert!(e.handle(&go(), t0).starts_with(b"+6,"));
        assert_eq!(e.handle(&go(), t0 + Duration::from_secs(3)), b"-");
    }
}
