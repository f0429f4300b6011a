//! transhumus-agv-protocol: the AGV controller's TCP ASCII protocol, sans I/O: commands to bytes,
//! bytes to replies. The driver (`agv-driver`) and the controller emulator (`agv-emulator`) both use it.
//!
//! Commands are `name(arg, ...)`; the closing `)` ends a command, so [`parse_command`] (the emulator's
//! side) can cut them out of a byte stream. Replies have **no terminator**. The controller writes each
//! reply in one go and then waits for the next command, so the driver's link considers a
//! reply complete when bytes stopped arriving for a short gap (default 30 ms, `agv-driver`'s
//! `link::DEFAULT_REPLY_GAP`); [`parse_reply`] then checks the shape it expects and answers
//! [`ReplyError::Incomplete`] for a prefix of a valid reply (fewer fields than expected, a dangling
//! comma), so a reply cut by a slow link is waited for instead of being misread.
//!
//! Reply forms:
//! - `-...`: acknowledgement (and "no error" for `getErrors()`);
//! - `+N, text`: error code N (see [`ErrorCode`]);
//! - `<code>, v1, t1, v2, t2, v3, t3` for `getSpeedAndPosition()`, `<code>` being `-` or `+N` (the
//!   controller still measures while it refuses orders);
//! - for `getErrors()`, any other text is the controller's own error text.

use std::fmt;

use transhumus_proto::turret::{split_turns, TurretOrders};
use transhumus_proto::wire::N_TURRETS;

/// Longest command the emulator buffers before deciding the bytes are not a command at all.
pub const MAX_COMMAND_LEN: usize = 256;

/// One command to the AGV controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// `getSpeedAndPosition()`: measured traction speeds and cumulative orientations.
    GetSpeedAndPosition,
    /// `setSpeedAndPosition(v1, t1, v2, t2, v3, t3)`: orders (mm/s, radians).
    SetSpeedAndPosition(Orders),
    /// `setSpeedAndPositionCalibration(...)`: the same in calibration ("boost") mode.
    SetSpeedAndPositionCalibration(Orders),
    /// `stop()`: no traction, wheels held.
    Stop,
    /// `getErrors()`: the controller's current error, `-` when none.
    GetErrors,
}

/// Traction speed (mm/s, negative when driving reversed) and orientation (radians) of each turret.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Orders {
    /// Traction speed of each wheel, mm/s.
    pub speed: [f64; N_TURRETS],
    /// Orientation of each wheel, radians, platform frame.
    pub orientation: [f64; N_TURRETS],
}

impl From<&TurretOrders> for Orders {
    fn from(o: &TurretOrders) -> Orders {
        Orders {
            speed: o.speed,
            orientation: o.orientation,
        }
    }
}

impl Command {
    /// The command's name on the wire.
    pub fn name(&self) -> &'static str {
        match self {
            Command::GetSpeedAndPosition => "getSpeedAndPosition",
            Command::SetSpeedAndPosition(_) => "setSpeedAndPosition",
            Command::SetSpeedAndPositionCalibration(_) => "setSpeedAndPositionCalibration",
            Command::Stop => "stop",
            Command::GetErrors => "getErrors",
        }
    }

    /// The reply shape this command expects.
    pub fn expects(&self) -> Expect {
        match self {
            Command::GetSpeedAndPosition => Expect::Measurement,
            Command::GetErrors => Expect::Errors,
            _ => Expect::Ack,
        }
    }

    /// The bytes sent to the controller (no terminator: the `)` ends the command).
    pub fn encode(&self) -> Vec<u8> {
        let args = match self {
            Command::SetSpeedAndPosition(o) | Command::SetSpeedAndPositionCalibration(o) => (0
                ..N_TURRETS)
                .map(|i| format!("{:.2}, {:.4}", o.speed[i], o.orientation[i]))
                .collect::<Vec<_>>()
                .join(", "),
            _ => String::new(),
        };
        format!("{}({args})", self.name()).into_bytes()
    }
}

/// Why bytes are not a command (emulator side).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandError {
    /// No closing `)` yet: wait for more bytes.
    #[error("command incomplete")]
    Incomplete,
    /// The bytes up to `consumed` are not a valid command; drop them and answer `+2`.
    #[error("invalid command: {reason}")]
    Invalid {
        /// How many bytes to discard.
        consumed: usize,
        /// What was wrong.
        reason: String,
    },
}

