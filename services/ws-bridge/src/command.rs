//! What a browser may ask for, parsed and checked before anything reaches the bus.
//!
//! A pure function of the message text, the site and the configured token: [`parse_command`] either
//! returns a [`Command`] whose patches are safe to push, or a [`Refusal`] naming what was wrong. Nothing is
//! forwarded on a refusal, and a refusal never changes the bridge's state.

use serde_json::{Map, Value};
use transhumus_proto::geometry::pt;
use transhumus_proto::site::{DestinationRefusal, Site};
use transhumus_proto::wire::{preview, HostId, Patch};

use crate::offroad::{is_piano, piano_name};
use crate::replay::{Control, SPEEDS};

/// A boolean operator field as the dashboard shows it: its button's text when the field is off and
/// when it is on. The page draws its buttons from this list (sent in the site message), so the
/// fields a page offers are the fields the bridge accepts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct OperatorToggle {
    /// The state field.
    pub field: &'static str,
    /// The button's text while the field is false.
    pub off: &'static str,
    /// The button's text while the field is true.
    pub on: &'static str,
}

/// The boolean fields an operator may set (the trajectory's operator fields, thesis D.5.1), in the
/// order of the panel's buttons.
pub const OPERATOR_TOGGLES: &[OperatorToggle] = &[
    OperatorToggle {
        field: "stop",
        off: "Stop",
        on: "Stopped — Resume",
    },
    OperatorToggle {
        field: "boost",
        off: "Boost",
        on: "Boost on ✓",
    },
    OperatorToggle {
        field: "smoothe",
        off: "Turret smoothing",
        on: "Turret smoothing ✓",
    },
    OperatorToggle {
        field: "smoothe_speed",
        off: "Speed smoothing",
        on: "Speed smoothing ✓",
    },
    OperatorToggle {
        field: "reverse",
        off: "Reversal",
        on: "Reversal allowed ✓",
    },
    OperatorToggle {
        field: "back",
        off: "Back out",
        on: "Backing out ✓",
    },
];

/// Whether `field` is one of the boolean operator fields.
pub fn is_operator_bool(field: &str) -> bool {
    OPERATOR_TOGGLES.iter().any(|t| t.field == field)
}

/// The one non-boolean operator field: a new goal `[x, y]`, metres, site frame, inside the AGV's zone.
pub const DESTINATION: &str = "destination";

/// Longest command accepted from a browser, bytes (a command is a few hundred bytes).
pub const MAX_COMMAND_BYTES: usize = 4096;

/// The operator token the bridge was started with.
///
/// Compared in constant time so the time a refusal takes says nothing about how much of it was right.
#[derive(Clone)]
pub struct Token(String);

impl Token {
    /// A token; `None` for an empty one (an empty token would let anybody steer).
    pub fn new(text: &str) -> Option<Token> {
        let text = text.trim();
        (!text.is_empty()).then(|| Token(text.to_owned()))
    }

    /// Whether `candidate` is this token, in time that depends only on the lengths.
    pub fn matches(&self, candidate: &str) -> bool {
        constant_time_eq(self.0.as_bytes(), candidate.as_bytes())
    }
}

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Token(<hidden>)")
    }
}

/// Byte equality whose running time does not depend on where the first difference is.
pub fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    let mut diff = u8::from(a.len() != b.len());
    for i in 0..a.len().max(b.len()) {
        let x = a.get(i).copied().unwrap_or(0);
        let y = b.get(i).copied().unwrap_or(0xff);
        diff |= x ^ y;
    }
    diff == 0
}

