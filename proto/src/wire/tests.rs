//! Unit tests of the wire contract (values, state, frames, schema).

use super::*;
use serde_json::json;
use serde_json::{Map, Value};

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
fn timestamps_read_and_write_as_chrono_does() {
    use chrono::NaiveDateTime;
    let chrono_parse = |text: &str| {
        NaiveDateTime::parse_from_str(text.trim(), "%Y-%m-%d %H:%M:%S%.f")
            .ok()
            .map(Timestamp)
    };
    let texts = [
        "2015-05-05 10:30:00.250000",
        "1970-01-01 00:00:00",
        "2016-02-29 23:59:59.999999",
        " 2015-05-05 10:30:00.000001 ",
        "2015-05-05 10:30:00.25",
        "2015-05-05 10:30:00.123456789",
        "2015-02-30 10:30:00.000000",
        "2015-05-05 24:00:00.000000",
        "2015-05-05 10:60:00",
        "2015-05-05T10:30:00.000000",
        "2015-05-05 10:30:00.00000x",
        "+2015-05-05 10:30:00",
        "0000-01-01 00:00:00",
        "",
    ];
    for text in texts {
        assert_eq!(Timestamp::parse(text), chrono_parse(text), "{text:?}");
    }
    for seconds in [
        0_i64,
        1_431_000_000,
        1_431_000_000_123,
        -62_135_596_800,
        253_402_300_799,
    ] {
        for micros in [0_u32, 1, 250_000, 999_999] {
            let Some(t) = chrono::DateTime::from_timestamp(seconds, micros * 1000) else {
                continue;
            };
            let t = Timestamp(t.naive_utc());
            assert_eq!(t.to_string(), t.0.format(TIMESTAMP_FORMAT).to_string());
            assert_eq!(Timestamp::parse(&t.to_string()), Some(t));
        }
    }
}

#[test]
fn a_batch_frame_gives_its_patches_in_order_and_a_bad_pair_refuses_it_whole() {
    let a = Patch::new().vm([0.5, 0.4, 0.3]);
    let b = Patch::new().with_field("wind", 3.0);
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
    let patch = Patch::new().x(1.5).stop(true);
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
        let patch = Patch::new().x(x).a(a).v(v);
        state.apply(&patch.0).expect("valid");
        let back = AgvState::from_json(3, &state.to_json()).expect("own output parses");
        proptest::prop_assert_eq!(back, state);
    }
}

#[test]
fn goal_state_codes_round_trip_and_anything_else_is_refused() {
    for state in GoalState::ALL {
        assert_eq!(GoalState::from_code(state.code()), Some(state));
        assert_eq!(GoalState::from_wire(&state.to_wire()), Some(state));
    }
    let codes: Vec<i64> = GoalState::ALL.iter().map(|s| s.code()).collect();
    assert_eq!(codes, [-1, 0, 1, 2, 3, 4]);
    assert_eq!(AgvState::new(2).state, GoalState::NoGoal);
    let mut state = AgvState::new(2);
    let err = state
        .apply(&object(json!({"state": 7, "x": 1.0})))
        .expect_err("7 is no goal state");
    assert!(
        matches!(&err, PatchError::WrongType { field, .. } if field == "state"),
        "{err}"
    );
    assert_eq!(state.x, 0.0, "refused whole");
    state.apply(&object(json!({"state": 3}))).expect("operator");
    assert_eq!(state.state, GoalState::Operator);
    let schema = json_schema();
    let cases = schema["$defs"]["state"]["properties"]["state"]["oneOf"]
        .as_array()
        .expect("every value documented")
        .len();
    assert_eq!(cases, GoalState::ALL.len());
}

