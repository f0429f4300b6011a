//! The values of the contract: host ids, timestamps, how each field type reads and writes JSON
//! ([`WireValue`]), and why a patch is refused ([`PatchError`]). Depends on nothing else of the crate.

use std::fmt;

use chrono::NaiveDateTime;
use serde_json::Value;

/// Identifier of one AGV on the bus (an integer; Venice 2015 used 2, 3 and 4, MONA 2017 used 3).
pub type HostId = u32;

/// Number of Granier probes per tree (three directions in the trunk, thesis D.2.2.2).
pub const N_PROBES: usize = 3;

/// Number of turrets per platform (thesis D.2.2.1).
pub const N_TURRETS: usize = 3;

/// Format of `last_seen_agv` and every other timestamp string on the bus (`%Y-%m-%d %H:%M:%S.%f` in Python).
pub const TIMESTAMP_FORMAT: &str = "%Y-%m-%d %H:%M:%S%.6f";

/// A wall-clock timestamp as written on the bus (`2015-05-05 10:30:00.000000`).
///
/// Parsing also accepts the form without fraction that Python's `str(datetime)` writes when the
/// microseconds are zero (the annex's initial `1970-01-01 00:00:00`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct Timestamp(pub NaiveDateTime);

impl Timestamp {
    /// The epoch, used by the original modules as "never seen".
    pub const EPOCH: Timestamp = Timestamp(chrono::DateTime::UNIX_EPOCH.naive_utc());

    /// Parses the bus format; `None` when the text is not a timestamp.
    pub fn parse(text: &str) -> Option<Timestamp> {
        let text = text.trim();
        Self::parse_plain(text).or_else(|| {
            NaiveDateTime::parse_from_str(text, "%Y-%m-%d %H:%M:%S%.f")
                .ok()
                .map(Timestamp)
        })
    }

    /// The form every module writes (`YYYY-MM-DD HH:MM:SS` and none or six digits of fraction),
    /// read without going through chrono's format interpreter (the batch simulator reads one per
    /// tree and step); anything else is left to chrono.
    fn parse_plain(text: &str) -> Option<Timestamp> {
        let b = text.as_bytes();
        if !(b.len() == 19 || (b.len() == 26 && b[19] == b'.')) {
            return None;
        }
        if b[4] != b'-' || b[7] != b'-' || b[10] != b' ' || b[13] != b':' || b[16] != b':' {
            return None;
        }
        let number = |range: std::ops::Range<usize>| -> Option<u32> {
            b[range].iter().try_fold(0u32, |n, &c| {
                c.is_ascii_digit().then(|| n * 10 + u32::from(c - b'0'))
            })
        };
        let date = chrono::NaiveDate::from_ymd_opt(
            i32::try_from(number(0..4)?).ok()?,
            number(5..7)?,
            number(8..10)?,
        )?;
        let micros = if b.len() == 26 { number(20..26)? } else { 0 };
        let time = chrono::NaiveTime::from_hms_micro_opt(
            number(11..13)?,
            number(14..16)?,
            number(17..19)?,
            micros,
        )?;
        Some(Timestamp(NaiveDateTime::new(date, time)))
    }

    /// The current local wall-clock time, for modules that stamp what they saw.
    pub fn now_local() -> Timestamp {
        Timestamp(chrono::Local::now().naive_local())
    }
}

impl fmt::Display for Timestamp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use chrono::{Datelike, Timelike};
        let (date, time) = (self.0.date(), self.0.time());
        // Four-digit years and no leap second: written directly (as chrono would); the rest by
        // chrono's formatter.
        if (0..=9999).contains(&date.year()) && time.nanosecond() < 1_000_000_000 {
            write!(
                f,
                "{:04}-{:02}-{:02} {:02}:{:02}:{:02}.{:06}",
                date.year(),
                date.month(),
                date.day(),
                time.hour(),
                time.minute(),
                time.second(),
                time.nanosecond() / 1000
            )
        } else {
            write!(f, "{}", self.0.format(TIMESTAMP_FORMAT))
        }
    }
}

/// A Rust type that a known state field can hold, with its JSON form.
pub trait WireValue: Sized + Clone + PartialEq {
    /// What the JSON must look like, for error messages ("a number", "an array of 3 booleans").
    const EXPECTED: &'static str;
    /// Reads the value from JSON; `None` when the JSON has the wrong type (or a non-finite number).
    fn from_wire(value: &Value) -> Option<Self>;
    /// Writes the value as JSON.
    fn to_wire(&self) -> Value;
    /// Whether every number in the value lies in `[lo, hi]` (always true for non-numeric values).
    fn within(&self, _lo: f64, _hi: f64) -> bool {
        true
    }
    /// JSON Schema of the value.
    fn schema() -> Value;
    /// True when the field must be left out of the published state (an optional field not set).
    fn is_absent(&self) -> bool {
        false
    }
    /// Whether JSON can carry the value ([`WireValue::from_wire`] of its [`WireValue::to_wire`]
    /// gives it back): false for a non-finite number. What a typed patch is checked with.
    fn is_wire_valid(&self) -> bool {
        true
    }
    /// Its length in bytes when it is a string (for the string cap of the merge limits).
    fn text_len(&self) -> Option<usize> {
        None
    }
}

