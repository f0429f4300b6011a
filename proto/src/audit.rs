//! The trajectory's audit of inputs: one JSON message per pushed frame, accepted or refused, with who
//! sent it.
//!
//! The trajectory publishes these on its audit PUB socket (default port 1339), apart from the state
//! frames on 1338 so the original subscribers see exactly what they always saw. The recorder keeps them
//! in the `patches` channel of its MCAP files; `tap --stats` counts them per field, sender and reason.
//!
//! This module only says what an audit message is (and its JSON Schema, kept in
//! `proto/schema/audit.schema.json`); it owns no socket and reads no clock: the time is passed in.

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// Longest excerpt kept of a frame that is not JSON, bytes (the rest is cut at a character boundary).
pub const RAW_EXCERPT_MAX: usize = 1024;

/// What the trajectory did with a pushed frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// Merged into the state.
    Accepted,
    /// Refused whole (bad shape, bad field, unknown host, not allowed for the sender's key).
    Refused,
}

/// One audited input frame, as published on the audit socket.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AuditRecord {
    /// Merged or refused.
    pub verdict: Verdict,
    /// When the trajectory handled it: seconds since the Unix epoch (wall clock of the trajectory).
    pub at: f64,
    /// The sender's IP address as libzmq saw it; `null` when libzmq did not say.
    pub peer: Option<String>,
    /// The name of the sender's key on an authenticated bus; `null` on a plaintext bus.
    pub client: Option<String>,
    /// The pushed frame, parsed (`[host, {patch}]` or `["room", {patch}]` when well formed, any JSON
    /// otherwise); `null` when it was not JSON at all (see `raw`).
    pub frame: Option<Value>,
    /// When the frame was not JSON: its first bytes as lossy UTF-8 (at most [`RAW_EXCERPT_MAX`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub raw: Option<String>,
    /// Refused only: a short stable key of the reason (`patch:3:vt`, `unknown-host:9`,
    /// `unauthorised:viewer`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kind: Option<String>,
    /// Refused only: the reason in words, as the trajectory logs it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// Accepted only: a safety change (`stop`, `is_up`) that the trajectory published at once.
    #[serde(default)]
    pub urgent: bool,
}

/// Who sent a frame, as the bus reported it.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Sender {
    /// IP address of the peer.
    pub peer: Option<String>,
    /// Name of its key (authenticated bus).
    pub client: Option<String>,
}

impl AuditRecord {
    /// The record of a merged frame.
    pub fn accepted(frame: &[u8], at: f64, sender: &Sender, urgent: bool) -> AuditRecord {
        let (frame, raw) = parse_frame(frame);
        AuditRecord {
            verdict: Verdict::Accepted,
            at,
            peer: sender.peer.clone(),
            client: sender.client.clone(),
            frame,
            raw,
            kind: None,
            reason: None,
            urgent,
        }
    }

    /// The record of a refused frame, with the reason's stable `kind` and its text.
    pub fn refused(
        frame: &[u8],
        at: f64,
        sender: &Sender,
        kind: String,
        reason: String,
    ) -> AuditRecord {
        let (frame, raw) = parse_frame(frame);
        AuditRecord {
            verdict: Verdict::Refused,
            at,
            peer: sender.peer.clone(),
            client: sender.client.clone(),
            frame,
            raw,
            kind: Some(kind),
            reason: Some(reason),
            urgent: false,
        }
    }

