//! How big the published state may grow: caps on the fields the contract does not know.
//!
//! Unknown fields are kept and republished every period so third-party modules can add their own
//! (annex 2). Unbounded, they let one push make every frame too large for every subscriber (whose
//! libzmq drops a message above its maximum size, and then never reconnects). So the trajectory
//! refuses, whole and with a reason, a patch that would take a host's or the room's unknown fields
//! past these caps; `null` deletes an unknown field. With the caps, a published frame stays well
//! under [`SUBSCRIBER_MAX_MESSAGE`] for any site of up to [`MAX_HOSTS_IN_BUDGET`] hosts.

use serde_json::{Map, Value};

use super::values::{preview, PatchError};

/// What every subscriber accepts by default, bytes (the bus's `--max-message-size`).
pub const SUBSCRIBER_MAX_MESSAGE: usize = 1 << 20;
/// Largest published frame the trajectory lets the state grow to, bytes: half of what a subscriber
/// accepts.
pub const FRAME_BUDGET: usize = 512 << 10;
/// Most unknown fields one host may carry.
pub const HOST_EXTRA_FIELDS: usize = 64;
/// Most bytes (as JSON) of one host's unknown fields.
pub const HOST_EXTRA_BYTES: usize = 24 << 10;
/// Longest string in a known field (`status`, `errors`, `restraint`), bytes.
pub const STRING_BYTES: usize = 1 << 10;
/// Most unknown fields of the room (planner views).
pub const ROOM_EXTRA_FIELDS: usize = 64;
/// Most bytes (as JSON) of the room's unknown fields: a planner's view, heat maps included.
pub const ROOM_EXTRA_BYTES: usize = 160 << 10;
/// Bytes a host's known fields take at most in a frame (45 fields of numbers, three strings capped
/// at [`STRING_BYTES`]).
pub const HOST_KNOWN_BYTES: usize = (4 << 10) + 3 * STRING_BYTES;
/// Sites with up to this many hosts fit [`FRAME_BUDGET`] with every cap reached.
pub const MAX_HOSTS_IN_BUDGET: usize =
    (FRAME_BUDGET - ROOM_EXTRA_BYTES - (16 << 10)) / (HOST_EXTRA_BYTES + HOST_KNOWN_BYTES);

/// Caps on a set of unknown fields.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExtraLimits {
    /// Most fields.
    pub max_fields: usize,
    /// Most bytes, as JSON (`"key":value,` for each field).
    pub max_bytes: usize,
    /// Longest string in a known field.
    pub max_string: usize,
}

impl ExtraLimits {
    /// The caps of one host.
    pub const HOST: ExtraLimits = ExtraLimits {
        max_fields: HOST_EXTRA_FIELDS,
        max_bytes: HOST_EXTRA_BYTES,
        max_string: STRING_BYTES,
    };
    /// The caps of the room.
    pub const ROOM: ExtraLimits = ExtraLimits {
        max_fields: ROOM_EXTRA_FIELDS,
        max_bytes: ROOM_EXTRA_BYTES,
        max_string: STRING_BYTES,
    };
}

/// Bytes one field takes in a JSON object: `"key":value,`.
pub fn field_bytes(key: &str, value: &Value) -> usize {
    // Serialising a Value into a byte count cannot fail (every key is a string).
    let mut counter = ByteCounter(0);
    let _ = serde_json::to_writer(&mut counter, value);
    key.len() + 4 + counter.0
}

/// Bytes of a whole set of unknown fields.
pub fn extra_bytes(extra: &Map<String, Value>) -> usize {
    extra.iter().map(|(k, v)| field_bytes(k, v)).sum()
}

/// Checks a set of unknown fields as it would be after a patch; `host_or_room` names it in the error.
pub fn check_extra(
    extra: &Map<String, Value>,
    limits: &ExtraLimits,
    host_or_room: &str,
) -> Result<(), PatchError> {
    if extra.len() > limits.max_fields {
        return Err(PatchError::TooLarge {
            field: "(unknown fields)".into(),
            reason: format!(
                "{host_or_room} would carry {} unknown fields, more than the {} allowed (push `null` to delete one)",
                extra.len(),
                limits.max_fields
            ),
        });
    }
    let bytes = extra_bytes(extra);
    if bytes > limits.max_bytes {
        let largest = extra
            .iter()
            .max_by_key(|(k, v)| field_bytes(k, v))
            .map(|(k, _)| k.clone())
            .unwrap_or_default();
        return Err(PatchError::TooLarge {
            field: largest,
            reason: format!(
                "{host_or_room}'s unknown fields would take {bytes} bytes, more than the {} allowed \
                 (large payloads go by file or on their own; push `null` to delete a field)",
                limits.max_bytes
            ),
        });
    }
    Ok(())
}

/// Checks a string value of a known field against [`ExtraLimits::max_string`].
pub fn check_string(field: &str, value: &Value, limits: &ExtraLimits) -> Result<(), PatchError> {
    match value {
        Value::String(text) if text.len() > limits.max_string => Err(PatchError::TooLarge {
            field: field.to_owned(),
            reason: format!(
                "a {}-byte string, longer than the {} allowed ({})",
                text.len(),
                limits.max_string,
                preview(value)
            ),
        }),
        _ => Ok(()),
    }
}

struct ByteCounter(usize);

impl std::io::Write for ByteCounter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0 += buf.len();
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn field_bytes_match_the_encoding() {
        let mut map = Map::new();
        map.insert("plan".into(), json!({"id": 1, "path": [[1.5, 2.0]]}));
        map.insert("k".into(), json!("v"));
        let encoded = serde_json::to_string(&map).expect("encode");
        // `{` + fields with a comma each + `}`, less the comma the last field does not have.
        assert_eq!(extra_bytes(&map), encoded.len() - 1);
    }

    #[test]
    fn caps_refuse_with_the_field_and_the_numbers() {
        let mut extra = Map::new();
        extra.insert("junk".into(), json!("x".repeat(HOST_EXTRA_BYTES)));
        let err = check_extra(&extra, &ExtraLimits::HOST, "host 2").expect_err("too big");
        let text = err.to_string();
        assert!(
            text.contains("`junk`") && text.contains("more than the 24576"),
            "{text}"
        );
        let many: Map<String, Value> = (0..=HOST_EXTRA_FIELDS)
            .map(|i| (format!("f{i}"), json!(1)))
            .collect();
        assert!(check_extra(&many, &ExtraLimits::HOST, "host 2")
            .expect_err("too many")
            .to_string()
            .contains("65 unknown fields"));
        assert!(check_string("status", &json!("x".repeat(2000)), &ExtraLimits::HOST).is_err());
        assert!(check_string("status", &json!("Running"), &ExtraLimits::HOST).is_ok());
    }

    // The frame budget holds a site of ten hosts at every cap, and is half of what a subscriber takes.
    const _: () = assert!(MAX_HOSTS_IN_BUDGET >= 10);
    const _: () = assert!(FRAME_BUDGET <= SUBSCRIBER_MAX_MESSAGE / 2);
}