/// An optional field: absent from the published state until some module sets it, `null` clears it.
/// Used for the fields only some kinds of host carry (the differential-drive pianos of *offroad*).
impl<T: WireValue> WireValue for Option<T> {
    const EXPECTED: &'static str = T::EXPECTED;
    fn from_wire(value: &Value) -> Option<Self> {
        if value.is_null() {
            Some(None)
        } else {
            T::from_wire(value).map(Some)
        }
    }
    fn to_wire(&self) -> Value {
        self.as_ref().map_or(Value::Null, WireValue::to_wire)
    }
    fn within(&self, lo: f64, hi: f64) -> bool {
        self.as_ref().is_none_or(|v| v.within(lo, hi))
    }
    fn schema() -> Value {
        serde_json::json!({"oneOf": [T::schema(), {"type": "null"}]})
    }
    fn is_absent(&self) -> bool {
        self.is_none()
    }
    fn is_wire_valid(&self) -> bool {
        self.as_ref().is_none_or(WireValue::is_wire_valid)
    }
    fn text_len(&self) -> Option<usize> {
        self.as_ref().and_then(WireValue::text_len)
    }
}

impl WireValue for bool {
    const EXPECTED: &'static str = "a boolean";
    fn from_wire(value: &Value) -> Option<Self> {
        value.as_bool()
    }
    fn to_wire(&self) -> Value {
        Value::Bool(*self)
    }
    fn schema() -> Value {
        serde_json::json!({"type": "boolean"})
    }
}

impl WireValue for f64 {
    const EXPECTED: &'static str = "a finite number";
    fn from_wire(value: &Value) -> Option<Self> {
        value.as_f64().filter(|x| x.is_finite())
    }
    fn to_wire(&self) -> Value {
        serde_json::Number::from_f64(*self)
            .map(Value::Number)
            .unwrap_or(Value::Null)
    }
    fn within(&self, lo: f64, hi: f64) -> bool {
        (lo..=hi).contains(self)
    }
    fn schema() -> Value {
        serde_json::json!({"type": "number"})
    }
    fn is_wire_valid(&self) -> bool {
        self.is_finite()
    }
}

impl WireValue for i64 {
    const EXPECTED: &'static str = "an integer";
    fn from_wire(value: &Value) -> Option<Self> {
        value.as_i64()
    }
    fn to_wire(&self) -> Value {
        Value::from(*self)
    }
    fn within(&self, lo: f64, hi: f64) -> bool {
        (lo..=hi).contains(&(*self as f64))
    }
    fn schema() -> Value {
        serde_json::json!({"type": "integer"})
    }
}

impl WireValue for String {
    const EXPECTED: &'static str = "a string";
    fn from_wire(value: &Value) -> Option<Self> {
        value.as_str().map(str::to_owned)
    }
    fn to_wire(&self) -> Value {
        Value::String(self.clone())
    }
    fn schema() -> Value {
        serde_json::json!({"type": "string"})
    }
    fn text_len(&self) -> Option<usize> {
        Some(self.len())
    }
}

impl WireValue for Timestamp {
    const EXPECTED: &'static str = "a timestamp string \"%Y-%m-%d %H:%M:%S.%f\"";
    fn from_wire(value: &Value) -> Option<Self> {
        value.as_str().and_then(Timestamp::parse)
    }
    fn to_wire(&self) -> Value {
        Value::String(self.to_string())
    }
    fn schema() -> Value {
        serde_json::json!({
            "type": "string",
            "pattern": "^[0-9]{4}-[0-9]{2}-[0-9]{2} [0-9]{2}:[0-9]{2}:[0-9]{2}(\\.[0-9]{1,9})?$"
        })
    }
}

macro_rules! fixed_array {
    ($elem:ty, $n:literal, $expected:literal) => {
        impl WireValue for [$elem; $n] {
            const EXPECTED: &'static str = $expected;
            fn from_wire(value: &Value) -> Option<Self> {
                let items = value.as_array()?;
                if items.len() != $n {
                    return None;
                }
                let mut out = [<$elem>::default(); $n];
                for (slot, item) in out.iter_mut().zip(items) {
                    *slot = <$elem as WireValue>::from_wire(item)?;
                }
                Some(out)
            }
            fn to_wire(&self) -> Value {
                Value::Array(self.iter().map(WireValue::to_wire).collect())
            }
            fn within(&self, lo: f64, hi: f64) -> bool {
                self.iter().all(|x| x.within(lo, hi))
            }
            fn is_wire_valid(&self) -> bool {
                self.iter().all(WireValue::is_wire_valid)
            }
            fn schema() -> Value {
                serde_json::json!({
                    "type": "array",
                    "items": <$elem as WireValue>::schema(),
                    "minItems": $n,
                    "maxItems": $n
                })
            }
        }
    };
}