/// Cuts the first command out of `buffer` (leading whitespace skipped): the command and the number of
/// bytes it used, [`CommandError::Incomplete`] without a `)` yet, or [`CommandError::Invalid`].
pub fn parse_command(buffer: &[u8]) -> Result<(Command, usize), CommandError> {
    let Some(end) = buffer.iter().position(|b| *b == b')') else {
        if buffer.len() > MAX_COMMAND_LEN {
            return Err(CommandError::Invalid {
                consumed: buffer.len(),
                reason: format!("no `)` in {} bytes", buffer.len()),
            });
        }
        return Err(CommandError::Incomplete);
    };
    let consumed = end + 1;
    let invalid = |reason: String| CommandError::Invalid { consumed, reason };
    let text = std::str::from_utf8(&buffer[..end])
        .map_err(|_| invalid("command is not ASCII".into()))?
        .trim_start();
    let Some((name, args)) = text.split_once('(') else {
        return Err(invalid(format!("no `(` in {text:?}")));
    };
    let args = args.trim();
    let no_args = |command: Command| {
        if args.is_empty() {
            Ok((command, consumed))
        } else {
            Err(invalid(format!(
                "{name}() takes no arguments, got {args:?}"
            )))
        }
    };
    match name.trim() {
        "getSpeedAndPosition" => no_args(Command::GetSpeedAndPosition),
        "stop" => no_args(Command::Stop),
        "getErrors" => no_args(Command::GetErrors),
        "setSpeedAndPosition" => Ok((
            Command::SetSpeedAndPosition(parse_orders(args).map_err(invalid)?),
            consumed,
        )),
        "setSpeedAndPositionCalibration" => Ok((
            Command::SetSpeedAndPositionCalibration(parse_orders(args).map_err(invalid)?),
            consumed,
        )),
        other => Err(invalid(format!("unknown command {other:?}"))),
    }
}

fn parse_orders(args: &str) -> Result<Orders, String> {
    let numbers = args
        .split(',')
        .map(|a| parse_number(a.trim()))
        .collect::<Option<Vec<f64>>>()
        .ok_or_else(|| format!("arguments must be numbers, got {args:?}"))?;
    if numbers.len() != 2 * N_TURRETS {
        return Err(format!("expected 6 arguments, got {}", numbers.len()));
    }
    let mut orders = Orders::default();
    for i in 0..N_TURRETS {
        orders.speed[i] = numbers[2 * i];
        orders.orientation[i] = numbers[2 * i + 1];
    }
    Ok(orders)
}

/// A finite decimal number (`nan`, `inf` and the empty string are not).
fn parse_number(text: &str) -> Option<f64> {
    text.parse::<f64>().ok().filter(|x| x.is_finite())
}

/// The reply shape a command expects.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Expect {
    /// `-...` or `+N, text`.
    Ack,
    /// `<code>, v1, t1, v2, t2, v3, t3` or `+N, text`.
    Measurement,
    /// `-...` (no error), `+N, text`, or any other text (the error text).
    Errors,
}

/// The controller's error codes (`+N, text`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorCode {
    /// 2: wrong number or format of arguments.
    WrongArguments,
    /// 3: a joystick is connected; the controller obeys it, not us.
    JoystickConnected,
    /// 4: the kill switch is armed.
    KillSwitch,
    /// 5: velocity or angle too high.
    TooHigh,
    /// 6: the controller is initialising.
    Initialising,
    /// 7: the turrets have turned too many times (their cables).
    TooManyTurns,
    /// Any other number.
    Other(u32),
    /// An error text without a code (from `getErrors()`).
    Unnumbered,
}

impl ErrorCode {
    /// The code for a number.
    pub fn from_number(n: u32) -> ErrorCode {
        match n {
            2 => ErrorCode::WrongArguments,
            3 => ErrorCode::JoystickConnected,
            4 => ErrorCode::KillSwitch,
            5 => ErrorCode::TooHigh,
            6 => ErrorCode::Initialising,
            7 => ErrorCode::TooManyTurns,
            n => ErrorCode::Other(n),
        }
    }

    /// The number on the wire (0 for [`ErrorCode::Unnumbered`]).
    pub fn number(self) -> u32 {
        match self {
            ErrorCode::WrongArguments => 2,
            ErrorCode::JoystickConnected => 3,
            ErrorCode::KillSwitch => 4,
            ErrorCode::TooHigh => 5,
            ErrorCode::Initialising => 6,
            ErrorCode::TooManyTurns => 7,
            ErrorCode::Other(n) => n,
            ErrorCode::Unnumbered => 0,
        }
    }