/// A checked operator command.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Set operator fields of one AGV.
    Set {
        /// The AGV, known to the site.
        host: HostId,
        /// Only operator fields, typed and in range.
        patch: Patch,
    },
    /// Stop every AGV and piano of the site (and hold the stop).
    StopAll,
    /// Release every held stop and set `stop=false` on every AGV and piano.
    ResumeAll,
    /// Acknowledge one alert of the shared board (for every page).
    Acknowledge {
        /// The alert's `host:kind`.
        key: String,
        /// Its start time (seconds since the Unix epoch), to acknowledge that occurrence only.
        since: Option<f64>,
        /// The operator's name as the page gave it.
        operator: Option<String>,
    },
    /// Acknowledge every alert of the board.
    AcknowledgeAll {
        /// The operator's name as the page gave it.
        operator: Option<String>,
    },
    /// Move the replay's playhead (replay mode only; needs no token, it moves nothing real).
    Replay(Control),
    /// Which tree a tap on the map would send to `at`, by the site's destination rule (needs no
    /// token: it moves nothing, the page asks before it shows the confirmation).
    Pick {
        /// The tapped point, metres, site frame.
        at: [f64; 2],
        /// The tree selected on the page, if any.
        selected: Option<HostId>,
    },
}

impl Command {
    /// The patches to push for this command, in order.
    pub fn patches(&self, site: &Site) -> Vec<(HostId, Patch)> {
        match self {
            Command::Set { host, patch } => vec![(*host, patch.clone())],
            Command::StopAll => site
                .all_hosts()
                .into_iter()
                .map(|h| (h, Patch::new().stop(true)))
                .collect(),
            Command::ResumeAll => site
                .all_hosts()
                .into_iter()
                .map(|h| (h, Patch::new().stop(false)))
                .collect(),
            Command::Acknowledge { .. }
            | Command::AcknowledgeAll { .. }
            | Command::Replay(_)
            | Command::Pick { .. } => Vec::new(),
        }
    }
}

/// Why a browser message was refused. The message is sent back to that browser.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    /// Longer than [`MAX_COMMAND_BYTES`].
    #[error("command is {0} bytes, more than the {MAX_COMMAND_BYTES} accepted")]
    TooLong(usize),
    /// Not JSON at all.
    #[error("command is not JSON: {0}")]
    NotJson(String),
    /// JSON, but not an object.
    #[error("command must be a JSON object, got {0}")]
    NotObject(String),
    /// `type` missing or unknown.
    #[error("unknown command type {0} (expected \"command\", \"stop_all\", \"resume_all\", \"ack_alert\", \"ack_all\" or \"replay\")")]
    UnknownType(String),
    /// A key of the envelope that this command type does not take.
    #[error("unexpected key `{0}` in the command")]
    UnexpectedKey(String),
    /// The bridge was started without `--token`: it is view-only.
    #[error("this bridge is view-only: no operator token is configured (start it with --token)")]
    ViewOnly,
    /// No `token` in the command.
    #[error("an operator token is required for commands")]
    MissingToken,
    /// The token does not match.
    #[error("wrong operator token")]
    WrongToken,
    /// `host` missing or not a non-negative integer.
    #[error("`host` must be the integer id of an AGV, got {0}")]
    BadHost(String),
    /// `host` is not an AGV (nor a piano) of this site.
    #[error("unknown host {host} (this site has {known:?})")]
    UnknownHost {
        /// The id asked for.
        host: u64,
        /// The site's hosts (trees and pianos).
        known: Vec<HostId>,
    },
    /// A destination for a piano: pianos climb offroad's potential field, they have no goals.
    #[error("a destination makes no sense for piano {host} ({name}): pianos follow offroad's potential field, not goals; only `stop` may be set on a piano")]
    PianoDestination {
        /// The piano.
        host: HostId,
        /// Its name in the site file.
        name: String,
    },
    /// A tree-only operator field (boost, smoothing, reversal, back out) for a piano.
    #[error("field `{field}` is for trees, not for piano {host} ({name}): only `stop` may be set on a piano")]
    NotForPianos {
        /// The piano.
        host: HostId,
        /// Its name in the site file.
        name: String,
        /// The field.
        field: String,
    },
    /// `set` missing, not an object, or empty.
    #[error("`set` must be a non-empty object of operator fields, got {0}")]
    BadSet(String),
    /// A field an operator may not set.
    #[error("field `{0}` is not an operator field (allowed: stop, boost, smoothe, smoothe_speed, reverse, back, destination)")]
    NotOperatorField(String),
    /// An operator field of the wrong type.
    #[error("field `{field}` must be {expected}, got {got}")]
    WrongType {
        /// The field.
        field: String,
        /// What it must hold.
        expected: &'static str,
        /// What was sent, shortened.
        got: String,
    },
    /// An operator name that is not a short line of text.
    #[error(
        "`operator` must be a name of 1 to {MAX_OPERATOR_CHARS} printable characters, got {0}"
    )]
    BadOperator(String),
    /// `key` missing or not a string, or `since` not a number.
    #[error("`key` must be the alert's \"host:kind\" and `since` a number, got {0}")]
    BadAlert(String),
    /// A replay control that is not play, pause, seek or speed.
    #[error("replay control must be {{\"action\": \"play\"|\"pause\"}}, {{\"action\": \"seek\", \"at\": seconds}} or {{\"action\": \"speed\", \"speed\": one of {SPEEDS:?}}}, got {0}")]
    BadControl(String),
    /// Any command to a replaying bridge.
    #[error("this dashboard replays a recording: commands are refused (nothing is pushed to any trajectory)")]
    Replaying,
    /// A replay control to a live bridge.
    #[error("this dashboard is live: there is no replay to control")]
    NotReplaying,
    /// A destination the site's rule refuses (outside the tree's zone, in no zone, or for a tap
    /// in a zone of several trees none of which is selected).
    #[error(transparent)]
    Destination(#[from] DestinationRefusal),
    /// A `pick` whose `at` is not [x, y] or whose `selected` is not a host id or null.
    #[error("a pick needs `at`: [x, y] (metres) and `selected`: a host id or null, got {0}")]
    BadPick(String),
}

