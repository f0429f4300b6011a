//! The JSON that travels on the bus.
//!
//! Two frames exist, both a single ZeroMQ frame of UTF-8 JSON, exactly as the original Python modules of
//! annex 2 sent them (`send_json`):
//! - pushed to the trajectory's PULL socket: `[host_id, {patch}]`, `host_id` an integer (or a batch
//!   of such pairs, `[[host_id, {patch}], ...]`, an addition of this implementation: see [`decode_frames`]);
//! - published on the trajectory's PUB socket: `{"<host_id>": {full state}, ..., "trajectory": "<name>"}`.
//!
//! The per-AGV state is the dictionary of code source 2-1, typed here as [`AgvState`]. Fields this crate
//! does not know are kept verbatim in [`AgvState::extra`] so third-party modules can add their own.

use std::collections::BTreeMap;
use std::fmt;

use chrono::NaiveDateTime;
use serde_json::{Map, Value};

use crate::room::{RoomState, ROOM_KEY};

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
        NaiveDateTime::parse_from_str(text.trim(), "%Y-%m-%d %H:%M:%S%.f")
            .ok()
            .map(Timestamp)
    }

    /// The current local wall-clock time, for modules that stamp what they saw.
    pub fn now_local() -> Timestamp {
        Timestamp(chrono::Local::now().naive_local())
    }
}

impl fmt::Display for Timestamp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0.format(TIMESTAMP_FORMAT))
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
    /// A room field ([`crate::room`]) was malformed or out of range.
    #[error("room field `{field}` {reason}; got {got}")]
    Room {
        /// The offending room field (`wind`, `visitors`).
        field: String,
        /// What was wrong with it.
        reason: String,
        /// The JSON that was sent, shortened.
        got: String,
    },
    /// The patch would take the state past a size cap ([`crate::limits`]).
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