    /// What operators read on the tablet, with what to do about it.
    pub fn operator_message(self) -> String {
        match self {
            ErrorCode::WrongArguments => {
                "AGV refused the orders: wrong number or format of arguments (driver bug, report it)"
                    .into()
            }
            ErrorCode::JoystickConnected => "Joystick connected: disconnect it".into(),
            ErrorCode::KillSwitch => {
                "Kill switch armed: disarm it and push the green button".into()
            }
            ErrorCode::TooHigh => "AGV refused the orders: velocity or angle too high".into(),
            ErrorCode::Initialising => "AGV initialising: wait".into(),
            ErrorCode::TooManyTurns => {
                "Too many turns of the turrets: unwind them before driving on".into()
            }
            ErrorCode::Other(n) => format!("AGV error {n}"),
            ErrorCode::Unnumbered => "AGV error".into(),
        }
    }

    /// The controller's own short text for the code (what the emulator sends).
    pub fn controller_text(self) -> &'static str {
        match self {
            ErrorCode::WrongArguments => "wrong number or format of arguments",
            ErrorCode::JoystickConnected => "joystick connected",
            ErrorCode::KillSwitch => "kill switch armed",
            ErrorCode::TooHigh => "velocity or angle too high",
            ErrorCode::Initialising => "initialisation ongoing",
            ErrorCode::TooManyTurns => "too many turns of the turrets",
            ErrorCode::Other(_) | ErrorCode::Unnumbered => "error",
        }
    }
}

/// An error the controller reported: its code and its own text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AgvError {
    /// The code.
    pub code: ErrorCode,
    /// The controller's text after the code (may be empty).
    pub text: String,
}

impl fmt::Display for AgvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.code {
            ErrorCode::Unnumbered => write!(f, "AGV error: {}", self.text),
            code => write!(f, "AGV error {}: {}", code.number(), self.text),
        }
    }
}

/// What `getSpeedAndPosition()` returned.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurement {
    /// Measured traction speed of each turret, mm/s.
    pub speed: [f64; N_TURRETS],
    /// Cumulative orientation of each turret, radians (unwrapped: whole turns count).
    pub cumulative: [f64; N_TURRETS],
    /// The error code the controller put in front of the measurement (`+N`), if any.
    pub code: Option<ErrorCode>,
}

impl Measurement {
    /// Orientation of each turret in [0, 2π) (`tm`).
    pub fn tm(&self) -> [f64; N_TURRETS] {
        self.cumulative.map(|a| split_turns(a).1)
    }

    /// Whole turns of each turret (`nt`).
    pub fn nt(&self) -> [i64; N_TURRETS] {
        self.cumulative.map(|a| split_turns(a).0)
    }
}

/// One parsed reply.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    /// `-...`: acknowledged (for `getErrors()`: no error); the text after `-`.
    Ack(String),
    /// `+N, text` (or an error text from `getErrors()`).
    Refused(AgvError),
    /// The answer to `getSpeedAndPosition()`.
    Measured(Measurement),
}

/// Why gathered bytes are not a reply.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplyError {
    /// A prefix of a valid reply: wait for more bytes.
    #[error("reply incomplete")]
    Incomplete,
    /// Not a reply of the expected shape.
    #[error("unreadable reply {preview:?}: {reason}")]
    Invalid {
        /// The start of the bytes, for the log.
        preview: String,
        /// What was wrong.
        reason: String,
    },
}

fn invalid(bytes: &[u8], reason: impl Into<String>) -> ReplyError {
    let mut preview: String = String::from_utf8_lossy(bytes).chars().take(60).collect();
    if bytes.len() > 60 {
        preview.push_str("...");
    }
    ReplyError::Invalid {
        preview,
        reason: reason.into(),
    }
}

/// Parses the bytes gathered for one reply of shape `expect`.
pub fn parse_reply(expect: Expect, bytes: &[u8]) -> Result<Reply, ReplyError> {
    let Ok(text) = std::str::from_utf8(bytes) else {
        return Err(invalid(bytes, "not ASCII"));
    };
    if !text.is_ascii() {
        return Err(invalid(bytes, "not ASCII"));
    }
    let text = text.trim();
    if text.is_empty() {
        return Err(ReplyError::Incomplete);
    }
    if let Some(rest) = text.strip_prefix('+') {
        return parse_plus(expect, bytes, rest);
    }
    if let Some(rest) = text.strip_prefix('-') {
        if expect != Expect::Measurement {
            return Ok(Reply::Ack(rest.trim().to_owned()));
        }
        let rest = rest.trim_start();
        // `-, v1, ...`: the code may carry text before its comma (`-0, ...`, `-ok, ...`).
        let Some((_, numbers)) = rest.split_once(',') else {
            return Err(ReplyError::Incomplete);
        };
        return parse_measurement(bytes, numbers, None);
    }
    match expect {
        Expect::Errors => Ok(Reply::Refused(AgvError {
            code: ErrorCode::Unnumbered,
            text: text.to_owned(),
        })),
        _ => Err(invalid(bytes, "a reply starts with `-` or `+`")),
    }
}