#[test]
fn typed_setters_write_the_field_under_its_wire_name_with_its_wire_form() {
    let typed = Patch::new()
        .stop(true)
        .x(1.5)
        .vm([1.0, 2.0, 3.0])
        .status("Running")
        .state(GoalState::Sun)
        .orders_at(Timestamp::EPOCH)
        .shocks(4);
    let by_name = Patch::new()
        .with_field("stop", true)
        .with_field("x", 1.5)
        .with_field("vm", [1.0, 2.0, 3.0])
        .with_field("status", "Running".to_owned())
        .with_field("state", 1i64)
        .with_field("orders_at", Timestamp::EPOCH)
        .with_field("shocks", 4i64);
    assert_eq!(typed, by_name);
    let mut state = AgvState::new(2);
    state.apply(&typed.0).expect("typed patches are valid");
    assert_eq!(state.state, GoalState::Sun);
    assert_eq!(state.shocks, Some(4));
}

/// A field as a simulator or a hostile in-process caller could type it: in and out of range,
/// non-finite, a string past the cap.
fn any_field() -> impl proptest::strategy::Strategy<Value = Field> {
    use proptest::prelude::*;
    let number = prop_oneof![
        -3.0f64..3.0,
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(1.0),
        Just(-1.0)
    ];
    let triple = proptest::array::uniform3(number.clone());
    prop_oneof![
        number.clone().prop_map(Field::x),
        number.clone().prop_map(Field::v),
        number.clone().prop_map(Field::w),
        number.prop_map(Field::a),
        triple.clone().prop_map(Field::vm),
        triple.clone().prop_map(Field::gm),
        triple.prop_map(Field::tc),
        proptest::array::uniform3(-5i64..5).prop_map(Field::nt),
        proptest::array::uniform3(any::<bool>()).prop_map(Field::reversed),
        any::<bool>().prop_map(Field::stop),
        (0usize..2).prop_map(|long| Field::status("é".repeat(if long == 1 {
            limits::STRING_BYTES
        } else {
            3
        }))),
        (0i64..2_000_000_000).prop_map(|s| Field::last_seen_agv(Timestamp(
            chrono::DateTime::from_timestamp(s, 0)
                .expect("in range")
                .naive_utc()
        ))),
    ]
}

proptest::proptest! {
    #[test]
    fn typed_fields_merge_as_their_json_does(
        drawn in proptest::collection::vec(any_field(), 0..12),
    ) {
        // Each field once (a JSON object has each key once), the last drawn.
        let mut fields: Vec<Field> = Vec::new();
        for field in drawn.into_iter().rev() {
            if !fields.iter().any(|f| f.name() == field.name()) {
                fields.push(field);
            }
        }
        let start = AgvState::new(2);
        let mut typed = start.clone();
        let mut json = start.clone();
        let by_fields = typed.apply_fields(&fields, &limits::ExtraLimits::HOST);
        let by_json = json.apply_limited(&Patch::from(fields.as_slice()).0, &limits::ExtraLimits::HOST);
        proptest::prop_assert_eq!(by_fields.is_ok(), by_json.is_ok(), "{:?} / {:?}", by_fields, by_json);
        proptest::prop_assert_eq!(&typed, &json);
        if by_fields.is_err() {
            proptest::prop_assert_eq!(&typed, &start);
        }
        if let (Ok(mut a), Ok(mut b)) = (by_fields, by_json) {
            a.sort_unstable();
            a.dedup();
            b.sort_unstable();
            proptest::prop_assert_eq!(a, b);
        }
    }
}

#[test]
fn a_refused_typed_field_is_named() {
    let mut state = AgvState::new(2);
    let error = state
        .apply_fields(&[Field::x(1.0), Field::v(1.5)], &limits::ExtraLimits::HOST)
        .expect_err("v is out of [0, 1]");
    assert!(error.to_string().contains('v'), "{error}");
    assert_eq!(state.x, 0.0, "nothing merged");
    let error = state
        .apply_fields(
            &[Field::vm([1.0, f64::NAN, 0.0])],
            &limits::ExtraLimits::HOST,
        )
        .expect_err("NaN");
    assert!(error.to_string().contains("vm"), "{error}");
}