impl Refusal {
    /// Whether the refusal is about the token (logged as an access attempt).
    pub fn is_access(&self) -> bool {
        matches!(
            self,
            Refusal::ViewOnly | Refusal::MissingToken | Refusal::WrongToken
        )
    }
}

/// The client's optional correlation id (`"id"`), echoed in the reply; any JSON number or string.
pub fn request_id(text: &str) -> Value {
    serde_json::from_str::<Value>(text)
        .ok()
        .and_then(|v| v.get("id").cloned())
        .filter(|id| id.is_number() || id.is_string())
        .unwrap_or(Value::Null)
}

/// Parses and checks one browser message against the site and the configured token.
pub fn parse_command(text: &str, site: &Site, token: Option<&Token>) -> Result<Command, Refusal> {
    if text.len() > MAX_COMMAND_BYTES {
        return Err(Refusal::TooLong(text.len()));
    }
    let value: Value = serde_json::from_str(text).map_err(|e| Refusal::NotJson(e.to_string()))?;
    let Value::Object(object) = value else {
        return Err(Refusal::NotObject(preview(&value)));
    };
    let kind = match object.get("type") {
        Some(Value::String(kind)) => kind.as_str(),
        Some(other) => return Err(Refusal::UnknownType(preview(other))),
        None => return Err(Refusal::UnknownType("(missing)".into())),
    };
    let allowed: &[&str] = match kind {
        "command" => &["type", "id", "token", "host", "set"],
        "stop_all" | "resume_all" => &["type", "id", "token"],
        "ack_alert" => &["type", "id", "token", "key", "since", "operator"],
        "ack_all" => &["type", "id", "token", "operator"],
        "replay" => &["type", "id", "token", "action", "at", "speed"],
        "pick" => &["type", "id", "token", "at", "selected"],
        other => return Err(Refusal::UnknownType(format!("\"{other}\""))),
    };
    if let Some(key) = object.keys().find(|k| !allowed.contains(&k.as_str())) {
        return Err(Refusal::UnexpectedKey(key.clone()));
    }
    match kind {
        "replay" => return check_control(&object).map(Command::Replay),
        "pick" => return check_pick(&object),
        // A view-only bridge lets anybody acknowledge (by address); otherwise the token is needed.
        "ack_alert" | "ack_all" if token.is_none() => {}
        _ => check_token(&object, token)?,
    }
    match kind {
        "stop_all" => Ok(Command::StopAll),
        "resume_all" => Ok(Command::ResumeAll),
        "ack_all" => Ok(Command::AcknowledgeAll {
            operator: check_operator(&object)?,
        }),
        "ack_alert" => {
            let key = object
                .get("key")
                .and_then(Value::as_str)
                .filter(|k| k.contains(':') && k.len() <= 64)
                .ok_or_else(|| {
                    Refusal::BadAlert(preview(object.get("key").unwrap_or(&Value::Null)))
                })?;
            let since = match object.get("since") {
                None | Some(Value::Null) => None,
                Some(v) => Some(v.as_f64().ok_or_else(|| Refusal::BadAlert(preview(v)))?),
            };
            Ok(Command::Acknowledge {
                key: key.to_owned(),
                since,
                operator: check_operator(&object)?,
            })
        }
        _ => {
            let host = check_host(&object, site)?;
            let patch = check_set(&object, site, host)?;
            Ok(Command::Set { host, patch })
        }
    }
}