macro_rules! agv_state {
    ($( $(#[doc = $doc:literal])* $name:ident : $ty:ty = $default:expr $(, range $lo:literal ..= $hi:literal)? ; )*) => {
        /// The full state of one AGV: the data dictionary of annex 2 (code source 2-1), typed.
        ///
        /// Every field is public so pure cores can read and write it directly; the bus only ever sees it
        /// through [`AgvState::to_json`] and [`AgvState::apply`].
        #[derive(Debug, Clone, PartialEq)]
        pub struct AgvState {
            /// The AGV's id, repeated inside its own state as the original modules did.
            pub host: HostId,
            $( $(#[doc = $doc])* pub $name: $ty, )*
            /// Fields this crate does not know, kept and republished verbatim.
            pub extra: Map<String, Value>,
        }

        /// The names of the fields [`AgvState`] knows, in wire order (without `host`).
        pub const KNOWN_FIELDS: &[&str] = &[$(stringify!($name)),*];

        /// JSON Schema properties of every known field (type, range, description).
        fn field_schemas() -> Map<String, Value> {
            let mut out = Map::new();
            $( {
                let mut schema = <$ty as WireValue>::schema();
                let doc: &str = concat!($($doc),*);
                schema["description"] = Value::String(doc.trim().to_owned());
                $(
                    let (lo, hi): (f64, f64) = ($lo, $hi);
                    if schema["type"] == "array" {
                        schema["items"]["minimum"] = Value::from(lo);
                        schema["items"]["maximum"] = Value::from(hi);
                    } else {
                        schema["minimum"] = Value::from(lo);
                        schema["maximum"] = Value::from(hi);
                    }
                )?
                out.insert(stringify!($name).to_owned(), schema);
            } )*
            out
        }

        /// One validated value of a patch, ready to be assigned.
        #[derive(Debug, Clone)]
        #[allow(non_camel_case_types)]
        enum Staged {
            $( $name($ty), )*
            Extra(String, Value),
        }

        impl AgvState {
            /// The state of an AGV nobody has heard from yet (annex 2 initial values, see field docs).
            pub fn new(host: HostId) -> AgvState {
                AgvState { host, $( $name: $default, )* extra: Map::new() }
            }

            /// Writes the whole state as the JSON object published on the bus (including `"host"`).
            pub fn to_json(&self) -> Map<String, Value> {
                let mut out = Map::with_capacity(KNOWN_FIELDS.len() + 1 + self.extra.len());
                for (key, value) in &self.extra {
                    out.insert(key.clone(), value.clone());
                }
                out.insert("host".to_owned(), Value::from(self.host));
                $( if !self.$name.is_absent() {
                    out.insert(stringify!($name).to_owned(), self.$name.to_wire());
                } )*
                out
            }

            /// Merges a patch into the state (shallow update, as Python's `dict.update`).
            ///
            /// All-or-nothing: when any known field has the wrong type or range, nothing is changed and the
            /// first offending field is reported. Unknown fields are stored in [`AgvState::extra`].
            /// Returns the names of the known fields that the patch carried.
            pub fn apply(&mut self, patch: &Map<String, Value>) -> Result<Vec<&'static str>, PatchError> {
                self.apply_within(patch, None)
            }

            /// [`AgvState::apply`] within size caps (what the trajectory merges with): a patch that would
            /// take the unknown fields past `limits`, or carries a longer string than allowed, is
            /// refused whole. `null` on an unknown field deletes it.
            pub fn apply_limited(
                &mut self,
                patch: &Map<String, Value>,
                limits: &crate::limits::ExtraLimits,
            ) -> Result<Vec<&'static str>, PatchError> {
                self.apply_within(patch, Some(limits))
            }

            fn apply_within(
                &mut self,
                patch: &Map<String, Value>,
                limits: Option<&crate::limits::ExtraLimits>,
            ) -> Result<Vec<&'static str>, PatchError> {
                let mut staged = Vec::with_capacity(patch.len());
                let mut touches_extra = false;
                for (key, value) in patch {
                    staged.push(match key.as_str() {
                        "host" => {
                            if value.as_u64() != Some(u64::from(self.host)) {
                                return Err(PatchError::HostMismatch { host: self.host, got: preview(value) });
                            }
                            continue;
                        }
                        $( stringify!($name) => {
                            if let Some(limits) = limits {
                                crate::limits::check_string(key, value, limits)?;
                            }
                            let typed = <$ty as WireValue>::from_wire(value).ok_or_else(|| PatchError::WrongType {
                                field: key.clone(),
                                expected: <$ty as WireValue>::EXPECTED,
                                got: preview(value),
                            })?;
                            $( if !typed.within($lo, $hi) {
                                return Err(PatchError::OutOfRange {
                                    field: key.clone(), lo: $lo, hi: $hi, got: preview(value),
                                });
                            } )?
                            Staged::$name(typed)
                        } )*
                        _ => {
                            touches_extra = true;
                            Staged::Extra(key.clone(), value.clone())
                        }
                    });
                }
                if let (Some(limits), true) = (limits, touches_extra) {
                    let mut after = self.extra.clone();
                    for item in &staged {
                        if let Staged::Extra(key, value) = item {
                            if value.is_null() {
                                after.remove(key);
                            } else {
                                after.insert(key.clone(), value.clone());
                            }
                        }
                    }
                    crate::limits::check_extra(&after, limits, &format!("host {}", self.host))?;
                }
                let mut applied = Vec::with_capacity(staged.len());
                for item in staged {
                    match item {
                        $( Staged::$name(value) => {
                            self.$name = value;
                            applied.push(stringify!($name));
                        } )*
                        // `null` deletes an unknown field (a module's way to clean up after itself).
                        Staged::Extra(key, Value::Null) => {
                            self.extra.remove(&key);
                        }
                        Staged::Extra(key, value) => {
                            self.extra.insert(key, value);
                        }
                    }
                }
                Ok(applied)
            }
        }
    };
}

agv_state! {
    /// Operator-readable status line ("Not connected", "Running", an AGV error).
    status: String = "Not connected".to_owned();
    /// Operator-readable error text of the AGV or its driver ("-" or empty when none).
    errors: String = "Not connected".to_owned();
    /// True when a module detected an anomaly that operators should look at.
    anomaly: bool = false;
    /// True while the AGV was seen within the last 2 s (written by `is-up`).
    is_up: bool = false;
    /// True while the platform centre is inside its zone polygon (written by `trajectory`).
    inside: bool = false;
    /// When the AGV (or the simulator standing in for it) last reported, on the reporter's clock.
    last_seen_agv: Timestamp = Timestamp::EPOCH;
    /// Platform centre abscissa, metres, site frame.
    x: f64 = 0.0;
    /// Platform centre ordinate, metres, site frame.
    y: f64 = 0.0;
    /// Platform heading, radians, site frame.
    a: f64 = 0.0;
    /// Current linear speed of the centre, in [0, 1] of the trunk limit (eq. D-2, after smoothing).
    v: f64 = 0.0, range 0.0..=1.0;
    /// Current angular speed, in [-1, 1] (eq. D-2, after smoothing).
    w: f64 = 0.0, range -1.0..=1.0;
    /// Current direction of motion, radians, platform frame, [-π, π) (eq. D-3, after smoothing).
    t: f64 = 0.0;
    /// Goal linear speed before smoothing, [0, 1].
    vg: f64 = 0.0, range 0.0..=1.0;
    /// Goal angular speed before smoothing, [-1, 1].
    wg: f64 = 0.0, range -1.0..=1.0;
    /// Goal direction before smoothing, radians, platform frame.
    tg: f64 = 0.0;
    /// Per-turret target traction speed, mm/s (eq. D-1 scaled to the site's limits).
    vt: [f64; 3] = [0.0; 3];
    /// Per-turret target orientation, radians, platform frame, [0, 2π).
    tt: [f64; 3] = [0.0; 3];
    /// Per-turret traction speed ordered to the AGV, mm/s (after slew limit / reversal).
    vc: [f64; 3] = [0.0; 3];
    /// Per-turret orientation ordered to the AGV, radians, [0, 2π).
    tc: [f64; 3] = [0.0; 3];
    /// Per-turret traction speed measured on the AGV, mm/s.
    vm: [f64; 3] = [0.0; 3];
    /// Per-turret orientation measured on the AGV, radians, [0, 2π).
    tm: [f64; 3] = [0.0; 3];
    /// Whole turns of each turret since power-on (the AGV refuses too many).
    nt: [i64; 3] = [0; 3];
    /// Raw Granier probe values (ΔT, °C for the shipped logs), one per probe.
    granier: [f64; 3] = [0.0; 3];
    /// Running minimum of each probe, as the normaliser saw it.
    gmi: [f64; 3] = [0.0; 3];
    /// Running maximum of each probe, as the normaliser saw it.
    gma: [f64; 3] = [0.0; 3];
    /// Normalised probes (s1, s2, s3) in [0, 1]; 0.5 until the normaliser has a range.
    gm: [f64; 3] = [0.5; 3], range 0.0..=1.0;
    /// Operator stop: the AGV must not move while true.
    stop: bool = false;
    /// Turret smoothing on the AGV side: slew-rate limit and wheel reversal (D.4.3).
    smoothe: bool = true;
    /// Speed smoothing in the trajectory: bounded change of v, ω, θ per period (D.4.3).
    smoothe_speed: bool = true;
    /// Calibration ("boost") mode: orders are sent with `setSpeedAndPositionCalibration`.
    boost: bool = false;
    /// Back out: traction reversed with the wheels kept where they are, to leave a rut.
    back: bool = false;
    /// Allow wheel reversal (turn by θ+π and reverse traction instead of turning more than 2π/3).
    reverse: bool = true;
    /// Which turrets currently drive reversed (written by the AGV side).
    reversed: [bool; 3] = [false; 3];
    /// Operator destination, metres, site frame: a new goal (how staff unlock a deadlock).
    destination: [f64; 2] = [0.0, 0.0];
    /// Goal state machine of algorithm D-3: -1 before the first goal, then 0, 1, 2.
    state: i64 = -1;
    /// The goal currently driven to, metres, site frame (written by `trajectory`).
    goal: [f64; 2] = [0.0, 0.0];
    /// Seconds the AGV has been waiting because no goal was reachable (0 when moving).
    waiting: f64 = 0.0;
    /// Fraction of its zone's goal cells the tree has visited, [0, 1] (written by `trajectory`).
    explored: f64 = 0.0, range 0.0..=1.0;
    /// Differential-drive hosts (offroad pianos) only: wheel speeds ordered, rad/s, [left, right]
    /// (eq. B-1), written by `offroad`. Absent on trees.
    wheels: Option<[f64; 2]> = None;
    /// Differential-drive hosts only: velocity of the reference point O ordered, [v m/s, ω rad/s],
    /// after the safety layer (eq. B-3), written by `offroad`.
    drive: Option<[f64; 2]> = None;
    /// Differential-drive hosts only: when `offroad` computed `wheels`, on its clock. A receiver that
    /// sees it unchanged for a second stops the wheels (the planner is gone).
    orders_at: Option<Timestamp> = None;
    /// Differential-drive hosts only: why the order is smaller than eq. B-3 asked (`none`,
    /// `speed_bound`, `clearance`, `blocked`, `stale_pose`, `operator_stop`).
    restraint: Option<String> = None;
    /// Differential-drive hosts only: shocks felt since the counter started (accelerometer on the
    /// piano, or a contact in the simulator); the planner reacts to each increase.
    shocks: Option<i64> = None;
}

impl AgvState {
    /// Reads a full published state (as found under its host key in a [`Snapshot`]).
    pub fn from_json(host: HostId, object: &Map<String, Value>) -> Result<AgvState, PatchError> {
        let mut state = AgvState::new(host);
        state.apply(object)?;
        Ok(state)
    }
}

/// The JSON Schema (draft 2020-12) of both frames and of the per-AGV state, generated from the Rust types
/// so it cannot drift from what the trajectory accepts. Kept in `proto/schema/transhumus.schema.json`.
pub fn json_schema() -> Value {
    let mut state_properties = field_schemas();
    state_properties.insert(
        "host".to_owned(),
        serde_json::json!({"type": "integer", "minimum": 0, "description": "The AGV's id (read-only: a patch may repeat it, not change it)."}),
    );
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "transhumus.schema.json",
        "title": "transhumus bus frames",
        "description": "One ZeroMQ frame of UTF-8 JSON. Pushed to the trajectory's PULL socket: a patch. Published on its PUB socket: the state of every AGV.",
        "oneOf": [{"$ref": "#/$defs/push"}, {"$ref": "#/$defs/room_push"}, {"$ref": "#/$defs/batch_push"}, {"$ref": "#/$defs/published"}],
        "$defs": {
            "batch_push": {
                "description": "[[host_id, {patch}] or [\"room\", {patch}], ...]: several patches in one message, merged in order, each applied or refused on its own as if pushed alone (a malformed pair refuses the whole frame). An addition of this implementation: the original modules push one pair per message.",
                "type": "array",
                "items": {"oneOf": [{"$ref": "#/$defs/push"}, {"$ref": "#/$defs/room_push"}]},
                "minItems": 1,
                "maxItems": MAX_BATCH
            },
            "room_push": {
                "description": "[\"room\", {patch}]: fields merged into the room shared by the site (wind, visitors, planner views).",
                "type": "array",
                "prefixItems": [
                    {"const": "room"},
                    {"$ref": "#/$defs/room"}
                ],
                "minItems": 2,
                "maxItems": 2
            },
            "room": RoomState::schema(),
            "push": {
                "description": "[host_id, {patch}]: fields merged into that AGV's state (shallow update). Known fields must match their types or the whole patch is refused; unknown fields are kept and republished.",
                "type": "array",
                "prefixItems": [
                    {"type": "integer", "minimum": 0, "maximum": 4294967295_u64},
                    {"$ref": "#/$defs/patch"}
                ],
                "minItems": 2,
                "maxItems": 2
            },
            "patch": {
                "type": "object",
                "properties": state_properties.clone(),
                "additionalProperties": true
            },
            "state": {
                "description": "The full state of one AGV, as published.",
                "type": "object",
                "properties": state_properties,
                "required": ["host"],
                "additionalProperties": true
            },
            "published": {
                "description": "{\"<host_id>\": state, ..., \"trajectory\": \"<strategy name>\"}, published every period.",
                "type": "object",
                "properties": {
                    "trajectory": {"type": "string", "description": "Strategy name: sapflow, destination or random."},
                    "room": {"$ref": "#/$defs/room"}
                },
                "patternProperties": {"^[0-9]+$": {"$ref": "#/$defs/state"}},
                "required": ["trajectory"],
                "additionalProperties": false
            }
        }
    })
}

