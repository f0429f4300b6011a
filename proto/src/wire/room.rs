//! The room: state shared by every host of a site rather than owned by one (the wind outside, the
//! visitors the ceiling cameras track, what the *offroad* planner makes of them).
//!
//! On the wire it extends the two frames of [`crate::wire`] without changing them for hosts:
//! - pushed: `["room", {patch}]` — fields merged into the room (shallow update, all or nothing);
//! - published: a `"room": {...}` entry beside the hosts, present once any room field was pushed.
//!
//! Known fields ([`Wind`], [`Visitors`]) are checked; others (the planner's `offroad` view) are kept
//! and republished verbatim, as unknown host fields are.

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use super::values::{preview, PatchError, Timestamp, WireValue};

/// The key of the room, in place of a host id, in both frames.
pub const ROOM_KEY: &str = "room";

/// Fastest wind accepted, m/s (above the strongest gust ever measured on land).
pub const MAX_WIND_M_S: f64 = 75.0;

/// One reading of the weather station (vane and anemometer), as the `wind` service pushes it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wind {
    /// Wind speed, m/s, in [0, 75].
    pub speed_m_s: f64,
    /// Where the wind comes from, degrees clockwise from north, in [0, 360].
    pub direction_deg: f64,
    /// Change of speed per second from the previous reading, m/s² (0 for the first).
    pub acceleration_m_s2: f64,
    /// When the reading was taken, on the sender's clock.
    pub at: Timestamp,
}

/// One visitor tracked by the ceiling cameras.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VisitorPoint {
    /// Tracker id, stable while the visitor stays tracked.
    pub id: u32,
    /// Metres, site frame.
    pub x: f64,
    /// Metres, site frame.
    pub y: f64,
}

/// Every visitor tracked at one instant (an empty list: nobody in the room).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Visitors {
    /// When the cameras saw them, on the sender's clock; a reader that sees it unchanged for a few
    /// seconds forgets the visitors (the tracker is gone).
    pub at: Timestamp,
    /// The tracked points.
    pub points: Vec<VisitorPoint>,
}

impl Serialize for Timestamp {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(&self.to_string())
    }
}

impl<'de> Deserialize<'de> for Timestamp {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        Timestamp::parse(&text).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "`{text}` is not a timestamp \"%Y-%m-%d %H:%M:%S.%f\""
            ))
        })
    }
}

impl Wind {
    fn check(&self) -> Result<(), String> {
        if !(0.0..=MAX_WIND_M_S).contains(&self.speed_m_s) {
            return Err(format!(
                "speed_m_s must lie in [0, {MAX_WIND_M_S}], got {}",
                self.speed_m_s
            ));
        }
        if !(0.0..=360.0).contains(&self.direction_deg) {
            return Err(format!(
                "direction_deg must lie in [0, 360], got {}",
                self.direction_deg
            ));
        }
        if !self.acceleration_m_s2.is_finite() {
            return Err("acceleration_m_s2 must be a finite number".to_owned());
        }
        Ok(())
    }
}

impl Visitors {
    fn check(&self) -> Result<(), String> {
        for point in &self.points {
            if !(point.x.is_finite() && point.y.is_finite()) {
                return Err(format!("visitor {} has a non-finite position", point.id));
            }
        }
        Ok(())
    }
}

/// Reads a typed room field with serde and its own range check, naming the field on error.
fn typed<T: for<'de> Deserialize<'de>>(
    field: &str,
    value: &Value,
    expected: &'static str,
    check: impl Fn(&T) -> Result<(), String>,
) -> Result<T, PatchError> {
    let typed: T = serde_json::from_value(value.clone()).map_err(|error| PatchError::Room {
        field: field.to_owned(),
        reason: format!("must be {expected}: {error}"),
        got: preview(value),
    })?;
    check(&typed).map_err(|reason| PatchError::Room {
        field: field.to_owned(),
        reason,
        got: preview(value),
    })?;
    Ok(typed)
}