fn check_pick(object: &Map<String, Value>) -> Result<Command, Refusal> {
    let bad = || Refusal::BadPick(preview(&Value::Object(object.clone())));
    let at = match object
        .get("at")
        .and_then(Value::as_array)
        .map(Vec::as_slice)
    {
        Some([x, y]) => match (x.as_f64(), y.as_f64()) {
            (Some(x), Some(y)) if x.is_finite() && y.is_finite() => [x, y],
            _ => return Err(bad()),
        },
        _ => return Err(bad()),
    };
    let selected = match object.get("selected") {
        None | Some(Value::Null) => None,
        Some(v) => Some(
            v.as_u64()
                .and_then(|h| HostId::try_from(h).ok())
                .ok_or_else(bad)?,
        ),
    };
    Ok(Command::Pick { at, selected })
}

/// Longest operator name, characters.
pub const MAX_OPERATOR_CHARS: usize = 40;

fn check_operator(object: &Map<String, Value>) -> Result<Option<String>, Refusal> {
    match object.get("operator") {
        None | Some(Value::Null) => Ok(None),
        Some(Value::String(s)) if s.trim().is_empty() => Ok(None),
        Some(Value::String(s))
            if s.trim().chars().count() <= MAX_OPERATOR_CHARS
                && !s.chars().any(char::is_control) =>
        {
            Ok(Some(s.trim().to_owned()))
        }
        Some(other) => Err(Refusal::BadOperator(preview(other))),
    }
}

fn check_control(object: &Map<String, Value>) -> Result<Control, Refusal> {
    let bad = || Refusal::BadControl(preview(&Value::Object(object.clone())));
    let number = |name: &str| {
        object
            .get(name)
            .and_then(Value::as_f64)
            .filter(|x| x.is_finite())
    };
    match object.get("action").and_then(Value::as_str) {
        Some("play") => Ok(Control::Play),
        Some("pause") => Ok(Control::Pause),
        Some("seek") => number("at").map(Control::Seek).ok_or_else(bad),
        Some("speed") => number("speed")
            .filter(|s| SPEEDS.contains(s))
            .map(Control::Speed)
            .ok_or_else(bad),
        _ => Err(bad()),
    }
}

fn check_token(object: &Map<String, Value>, token: Option<&Token>) -> Result<(), Refusal> {
    let Some(token) = token else {
        return Err(Refusal::ViewOnly);
    };
    match object.get("token") {
        None | Some(Value::Null) => Err(Refusal::MissingToken),
        Some(Value::String(s)) if s.is_empty() => Err(Refusal::MissingToken),
        Some(Value::String(s)) if token.matches(s) => Ok(()),
        Some(_) => Err(Refusal::WrongToken),
    }
}

fn check_host(object: &Map<String, Value>, site: &Site) -> Result<HostId, Refusal> {
    let value = object.get("host").unwrap_or(&Value::Null);
    let host = value
        .as_u64()
        .ok_or_else(|| Refusal::BadHost(preview(value)))?;
    let known = site.all_hosts();
    HostId::try_from(host)
        .ok()
        .filter(|h| known.contains(h))
        .ok_or(Refusal::UnknownHost { host, known })
}

