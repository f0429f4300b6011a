//! The room's `offroad` view for the dashboard: the piano outline, every piano's potentials and
//! its field (eq. B-2) as a heat-map grid. Numbers are rounded to 3 decimals (millimetres, 0.001
//! field units) to keep the frame small.

use serde_json::{json, Map, Value};
use transhumus_offroad::field::{field_value, Potential, SourceShape};
use transhumus_offroad::planner::{LabelledPotential, Planner, PlannerInput};
use transhumus_proto::footprint::Footprint;
use transhumus_proto::footprint::Ring;
use transhumus_proto::geometry::pt;
use transhumus_proto::geometry::Pose;
use transhumus_proto::{Patch, Timestamp};

/// Most cells a heat map may have (per piano): a finer `--field-step` is a configuration error.
/// (10 000 cells of about 7 bytes each, three pianos: some 200 kB, well under the bus's 1 MiB
/// message limit, which would get this service disconnected.)
pub const MAX_CELLS: usize = 10_000;

/// A view larger than this once encoded is not pushed (bytes; see [`MAX_CELLS`]).
pub const MAX_VIEW_BYTES: usize = 512 * 1024;

/// The name of the room field.
pub const VIEW_FIELD: &str = "offroad";

/// `x` rounded to 3 decimals (−0 becomes 0).
pub fn round3(x: f64) -> f64 {
    let rounded = (x * 1000.0).round() / 1000.0;
    if rounded == 0.0 {
        0.0
    } else {
        rounded
    }
}

/// A regular grid of square cells over the room's bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// West edge of the grid, metres.
    pub x0: f64,
    /// South edge of the grid, metres.
    pub y0: f64,
    /// Cell size, metres.
    pub step: f64,
    /// Cells along x.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
}

impl Grid {
    /// The grid of `step`-metre cells covering `room`; `Err` when it would exceed [`MAX_CELLS`].
    pub fn over(room: &Ring, step: f64) -> Result<Grid, String> {
        let points = room.points();
        let (mut low, mut high) = (
            (f64::INFINITY, f64::INFINITY),
            (f64::NEG_INFINITY, f64::NEG_INFINITY),
        );
        for p in &points {
            low = (low.0.min(p.x), low.1.min(p.y));
            high = (high.0.max(p.x), high.1.max(p.y));
        }
        if !(step.is_finite() && step > 0.0 && low.0.is_finite() && high.0.is_finite()) {
            return Err(format!("field step {step} m over an empty room"));
        }
        let cells = |span: f64| ((span / step) - 1e-9).ceil().max(1.0);
        let (nx, ny) = (cells(high.0 - low.0), cells(high.1 - low.1));
        if nx * ny > MAX_CELLS as f64 {
            return Err(format!(
                "a field step of {step} m makes {nx}×{ny} cells per piano, more than {MAX_CELLS}: use a larger --field-step"
            ));
        }
        Ok(Grid {
            x0: low.0,
            y0: low.1,
            step,
            nx: nx as usize,
            ny: ny as usize,
        })
    }

    /// Centre of cell (i, j).
    pub fn centre(&self, i: usize, j: usize) -> (f64, f64) {
        (
            self.x0 + (i as f64 + 0.5) * self.step,
            self.y0 + (j as f64 + 0.5) * self.step,
        )
    }
}

/// One heat map: `values[j*nx + i]` is C at the centre of cell (i, j), `null` outside the room.
pub fn field_json(grid: &Grid, room: &Ring, potentials: &[Potential]) -> Value {
    let mut values = Vec::with_capacity(grid.nx * grid.ny);
    let (mut min, mut max) = (f64::INFINITY, f64::NEG_INFINITY);
    for j in 0..grid.ny {
        for i in 0..grid.nx {
            let (x, y) = grid.centre(i, j);
            let p = pt(x, y);
            if !room.contains(p) {
                values.push(Value::Null);
                continue;
            }
            let c = round3(field_value(potentials, p));
            if c.is_finite() {
                min = min.min(c);
                max = max.max(c);
                values.push(json!(c));
            } else {
                values.push(Value::Null);
            }
        }
    }
    let bound = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
    json!({
        "x0": round3(grid.x0),
        "y0": round3(grid.y0),
        "step": round3(grid.step),
        "nx": grid.nx,
        "ny": grid.ny,
        "values": values,
        "min": bound(min),
        "max": bound(max),
    })
}

/// The potentials as the dashboard lists them: kind, sign, strength, point sources' x and y, name.
pub fn potentials_json(potentials: &[LabelledPotential]) -> Value {
    Value::Array(
        potentials
            .iter()
            .map(|labelled| {
                let potential = &labelled.potential;
                let mut entry = Map::new();
                entry.insert("kind".into(), json!(labelled.kind.as_str()));
                entry.insert("sign".into(), json!(potential.polarity.sign() as i64));
                entry.insert("strength".into(), json!(round3(potential.strength)));
                if let SourceShape::Point(p) = potential.shape {
                    entry.insert("x".into(), json!(round3(p.x)));
                    entry.insert("y".into(), json!(round3(p.y)));
                }
                if let Some(name) = &labelled.name {
                    entry.insert("name".into(), json!(name));
                }
                Value::Object(entry)
            })
            .collect(),
    )
}

/// The piano outline in its own frame (O at the origin, x towards the tail), metres.
pub fn outline_json(footprint: &Footprint) -> Value {
    Value::Array(
        footprint
            .placed(&Pose::new(0.0, 0.0, 0.0))
            .iter()
            .map(|p| json!([round3(p.x), round3(p.y)]))
            .collect(),
    )
}

