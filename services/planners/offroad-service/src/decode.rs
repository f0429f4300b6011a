//! Reading the published state without trusting it: a malformed host or room field is skipped
//! (and reported), never a reason to lose the rest of the frame or to crash.

use serde_json::{Map, Value};
use transhumus_proto::room::{RoomState, ROOM_KEY};
use transhumus_proto::wire::preview;
use transhumus_proto::{AgvState, HostId, Snapshot};

/// A published frame read as far as it could be, with what had to be skipped.
#[derive(Debug, Clone, Default)]
pub struct Decoded {
    /// The hosts and room fields that could be read (`wind` and `visitors` only: other room fields,
    /// such as this service's own view, are not needed and not copied).
    pub snapshot: Snapshot,
    /// One line per skipped part.
    pub problems: Vec<String>,
}

/// Decodes a published frame leniently. `Err` only when the frame is not a JSON object at all.
pub fn decode_state(bytes: &[u8]) -> Result<Decoded, String> {
    let value: Value =
        serde_json::from_slice(bytes).map_err(|e| format!("published frame is not JSON: {e}"))?;
    let Value::Object(object) = value else {
        return Err(format!(
            "published frame must be a JSON object, got {}",
            preview(&value)
        ));
    };
    let mut out = Decoded::default();
    for (key, value) in &object {
        match key.as_str() {
            "trajectory" => {
                out.snapshot.trajectory = value.as_str().unwrap_or_default().to_owned();
            }
            ROOM_KEY => read_room(value, &mut out),
            _ => {
                let Ok(host) = key.parse::<HostId>() else {
                    continue;
                };
                let Value::Object(state) = value else {
                    out.problems
                        .push(format!("host {host}: state is not an object, skipped"));
                    continue;
                };
                match AgvState::from_json(host, state) {
                    Ok(state) => {
                        out.snapshot.agvs.insert(host, state);
                    }
                    Err(e) => out.problems.push(format!("host {host}: {e}; skipped")),
                }
            }
        }
    }
    Ok(out)
}

fn read_room(value: &Value, out: &mut Decoded) {
    let Value::Object(room) = value else {
        out.problems
            .push(format!("room is not an object: {}", preview(value)));
        return;
    };
    for field in ["wind", "visitors"] {
        let Some(value) = room.get(field) else {
            continue;
        };
        let mut one = Map::new();
        one.insert(field.to_owned(), value.clone());
        let mut state = RoomState::default();
        match state.apply(&one) {
            Ok(_) => {
                if state.wind.is_some() {
                    out.snapshot.room.wind = state.wind;
                }
                if state.visitors.is_some() {
                    out.snapshot.room.visitors = state.visitors;
                }
            }
            Err(e) => out.problems.push(format!("{e}; ignored")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn good_parts_survive_bad_ones() {
        let frame = json!({
            "21": {"host": 21, "x": 3.0, "last_seen_agv": "2014-06-01 10:00:00.100000"},
            "22": {"host": 22, "x": "far"},
            "23": [1, 2],
            "notahost": 4,
            "room": {
                "wind": {"speed_m_s": 3.0, "direction_deg": 10.0, "acceleration_m_s2": 0.0, "at": "2014-06-01 10:00:00"},
                "visitors": {"at": "never", "points": []},
                "offroad": {"fields": {}}
            },
            "trajectory": "sapflow"
        });
        let decoded = decode_state(frame.to_string().as_bytes()).expect("an object");
        assert_eq!(decoded.snapshot.trajectory, "sapflow");
        assert_eq!(decoded.snapshot.agvs.len(), 1);
        assert_eq!(decoded.snapshot.agvs[&21].x, 3.0);
        assert_eq!(decoded.snapshot.room.wind.expect("wind").speed_m_s, 3.0);
        assert!(decoded.snapshot.room.visitors.is_none());
        assert!(decoded.snapshot.room.extra.is_empty());
        assert_eq!(decoded.problems.len(), 3, "{:?}", decoded.problems);
        assert!(decoded.problems.iter().any(|p| p.contains("host 22")));
        assert!(decoded.problems.iter().any(|p| p.contains("visitors")));
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        for bad in [&b"not json"[..], b"[1, 2]", b"\xff", b"", b"{\"room\": 3}"] {
            match decode_state(bad) {
                Ok(decoded) => assert!(!decoded.problems.is_empty()),
                Err(e) => assert!(e.contains("published frame"), "{e}"),
            }
        }
    }
}
