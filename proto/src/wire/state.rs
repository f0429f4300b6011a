//! The per-AGV state ([`AgvState`], code source 2-1, typed) and the [`Patch`] a module builds to change
//! it, both generated from one field list by the `agv_state!` macro: a field's name, type, default,
//! range and doc exist once.

use serde_json::{Map, Value};

use super::values::{preview, GoalState, HostId, PatchError, Timestamp, WireValue};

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
        pub(crate) fn field_schemas() -> Map<String, Value> {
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

        /// Typed setters, one per known field, named after it: `Patch::new().stop(true).x(1.5)`. A typo
        /// in a field name is a compile error; a module's own fields go through [`Patch::with_field`].
        impl Patch {
            $(
                $(#[doc = $doc])*
                pub fn $name(mut self, value: impl Into<$ty>) -> Patch {
                    let value: $ty = value.into();
                    self.0.insert(stringify!($name).to_owned(), value.to_wire());
                    self
                }
            )*
        }

        /// A known field with its typed value: a patch without JSON, for an in-process caller
        /// that merges many each second (the batch simulator). [`AgvState::apply_fields`] merges it
        /// with the checks of the JSON path; [`Field::to_wire`] gives the JSON a module would push.
        #[derive(Debug, Clone, PartialEq)]
        #[allow(non_camel_case_types)]
        pub enum Field {
            $( $(#[doc = $doc])* $name($ty), )*
        }

        impl Field {
            /// The field's name on the wire.
            pub fn name(&self) -> &'static str {
                match self {
                    $( Field::$name(_) => stringify!($name), )*
                }
            }

            /// The value as JSON.
            pub fn to_wire(&self) -> Value {
                match self {
                    $( Field::$name(value) => value.to_wire(), )*
                }
            }
        }

        impl From<&[Field]> for Patch {
            fn from(fields: &[Field]) -> Patch {
                Patch(fields.iter().map(|f| (f.name().to_owned(), f.to_wire())).collect())
            }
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

            /// Merges typed fields (each at most once) as [`AgvState::apply_limited`] merges the
            /// same fields as JSON (`Patch::from(fields)`): the same checks (a non-finite number, a
            /// value out of its range, a string past the cap), all or nothing, the same state
            /// after, and the names of the fields carried. No JSON is built unless a field is
            /// refused (the first refused in the order given is named).
            pub fn apply_fields(
                &mut self,
                fields: &[Field],
                limits: &super::limits::ExtraLimits,
            ) -> Result<Vec<&'static str>, PatchError> {
                for field in fields {
                    match field {
                        $( Field::$name(typed) => {
                            let key = stringify!($name);
                            if typed.text_len().is_some_and(|n| n > limits.max_string) {
                                super::limits::check_string(key, &typed.to_wire(), limits)?;
                            }
                            if !typed.is_wire_valid() {
                                return Err(PatchError::WrongType {
                                    field: key.to_owned(),
                                    expected: <$ty as WireValue>::EXPECTED,
                                    got: preview(&typed.to_wire()),
                                });
                            }
                            $( if !typed.within($lo, $hi) {
                                return Err(PatchError::OutOfRange {
                                    field: key.to_owned(), lo: $lo, hi: $hi, got: preview(&typed.to_wire()),
                                });
                            } )?
                        } )*
                    }
                }
                let mut applied = Vec::with_capacity(fields.len());
                for field in fields {
                    match field {
                        $( Field::$name(value) => {
                            self.$name = value.clone();
                            applied.push(stringify!($name));
                        } )*
                    }
                }
                Ok(applied)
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
                limits: &super::limits::ExtraLimits,
            ) -> Result<Vec<&'static str>, PatchError> {
                self.apply_within(patch, Some(limits))
            }

            fn apply_within(
                &mut self,
                patch: &Map<String, Value>,
                limits: Option<&super::limits::ExtraLimits>,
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
                                super::limits::check_string(key, value, limits)?;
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
                    super::limits::check_extra(&after, limits, &format!("host {}", self.host))?;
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
    /// What the tree drives to (algorithm D-3's goal states and two more): -1 no goal yet, 0 the
    /// least recently visited cell, 1 the sun (lowest s3), 2 the shade (highest s3), 3 an operator's
    /// destination, 4 a goal of the `random` strategy (written by `trajectory`).
    state: GoalState = GoalState::NoGoal;
    /// The goal currently driven to, metres, site frame (written by `trajectory`).
    goal: [f64; 2] = [0.0, 0.0];
    /// Seconds the AGV has been waiting because no goal was reachable (0 when moving).
    waiting: f64 = 0.0;
    /// D-3 waits since the trajectory started driving this tree: how many times no goal was
    /// reachable and the tree began to wait in place (written by `trajectory`).
    waits: i64 = 0;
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
    /// Why the order is smaller than asked. Differential-drive hosts, written by `offroad`: eq. B-3
    /// (`none`, `speed_bound`, `clearance`, `blocked`, `stale_pose`, `operator_stop`). Trees,
    /// written by `trajectory` while its motion guard brakes them (`border`, `obstacle`, `tree`:
    /// the motion as it is would bring the trunk or the footprint that close before it could stop);
    /// absent otherwise.
    restraint: Option<String> = None;
    /// Differential-drive hosts only: shocks felt since the counter started (accelerometer on the
    /// piano, or a contact in the simulator); the planner reacts to each increase.
    shocks: Option<i64> = None;
}

impl AgvState {
    /// Reads a full published state (as found under its host key in a [`Snapshot`](super::Snapshot)).
    pub fn from_json(host: HostId, object: &Map<String, Value>) -> Result<AgvState, PatchError> {
        let mut state = AgvState::new(host);
        state.apply(object)?;
        Ok(state)
    }
}

/// A patch under construction: a JSON object of fields to merge into one AGV's state.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Patch(pub Map<String, Value>);

impl Patch {
    /// An empty patch.
    pub fn new() -> Patch {
        Patch(Map::new())
    }

    /// Adds a field by its wire name (builder style): a module's own field (`loc_quality`), or a
    /// known field whose name is chosen at run time. For the contract's fields prefer the typed
    /// setters (`Patch::new().stop(true)`), which catch a misspelt name at compile time.
    pub fn with_field(mut self, field: &str, value: impl WireValue) -> Patch {
        self.0.insert(field.to_owned(), value.to_wire());
        self
    }

    /// Adds a field holding any JSON: a module's own field (known fields are still checked by the
    /// trajectory when it merges the patch).
    pub fn with_json(mut self, field: &str, value: Value) -> Patch {
        self.0.insert(field.to_owned(), value);
        self
    }

    /// Adds a field by its wire name in place (see [`Patch::with_field`]).
    pub fn set_field(&mut self, field: &str, value: impl WireValue) {
        self.0.insert(field.to_owned(), value.to_wire());
    }

    /// True when the patch carries no field.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}