/// A patch under construction: a JSON object of fields to merge into one AGV's state.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Patch(pub Map<String, Value>);

impl Patch {
    /// An empty patch.
    pub fn new() -> Patch {
        Patch(Map::new())
    }

    /// Adds a field (builder style).
    pub fn with(mut self, field: &str, value: impl WireValue) -> Patch {
        self.0.insert(field.to_owned(), value.to_wire());
        self
    }

    /// Adds a field holding any JSON: a module's own field (known fields are still checked by the
    /// trajectory when it merges the patch).
    pub fn with_json(mut self, field: &str, value: Value) -> Patch {
        self.0.insert(field.to_owned(), value);
        self
    }

    /// Adds a field in place.
    pub fn set(&mut self, field: &str, value: impl WireValue) {
        self.0.insert(field.to_owned(), value.to_wire());
    }

    /// True when the patch carries no field.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// Why a pushed frame could not be read at all.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The bytes are not UTF-8 JSON.
    #[error("frame is not JSON: {0}")]
    NotJson(#[from] serde_json::Error),
    /// The JSON is not the `[host_id, {patch}]` pair.
    #[error("frame must be a JSON array [host_id, {{patch}}], got {0}")]
    WrongShape(String),
    /// The first element is not a non-negative integer that fits a host id (nor `"room"`).
    #[error("host id must be a non-negative integer (or \"room\"), got {0}")]
    BadHost(String),
}

/// Whom a pushed frame is addressed to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// One host's state: `[host_id, {patch}]`.
    Host(HostId),
    /// The room shared by the site: `["room", {patch}]` (see [`crate::room`]).
    Room,
}

