//! The `plan_request` field: what a module asks the planner for.
//!
//! ```json
//! {"plan_request": {"id": 7, "points": [[0, 0], [0.05, 0], ...], "resolution": 0.05,
//!                   "start": [1.0, 1.0, 0.0], "pillar_radii": [0.3], "robot": {...}}}
//! ```
//! The map is either inline `points` (obstacle points, metres) or `points_file` / `image_file` (+
//! `scale`) naming a file on the service's machine. `id` is chosen by the requester; a new id is a new
//! request.

use serde::Deserialize;
use serde_json::Value;
use transhumus_lemon::geom::{Point, Pose};
use transhumus_lemon::robot::RobotConfig;
use transhumus_lemon::{input, MapSource, PlanRequest};

/// Why a request cannot be planned.
#[derive(Debug, thiserror::Error)]
pub enum RequestError {
    /// The JSON does not have the documented shape (unknown field, wrong type).
    #[error("malformed plan_request: {0}")]
    Malformed(#[from] serde_json::Error),
    /// No map, or two maps.
    #[error("plan_request needs exactly one of `points`, `points_file`, `image_file`")]
    Map,
    /// A number is NaN, infinite or out of range.
    #[error("plan_request field `{0}` must be a finite positive number")]
    BadNumber(&'static str),
    /// An image without its scale.
    #[error("plan_request with `image_file` needs `scale` (metres per pixel)")]
    MissingScale,
    /// A map file could not be read or decoded.
    #[error("plan_request map: {0}")]
    File(String),
}

/// The raw message, as pushed.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    id: i64,
    #[serde(default)]
    points: Option<Vec<[f64; 2]>>,
    #[serde(default)]
    points_file: Option<String>,
    #[serde(default)]
    image_file: Option<String>,
    #[serde(default)]
    scale: Option<f64>,
    #[serde(default)]
    resolution: Option<f64>,
    #[serde(default)]
    start: Option<[f64; 3]>,
    #[serde(default)]
    pillar_radii: Vec<f64>,
    #[serde(default)]
    robot: Option<RobotConfig>,
    #[serde(default)]
    single_direction: bool,
}

/// A checked request, ready for the planner.
#[derive(Debug, Clone)]
pub struct Request {
    /// The requester's id, echoed in the answer.
    pub id: i64,
    /// The map.
    pub map: MapSource,
    /// Planner options.
    pub plan: PlanRequest,
}

/// Default grid resolution for point maps, metres per pixel.
pub const DEFAULT_RESOLUTION: f64 = 0.05;

/// The id of a request without parsing the rest (to tell a new request from the one already answered).
pub fn request_id(value: &Value) -> Option<i64> {
    value.get("id").and_then(Value::as_i64)
}

fn positive(value: f64, field: &'static str) -> Result<f64, RequestError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(RequestError::BadNumber(field))
    }
}

/// Parses and checks a request; files named by it are read here (the only I/O of this module).
pub fn parse(value: &Value) -> Result<Request, RequestError> {
    let raw: Raw = serde_json::from_value(value.clone())?;
    let maps = [
        raw.points.is_some(),
        raw.points_file.is_some(),
        raw.image_file.is_some(),
    ];
    if maps.iter().filter(|m| **m).count() != 1 {
        return Err(RequestError::Map);
    }
    let resolution = positive(raw.resolution.unwrap_or(DEFAULT_RESOLUTION), "resolution")?;
    let map = if let Some(points) = raw.points {
        if points.iter().flatten().any(|c| !c.is_finite()) {
            return Err(RequestError::BadNumber("points"));
        }
        MapSource::Points {
            points: points.into_iter().map(|[x, y]| Point::new(x, y)).collect(),
            resolution,
        }
    } else if let Some(path) = raw.points_file {
        let text = std::fs::read_to_string(&path)
            .map_err(|e| RequestError::File(format!("{path}: {e}")))?;
        let points =
            input::parse_points(&text).map_err(|e| RequestError::File(format!("{path}: {e}")))?;
        MapSource::Points { points, resolution }
    } else {
        let path = raw.image_file.unwrap_or_default();
        let scale = positive(raw.scale.ok_or(RequestError::MissingScale)?, "scale")?;
        let bytes = std::fs::read(&path).map_err(|e| RequestError::File(format!("{path}: {e}")))?;
        let rows = input::decode_floor_plan(&bytes)
            .map_err(|e| RequestError::File(format!("{path}: {e}")))?;
        MapSource::Occupancy { rows, scale }
    };
    for r in &raw.pillar_radii {
        positive(*r, "pillar_radii")?;
    }
    if raw.start.is_some_and(|s| s.iter().any(|c| !c.is_finite())) {
        return Err(RequestError::BadNumber("start"));
    }
    Ok(Request {
        id: raw.id,
        map,
        plan: PlanRequest {
            robot: raw.robot.unwrap_or_default(),
            start: raw.start.map(|[x, y, t]| Pose::new(x, y, t)),
            forbidden: Vec::new(),
            pillar_radii: raw.pillar_radii,
            single_direction: raw.single_direction,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn inline_points_parse_with_defaults() {
        let r = parse(&json!({"id": 3, "points": [[0, 0], [1, 0]], "start": [0.5, 0.5, 0]}))
            .expect("ok");
        assert_eq!(r.id, 3);
        match r.map {
            MapSource::Points { points, resolution } => {
                assert_eq!(points.len(), 2);
                assert_eq!(resolution, DEFAULT_RESOLUTION);
            }
            other => panic!("{other:?}"),
        }
        assert!(r.plan.start.is_some());
    }

    #[test]
    fn malformed_requests_name_what_is_wrong() {
        let cases = [
            (json!({"points": [[0, 0]]}), "id"),
            (json!({"id": 1}), "exactly one of"),
            (
                json!({"id": 1, "points": [[0, 0]], "points_file": "x"}),
                "exactly one of",
            ),
            (json!({"id": 1, "points": [["a", 0]]}), "malformed"),
            (
                json!({"id": 1, "points": [[0, 0]], "resolution": -1}),
                "`resolution`",
            ),
            (
                json!({"id": 1, "image_file": "/nonexistent.png"}),
                "`scale`",
            ),
            (
                json!({"id": 1, "points_file": "/nonexistent.txt"}),
                "/nonexistent.txt",
            ),
            (
                json!({"id": 1, "points": [[0, 0]], "colour": "red"}),
                "colour",
            ),
            (
                json!({"id": 1, "points": [[0, 0]], "robot": {"wheels": 4}}),
                "wheels",
            ),
        ];
        for (value, needle) in cases {
            let err = parse(&value).expect_err("must fail").to_string();
            assert!(err.contains(needle), "{value}: {err}");
        }
    }

    #[test]
    fn ids_are_read_without_parsing_the_rest() {
        assert_eq!(request_id(&json!({"id": 9, "junk": true})), Some(9));
        assert_eq!(request_id(&json!({"points": []})), None);
    }
}