/// `+N, text` or, for a measurement, `+N, v1, t1, ...`.
fn parse_plus(expect: Expect, bytes: &[u8], rest: &str) -> Result<Reply, ReplyError> {
    let (number, after) = match rest.split_once(',') {
        Some((n, after)) => (n.trim(), Some(after)),
        None => (rest.trim(), None),
    };
    if number.is_empty() {
        return Err(ReplyError::Incomplete);
    }
    let code = number
        .parse::<u32>()
        .map(ErrorCode::from_number)
        .map_err(|_| invalid(bytes, format!("error code {number:?} is not a number")))?;
    let Some(after) = after else {
        return Ok(Reply::Refused(AgvError {
            code,
            text: String::new(),
        }));
    };
    let first = after.split(',').next().unwrap_or_default().trim();
    let numeric = !first.is_empty() && first.parse::<f64>().is_ok();
    if expect == Expect::Measurement && (numeric || first.is_empty()) {
        return parse_measurement(bytes, after, Some(code));
    }
    Ok(Reply::Refused(AgvError {
        code,
        text: after.trim().to_owned(),
    }))
}

fn parse_measurement(
    bytes: &[u8],
    numbers: &str,
    code: Option<ErrorCode>,
) -> Result<Reply, ReplyError> {
    let fields: Vec<&str> = numbers.split(',').map(str::trim).collect();
    if fields.len() > 2 * N_TURRETS {
        return Err(invalid(
            bytes,
            format!("expected 6 numbers, got {}", fields.len()),
        ));
    }
    let last = fields.len() - 1;
    let mut values = Vec::with_capacity(fields.len());
    for (i, field) in fields.iter().enumerate() {
        match parse_number(field) {
            Some(x) => values.push(x),
            // A dangling comma or a number cut in the middle (`1.`, `-`, `1e`) may still be completed.
            None if i == last && number_prefix(field) => return Err(ReplyError::Incomplete),
            None => return Err(invalid(bytes, format!("{field:?} is not a number"))),
        }
    }
    if values.len() < 2 * N_TURRETS {
        return Err(ReplyError::Incomplete);
    }
    let mut m = Measurement {
        code,
        ..Measurement::default()
    };
    for i in 0..N_TURRETS {
        m.speed[i] = values[2 * i];
        m.cumulative[i] = values[2 * i + 1];
    }
    Ok(Reply::Measured(m))
}

/// Whether `field` could be the beginning of a decimal number.
fn number_prefix(field: &str) -> bool {
    field
        .bytes()
        .all(|b| b.is_ascii_digit() || matches!(b, b'-' | b'+' | b'.' | b'e' | b'E'))
}

/// Encodes a `+N, text` reply (emulator side).
pub fn encode_error(code: ErrorCode) -> Vec<u8> {
    format!("+{}, {}", code.number(), code.controller_text()).into_bytes()
}