/// Encodes a pushed room frame `["room", {patch}]`.
pub fn encode_room_push(patch: &Patch) -> Vec<u8> {
    serde_json::to_vec(&(crate::room::ROOM_KEY, &patch.0)).unwrap_or_default()
}

/// Decodes any pushed frame: to a host or to the room.
pub fn decode_frame(bytes: &[u8]) -> Result<(Target, Map<String, Value>), FrameError> {
    let value: Value = serde_json::from_slice(bytes)?;
    let Value::Array(items) = value else {
        return Err(FrameError::WrongShape(preview(&value)));
    };
    decode_pair(items)
}

/// One `[target, {patch}]` pair, already parsed.
fn decode_pair(mut items: Vec<Value>) -> Result<Addressed, FrameError> {
    if items.len() != 2 || !items[1].is_object() {
        return Err(FrameError::WrongShape(preview(&Value::Array(items))));
    }
    let target = if items[0].as_str() == Some(crate::room::ROOM_KEY) {
        Target::Room
    } else {
        Target::Host(
            items[0]
                .as_u64()
                .and_then(|h| HostId::try_from(h).ok())
                .ok_or_else(|| FrameError::BadHost(preview(&items[0])))?,
        )
    };
    let Some(Value::Object(patch)) = items.pop() else {
        unreachable!("checked above that the second element is an object")
    };
    Ok((target, patch))
}

