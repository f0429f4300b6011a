//! The `plan_request` field: what a module asks the planner for.
//!
//! ```json
//! {"plan_request": {"id": 7, "map": "depot.yaml", "start": [1.0, 1.0, 0.0]}}
//! {"plan_request": {"id": 8, "points": [[0, 0], [0.05, 0], ...], "resolution": 0.05}}
//! ```
//! The map is either inline `points` (obstacle points, metres; small maps only: the trajectory
//! caps what a host may carry on the bus) or `map`, the name of a file of the service's maps folder:
//! a ROS `map_server` YAML (`.yaml`/`.yml`, whose `image` is another name of the folder), a floor
//! plan image (`.png`/`.pgm`, with `scale` and optional thresholds) or a points file (anything
//! else). `id` is chosen by the requester; a new id is a new request.

use serde::Deserialize;
use serde_json::Value;
use transhumus_lemon::geom::pose;
use transhumus_lemon::geom::Point;
use transhumus_lemon::robot::RobotConfig;
use transhumus_lemon::rosmap::{MapMode, Thresholds};
use transhumus_lemon::{input, rosmap, LemonError, MapSource, PlanRequest};

use crate::maps::{MapFileError, MapsDir};

/// Why a request cannot be planned.
#[derive(Debug, thiserror::Error)]
pub enum RequestError {
    /// The JSON does not have the documented shape (unknown field, wrong type).
    #[error("malformed plan_request: {0}")]
    Malformed(#[from] serde_json::Error),
    /// No map, or two maps.
    #[error("plan_request needs exactly one of `points`, `map`")]
    Map,
    /// A path instead of a name (the fields of earlier versions).
    #[error("plan_request field `{0}` is not accepted: put the file in the service's maps folder and name it with `map`")]
    PathField(&'static str),
    /// A number is NaN, infinite or out of range.
    #[error("plan_request field `{0}` must be a finite positive number")]
    BadNumber(&'static str),
    /// An image without its scale.
    #[error("plan_request with an image `map` needs `scale` (metres per pixel)")]
    MissingScale,
    /// An unknown robot preset.
    #[error("plan_request field `preset` must be one of {presets:?}", presets = transhumus_lemon::robot::PRESETS)]
    Preset,
    /// The map file could not be read.
    #[error("plan_request map: {0}")]
    File(#[from] MapFileError),
    /// The map's grid is over the service's pixel budget.
    #[error("plan_request map has {pixels} pixels, over this service's budget of {limit}: use a coarser resolution or a smaller map")]
    TooManyPixels {
        /// Pixels of the grid.
        pixels: usize,
        /// The budget.
        limit: usize,
    },
    /// The map's content is invalid (the message names the field or line, never the content).
    #[error("plan_request map `{name}`: {source}")]
    Content {
        /// The map's name (or `points`).
        name: String,
        /// What is wrong.
        source: LemonError,
    },
}

impl RequestError {
    /// A short kind for the refusal log (one line per kind per interval).
    pub fn kind(&self) -> &'static str {
        match self {
            RequestError::Malformed(_)
            | RequestError::Map
            | RequestError::PathField(_)
            | RequestError::BadNumber(_)
            | RequestError::MissingScale
            | RequestError::Preset => "malformed plan_request",
            RequestError::File(_) => "plan_request map file refused",
            RequestError::TooManyPixels { .. } => "plan_request over the pixel budget",
            RequestError::Content { .. } => "plan_request map invalid",
        }
    }
}

/// The raw message, as pushed.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    id: i64,
    #[serde(default)]
    points: Option<Vec<[f64; 2]>>,
    #[serde(default)]
    map: Option<String>,
    #[serde(default)]
    points_file: Option<Value>,
    #[serde(default)]
    image_file: Option<Value>,
    #[serde(default)]
    scale: Option<f64>,
    #[serde(default)]
    free_thresh: Option<f64>,
    #[serde(default)]
    occupied_thresh: Option<f64>,
    #[serde(default)]
    negate: bool,
    #[serde(default)]
    resolution: Option<f64>,
    #[serde(default)]
    start: Option<[f64; 3]>,
    #[serde(default)]
    pillar_radii: Vec<f64>,
    #[serde(default)]
    robot: Option<RobotConfig>,
    #[serde(default)]
    preset: Option<String>,
    #[serde(default)]
    single_direction: bool,
    #[serde(default)]
    whole_floor: bool,
    #[serde(default)]
    time_limit_s: Option<f64>,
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
    /// The time limit asked for (s), if any; the service caps it.
    pub time_limit_s: Option<f64>,
}

/// What the service allows.
#[derive(Debug, Clone)]
pub struct Limits {
    /// The maps folder, if any.
    pub maps: Option<MapsDir>,
    /// Most pixels of a request's grid.
    pub max_pixels: usize,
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

fn within_budget(map: MapSource, limits: &Limits) -> Result<MapSource, RequestError> {
    let pixels = map.grid_pixels();
    if pixels > limits.max_pixels {
        return Err(RequestError::TooManyPixels {
            pixels,
            limit: limits.max_pixels,
        });
    }
    Ok(map)
}

/// Reads the map named `name` from the maps folder (the only I/O of this module).
fn named_map(name: &str, raw: &Raw, limits: &Limits) -> Result<MapSource, RequestError> {
    let maps = limits.maps.as_ref().ok_or(MapFileError::NoFolder)?;
    let content = |source: LemonError| RequestError::Content {
        name: name.to_string(),
        source,
    };
    let too_many = |e: LemonError| match e {
        LemonError::MapTooLarge { width, height, .. } => RequestError::TooManyPixels {
            pixels: width.saturating_mul(height),
            limit: limits.max_pixels,
        },
        other => content(other),
    };
    let lower = name.to_ascii_lowercase();
    if lower.ends_with(".yaml") || lower.ends_with(".yml") {
        let text = String::from_utf8(maps.read(name)?).map_err(|_| {
            content(LemonError::MapFile {
                field: "yaml".into(),
                reason: "is not UTF-8 text".into(),
            })
        })?;
        let mut file_error = None;
        let mut read_image = |image: &str| {
            maps.read(image).map_err(|e| {
                file_error = Some(e);
                LemonError::MapFile {
                    field: "image".into(),
                    reason: "names no readable map of the folder".into(),
                }
            })
        };
        let source = input::ros_map(&text, &mut read_image, limits.max_pixels);
        if let Some(e) = file_error {
            return Err(e.into());
        }
        return within_budget(source.map_err(too_many)?, limits);
    }
    if lower.ends_with(".png") || lower.ends_with(".pgm") {
        let scale = positive(raw.scale.ok_or(RequestError::MissingScale)?, "scale")?;
        let defaults = Thresholds::default();
        let thresholds = Thresholds {
            mode: MapMode::Trinary,
            negate: raw.negate,
            occupied: raw.occupied_thresh.unwrap_or(defaults.occupied),
            free: raw.free_thresh.unwrap_or(defaults.free),
        }
        .checked()
        .map_err(content)?;
        let rows = rosmap::decode_occupancy(&maps.read(name)?, &thresholds, limits.max_pixels)
            .map_err(too_many)?;
        return within_budget(
            MapSource::Occupancy {
                rows,
                scale,
                origin: Point::new(0.0, 0.0),
                yaw: 0.0,
            },
            limits,
        );
    }
    let text = String::from_utf8(maps.read(name)?).map_err(|_| {
        content(LemonError::BadPointLine {
            line: 0,
            reason: "the file is not UTF-8 text".into(),
        })
    })?;
    let points = input::parse_points(&text).map_err(content)?;
    let resolution = positive(raw.resolution.unwrap_or(DEFAULT_RESOLUTION), "resolution")?;
    within_budget(MapSource::Points { points, resolution }, limits)
}

/// Parses and checks a request; a named map is read from the maps folder here.
pub fn parse(value: &Value, limits: &Limits) -> Result<Request, RequestError> {
    let raw: Raw = serde_json::from_value(value.clone())?;
    if raw.points_file.is_some() {
        return Err(RequestError::PathField("points_file"));
    }
    if raw.image_file.is_some() {
        return Err(RequestError::PathField("image_file"));
    }
    if raw.points.is_some() == raw.map.is_some() {
        return Err(RequestError::Map);
    }
    let resolution = positive(raw.resolution.unwrap_or(DEFAULT_RESOLUTION), "resolution")?;
    for r in &raw.pillar_radii {
        positive(*r, "pillar_radii")?;
    }
    if raw.start.is_some_and(|s| s.iter().any(|c| !c.is_finite())) {
        return Err(RequestError::BadNumber("start"));
    }
    if let Some(t) = raw.time_limit_s {
        positive(t, "time_limit_s")?;
    }
    let robot = match (&raw.robot, &raw.preset) {
        (Some(r), _) => r.clone(),
        (None, Some(p)) => RobotConfig::preset(p).ok_or(RequestError::Preset)?,
        (None, None) => RobotConfig::default(),
    };
    let map = if let Some(points) = &raw.points {
        if points.iter().flatten().any(|c| !c.is_finite()) {
            return Err(RequestError::BadNumber("points"));
        }
        within_budget(
            MapSource::Points {
                points: points.iter().map(|[x, y]| Point::new(*x, *y)).collect(),
                resolution,
            },
            limits,
        )?
    } else {
        named_map(raw.map.as_deref().unwrap_or_default(), &raw, limits)?
    };
    Ok(Request {
        id: raw.id,
        map,
        time_limit_s: raw.time_limit_s,
        plan: PlanRequest {
            robot,
            start: raw.start.map(|[x, y, t]| pose(x, y, t)),
            forbidden: Vec::new(),
            pillar_radii: raw.pillar_radii,
            single_direction: raw.single_direction,
            whole_floor: raw.whole_floor,
            no_corner_shortcut: false,
            no_corner_poke: false,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn limits(maps: Option<&std::path::Path>) -> Limits {
        Limits {
            maps: maps.map(|d| MapsDir::new(d, 1 << 20)),
            max_pixels: 1_000_000,
        }
    }

    #[test]
    fn inline_points_parse_with_defaults() {
        let r = parse(
            &json!({"id": 3, "points": [[0, 0], [1, 0]], "start": [0.5, 0.5, 0]}),
            &limits(None),
        )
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
                json!({"id": 1, "points": [[0, 0]], "map": "x"}),
                "exactly one of",
            ),
            (json!({"id": 1, "points": [["a", 0]]}), "malformed"),
            (
                json!({"id": 1, "points": [[0, 0]], "resolution": -1}),
                "`resolution`",
            ),
            (json!({"id": 1, "map": "hall.png"}), "maps folder"),
            (
                json!({"id": 1, "points_file": "/etc/passwd"}),
                "`points_file` is not accepted",
            ),
            (
                json!({"id": 1, "image_file": "/dev/zero"}),
                "`image_file` is not accepted",
            ),
            (
                json!({"id": 1, "points": [[0, 0]], "colour": "red"}),
                "colour",
            ),
            (
                json!({"id": 1, "points": [[0, 0]], "robot": {"wheels": 4}}),
                "wheels",
            ),
            (
                json!({"id": 1, "points": [[0, 0]], "preset": "tank"}),
                "preset",
            ),
            (
                json!({"id": 1, "points": [[0, 0]], "time_limit_s": 0}),
                "time_limit_s",
            ),
            // 1 km x 1 km at 5 cm: 400 M pixels.
            (json!({"id": 1, "points": [[0, 0], [1000, 1000]]}), "budget"),
        ];
        for (value, needle) in cases {
            let err = parse(&value, &limits(None))
                .expect_err("must fail")
                .to_string();
            assert!(err.contains(needle), "{value}: {err}");
        }
    }

    #[test]
    fn named_maps_are_read_from_the_folder_only() {
        let dir = tempfile::tempdir().expect("tempdir");
        std::fs::write(dir.path().join("room.txt"), "0 0\n4 0\n4 3\n0 3\n").expect("write");
        std::fs::write(dir.path().join("secret.txt"), "password123 hunter2\n").expect("write");
        let mut pgm = b"P5\n4 3\n255\n".to_vec();
        pgm.extend([0u8; 4]);
        pgm.extend([0, 254, 205, 0, 0, 0, 0, 0]);
        std::fs::write(dir.path().join("tiny.pgm"), &pgm).expect("write");
        std::fs::write(
            dir.path().join("tiny.yaml"),
            "image: tiny.pgm\nresolution: 0.5\norigin: [-1, -2, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        )
        .expect("write");
        std::fs::write(
            dir.path().join("escape.yaml"),
            "image: ../escape.pgm\nresolution: 0.5\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        )
        .expect("write");
        let l = limits(Some(dir.path()));
        let r = parse(&json!({"id": 1, "map": "room.txt"}), &l).expect("points by name");
        assert!(matches!(r.map, MapSource::Points { ref points, .. } if points.len() == 4));
        let r = parse(&json!({"id": 2, "map": "tiny.yaml"}), &l).expect("ros map by name");
        match r.map {
            MapSource::Occupancy {
                rows,
                scale,
                origin,
                ..
            } => {
                assert_eq!(
                    (rows.len(), scale, origin),
                    (3, 0.5, Point::new(-1.0, -2.0))
                );
                // Free, unknown: only the free pixel is floor.
                assert_eq!(rows[1], vec![true, false, true, true]);
            }
            other => panic!("{other:?}"),
        }
        let e = parse(&json!({"id": 3, "map": "secret.txt"}), &l)
            .expect_err("not points")
            .to_string();
        assert!(
            e.contains("line 1") && !e.contains("password") && !e.contains("hunter"),
            "{e}"
        );
        for (name, needle) in [
            ("../etc/passwd", "file name"),
            ("/etc/passwd", "file name"),
            ("none.txt", "no such map"),
            ("escape.yaml", "file name"),
            ("tiny.png", "`scale`"),
        ] {
            let e = parse(&json!({"id": 4, "map": name}), &l)
                .expect_err(name)
                .to_string();
            assert!(e.contains(needle), "{name}: {e}");
        }
        let small = Limits { max_pixels: 5, ..l };
        let e = parse(&json!({"id": 5, "map": "tiny.yaml"}), &small)
            .expect_err("budget")
            .to_string();
        assert!(e.contains("budget of 5"), "{e}");
    }

    #[test]
    fn ids_are_read_without_parsing_the_rest() {
        assert_eq!(request_id(&json!({"id": 9, "junk": true})), Some(9));
        assert_eq!(request_id(&json!({"points": []})), None);
    }
}
