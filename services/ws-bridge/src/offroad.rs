//! The *offroad* part of a site, as the page draws it.
//!
//! A site with an `[offroad]` table (abattoirs-2014) has no zones and no trees: a room, forbidden
//! areas and pianos. The raw TOML table reaches this crate as [`Site::offroad`]; [`site_view`] turns it
//! into the convenient JSON of the site message (`offroad` key): the room polygon, the forbidden
//! areas, the pianos with their start poses in radians, the direction of north and a fallback piano
//! outline, plus the raw table under `table`. Pure functions, no I/O.

use serde_json::{json, Map, Value};
use transhumus_proto::site::Site;
use transhumus_proto::wire::HostId;

/// Outline drawn for a piano until `room.offroad.outline` arrives: a 2.33 m × 1.5 m rectangle in the
/// piano frame (O at the middle of the keyboard, +x keyboard → tail), the bounding box of the
/// grand-piano outline of `transhumus-offroad`.
pub const FALLBACK_OUTLINE: [[f64; 2]; 4] =
    [[-0.25, -0.75], [2.08, -0.75], [2.08, 0.75], [-0.25, 0.75]];

/// Direction of north in the site frame when the table does not say, degrees counter-clockwise from +x.
pub const DEFAULT_NORTH_DEG: f64 = 90.0;

/// Why the `[offroad]` table cannot be drawn.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("offroad.{field}: {reason}")]
pub struct ViewError {
    /// The offending key, dotted (`pianos[1].x_m`).
    pub field: String,
    /// What is wrong with it.
    pub reason: String,
}

fn error(field: impl Into<String>, reason: impl Into<String>) -> ViewError {
    ViewError {
        field: field.into(),
        reason: reason.into(),
    }
}

/// Reads a polygon `[[x, y], ...]` of at least three finite points.
fn polygon(value: Option<&Value>, field: &str) -> Result<Vec<[f64; 2]>, ViewError> {
    let items = value
        .and_then(Value::as_array)
        .ok_or_else(|| error(field, "must be a list of [x, y] points"))?;
    let points = items
        .iter()
        .map(|p| match p.as_array().map(Vec::as_slice) {
            Some([x, y]) => match (x.as_f64(), y.as_f64()) {
                (Some(x), Some(y)) if x.is_finite() && y.is_finite() => Some([x, y]),
                _ => None,
            },
            _ => None,
        })
        .collect::<Option<Vec<_>>>()
        .ok_or_else(|| error(field, "every point must be [x, y] (metres)"))?;
    if points.len() < 3 {
        return Err(error(field, "needs at least 3 points"));
    }
    Ok(points)
}

fn number(object: &Map<String, Value>, key: &str, field: &str) -> Result<f64, ViewError> {
    object
        .get(key)
        .and_then(Value::as_f64)
        .filter(|x| x.is_finite())
        .ok_or_else(|| error(format!("{field}.{key}"), "must be a finite number"))
}

/// The site message's `offroad` object, from the raw `[offroad]` table (as JSON).
///
/// ```json
/// {"room": [[x, y], ...], "forbidden": [{"name", "polygon"}], "north_deg": 90,
///  "pianos": [{"host", "name", "start": [x, y, a_rad], "wind_offset_deg"}],
///  "outline": [[x, y], ...] (fallback, piano frame), "table": {raw [offroad] table}}
/// ```
pub fn site_view(table: &Value) -> Result<Value, ViewError> {
    let object = table
        .as_object()
        .ok_or_else(|| error("", "must be a table"))?;
    let room = polygon(object.get("room"), "room")?;
    let forbidden = match object.get("forbidden") {
        None => Vec::new(),
        Some(Value::Array(areas)) => areas
            .iter()
            .enumerate()
            .map(|(i, area)| {
                let field = format!("forbidden[{i}]");
                let name = area
                    .get("name")
                    .and_then(Value::as_str)
                    .unwrap_or("forbidden");
                let outline = polygon(area.get("outline"), &format!("{field}.outline"))?;
                Ok(json!({"name": name, "polygon": outline}))
            })
            .collect::<Result<Vec<_>, ViewError>>()?,
        Some(_) => return Err(error("forbidden", "must be a list of areas")),
    };
    let Some(Value::Array(list)) = object.get("pianos") else {
        return Err(error("pianos", "must list at least one piano"));
    };
    let pianos = list
        .iter()
        .enumerate()
        .map(|(i, piano)| {
            let field = format!("pianos[{i}]");
            let piano = piano
                .as_object()
                .ok_or_else(|| error(&field, "must be a table"))?;
            let host = piano
                .get("host")
                .and_then(Value::as_u64)
                .and_then(|h| HostId::try_from(h).ok())
                .ok_or_else(|| error(format!("{field}.host"), "must be a host id"))?;
            let x = number(piano, "x_m", &field)?;
            let y = number(piano, "y_m", &field)?;
            let heading = number(piano, "heading_deg", &field)?;
            let name = piano
                .get("name")
                .and_then(Value::as_str)
                .map_or_else(|| format!("piano {host}"), str::to_owned);
            Ok(json!({
                "host": host,
                "name": name,
                "start": [x, y, heading.to_radians()],
                "wind_offset_deg": piano.get("wind_offset_deg").and_then(Value::as_f64).unwrap_or(0.0),
            }))
        })
        .collect::<Result<Vec<_>, ViewError>>()?;
    let north_deg = object
        .get("behaviour")
        .and_then(|b| b.get("north_deg"))
        .and_then(Value::as_f64)
        .filter(|x| x.is_finite())
        .unwrap_or(DEFAULT_NORTH_DEG);
    Ok(json!({
        "room": room,
        "forbidden": forbidden,
        "north_deg": north_deg,
        "pianos": pianos,
        "outline": FALLBACK_OUTLINE,
        "table": table,
    }))
}