/// One decoded patch and whom it is addressed to.
pub type Addressed = (Target, Map<String, Value>);

/// Most patches one batch frame may carry (see [`decode_frames`]).
pub const MAX_BATCH: usize = 4096;

/// Decodes a pushed frame that may be a batch: a single `[target, {patch}]` pair gives one patch, a
/// batch `[[target, {patch}], [target, {patch}], ...]` (1 to [`MAX_BATCH`] pairs) gives them in
/// order. A batch lets a busy module send several patches in one message, which matters on an
/// authenticated bus where each message costs one encryption and one decryption. Any malformed pair
/// refuses the whole frame (nothing of it is applied); each well-formed patch is then merged, or
/// refused, on its own, exactly as if it had been pushed alone.
pub fn decode_frames(bytes: &[u8]) -> Result<Vec<Addressed>, FrameError> {
    let value: Value = serde_json::from_slice(bytes)?;
    let Value::Array(items) = value else {
        return Err(FrameError::WrongShape(preview(&value)));
    };
    if !items.first().is_some_and(Value::is_array) {
        return decode_pair(items).map(|pair| vec![pair]);
    }
    if items.len() > MAX_BATCH {
        return Err(FrameError::WrongShape(format!(
            "a batch of {} patches (at most {MAX_BATCH})",
            items.len()
        )));
    }
    items
        .into_iter()
        .map(|item| match item {
            Value::Array(pair) => decode_pair(pair),
            other => Err(FrameError::WrongShape(format!(
                "batch item {} is not a [host_id, {{patch}}] pair",
                preview(&other)
            ))),
        })
        .collect()
}