/// What [`Wind`] must look like, for error messages.
const WIND_EXPECTED: &str = "{\"speed_m_s\", \"direction_deg\", \"acceleration_m_s2\", \"at\"}";
/// What [`Visitors`] must look like, for error messages.
const VISITORS_EXPECTED: &str = "{\"at\", \"points\": [{\"id\", \"x\", \"y\"}]}";

/// The room's state as the trajectory keeps and publishes it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RoomState {
    /// The latest wind reading, if a `wind` service runs.
    pub wind: Option<Wind>,
    /// The latest visitors, if a tracker (or the simulator) runs.
    pub visitors: Option<Visitors>,
    /// Other room fields (the planner's `offroad` view), kept verbatim.
    pub extra: Map<String, Value>,
}

impl RoomState {
    /// True when nothing was ever pushed to the room (its entry is then left out of the frame).
    pub fn is_empty(&self) -> bool {
        self.wind.is_none() && self.visitors.is_none() && self.extra.is_empty()
    }

    /// Merges a room patch (shallow update). All or nothing: a malformed known field changes
    /// nothing and is reported. `null` clears a field. Returns the names of the fields carried.
    pub fn apply(&mut self, patch: &Map<String, Value>) -> Result<Vec<String>, PatchError> {
        let mut wind = self.wind;
        let mut visitors = self.visitors.clone();
        let mut extra = self.extra.clone();
        for (key, value) in patch {
            match (key.as_str(), value) {
                ("wind", Value::Null) => wind = None,
                ("wind", value) => wind = Some(typed(key, value, WIND_EXPECTED, Wind::check)?),
                ("visitors", Value::Null) => visitors = None,
                ("visitors", value) => {
                    visitors = Some(typed(key, value, VISITORS_EXPECTED, Visitors::check)?)
                }
                (_, Value::Null) => {
                    extra.remove(key);
                }
                (_, value) => {
                    extra.insert(key.clone(), value.clone());
                }
            }
        }
        (self.wind, self.visitors, self.extra) = (wind, visitors, extra);
        Ok(patch.keys().cloned().collect())
    }

    /// [`RoomState::apply`] within the room's size caps: a patch that would take the room's free
    /// fields past `limits` is refused whole.
    pub fn apply_limited(
        &mut self,
        patch: &Map<String, Value>,
        limits: &super::limits::ExtraLimits,
    ) -> Result<Vec<String>, PatchError> {
        let touches_extra = patch.keys().any(|k| k != "wind" && k != "visitors");
        if touches_extra {
            let mut after = self.extra.clone();
            for (key, value) in patch {
                match (key.as_str(), value) {
                    ("wind" | "visitors", _) => {}
                    (_, Value::Null) => {
                        after.remove(key);
                    }
                    (_, value) => {
                        after.insert(key.clone(), value.clone());
                    }
                }
            }
            super::limits::check_extra(&after, limits, "the room")?;
        }
        self.apply(patch)
    }

    /// The room as published.
    pub fn to_json(&self) -> Map<String, Value> {
        let mut out = self.extra.clone();
        if let Some(wind) = &self.wind {
            out.insert(
                "wind".to_owned(),
                serde_json::to_value(wind).unwrap_or_default(),
            );
        }
        if let Some(visitors) = &self.visitors {
            out.insert(
                "visitors".to_owned(),
                serde_json::to_value(visitors).unwrap_or_default(),
            );
        }
        out
    }

    /// Reads a published room.
    pub fn from_json(object: &Map<String, Value>) -> Result<RoomState, PatchError> {
        let mut room = RoomState::default();
        room.apply(object)?;
        Ok(room)
    }