    /// The message of a merged frame, encoded without parsing the frame again: its bytes are spliced
    /// in as they came. Only for a frame the trajectory decoded as JSON (every merged frame is);
    /// decodes to the same record as [`AuditRecord::accepted`].
    pub fn encode_accepted(frame: &[u8], at: f64, sender: &Sender, urgent: bool) -> Vec<u8> {
        let text = |value: &Option<String>| {
            // A string or null always serialises.
            serde_json::to_string(value).expect("a string serialises")
        };
        let at = serde_json::Number::from_f64(at).map_or_else(|| "0".to_owned(), |n| n.to_string());
        let mut out = Vec::with_capacity(frame.len() + 128);
        out.extend_from_slice(b"{\"verdict\":\"accepted\",\"at\":");
        out.extend_from_slice(at.as_bytes());
        out.extend_from_slice(b",\"peer\":");
        out.extend_from_slice(text(&sender.peer).as_bytes());
        out.extend_from_slice(b",\"client\":");
        out.extend_from_slice(text(&sender.client).as_bytes());
        out.extend_from_slice(b",\"frame\":");
        out.extend_from_slice(frame);
        out.extend_from_slice(if urgent {
            b",\"urgent\":true}"
        } else {
            b",\"urgent\":false}"
        });
        out
    }

    /// The JSON message published on the audit socket.
    pub fn encode(&self) -> Vec<u8> {
        // Serialising a struct of strings, numbers and JSON values cannot fail (no map with non-string
        // keys, no failing Serialize impl).
        serde_json::to_vec(self).expect("an audit record always serialises")
    }

    /// Reads an audit message.
    pub fn decode(bytes: &[u8]) -> Result<AuditRecord, serde_json::Error> {
        serde_json::from_slice(bytes)
    }

    /// What the frame addressed: the host id as text, `room`, or `None` when it had no such shape.
    pub fn target(&self) -> Option<String> {
        match self.frame.as_ref()?.as_array()?.first()? {
            Value::Number(n) => Some(n.to_string()),
            Value::String(s) => Some(s.clone()),
            _ => None,
        }
    }

    /// The fields the frame's patch named (empty when it had no `{patch}` object).
    pub fn fields(&self) -> Vec<&str> {
        self.frame
            .as_ref()
            .and_then(|f| f.as_array())
            .and_then(|a| a.get(1))
            .and_then(|p| p.as_object())
            .map(|p| p.keys().map(String::as_str).collect())
            .unwrap_or_default()
    }

    /// Who sent it: the key's name when known, else the peer address, else `unknown`.
    pub fn sender(&self) -> &str {
        self.client
            .as_deref()
            .or(self.peer.as_deref())
            .unwrap_or("unknown")
    }
}

fn parse_frame(bytes: &[u8]) -> (Option<Value>, Option<String>) {
    match serde_json::from_slice::<Value>(bytes) {
        Ok(value) => (Some(value), None),
        Err(_) => {
            let text = String::from_utf8_lossy(bytes);
            let mut end = text.len().min(RAW_EXCERPT_MAX);
            while !text.is_char_boundary(end) {
                end -= 1;
            }
            (None, Some(text[..end].to_owned()))
        }
    }
}