/// The site's `[offroad]` table as JSON, when it has one.
pub fn table_of(site: &Site) -> Option<Value> {
    site.offroad
        .as_ref()
        .and_then(|t| serde_json::to_value(t).ok())
}

/// The name of piano `host` in the site's `[offroad]` table (`None` for a tree or unknown host).
pub fn piano_name(site: &Site, host: HostId) -> Option<String> {
    let table = table_of(site)?;
    table
        .get("pianos")?
        .as_array()?
        .iter()
        .find(|p| p.get("host").and_then(Value::as_u64) == Some(u64::from(host)))
        .map(|p| {
            p.get("name")
                .and_then(Value::as_str)
                .map_or_else(|| format!("piano {host}"), str::to_owned)
        })
}

/// Whether `host` is one of the site's pianos (driven by `offroad`, not by the trajectory).
pub fn is_piano(site: &Site, host: HostId) -> bool {
    site.piano_hosts().contains(&host)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn abattoirs() -> Site {
        Site::load("abattoirs-2014").expect("built-in site")
    }

    #[test]
    fn the_abattoirs_table_becomes_room_forbidden_and_pianos() {
        let site = abattoirs();
        let view = site_view(&table_of(&site).expect("table")).expect("view");
        assert_eq!(view["room"].as_array().map(Vec::len), Some(6));
        assert_eq!(view["room"][1], json!([30.0, 0.0]));
        assert_eq!(view["forbidden"][0]["name"], "staircase");
        assert_eq!(
            view["forbidden"][0]["polygon"].as_array().map(Vec::len),
            Some(4)
        );
        assert_eq!(view["north_deg"], 90.0);
        let hosts: Vec<u64> = view["pianos"]
            .as_array()
            .expect("pianos")
            .iter()
            .filter_map(|p| p["host"].as_u64())
            .collect();
        assert_eq!(hosts, vec![21, 22, 23]);
        assert_eq!(view["pianos"][1]["name"], "erard");
        let start = &view["pianos"][1]["start"];
        assert_eq!(
            (start[0].as_f64(), start[1].as_f64()),
            (Some(15.0), Some(8.0))
        );
        assert!((start[2].as_f64().expect("a") - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(view["outline"].as_array().map(Vec::len), Some(4));
        assert_eq!(view["table"]["drive"]["axle_length_m"], 1.5);
        assert_eq!(piano_name(&site, 23).as_deref(), Some("gaveau"));
        assert_eq!(piano_name(&site, 2), None);
        assert!(is_piano(&site, 21) && !is_piano(&site, 2));
        let venice = Site::load("venice-2015").expect("venice");
        assert!(table_of(&venice).is_none());
        assert!(!is_piano(&venice, 2));
    }

    #[test]
    fn a_malformed_table_is_an_error_naming_the_key() {
        let ok = json!({"room": [[0, 0], [1, 0], [1, 1]], "pianos": [{"host": 5, "x_m": 0.5, "y_m": 0.5, "heading_deg": 0}]});
        let view = site_view(&ok).expect("minimal");
        assert_eq!(view["pianos"][0]["name"], "piano 5");
        assert_eq!(view["forbidden"], json!([]));
        assert_eq!(view["north_deg"], DEFAULT_NORTH_DEG);
        for (bad, needle) in [
            (json!(3), "must be a table"),
            (json!({"pianos": []}), "offroad.room"),
            (
                json!({"room": [[0, 0], [1, 0]], "pianos": []}),
                "at least 3",
            ),
            (
                json!({"room": [[0, 0], [1, "x"], [1, 1]], "pianos": []}),
                "[x, y]",
            ),
            (json!({"room": [[0, 0], [1, 0], [1, 1]]}), "offroad.pianos"),
            (
                json!({"room": [[0, 0], [1, 0], [1, 1]], "pianos": [{"host": 5, "x_m": 0.5, "heading_deg": 0}]}),
                "pianos[0].y_m",
            ),
            (
                json!({"room": [[0, 0], [1, 0], [1, 1]], "pianos": [{"host": -5, "x_m": 0.5, "y_m": 0, "heading_deg": 0}]}),
                "pianos[0].host",
            ),
            (
                json!({"room": [[0, 0], [1, 0], [1, 1]], "forbidden": [{"outline": [[0, 0]]}], "pianos": []}),
                "forbidden[0].outline",
            ),
        ] {
            let err = site_view(&bad).expect_err(&bad.to_string());
            assert!(err.to_string().contains(needle), "{bad}: {err}");
        }
    }
}