/// Encodes a batch frame `[[target, {patch}], ...]` (see [`decode_frames`]).
pub fn encode_batch<'a>(patches: impl IntoIterator<Item = (Target, &'a Patch)>) -> Vec<u8> {
    let items: Vec<Value> = patches
        .into_iter()
        .map(|(target, patch)| {
            let target = match target {
                Target::Host(host) => Value::from(host),
                Target::Room => Value::from(ROOM_KEY),
            };
            Value::Array(vec![target, Value::Object(patch.0.clone())])
        })
        .collect();
    serde_json::to_vec(&items).unwrap_or_default()
}

/// Encodes a pushed frame `[host, {patch}]`.
pub fn encode_push(host: HostId, patch: &Patch) -> Vec<u8> {
    // Writing a Value into a Vec cannot fail: every map key is a string.
    serde_json::to_vec(&(host, &patch.0)).unwrap_or_default()
}

/// Decodes a pushed frame addressed to a host into its host id and patch object (a room frame is
/// refused here; see [`decode_frame`] for both).
pub fn decode_push(bytes: &[u8]) -> Result<(HostId, Map<String, Value>), FrameError> {
    match decode_frame(bytes)? {
        (Target::Host(host), patch) => Ok((host, patch)),
        (Target::Room, _) => Err(FrameError::BadHost(format!(
            "\"{}\" (a room frame where a host frame was expected)",
            crate::room::ROOM_KEY
        ))),
    }
}

/// One published state of the whole mesh: every AGV's full state and the strategy's name.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Snapshot {
    /// Name of the trajectory strategy that produced it (`"sapflow"`, `"destination"`, `"random"`).
    pub trajectory: String,
    /// Every AGV's state, by host id.
    pub agvs: BTreeMap<HostId, AgvState>,
    /// The room shared by the site (wind, visitors, planner views); left out of the frame when empty.
    pub room: RoomState,
}

/// Why a published frame could not be read.
#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    /// The bytes are not UTF-8 JSON.
    #[error("published frame is not JSON: {0}")]
    NotJson(#[from] serde_json::Error),
    /// The JSON is not an object.
    #[error("published frame must be a JSON object, got {0}")]
    NotObject(String),
    /// The room entry is malformed.
    #[error("room: {0}")]
    BadRoom(PatchError),
    /// An AGV's state has a known field of the wrong type.
    #[error("state of host {host}: {source}")]
    BadState {
        /// The AGV whose state is malformed.
        host: HostId,
        /// What was wrong.
        source: PatchError,
    },
}