fixed_array!(f64, 2, "an array of 2 finite numbers");
fixed_array!(f64, 3, "an array of 3 finite numbers");
fixed_array!(i64, 3, "an array of 3 integers");
fixed_array!(bool, 3, "an array of 3 booleans");

/// What a tree is driving to, published as the integer `state` (algorithm D-3's goal states, plus
/// the two this implementation adds). One enum for the trajectory that writes it, the schema that
/// documents it and every reader.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum GoalState {
    /// `-1`: no goal chosen yet (just started, or not inside its zone).
    #[default]
    NoGoal,
    /// `0`: the cell visited least recently, or never (D-3 state 0).
    Unexplored,
    /// `1`: the cell where the normalised probe s3 was lowest: lowest ΔT, fastest sap, the sun.
    Sun,
    /// `2`: the cell where s3 was highest: slow sap, the shade.
    Shade,
    /// `3`: a destination given by an operator.
    Operator,
    /// `4`: a goal drawn by the `random` strategy.
    Random,
}

impl GoalState {
    /// Every state, in code order.
    pub const ALL: [GoalState; 6] = [
        GoalState::NoGoal,
        GoalState::Unexplored,
        GoalState::Sun,
        GoalState::Shade,
        GoalState::Operator,
        GoalState::Random,
    ];

    /// The integer on the wire.
    pub fn code(self) -> i64 {
        match self {
            GoalState::NoGoal => -1,
            GoalState::Unexplored => 0,
            GoalState::Sun => 1,
            GoalState::Shade => 2,
            GoalState::Operator => 3,
            GoalState::Random => 4,
        }
    }

    /// The state of a wire integer; `None` for an integer that is no goal state.
    pub fn from_code(code: i64) -> Option<GoalState> {
        GoalState::ALL.into_iter().find(|s| s.code() == code)
    }

    /// What an operator reads ("seeking sun").
    pub fn label(self) -> &'static str {
        match self {
            GoalState::NoGoal => "no goal yet",
            GoalState::Unexplored => "seeking unexplored",
            GoalState::Sun => "seeking sun",
            GoalState::Shade => "seeking shade",
            GoalState::Operator => "operator destination",
            GoalState::Random => "random",
        }
    }
}

impl WireValue for GoalState {
    const EXPECTED: &'static str = "a goal state: -1, 0, 1, 2, 3 or 4";
    fn from_wire(value: &Value) -> Option<Self> {
        value.as_i64().and_then(GoalState::from_code)
    }
    fn to_wire(&self) -> Value {
        Value::from(self.code())
    }
    fn schema() -> Value {
        let cases: Vec<Value> = GoalState::ALL
            .iter()
            .map(|s| serde_json::json!({"const": s.code(), "title": s.label()}))
            .collect();
        serde_json::json!({"type": "integer", "oneOf": cases})
    }
}

/// Why a pushed patch was refused. The AGV's state is left untouched whenever one is returned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PatchError {
    /// A known field carried JSON of the wrong type.
    #[error("field `{field}` must be {expected}, got {got}")]
    WrongType {
        /// The offending field.
        field: String,
        /// What the field must hold.
        expected: &'static str,
        /// The JSON that was sent, shortened.
        got: String,
    },
    /// A known numeric field was outside its documented range.
    #[error("field `{field}` must lie in [{lo}, {hi}], got {got}")]
    OutOfRange {
        /// The offending field.
        field: String,
        /// Lowest accepted value.
        lo: f64,
        /// Highest accepted value.
        hi: f64,
        /// The JSON that was sent, shortened.
        got: String,
    },
    /// A room field ([`super::room`]) was malformed or out of range.
    #[error("room field `{field}` {reason}; got {got}")]
    Room {
        /// The offending room field (`wind`, `visitors`).
        field: String,
        /// What was wrong with it.
        reason: String,
        /// The JSON that was sent, shortened.
        got: String,
    },
    /// The patch would take the state past a size cap ([`super::limits`]).
    #[error("field `{field}`: {reason}")]
    TooLarge {
        /// The offending field (or the largest unknown field).
        field: String,
        /// What cap, and by how much.
        reason: String,
    },
    /// The patch tried to change `host`, which is the AGV's identity.
    #[error("field `host` is the AGV's identity and cannot be changed (patch says {got}, AGV is {host})")]
    HostMismatch {
        /// The AGV the patch was addressed to.
        host: HostId,
        /// The JSON that was sent.
        got: String,
    },
}

/// Shortens a JSON value for a log line (a 10 MB array must not become a 10 MB log line).
pub fn preview(value: &Value) -> String {
    let mut text = value.to_string();
    if text.len() > 80 {
        let mut cut = 77;
        while !text.is_char_boundary(cut) {
            cut -= 1;
        }
        text.truncate(cut);
        text.push_str("...");
    }
    text
}