/// The whole view for `input` (the input of the step just made), as the room patch to push.
pub fn view_patch(
    planner: &Planner,
    input: &PlannerInput<'_>,
    grid: &Grid,
    room: &Ring,
    at: Timestamp,
) -> Patch {
    let mut potentials = Map::new();
    let mut fields = Map::new();
    for (index, piano) in planner.site().pianos.iter().enumerate() {
        let labelled = planner.labelled_potentials_for(index, input);
        let plain: Vec<Potential> = labelled.iter().map(|l| l.potential.clone()).collect();
        potentials.insert(piano.host.to_string(), potentials_json(&labelled));
        fields.insert(piano.host.to_string(), field_json(grid, room, &plain));
    }
    let view = json!({
        "at": at.to_string(),
        "outline": outline_json(planner.footprint()),
        "wind_run_m": round3(planner.wind_run_m()),
        "designated_visitor": planner.designated_visitor(),
        "potentials": potentials,
        "fields": fields,
    });
    Patch::new().with_json(VIEW_FIELD, view)
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_offroad::field::Polarity;
    use transhumus_offroad::planner::{PianoObservation, PotentialKind};
    use transhumus_proto::site::OffroadSite;
    use transhumus_weather_protocol::WindSample;

    #[test]
    fn rounding() {
        assert_eq!(round3(1.23456), 1.235);
        assert_eq!(round3(-0.0001), 0.0);
        assert!(round3(-0.0001).is_sign_positive());
        assert_eq!(round3(-2.5e-3), -0.003);
    }

    #[test]
    fn the_grid_covers_the_room_with_nulls_outside() {
        let site = OffroadSite::abattoirs_2014();
        let room = Ring::from(&site.room);
        let grid = Grid::over(&room, 1.0).expect("grid");
        assert_eq!((grid.x0, grid.y0, grid.nx, grid.ny), (0.0, 0.0, 30, 16));
        assert!(Grid::over(&room, 0.01).is_err(), "4.8 M cells");
        assert!(Grid::over(&room, 0.2).is_err(), "12 000 cells");
        assert_eq!(Grid::over(&room, 0.25).map(|g| g.nx * g.ny), Ok(120 * 64));
        let potentials = [Potential {
            shape: SourceShape::Point(pt(10.5, 5.5)),
            strength: 2.0,
            polarity: Polarity::Attractive,
        }];
        let field = field_json(&grid, &room, &potentials);
        let values = field["values"].as_array().expect("values");
        assert_eq!(values.len(), 30 * 16);
        // Cell (10, 5) has its centre on the source: C = 2/(0 + 1).
        assert_eq!(values[5 * 30 + 10], json!(2.0));
        // Cell (11, 5): 2/(1 + 1).
        assert_eq!(values[5 * 30 + 11], json!(1.0));
        // The L's missing corner (x < 8, y > 12) is outside the room.
        assert_eq!(values[14 * 30 + 3], Value::Null);
        assert_eq!(field["max"], json!(2.0));
        let min = field["min"].as_f64().expect("min");
        assert!(min > 0.0 && min < 0.1, "{min}");
    }

    #[test]
    fn the_view_has_every_piano_with_labelled_potentials() {
        let site = OffroadSite::abattoirs_2014();
        let room = Ring::from(&site.room);
        let grid = Grid::over(&room, 2.0).expect("grid");
        let mut planner = Planner::new(site.clone());
        let pianos: Vec<PianoObservation> = site
            .pianos
            .iter()
            .map(|p| PianoObservation {
                pose: p.start_pose(),
                pose_at_s: 0.0,
            })
            .collect();
        let input = PlannerInput {
            now_s: 0.0,
            wind: WindSample {
                speed: 5.0,
                direction: 0.0,
                acceleration: 0.0,
            },
            pianos: &pianos,
            visitors: &[],
            shocks: &[],
            operator_stop: false,
            period_s: 0.5,
        };
        planner.step(&input);
        let at = Timestamp::parse("2014-06-01 10:00:00").expect("literal");
        let patch = view_patch(&planner, &input, &grid, &room, at);
        let view = &patch.0[VIEW_FIELD];
        assert_eq!(view["at"], json!("2014-06-01 10:00:00.000000"));
        assert_eq!(view["outline"].as_array().expect("outline").len(), 14);
        assert_eq!(view["outline"][0], json!([-0.25, -0.75]));
        assert_eq!(view["designated_visitor"], Value::Null);
        for host in ["21", "22", "23"] {
            let list = view["potentials"][host].as_array().expect("potentials");
            let kinds: Vec<&str> = list.iter().filter_map(|p| p["kind"].as_str()).collect();
            assert_eq!(
                kinds,
                ["wall", "forbidden", "wind", "piano", "piano"],
                "{host}"
            );
            let wind = &list[2];
            assert_eq!(wind["sign"], json!(1));
            assert_eq!(wind["strength"], json!(30.0), "6 per m/s × 5 m/s");
            assert!(wind["x"].is_number() && wind["y"].is_number());
            assert!(list[0].get("x").is_none(), "walls are not a point");
            assert_eq!(list[0]["sign"], json!(-1));
            assert_eq!(list[1]["name"], json!("staircase"));
            let field = &view["fields"][host];
            assert_eq!(field["nx"], json!(15));
            assert_eq!(field["ny"], json!(8));
            assert_eq!(field["values"].as_array().expect("values").len(), 120);
        }
        assert_eq!(PotentialKind::Piano.as_str(), "piano");
        // Small enough for a frame a second.
        let bytes = serde_json::to_vec(&patch.0).expect("json").len();
        assert!(bytes < 20_000, "{bytes} bytes");
    }
}
