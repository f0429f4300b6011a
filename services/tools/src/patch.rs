//! What `send` pushes: `key=value` assignments (or a JSON object) turned into a checked [`Patch`].
//!
//! A value is read as JSON when it parses (`true`, `12.5`, `[12,9]`, `"text"`), otherwise it is taken
//! as a plain string (`status=Running`). The patch is then applied to a fresh [`AgvState`] exactly as
//! the trajectory will apply it, so a wrong type is reported here, naming the field and the expected
//! type, and nothing is sent.

use serde_json::{Map, Value};
use transhumus_proto::room::RoomState;
use transhumus_proto::{AgvState, HostId, Patch, PatchError};

/// Why the command line does not describe a patch.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AssignError {
    /// An argument is not `key=value`.
    #[error("`{0}` is not an assignment: write field=value, e.g. stop=true or destination=[12,9]")]
    NotAssignment(String),
    /// The same field is assigned twice.
    #[error("field `{0}` is assigned twice")]
    Duplicate(String),
    /// `--json` is not a JSON object.
    #[error("--json must be a JSON object such as '{{\"stop\": true}}': {0}")]
    NotObject(String),
    /// Neither assignments nor `--json` were given.
    #[error("nothing to send: give field=value arguments or --json")]
    Empty,
}

/// Splits `key=value` and reads the value (JSON if it parses, else a plain string).
pub fn parse_assignment(arg: &str) -> Result<(String, Value), AssignError> {
    let Some((key, text)) = arg.split_once('=') else {
        return Err(AssignError::NotAssignment(arg.to_owned()));
    };
    let key = key.trim();
    if key.is_empty() {
        return Err(AssignError::NotAssignment(arg.to_owned()));
    }
    let value = serde_json::from_str(text).unwrap_or_else(|_| Value::String(text.to_owned()));
    Ok((key.to_owned(), value))
}

/// Builds the patch from the assignments and the `--json` object (both may be given; a field set in
/// both is a duplicate).
pub fn build_patch(assignments: &[String], json: Option<&str>) -> Result<Patch, AssignError> {
    let mut fields = match json {
        Some(text) => match serde_json::from_str::<Value>(text) {
            Ok(Value::Object(map)) => map,
            Ok(other) => {
                return Err(AssignError::NotObject(transhumus_proto::wire::preview(
                    &other,
                )))
            }
            Err(e) => return Err(AssignError::NotObject(e.to_string())),
        },
        None => Map::new(),
    };
    for arg in assignments {
        let (key, value) = parse_assignment(arg)?;
        if fields.contains_key(&key) {
            return Err(AssignError::Duplicate(key));
        }
        fields.insert(key, value);
    }
    if fields.is_empty() {
        return Err(AssignError::Empty);
    }
    Ok(Patch(fields))
}

/// Checks the patch against the state types, as the trajectory will; returns the known fields it sets.
pub fn check(host: HostId, patch: &Patch) -> Result<Vec<&'static str>, PatchError> {
    AgvState::new(host).apply(&patch.0)
}

/// Checks a room patch as the trajectory will (`wind`, `visitors` typed; others kept).
pub fn check_room(patch: &Patch) -> Result<(), PatchError> {
    RoomState::default().apply(&patch.0).map(|_| ())
}

/// Whether the published `room` shows every value of `patch` (after the same typed conversion; a
/// field sent as `null` must be absent).
pub fn room_echoed(room: &RoomState, patch: &Patch) -> bool {
    let mut expected = RoomState::default();
    if expected.apply(&patch.0).is_err() {
        return false;
    }
    let (expected, published) = (expected.to_json(), room.to_json());
    patch
        .0
        .keys()
        .all(|key| expected.get(key) == published.get(key))
}