/// The JSON Schema (draft 2020-12) of an audit message. Kept in `proto/schema/audit.schema.json`.
pub fn json_schema() -> Value {
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "audit.schema.json",
        "title": "transhumus audit of inputs",
        "description": "One frame published on the trajectory's audit PUB socket (default port 1339): a pushed frame it merged or refused, with its sender.",
        "type": "object",
        "properties": {
            "verdict": {"enum": ["accepted", "refused"], "description": "Merged into the state, or refused whole."},
            "at": {"type": "number", "description": "When the trajectory handled it, seconds since the Unix epoch (its wall clock)."},
            "peer": {"type": ["string", "null"], "description": "The sender's IP address as libzmq saw it."},
            "client": {"type": ["string", "null"], "description": "The name of the sender's key on an authenticated bus; null on a plaintext bus."},
            "frame": {"description": "The pushed frame parsed as JSON ([host, {patch}] or [\"room\", {patch}] when well formed; any JSON when refused); null when it was not JSON."},
            "raw": {"type": "string", "maxLength": RAW_EXCERPT_MAX, "description": "A frame that was not JSON: its first bytes as lossy UTF-8."},
            "kind": {"type": "string", "description": "Refused only: stable key of the reason (patch:3:vt, unknown-host:9, unauthorised:viewer)."},
            "reason": {"type": "string", "description": "Refused only: the reason in words."},
            "urgent": {"type": "boolean", "description": "Accepted only: a safety change (stop, is_up) published at once."}
        },
        "required": ["verdict", "at", "peer", "client", "frame"],
        "additionalProperties": false
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepted_patch_round_trips_and_names_its_fields() {
        let sender = Sender {
            peer: Some("127.0.0.1".into()),
            client: Some("operator".into()),
        };
        let record = AuditRecord::accepted(br#"[3,{"stop":true,"v":0.5}]"#, 12.5, &sender, true);
        let back = AuditRecord::decode(&record.encode()).expect("decode");
        assert_eq!(back, record);
        assert_eq!(back.target().as_deref(), Some("3"));
        let mut fields = back.fields();
        fields.sort_unstable();
        assert_eq!(fields, ["stop", "v"]);
        assert_eq!(back.sender(), "operator");
        assert!(back.urgent);
        let text = String::from_utf8(record.encode()).expect("utf-8");
        assert!(!text.contains("\"reason\""), "{text}");
    }

    #[test]
    fn the_spliced_encoding_decodes_to_the_same_record() {
        let sender = Sender {
            peer: Some("127.0.0.1".into()),
            client: Some("a \"quoted\" name".into()),
        };
        for (frame, urgent) in [
            (&br#"[3,{"stop":true,"x":1.5e3}]"#[..], true),
            (&b" [\"room\", {\"wind\": null}]\n"[..], false),
        ] {
            let fast = AuditRecord::encode_accepted(frame, 1797588656.768_038, &sender, urgent);
            let slow = AuditRecord::accepted(frame, 1797588656.768_038, &sender, urgent);
            assert_eq!(AuditRecord::decode(&fast).expect("decode"), slow);
        }
        let plain = AuditRecord::encode_accepted(b"[2,{}]", 1.0, &Sender::default(), false);
        assert_eq!(
            AuditRecord::decode(&plain).expect("decode"),
            AuditRecord::accepted(b"[2,{}]", 1.0, &Sender::default(), false)
        );
    }

    #[test]
    fn refused_garbage_keeps_a_bounded_excerpt() {
        let mut bytes = vec![0xff_u8; 10];
        bytes.extend("é".repeat(2000).as_bytes());
        let record = AuditRecord::refused(
            &bytes,
            1.0,
            &Sender::default(),
            "frame:json".into(),
            "not json".into(),
        );
        assert_eq!(record.frame, None);
        let raw = record.raw.as_deref().expect("raw excerpt");
        assert!(raw.len() <= RAW_EXCERPT_MAX);
        assert!(raw.starts_with('\u{fffd}'));
        assert_eq!(record.target(), None);
        assert!(record.fields().is_empty());
        assert_eq!(record.sender(), "unknown");
        let back = AuditRecord::decode(&record.encode()).expect("decode");
        assert_eq!(back.kind.as_deref(), Some("frame:json"));
    }

    #[test]
    fn decode_names_what_is_wrong() {
        let err = AuditRecord::decode(
            br#"{"verdict":"maybe","at":1,"peer":null,"client":null,"frame":null}"#,
        )
        .expect_err("bad verdict");
        assert!(err.to_string().contains("maybe"), "{err}");
    }

    #[test]
    fn schema_file_is_current() {
        crate::assert_schema_file_current("audit.schema.json", &json_schema());
        // Every field of the record is described, and nothing else is allowed.
        let record = AuditRecord::refused(b"x", 0.0, &Sender::default(), "k".into(), "r".into());
        let value: Value = serde_json::from_slice(&record.encode()).expect("json");
        for key in value.as_object().expect("object").keys() {
            assert!(json_schema()["properties"].get(key).is_some(), "{key}");
        }
    }
}
