//! The JSON Schema of the frames and the per-AGV state, generated from the Rust types.

use serde_json::Value;

use super::frames::MAX_BATCH;
use super::room::RoomState;
use super::state::field_schemas;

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