/// Encodes a measurement reply (emulator side): code `-` or `+N`, then speed and cumulative orientation
/// of each turret.
pub fn encode_measurement(m: &Measurement) -> Vec<u8> {
    let code = match m.code {
        Some(c) => format!("+{}", c.number()),
        None => "-".to_owned(),
    };
    let mut out = code;
    for i in 0..N_TURRETS {
        out.push_str(&format!(", {:.2}, {:.4}", m.speed[i], m.cumulative[i]));
    }
    out.into_bytes()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn orders() -> Orders {
        Orders {
            speed: [12.5, -3.25, 0.0],
            orientation: [0.0, 1.25, 6.2],
        }
    }

    #[test]
    fn commands_encode_as_the_controller_expects() {
        assert_eq!(
            Command::GetSpeedAndPosition.encode(),
            b"getSpeedAndPosition()"
        );
        assert_eq!(Command::Stop.encode(), b"stop()");
        assert_eq!(Command::GetErrors.encode(), b"getErrors()");
        assert_eq!(
            String::from_utf8(Command::SetSpeedAndPosition(orders()).encode()).expect("ascii"),
            "setSpeedAndPosition(12.50, 0.0000, -3.25, 1.2500, 0.00, 6.2000)"
        );
        let calib = Command::SetSpeedAndPositionCalibration(orders()).encode();
        assert!(calib.starts_with(b"setSpeedAndPositionCalibration(12.50, 0.0000"));
    }

    #[test]
    fn commands_round_trip_and_are_cut_from_a_stream() {
        let mut stream = Vec::new();
        let sent = [
            Command::GetSpeedAndPosition,
            Command::SetSpeedAndPosition(orders()),
            Command::Stop,
            Command::SetSpeedAndPositionCalibration(orders()),
            Command::GetErrors,
        ];
        for c in &sent {
            stream.extend(c.encode());
        }
        let mut at = 0;
        for c in &sent {
            let (got, used) = parse_command(&stream[at..]).expect("valid");
            assert_eq!(&got, c);
            at += used;
        }
        assert_eq!(at, stream.len());
        assert_eq!(parse_command(b""), Err(CommandError::Incomplete));
        assert_eq!(
            parse_command(b"setSpeedAndPosition(1, 2"),
            Err(CommandError::Incomplete)
        );
    }

    #[test]
    fn malformed_commands_are_invalid_and_skipped() {
        for bad in [
            &b"stop(1)"[..],
            b"halt()",
            b"setSpeedAndPosition(1, 2, 3)",
            b"setSpeedAndPosition(1, 2, 3, 4, 5, x)",
            b"setSpeedAndPosition(1, 2, 3, 4, 5, nan)",
            b"setSpeedAndPosition()",
            b"stop)",
            b"\xff\xfe)",
        ] {
            match parse_command(bad) {
                Err(CommandError::Invalid { consumed, .. }) => {
                    assert_eq!(consumed, bad.len(), "{:?}", String::from_utf8_lossy(bad))
                }
                other => panic!("{:?}: {other:?}", String::from_utf8_lossy(bad)),
            }
        }
        let long = vec![b'a'; MAX_COMMAND_LEN + 1];
        assert!(matches!(
            parse_command(&long),
            Err(CommandError::Invalid { .. })
        ));
    }

    #[test]
    fn replies_parse() {
        assert_eq!(
            parse_reply(Expect::Ack, b"-"),
            Ok(Reply::Ack(String::new()))
        );
        assert_eq!(
            parse_reply(Expect::Ack, b"-ok"),
            Ok(Reply::Ack("ok".into()))
        );
        assert_eq!(
            parse_reply(Expect::Ack, b"+4, kill switch armed"),
            Ok(Reply::Refused(AgvError {
                code: ErrorCode::KillSwitch,
                text: "kill switch armed".into()
            }))
        );
        assert_eq!(
            parse_reply(Expect::Errors, b"motor 2 overheating"),
            Ok(Reply::Refused(AgvError {
                code: ErrorCode::Unnumbered,
                text: "motor 2 overheating".into()
            }))
        );
        let m = parse_reply(Expect::Measurement, b"-, 10.5, 0.5, -2, 7.0, 0, -1.0")
            .expect("measurement");
        let Reply::Measured(m) = m else {
            panic!("{m:?}")
        };
        assert_eq!(m.speed, [10.5, -2.0, 0.0]);
        assert_eq!(m.cumulative, [0.5, 7.0, -1.0]);
        assert_eq!(m.code, None);
        assert_eq!(m.nt(), [0, 1, -1]);
        let Ok(Reply::Measured(m)) =
            parse_reply(Expect::Measurement, b"+3, 0, 0.5, 0, 0.5, 0, 0.5")
        else {
            panic!("measurement with a code")
        };
        assert_eq!(m.code, Some(ErrorCode::JoystickConnected));
        assert!(matches!(
            parse_reply(Expect::Measurement, b"+6, initialisation ongoing"),
            Ok(Reply::Refused(AgvError {
                code: ErrorCode::Initialising,
                ..
            }))
        ));
    }

    #[test]
    fn prefixes_are_incomplete_and_garbage_is_invalid() {
        for partial in [
            &b""[..],
            b"  ",
            b"+",
            b"-",
            b"-, 1.0, 2.0",
            b"-, 1.0, 2.0,",
            b"-, 1, 2, 3, 4, 5, ",
            b"-, 1, 2, 3, 4, 5, -",
            b"-, 1, 2, 3, 4, 5, 1e",
            b"+3, 1.0, 2",
        ] {
            assert_eq!(
                parse_reply(Expect::Measurement, partial),
                Err(ReplyError::Incomplete),
                "{:?}",
                String::from_utf8_lossy(partial)
            );
        }
        for garbage in [
            &b"hello"[..],
            b"-, a, b, c, d, e, f",
            b"-, 1, 2, 3, 4, 5, 6, 7",
            b"-, 1, 2, nan, 4, 5, 6",
            b"+x, joystick",
            b"\xff\x00\x13",
            "-, 1, 2, 3, 4, 5, 6é".as_bytes(),
        ] {
            assert!(
                matches!(
                    parse_reply(Expect::Measurement, garbage),
                    Err(ReplyError::Invalid { .. })
                ),
                "{:?}",
                String::from_utf8_lossy(garbage)
            );
        }
        assert!(matches!(
            parse_reply(Expect::Ack, b"ok"),
            Err(ReplyError::Invalid { .. })
        ));
    }

    #[test]
    fn every_code_has_an_operator_message() {
        for n in 2..=7 {
            let code = ErrorCode::from_number(n);
            assert_eq!(code.number(), n);
            assert!(!matches!(code, ErrorCode::Other(_)));
            let reply = parse_reply(Expect::Ack, &encode_error(code)).expect("own encoding");
            assert_eq!(
                reply,
                Reply::Refused(AgvError {
                    code,
                    text: code.controller_text().into()
                })
            );
        }
        assert_eq!(
            ErrorCode::KillSwitch.operator_message(),
            "Kill switch armed: disarm it and push the green button"
        );
        assert_eq!(
            ErrorCode::JoystickConnected.operator_message(),
            "Joystick connected: disconnect it"
        );
        assert_eq!(
            ErrorCode::from_number(42).operator_message(),
            "AGV error 42"
        );
    }

    fn finite() -> impl Strategy<Value = f64> {
        -1e4f64..1e4
    }

    proptest! {
        #[test]
        fn measurements_round_trip(
            speed in proptest::array::uniform3(finite()),
            cumulative in proptest::array::uniform3(finite()),
            code in proptest::option::of(2u32..10),
        ) {
            let m = Measurement { speed, cumulative, code: code.map(ErrorCode::from_number) };
            let Ok(Reply::Measured(back)) = parse_reply(Expect::Measurement, &encode_measurement(&m)) else {
                return Err(TestCaseError::fail("own encoding does not parse"));
            };
            prop_assert_eq!(back.code, m.code);
            for i in 0..3 {
                prop_assert!((back.speed[i] - speed[i]).abs() <= 0.005 + 1e-9);
                prop_assert!((back.cumulative[i] - cumulative[i]).abs() <= 0.00005 + 1e-9);
            }
        }

        #[test]
        fn every_prefix_of_a_measurement_is_incomplete_or_parses(
            speed in proptest::array::uniform3(finite()),
            cumulative in proptest::array::uniform3(finite()),
        ) {
            let bytes = encode_measurement(&Measurement { speed, cumulative, code: None });
            for cut in 0..bytes.len() {
                let r = parse_reply(Expect::Measurement, &bytes[..cut]);
                prop_assert!(
                    matches!(r, Err(ReplyError::Incomplete) | Ok(Reply::Measured(_))),
                    "{:?} -> {:?}", String::from_utf8_lossy(&bytes[..cut]), r
                );
            }
        }

        #[test]
        fn orders_round_trip(
            speed in proptest::array::uniform3(finite()),
            orientation in proptest::array::uniform3(0f64..7.0),
            calibration in any::<bool>(),
        ) {
            let o = Orders { speed, orientation };
            let c = if calibration { Command::SetSpeedAndPositionCalibration(o) } else { Command::SetSpeedAndPosition(o) };
            let bytes = c.encode();
            let (back, used) = parse_command(&bytes).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert_eq!(used, bytes.len());
            prop_assert_eq!(back.name(), c.name());
        }

        #[test]
        fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..80)) {
            for expect in [Expect::Ack, Expect::Measurement, Expect::Errors] {
                let _ = parse_reply(expect, &bytes);
            }
            let _ = parse_command(&bytes);
        }

        #[test]
        fn ascii_soup_never_panics(text in "[-+0-9., a-z()]{0,60}") {
            for expect in [Expect::Ack, Expect::Measurement, Expect::Errors] {
                let _ = parse_reply(expect, text.as_bytes());
            }
            let _ = parse_command(text.as_bytes());
        }
    }
}