fn check_set(object: &Map<String, Value>, site: &Site, host: HostId) -> Result<Patch, Refusal> {
    let set = match object.get("set") {
        Some(Value::Object(set)) if !set.is_empty() => set,
        Some(other) => return Err(Refusal::BadSet(preview(other))),
        None => return Err(Refusal::BadSet("(missing)".into())),
    };
    let piano = is_piano(site, host);
    let piano_refusal = |field: &str| {
        let name = piano_name(site, host).unwrap_or_default();
        if field == DESTINATION {
            Refusal::PianoDestination { host, name }
        } else {
            Refusal::NotForPianos {
                host,
                name,
                field: field.to_owned(),
            }
        }
    };
    let mut patch = Patch::new();
    for (field, value) in set {
        if piano && field != "stop" && (field == DESTINATION || is_operator_bool(field)) {
            return Err(piano_refusal(field));
        }
        if is_operator_bool(field) {
            let flag = value.as_bool().ok_or_else(|| Refusal::WrongType {
                field: field.clone(),
                expected: "a boolean",
                got: preview(value),
            })?;
            patch.set_field(field, flag);
        } else if field == DESTINATION {
            patch.set_field(field, check_destination(value, site, host)?);
        } else {
            return Err(Refusal::NotOperatorField(field.clone()));
        }
    }
    Ok(patch)
}