    /// JSON Schema of the room object.
    pub fn schema() -> Value {
        let timestamp = Timestamp::schema();
        serde_json::json!({
            "description": "State shared by the whole site: pushed as [\"room\", {patch}], published under \"room\". Unknown fields are kept; null clears a field.",
            "type": "object",
            "properties": {
                "wind": {
                    "description": "The latest weather-station reading (written by `wind`).",
                    "type": "object",
                    "properties": {
                        "speed_m_s": {"type": "number", "minimum": 0, "maximum": MAX_WIND_M_S, "description": "Wind speed, m/s."},
                        "direction_deg": {"type": "number", "minimum": 0, "maximum": 360, "description": "Where the wind comes from, degrees clockwise from north."},
                        "acceleration_m_s2": {"type": "number", "description": "Change of speed per second since the previous reading."},
                        "at": timestamp.clone()
                    },
                    "required": ["speed_m_s", "direction_deg", "acceleration_m_s2", "at"],
                    "additionalProperties": false
                },
                "visitors": {
                    "description": "Visitors tracked by the ceiling cameras (or the simulator).",
                    "type": "object",
                    "properties": {
                        "at": timestamp,
                        "points": {
                            "type": "array",
                            "items": {
                                "type": "object",
                                "properties": {
                                    "id": {"type": "integer", "minimum": 0},
                                    "x": {"type": "number"},
                                    "y": {"type": "number"}
                                },
                                "required": ["id", "x", "y"],
                                "additionalProperties": false
                            }
                        }
                    },
                    "required": ["at", "points"],
                    "additionalProperties": false
                },
                "offroad": {
                    "description": "What the offroad planner publishes: the piano outline, per-piano potentials and a heat map of the field (see services/planners/offroad-service/README.md).",
                    "type": "object"
                }
            },
            "additionalProperties": true
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn object(value: Value) -> Map<String, Value> {
        value.as_object().cloned().expect("object literal")
    }

    #[test]
    fn wind_and_visitors_are_checked_all_or_nothing() {
        let mut room = RoomState::default();
        assert!(room.is_empty());
        room.apply(&object(json!({
            "wind": {"speed_m_s": 3.5, "direction_deg": 271.0, "acceleration_m_s2": 0.0, "at": "2014-06-01 10:00:00.000000"},
            "visitors": {"at": "2014-06-01 10:00:00.500000", "points": [{"id": 4, "x": 1.0, "y": 2.5}]},
            "offroad": {"anything": [1, 2]}
        })))
        .expect("valid room patch");
        assert_eq!(room.wind.expect("wind").speed_m_s, 3.5);
        assert_eq!(room.visitors.as_ref().expect("visitors").points[0].id, 4);
        let before = room.clone();
        for bad in [
            json!({"wind": {"speed_m_s": -1.0, "direction_deg": 0.0, "acceleration_m_s2": 0.0, "at": "2014-06-01 10:00:00"}}),
            json!({"wind": {"speed_m_s": 1.0, "direction_deg": 400.0, "acceleration_m_s2": 0.0, "at": "2014-06-01 10:00:00"}}),
            json!({"wind": {"speed_m_s": "fast"}}),
            json!({"wind": 3}),
            json!({"visitors": {"at": "yesterday", "points": []}}),
            json!({"visitors": {"at": "2014-06-01 10:00:00", "points": [{"id": -1, "x": 0, "y": 0}]}}),
            json!({"offroad": 1, "wind": {"speed_m_s": 1.0, "direction_deg": 0.0, "acceleration_m_s2": 0.0, "at": "2014-06-01 10:00:00", "gust": 1}}),
        ] {
            let error = room.apply(&object(bad.clone())).expect_err("refused");
            assert!(error.to_string().contains("room field"), "{bad}: {error}");
            assert_eq!(room, before, "{bad} changed the room");
        }
        room.apply(&object(json!({"offroad": null, "wind": null})))
            .expect("null clears");
        assert!(room.wind.is_none());
        assert!(!room.extra.contains_key("offroad"));
        assert_eq!(
            RoomState::from_json(&room.to_json()).expect("own output"),
            room
        );
    }
}