/// Whether `state` shows every value of `patch` (compared after the same typed conversion, so `12`
/// sent for a number matches the published `12.0`).
pub fn echoed(state: &AgvState, patch: &Patch) -> bool {
    let mut expected = AgvState::new(state.host);
    if expected.apply(&patch.0).is_err() {
        return false;
    }
    let (expected, published) = (expected.to_json(), state.to_json());
    patch
        .0
        .keys()
        .all(|key| expected.get(key) == published.get(key))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn room_patches_are_checked_and_echoed() {
        let wind = Patch::new().with_json(
            "wind",
            json!({"speed_m_s": 3.0, "direction_deg": 90.0, "acceleration_m_s2": 0.0, "at": "2014-06-01 10:00:00"}),
        );
        assert!(check_room(&wind).is_ok());
        assert!(check_room(&Patch::new().with_json("wind", json!({"speed_m_s": 99.0}))).is_err());
        let mut room = RoomState::default();
        assert!(!room_echoed(&room, &wind));
        room.apply(&wind.0).expect("valid");
        assert!(room_echoed(&room, &wind));
        let clear = Patch::new().with_json("wind", json!(null));
        assert!(!room_echoed(&room, &clear));
        room.apply(&clear.0).expect("valid");
        assert!(room_echoed(&room, &clear));
    }

    #[test]
    fn values_are_json_or_plain_strings() {
        assert_eq!(
            parse_assignment("stop=true"),
            Ok(("stop".into(), json!(true)))
        );
        assert_eq!(parse_assignment("x=12.5"), Ok(("x".into(), json!(12.5))));
        assert_eq!(
            parse_assignment("destination=[12,9]"),
            Ok(("destination".into(), json!([12, 9])))
        );
        assert_eq!(
            parse_assignment("status=\"a b\""),
            Ok(("status".into(), json!("a b")))
        );
        assert_eq!(
            parse_assignment("status=Running"),
            Ok(("status".into(), json!("Running")))
        );
        assert_eq!(
            parse_assignment("errors="),
            Ok(("errors".into(), json!("")))
        );
        assert_eq!(
            parse_assignment("note=a=b"),
            Ok(("note".into(), json!("a=b")))
        );
        assert!(matches!(
            parse_assignment("stop"),
            Err(AssignError::NotAssignment(_))
        ));
        assert!(matches!(
            parse_assignment("=1"),
            Err(AssignError::NotAssignment(_))
        ));
    }

    #[test]
    fn patches_from_arguments_and_json() {
        let patch =
            build_patch(&["stop=true".into()], Some(r#"{"destination": [12, 9]}"#)).expect("valid");
        assert_eq!(
            Value::Object(patch.0.clone()),
            json!({"stop": true, "destination": [12, 9]})
        );
        let mut set = check(3, &patch).expect("valid types");
        set.sort_unstable();
        assert_eq!(set, vec!["destination", "stop"]);
        assert!(matches!(build_patch(&[], None), Err(AssignError::Empty)));
        assert!(matches!(
            build_patch(&[], Some("[1]")),
            Err(AssignError::NotObject(_))
        ));
        assert!(matches!(
            build_patch(&[], Some("{")),
            Err(AssignError::NotObject(_))
        ));
        assert!(matches!(
            build_patch(&["x=1".into(), "x=2".into()], None),
            Err(AssignError::Duplicate(_))
        ));
    }

    #[test]
    fn wrong_types_name_the_field_and_the_type() {
        let patch = build_patch(&["stop=yes".into()], None).expect("parses");
        let err = check(3, &patch).expect_err("stop is a boolean");
        assert_eq!(
            err.to_string(),
            "field `stop` must be a boolean, got \"yes\""
        );
        let patch = build_patch(&["destination=[1,2,3]".into()], None).expect("parses");
        assert!(check(3, &patch).is_err());
        let patch = build_patch(&["gm=[0,2,0]".into()], None).expect("parses");
        assert!(matches!(
            check(3, &patch),
            Err(PatchError::OutOfRange { .. })
        ));
        // Unknown fields go through verbatim (modules may add their own).
        assert_eq!(
            check(
                3,
                &build_patch(&["my_field=1".into()], None).expect("parses")
            ),
            Ok(vec![])
        );
    }

    #[test]
    fn echo_compares_typed_values() {
        let patch = build_patch(
            &["x=12".into(), "stop=true".into(), "extra=[1]".into()],
            None,
        )
        .expect("ok");
        let mut state = AgvState::new(3);
        assert!(!echoed(&state, &patch));
        state.apply(&patch.0).expect("valid");
        assert!(echoed(&state, &patch));
    }

    proptest::proptest! {
        #[test]
        fn arbitrary_arguments_never_panic(arg in "\\PC{0,40}") {
            if let Ok(patch) = build_patch(&[arg], None) {
                let _ = check(3, &patch);
            }
        }
    }
}