fn check_destination(value: &Value, site: &Site, host: HostId) -> Result<[f64; 2], Refusal> {
    let wrong = || Refusal::WrongType {
        field: DESTINATION.into(),
        expected: "an array [x, y] of 2 finite numbers (metres)",
        got: preview(value),
    };
    let items = value
        .as_array()
        .filter(|a| a.len() == 2)
        .ok_or_else(wrong)?;
    let x = items[0]
        .as_f64()
        .filter(|x| x.is_finite())
        .ok_or_else(wrong)?;
    let y = items[1]
        .as_f64()
        .filter(|y| y.is_finite())
        .ok_or_else(wrong)?;
    // The host was checked against the site just before.
    site.check_destination(host, pt(x, y))?;
    Ok([x, y])
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn venice() -> Site {
        Site::load("venice-2015").expect("built-in site")
    }

    fn token() -> Token {
        Token::new("s3cret").expect("non-empty")
    }

    fn parse(value: Value) -> Result<Command, Refusal> {
        parse_command(&value.to_string(), &venice(), Some(&token()))
    }

    fn inside_point(site: &Site, host: HostId) -> [f64; 2] {
        let agv = site.agv(host).expect("host");
        [agv.start[0], agv.start[1]]
    }

    #[test]
    fn accepts_operator_fields() {
        let cmd = parse(
            json!({"type": "command", "host": 3, "token": "s3cret", "id": 7,
            "set": {"stop": true, "boost": false, "smoothe": true, "smoothe_speed": false,
                    "reverse": true, "back": false}}),
        )
        .expect("valid");
        let Command::Set { host, patch } = cmd else {
            panic!("not a set")
        };
        assert_eq!(host, 3);
        assert_eq!(patch.0.len(), 6);
        assert_eq!(patch.0["stop"], json!(true));
    }

    #[test]
    fn the_toggles_and_the_destination_are_exactly_the_operator_fields() {
        let mut offered: Vec<&str> = OPERATOR_TOGGLES.iter().map(|t| t.field).collect();
        offered.push(DESTINATION);
        offered.sort_unstable();
        let mut operator = transhumus_proto::auth::OPERATOR_FIELDS.to_vec();
        operator.sort_unstable();
        assert_eq!(offered, operator);
        assert!(OPERATOR_TOGGLES.iter().all(|t| t.on != t.off));
    }

    #[test]
    fn a_pick_needs_a_point_and_no_token() {
        let site = venice();
        let pick = parse_command(
            &json!({"type": "pick", "at": [5.0, 5.0], "selected": 3}).to_string(),
            &site,
            Some(&token()),
        );
        assert_eq!(
            pick.expect("pick"),
            Command::Pick {
                at: [5.0, 5.0],
                selected: Some(3)
            }
        );
        let none = parse(json!({"type": "pick", "at": [1, 2], "selected": null}));
        assert!(matches!(none, Ok(Command::Pick { selected: None, .. })));
        for bad in [
            json!({"type": "pick"}),
            json!({"type": "pick", "at": [1.0]}),
            json!({"type": "pick", "at": [1.0, "y"]}),
            json!({"type": "pick", "at": [1.0, 2.0], "selected": -2}),
            json!({"type": "pick", "at": [1.0, 2.0], "selected": "3"}),
        ] {
            let err = parse(bad.clone()).expect_err(&bad.to_string());
            assert!(matches!(err, Refusal::BadPick(_)), "{bad}: {err}");
        }
        let extra = parse(json!({"type": "pick", "at": [1, 2], "set": {}}));
        assert!(matches!(extra, Err(Refusal::UnexpectedKey(k)) if k == "set"));
        assert!(Command::Pick {
            at: [5.0, 5.0],
            selected: None
        }
        .patches(&site)
        .is_empty());
    }

    #[test]
    fn destination_must_be_inside_that_agvs_zone() {
        let site = venice();
        let [x, y] = inside_point(&site, 2);
        let ok = parse(json!({"type": "command", "host": 2, "token": "s3cret",
            "set": {"destination": [x, y]}}))
        .expect("inside");
        assert_eq!(
            ok,
            Command::Set {
                host: 2,
                patch: Patch::new().destination([x, y])
            }
        );
        // A point of another AGV's zone is outside this one's.
        let other = site
            .agvs
            .iter()
            .find(|a| a.zone != site.agv(2).expect("2").zone)
            .expect("a second zone");
        let err = parse(json!({"type": "command", "host": 2, "token": "s3cret",
            "set": {"destination": [other.start[0], other.start[1]]}}))
        .expect_err("outside");
        assert!(
            matches!(
                err,
                Refusal::Destination(DestinationRefusal::OutsideZone { host: 2, .. })
            ),
            "{err}"
        );
        for bad in [
            json!([1.0]),
            json!("1,2"),
            json!([1.0, "2"]),
            json!([1.0, 2.0, 3.0]),
            json!(null),
        ] {
            let err = parse(json!({"type": "command", "host": 2, "token": "s3cret",
                "set": {"destination": bad}}))
            .expect_err("bad destination");
            assert!(err.to_string().contains("destination"), "{err}");
        }
    }

    #[test]
    fn refuses_everything_else_naming_what_was_wrong() {
        let cases: Vec<(String, &str)> = vec![
            ("not json".into(), "not JSON"),
            ("[1, 2]".into(), "JSON object"),
            (json!({"host": 3}).to_string(), "(missing)"),
            (json!({"type": "reboot", "token": "s3cret"}).to_string(), "reboot"),
            (json!({"type": "command", "token": "s3cret", "host": 3, "set": {"x": 1.0}}).to_string(), "`x`"),
            (json!({"type": "command", "token": "s3cret", "host": 3, "set": {"gm": [1, 1, 1]}}).to_string(), "`gm`"),
            (json!({"type": "command", "token": "s3cret", "host": 3, "set": {"stop": "yes"}}).to_string(), "`stop` must be a boolean"),
            (json!({"type": "command", "token": "s3cret", "host": 3, "set": {"stop": 1}}).to_string(), "`stop` must be a boolean"),
            (json!({"type": "command", "token": "s3cret", "host": 3, "set": {}}).to_string(), "non-empty"),
            (json!({"type": "command", "token": "s3cret", "host": 3}).to_string(), "`set`"),
            (json!({"type": "command", "token": "s3cret", "host": 9, "set": {"stop": true}}).to_string(), "unknown host 9"),
            (json!({"type": "command", "token": "s3cret", "host": "3", "set": {"stop": true}}).to_string(), "`host`"),
            (json!({"type": "command", "token": "s3cret", "host": -3, "set": {"stop": true}}).to_string(), "`host`"),
            (json!({"type": "command", "token": "s3cret", "host": 3, "set": {"stop": true}, "extra": 1}).to_string(), "`extra`"),
            (json!({"type": "stop_all", "token": "s3cret", "host": 3}).to_string(), "`host`"),
            ("x".repeat(MAX_COMMAND_BYTES + 1), "bytes"),
        ];
        for (text, needle) in cases {
            let err = parse_command(&text, &venice(), Some(&token())).expect_err(&text);
            assert!(err.to_string().contains(needle), "{text}: {err}");
        }
    }

    #[test]
    fn token_is_required_and_checked() {
        let site = venice();
        let cmd = |token: Value| json!({"type": "stop_all", "token": token}).to_string();
        assert_eq!(
            parse_command(&cmd(json!("s3cret")), &site, Some(&token())),
            Ok(Command::StopAll)
        );
        assert_eq!(
            parse_command(
                r#"{"type":"resume_all","token":"s3cret"}"#,
                &site,
                Some(&token())
            ),
            Ok(Command::ResumeAll)
        );
        assert_eq!(
            parse_command(&cmd(json!("s3cre")), &site, Some(&token())),
            Err(Refusal::WrongToken)
        );
        assert_eq!(
            parse_command(&cmd(json!("s3cretx")), &site, Some(&token())),
            Err(Refusal::WrongToken)
        );
        assert_eq!(
            parse_command(&cmd(json!(42)), &site, Some(&token())),
            Err(Refusal::WrongToken)
        );
        assert_eq!(
            parse_command(&cmd(json!("")), &site, Some(&token())),
            Err(Refusal::MissingToken)
        );
        assert_eq!(
            parse_command(r#"{"type":"stop_all"}"#, &site, Some(&token())),
            Err(Refusal::MissingToken)
        );
        // Without a configured token the bridge is view-only, whatever the browser sends.
        assert_eq!(
            parse_command(&cmd(json!("s3cret")), &site, None),
            Err(Refusal::ViewOnly)
        );
        assert!(Refusal::WrongToken.is_access());
        // The token is checked before the host, so probing hosts needs the token.
        let probe = json!({"type": "command", "host": 99, "set": {"stop": true}}).to_string();
        assert_eq!(
            parse_command(&probe, &site, Some(&token())),
            Err(Refusal::MissingToken)
        );
    }

    #[test]
    fn constant_time_eq_is_equality() {
        assert!(constant_time_eq(b"abc", b"abc"));
        assert!(!constant_time_eq(b"abc", b"abd"));
        assert!(!constant_time_eq(b"abc", b"ab"));
        assert!(!constant_time_eq(b"", b"a"));
        assert!(constant_time_eq(b"", b""));
        assert!(Token::new("  ").is_none());
        assert_eq!(format!("{:?}", token()), "Token(<hidden>)");
    }

    #[test]
    fn fleet_commands_expand_to_every_host() {
        let site = venice();
        let stops = Command::StopAll.patches(&site);
        assert_eq!(stops.len(), site.agvs.len());
        assert!(stops.iter().all(|(_, p)| p.0["stop"] == json!(true)));
        let resumes = Command::ResumeAll.patches(&site);
        assert!(resumes.iter().all(|(_, p)| p.0["stop"] == json!(false)));
    }

    #[test]
    fn pianos_take_stop_only_and_refuse_destinations_clearly() {
        let site = Site::load("abattoirs-2014").expect("abattoirs");
        let parse = |v: Value| parse_command(&v.to_string(), &site, Some(&token()));
        for host in [21, 22, 23] {
            let cmd = parse(
                json!({"type": "command", "host": host, "token": "s3cret", "set": {"stop": true}}),
            )
            .expect("stop a piano");
            assert_eq!(
                cmd,
                Command::Set {
                    host,
                    patch: Patch::new().stop(true)
                }
            );
        }
        let err = parse(json!({"type": "command", "host": 21, "token": "s3cret",
            "set": {"destination": [5.0, 4.0]}}))
        .expect_err("destination for a piano");
        assert!(
            matches!(err, Refusal::PianoDestination { host: 21, .. }),
            "{err}"
        );
        let text = err.to_string();
        assert!(
            text.contains("piano 21 (pleyel)") && text.contains("destination"),
            "{text}"
        );
        // Even with a stop beside it: all or nothing.
        let err = parse(json!({"type": "command", "host": 22, "token": "s3cret",
            "set": {"stop": true, "boost": true}}))
        .expect_err("boost for a piano");
        assert!(err.to_string().contains("`boost` is for trees"), "{err}");
        let err = parse(json!({"type": "command", "host": 22, "token": "s3cret",
            "set": {"wheels": [1.0, 1.0]}}))
        .expect_err("wheels are offroad's");
        assert!(err.to_string().contains("not an operator field"), "{err}");
        let err =
            parse(json!({"type": "command", "host": 2, "token": "s3cret", "set": {"stop": true}}))
                .expect_err("no tree here");
        assert!(err.to_string().contains("[21, 22, 23]"), "{err}");
        let stops = Command::StopAll.patches(&site);
        assert_eq!(
            stops.iter().map(|(h, _)| *h).collect::<Vec<_>>(),
            vec![21, 22, 23]
        );
        assert!(Command::ResumeAll
            .patches(&site)
            .iter()
            .all(|(_, p)| p.0["stop"] == json!(false)));
    }

    #[test]
    fn request_id_is_echoed_only_when_simple() {
        assert_eq!(request_id(r#"{"id": 5}"#), json!(5));
        assert_eq!(request_id(r#"{"id": "a"}"#), json!("a"));
        assert_eq!(request_id(r#"{"id": {"x": 1}}"#), Value::Null);
        assert_eq!(request_id("garbage"), Value::Null);
    }

    #[test]
    fn acknowledgements_and_replay_controls_are_checked() {
        let ack = parse(
            json!({"type": "ack_alert", "key": "3:not_up", "since": 12.5,
                               "operator": " Anna ", "token": "s3cret"}),
        );
        assert_eq!(
            ack,
            Ok(Command::Acknowledge {
                key: "3:not_up".into(),
                since: Some(12.5),
                operator: Some("Anna".into())
            })
        );
        assert!(parse(json!({"type": "ack_all", "token": "s3cret"})).is_ok());
        assert_eq!(
            parse(json!({"type": "ack_all"})),
            Err(Refusal::MissingToken),
            "a bridge with a token wants it for acknowledgements"
        );
        let open = parse_command(r#"{"type":"ack_all","operator":"Ben"}"#, &venice(), None);
        assert!(open.is_ok(), "a view-only bridge lets anybody acknowledge");
        for bad in [
            json!({"type": "ack_alert", "key": "nocolon", "token": "s3cret"}),
            json!({"type": "ack_alert", "key": "3:stop", "since": "x", "token": "s3cret"}),
            json!({"type": "ack_alert", "key": "3:stop", "operator": "a\u{7}b", "token": "s3cret"}),
            json!({"type": "ack_alert", "key": "3:stop", "operator": "x".repeat(41), "token": "s3cret"}),
            json!({"type": "ack_alert", "key": "3:stop", "set": {}, "token": "s3cret"}),
        ] {
            assert!(parse(bad.clone()).is_err(), "{bad}");
        }
        assert_eq!(
            parse(json!({"type": "replay", "action": "speed", "speed": 60})),
            Ok(Command::Replay(Control::Speed(60.0)))
        );
        assert_eq!(
            parse(json!({"type": "replay", "action": "seek", "at": 100.5})),
            Ok(Command::Replay(Control::Seek(100.5)))
        );
        for bad in [
            json!({"type": "replay", "action": "speed", "speed": 3}),
            json!({"type": "replay", "action": "seek"}),
            json!({"type": "replay", "action": "rewind"}),
        ] {
            let e = parse(bad.clone()).expect_err("refused");
            assert!(matches!(e, Refusal::BadControl(_)), "{bad}: {e}");
        }
    }
}