impl Snapshot {
    /// Encodes the published frame.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Map::with_capacity(self.agvs.len() + 1);
        for (host, state) in &self.agvs {
            out.insert(host.to_string(), Value::Object(state.to_json()));
        }
        if !self.room.is_empty() {
            out.insert(ROOM_KEY.to_owned(), Value::Object(self.room.to_json()));
        }
        out.insert(
            "trajectory".to_owned(),
            Value::String(self.trajectory.clone()),
        );
        serde_json::to_vec(&Value::Object(out)).unwrap_or_default()
    }

    /// Decodes a published frame. Keys that are not decimal host ids (other than `trajectory` and
    /// `room`) are ignored.
    pub fn decode(bytes: &[u8]) -> Result<Snapshot, SnapshotError> {
        let value: Value = serde_json::from_slice(bytes)?;
        let Value::Object(object) = value else {
            return Err(SnapshotError::NotObject(preview(&value)));
        };
        let mut snapshot = Snapshot::default();
        for (key, value) in &object {
            if key == "trajectory" {
                snapshot.trajectory = value.as_str().unwrap_or_default().to_owned();
                continue;
            }
            if key == ROOM_KEY {
                if let Value::Object(room) = value {
                    snapshot.room = RoomState::from_json(room).map_err(SnapshotError::BadRoom)?;
                }
                continue;
            }
            let (Ok(host), Value::Object(state)) = (key.parse::<HostId>(), value) else {
                continue;
            };
            let state = AgvState::from_json(host, state)
                .map_err(|source| SnapshotError::BadState { host, source })?;
            snapshot.agvs.insert(host, state);
        }
        Ok(snapshot)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn object(value: Value) -> Map<String, Value> {
        value
            .as_object()
            .cloned()
            .expect("test literal is an object")
    }

    #[test]
    fn patch_merges_known_and_keeps_unknown_fields() {
        let mut state = AgvState::new(3);
        let applied = state
            .apply(&object(
                json!({"x": 12.5, "stop": true, "my_plugin": {"k": [1, 2]}}),
            ))
            .expect("valid patch");
        assert_eq!(applied, vec!["stop", "x"]);
        assert_eq!(state.x, 12.5);
        assert!(state.stop);
        assert_eq!(state.extra["my_plugin"], json!({"k": [1, 2]}));
        assert_eq!(state.to_json()["my_plugin"], json!({"k": [1, 2]}));
    }

    #[test]
    fn wrong_type_rejects_whole_patch() {
        let mut state = AgvState::new(3);
        let before = state.clone();
        let err = state
            .apply(&object(json!({"x": 1.0, "vt": [1, 2], "other": 1})))
            .expect_err("vt has 2 items");
        assert_eq!(state, before);
        match err {
            PatchError::WrongType {
                field, expected, ..
            } => {
                assert_eq!(field, "vt");
                assert_eq!(expected, "an array of 3 finite numbers");
            }
            other => panic!("unexpected {other}"),
        }
        assert!(state.apply(&object(json!({"stop": "yes"}))).is_err());
        assert!(state.apply(&object(json!({"nt": [1.5, 2, 3]}))).is_err());
        assert!(state
            .apply(&object(json!({"last_seen_agv": "yesterday"})))
            .is_err());
        assert_eq!(state, before);
    }

    #[test]
    fn ranges_are_checked() {
        let mut state = AgvState::new(2);
        assert!(matches!(
            state.apply(&object(json!({"gm": [0.1, 1.5, 0.2]}))),
            Err(PatchError::OutOfRange { .. })
        ));
        assert!(state.apply(&object(json!({"w": -1.0, "v": 1}))).is_ok());
        assert_eq!(state.v, 1.0);
    }

    #[test]
    fn host_cannot_be_changed_but_may_be_repeated() {
        let mut state = AgvState::new(4);
        assert!(state.apply(&object(json!({"host": 4, "x": 1}))).is_ok());
        assert!(matches!(
            state.apply(&object(json!({"host": 5}))),
            Err(PatchError::HostMismatch { .. })
        ));
    }

    #[test]
    fn timestamps_parse_both_python_forms() {
        let a = Timestamp::parse("1970-01-01 00:00:00").expect("no fraction");
        assert_eq!(a, Timestamp::EPOCH);
        let b = Timestamp::parse("2015-05-05 10:30:00.250000").expect("fraction");
        assert_eq!(b.to_string(), "2015-05-05 10:30:00.250000");
        assert!(Timestamp::parse("05/05/2015").is_none());
    }

    #[test]
    fn a_batch_frame_gives_its_patches_in_order_and_a_bad_pair_refuses_it_whole() {
        let a = Patch::new().with("vm", 0.5);
        let b = Patch::new().with("wind", 3.0);
        let bytes = encode_batch([
            (Target::Host(3), &a),
            (Target::Room, &b),
            (Target::Host(2), &a),
        ]);
        let decoded = decode_frames(&bytes).expect("batch");
        let targets: Vec<Target> = decoded.iter().map(|(t, _)| *t).collect();
        assert_eq!(
            targets,
            vec![Target::Host(3), Target::Room, Target::Host(2)]
        );
        assert_eq!(decoded[0].1, a.0);
        assert_eq!(decoded[1].1, b.0);
        // A single pair is a batch of one.
        let single = decode_frames(&encode_push(7, &a)).expect("single");
        assert_eq!(single, vec![(Target::Host(7), a.0.clone())]);
        for bad in [
            &br#"[[2, {}], [3]]"#[..],
            br#"[[2, {}], 5]"#,
            br#"[[2, {}], [-1, {}]]"#,
            br#"[[]]"#,
            br#"[[2, {}], ["hall", {}]]"#,
        ] {
            assert!(
                decode_frames(bad).is_err(),
                "{:?} accepted",
                String::from_utf8_lossy(bad)
            );
        }
        let too_many = format!("[{}]", vec!["[2, {}]"; MAX_BATCH + 1].join(","));
        let error = decode_frames(too_many.as_bytes()).expect_err("over the batch limit");
        assert!(error.to_string().contains("at most 4096"), "{error}");
        let at_limit = format!("[{}]", vec!["[2, {}]"; MAX_BATCH].join(","));
        assert_eq!(
            decode_frames(at_limit.as_bytes())
                .expect("at the limit")
                .len(),
            MAX_BATCH
        );
    }

    #[test]
    fn push_frame_round_trip_and_malformed() {
        let patch = Patch::new().with("x", 1.5).with("stop", true);
        let bytes = encode_push(3, &patch);
        let (host, decoded) = decode_push(&bytes).expect("round trip");
        assert_eq!(host, 3);
        assert_eq!(Patch(decoded), patch);
        for bad in [
            &b"not json"[..],
            b"{\"x\": 1}",
            b"[3]",
            b"[3, {}, 4]",
            b"[3, [1]]",
            b"[-1, {}]",
            b"[\"3\", {}]",
            b"[3.5, {}]",
            b"[99999999999, {}]",
            b"[3, {\"x\": NaN}]",
            b"\xff\xfe",
        ] {
            assert!(
                decode_push(bad).is_err(),
                "{:?}",
                String::from_utf8_lossy(bad)
            );
        }
    }

    #[test]
    fn room_frames_and_optional_fields() {
        let patch = Patch::new().with_json(
            "visitors",
            json!({"at": "2014-06-01 10:00:00", "points": []}),
        );
        let bytes = encode_room_push(&patch);
        assert_eq!(
            String::from_utf8_lossy(&bytes),
            r#"["room",{"visitors":{"at":"2014-06-01 10:00:00","points":[]}}]"#
        );
        let (target, decoded) = decode_frame(&bytes).expect("room frame");
        assert_eq!((target, Patch(decoded)), (Target::Room, patch));
        assert!(decode_push(&bytes).is_err(), "a host frame was expected");
        assert!(decode_frame(br#"["hall", {}]"#).is_err());
        assert_eq!(
            decode_frame(br#"[7, {}]"#).expect("host").0,
            Target::Host(7)
        );

        let mut state = AgvState::new(21);
        assert!(!state.to_json().contains_key("wheels"));
        state
            .apply(&object(json!({"wheels": [0.5, -0.5], "shocks": 2})))
            .expect("piano fields");
        assert_eq!(state.wheels, Some([0.5, -0.5]));
        assert_eq!(state.to_json()["shocks"], json!(2));
        assert!(state.apply(&object(json!({"wheels": [0.5]}))).is_err());
        state
            .apply(&object(json!({"wheels": null})))
            .expect("null clears");
        assert_eq!(state.wheels, None);
        assert_eq!(
            AgvState::from_json(21, &state.to_json()).expect("round trip"),
            state
        );
    }

    #[test]
    fn snapshot_round_trip() {
        let mut snapshot = Snapshot {
            trajectory: "sapflow".to_owned(),
            ..Snapshot::default()
        };
        let mut s = AgvState::new(2);
        s.x = 3.25;
        s.extra.insert("plugin".into(), json!("kept"));
        snapshot.agvs.insert(2, s);
        snapshot.agvs.insert(4, AgvState::new(4));
        let bytes = snapshot.encode();
        let text = String::from_utf8(bytes.clone()).expect("utf-8");
        assert!(text.contains("\"2\":{"));
        assert!(text.contains("\"trajectory\":\"sapflow\""));
        assert_eq!(Snapshot::decode(&bytes).expect("decode"), snapshot);
    }

    #[test]
    fn schema_file_is_current() {
        crate::assert_schema_file_current("transhumus.schema.json", &json_schema());
        let schema = json_schema();
        assert_eq!(schema["$defs"]["state"]["properties"]["vt"]["maxItems"], 3);
        assert_eq!(
            schema["$defs"]["state"]["properties"]["gm"]["items"]["maximum"],
            1.0
        );
        assert!(schema["$defs"]["state"]["properties"]["x"]["description"]
            .as_str()
            .is_some_and(|d| d.contains("metres")));
    }

    proptest::proptest! {
        #[test]
        fn decode_push_never_panics(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..64)) {
            let _ = decode_push(&bytes);
        }

        #[test]
        fn apply_numbers_round_trip(x in -1e6f64..1e6, a in -10f64..10.0, v in 0f64..=1.0) {
            let mut state = AgvState::new(3);
            let patch = Patch::new().with("x", x).with("a", a).with("v", v);
            state.apply(&patch.0).expect("valid");
            let back = AgvState::from_json(3, &state.to_json()).expect("own output parses");
            proptest::prop_assert_eq!(back, state);
        }
    }
}
