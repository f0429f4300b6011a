//! ROS `map_server` maps: the YAML description and its occupancy image (PGM or PNG).
//!
//! Semantics as documented for `map_server`: a pixel's occupancy probability is
//! `p = (255 − v) / 255` (or `v / 255` with `negate`), `v` the grey value (the mean of the colour
//! channels). In `trinary` and `scale` modes `p > occupied_thresh` is occupied, `p < free_thresh` is
//! free and anything between is unknown (`scale` would grade it; the planner treats it as unknown).
//! In `raw` mode `v` is the occupancy in percent and values above 100 are unknown; a pixel is free
//! when `v / 100 < free_thresh`. A transparent pixel is unknown. **Unknown is not floor**: only free
//! pixels are given to the planner as floor.
//!
//! Errors name the field or the image and never quote the file's content.

use crate::error::{LemonError, Result};
use crate::geom::Point;

/// How grey values are read (`mode:` of the YAML).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MapMode {
    /// Occupied, free or unknown by the two thresholds.
    #[default]
    Trinary,
    /// As trinary for the planner: the graded values between the thresholds are not floor.
    Scale,
    /// The value is the occupancy in percent; above 100 is unknown.
    Raw,
}

/// How an occupancy image is turned into floor / not floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thresholds {
    /// Reading of the grey values.
    pub mode: MapMode,
    /// White is occupied instead of free.
    pub negate: bool,
    /// Occupancy probability above which a pixel is occupied, in [0, 1].
    pub occupied: f64,
    /// Occupancy probability below which a pixel is free, in [0, 1], ≤ `occupied`.
    pub free: f64,
}

impl Default for Thresholds {
    /// `map_server`'s usual values: grey 205 (ROS "unknown") and darker are not floor.
    fn default() -> Self {
        Thresholds {
            mode: MapMode::Trinary,
            negate: false,
            occupied: 0.65,
            free: 0.196,
        }
    }
}

impl Thresholds {
    /// Checks the ranges, naming the field that is wrong.
    pub fn checked(self) -> Result<Self> {
        for (name, v) in [
            ("occupied_thresh", self.occupied),
            ("free_thresh", self.free),
        ] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(bad(name, "must be a number between 0 and 1"));
            }
        }
        if self.free > self.occupied {
            return Err(bad("free_thresh", "must not exceed occupied_thresh"));
        }
        Ok(self)
    }

    /// What one pixel is: grey value `v` (0–255) and alpha (0–255).
    pub fn classify(&self, v: u8, alpha: u8) -> Occupancy {
        if alpha < 128 {
            return Occupancy::Unknown;
        }
        match self.mode {
            MapMode::Raw => {
                if v > 100 {
                    Occupancy::Unknown
                } else if (v as f64 / 100.0) < self.free {
                    Occupancy::Free
                } else if (v as f64 / 100.0) > self.occupied {
                    Occupancy::Occupied
                } else {
                    Occupancy::Unknown
                }
            }
            MapMode::Trinary | MapMode::Scale => {
                let p = if self.negate {
                    v as f64 / 255.0
                } else {
                    (255.0 - v as f64) / 255.0
                };
                if p > self.occupied {
                    Occupancy::Occupied
                } else if p < self.free {
                    Occupancy::Free
                } else {
                    Occupancy::Unknown
                }
            }
        }
    }
}

/// One pixel of an occupancy map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Occupancy {
    /// Floor the robot may drive on.
    Free,
    /// An obstacle.
    Occupied,
    /// Never seen: not floor.
    Unknown,
}

/// A ROS map description (the YAML beside the image).
#[derive(Debug, Clone, PartialEq)]
pub struct MapYaml {
    /// The image file, as written (relative to the YAML's folder unless absolute).
    pub image: String,
    /// Metres per pixel.
    pub resolution: f64,
    /// Map-frame pose of the bottom-left pixel's corner: x, y (m), yaw (rad).
    pub origin: [f64; 3],
    /// Mode, negate and thresholds.
    pub thresholds: Thresholds,
}

impl MapYaml {
    /// The origin's position.
    pub fn origin_point(&self) -> Point {
        Point::new(self.origin[0], self.origin[1])
    }
}

fn bad(field: &str, reason: &str) -> LemonError {
    LemonError::MapFile {
        field: field.to_string(),
        reason: reason.to_string(),
    }
}

fn number(v: &serde_norway::Value) -> Option<f64> {
    match v {
        serde_norway::Value::Number(n) => n.as_f64(),
        _ => None,
    }
}

/// Parses a `map_server` YAML. Required: `image`, `resolution`, `origin`, `occupied_thresh`,
/// `free_thresh`; optional: `negate` (0/1 or a boolean, default 0), `mode` (`trinary`, `scale` or
/// `raw`, default `trinary`). Other keys are ignored, as `map_server` does.
pub fn parse_map_yaml(text: &str) -> Result<MapYaml> {
    // The YAML library's messages may quote the text: only its line and column are kept.
    let doc: serde_norway::Value = serde_norway::from_str(text).map_err(|e| {
        let at = e
            .location()
            .map(|l| format!(" at line {} column {}", l.line(), l.column()))
            .unwrap_or_default();
        bad("yaml", &format!("not a YAML mapping{at}"))
    })?;
    let map = doc
        .as_mapping()
        .ok_or_else(|| bad("yaml", "must be a mapping of keys to values"))?;
    let get = |key: &str| map.get(serde_norway::Value::String(key.to_string()));
    let image = match get("image") {
        Some(serde_norway::Value::String(s)) if !s.is_empty() => s.clone(),
        Some(_) => return Err(bad("image", "must be a file name")),
        None => return Err(bad("image", "is missing")),
    };
    let positive = |key: &str| -> Result<f64> {
        match get(key).map(number) {
            None => Err(bad(key, "is missing")),
            Some(Some(v)) if v.is_finite() && v > 0.0 => Ok(v),
            Some(_) => Err(bad(key, "must be a positive number")),
        }
    };
    let resolution = positive("resolution")?;
    let origin = match get("origin") {
        None => return Err(bad("origin", "is missing")),
        Some(serde_norway::Value::Sequence(seq)) => {
            let v: Vec<Option<f64>> = seq.iter().map(number).collect();
            match v.as_slice() {
                [Some(x), Some(y), Some(t)] if x.is_finite() && y.is_finite() && t.is_finite() => {
                    [*x, *y, *t]
                }
                _ => return Err(bad("origin", "must be [x, y, yaw], three finite numbers")),
            }
        }
        Some(_) => return Err(bad("origin", "must be [x, y, yaw], three finite numbers")),
    };
    let unit = |key: &str| -> Result<f64> {
        match get(key).map(number) {
            None => Err(bad(key, "is missing")),
            Some(Some(v)) => Ok(v),
            Some(None) => Err(bad(key, "must be a number between 0 and 1")),
        }
    };
    let occupied = unit("occupied_thresh")?;
    let free = unit("free_thresh")?;
    let negate = match get("negate") {
        None => false,
        Some(serde_norway::Value::Bool(b)) => *b,
        Some(v) => match number(v) {
            Some(0.0) => false,
            Some(1.0) => true,
            _ => return Err(bad("negate", "must be 0 or 1")),
        },
    };
    let mode = match get("mode") {
        None => MapMode::Trinary,
        Some(serde_norway::Value::String(s)) => match s.as_str() {
            "trinary" => MapMode::Trinary,
            "scale" => MapMode::Scale,
            "raw" => MapMode::Raw,
            _ => return Err(bad("mode", "must be trinary, scale or raw")),
        },
        Some(_) => return Err(bad("mode", "must be trinary, scale or raw")),
    };
    let thresholds = Thresholds {
        mode,
        negate,
        occupied,
        free,
    }
    .checked()?;
    Ok(MapYaml {
        image,
        resolution,
        origin,
        thresholds,
    })
}

/// Decodes an occupancy image (PGM or PNG) into rows, top row first, `true` = not floor
/// (occupied or unknown). Images of more than `max_pixels` pixels are refused from their header,
/// before anything is decoded.
pub fn decode_occupancy(
    bytes: &[u8],
    thresholds: &Thresholds,
    max_pixels: usize,
) -> Result<Vec<Vec<bool>>> {
    let cells = decode_cells(bytes, thresholds, max_pixels)?;
    Ok(cells
        .into_iter()
        .map(|row| row.into_iter().map(|c| c != Occupancy::Free).collect())
        .collect())
}

/// As [`decode_occupancy`], keeping the three classes.
pub fn decode_cells(
    bytes: &[u8],
    thresholds: &Thresholds,
    max_pixels: usize,
) -> Result<Vec<Vec<Occupancy>>> {
    let reader = || {
        image::ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|_| LemonError::Image("cannot read the image".into()))
    };
    let (w, h) = reader()?
        .into_dimensions()
        .map_err(|_| LemonError::Image("not a PNG or PGM image".into()))?;
    let (w, h) = (w as usize, h as usize);
    if w == 0 || h == 0 {
        return Err(LemonError::EmptyMap("the image has no pixel".into()));
    }
    if w.saturating_mul(h) > max_pixels {
        return Err(LemonError::MapTooLarge {
            width: w,
            height: h,
            limit: max_pixels,
        });
    }
    let mut r = reader()?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(w as u32);
    limits.max_image_height = Some(h as u32);
    limits.max_alloc = Some((w as u64 * h as u64 * 8).max(1 << 20));
    r.limits(limits);
    let img = r
        .decode()
        .map_err(|e| LemonError::Image(format!("cannot decode the image ({})", error_kind(&e))))?;
    let rgba = img.to_rgba8();
    let mut rows = Vec::with_capacity(h);
    for y in 0..h as u32 {
        let mut row = Vec::with_capacity(w);
        for x in 0..w as u32 {
            let p = rgba.get_pixel(x, y).0;
            let grey = ((p[0] as u16 + p[1] as u16 + p[2] as u16) / 3) as u8;
            row.push(thresholds.classify(grey, p[3]));
        }
        rows.push(row);
    }
    Ok(rows)
}

/// The class of an image error, without the decoder's details (which may quote bytes).
fn error_kind(e: &image::ImageError) -> &'static str {
    match e {
        image::ImageError::Decoding(_) => "corrupt data",
        image::ImageError::Limits(_) => "over the size limit",
        image::ImageError::Unsupported(_) => "unsupported format",
        image::ImageError::IoError(_) => "truncated",
        _ => "invalid",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEPOT: &str = "image: depot.pgm\nmode: trinary\nresolution: 0.05\norigin: [0.0, -2.5, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.25\n";

    #[test]
    fn a_nav2_yaml_parses() {
        let m = parse_map_yaml(DEPOT).expect("depot");
        assert_eq!(m.image, "depot.pgm");
        assert_eq!(m.resolution, 0.05);
        assert_eq!(m.origin, [0.0, -2.5, 0.0]);
        assert_eq!(m.thresholds.free, 0.25);
        assert!(!m.thresholds.negate);
        let m = parse_map_yaml(
            &DEPOT
                .replace("mode: trinary\n", "")
                .replace("negate: 0", "negate: true"),
        )
        .expect("no mode");
        assert_eq!(m.thresholds.mode, MapMode::Trinary);
        assert!(m.thresholds.negate);
    }

    #[test]
    fn bad_yaml_names_the_field_and_never_quotes_it() {
        let cases = [
            (
                DEPOT.replace("resolution: 0.05", "resolution: secret"),
                "resolution",
            ),
            (DEPOT.replace("resolution: 0.05\n", ""), "resolution"),
            (
                DEPOT.replace("origin: [0.0, -2.5, 0]", "origin: [1, secret]"),
                "origin",
            ),
            (DEPOT.replace("negate: 0", "negate: 7"), "negate"),
            (
                DEPOT.replace("free_thresh: 0.25", "free_thresh: 0.9"),
                "free_thresh",
            ),
            (
                DEPOT.replace("occupied_thresh: 0.65", "occupied_thresh: 1.5"),
                "occupied_thresh",
            ),
            (DEPOT.replace("mode: trinary", "mode: secret"), "mode"),
            (
                DEPOT.replace("image: depot.pgm", "image: [secret]"),
                "image",
            ),
            ("secret: [unclosed".to_string(), "yaml"),
            ("- secret\n".to_string(), "yaml"),
        ];
        for (text, field) in cases {
            let e = parse_map_yaml(&text).expect_err(field).to_string();
            assert!(e.contains(&format!("`{field}`")), "{e}");
            assert!(!e.contains("secret"), "{e}");
        }
    }

    #[test]
    fn classes_follow_map_server() {
        let t = Thresholds::default();
        assert_eq!(t.classify(254, 255), Occupancy::Free);
        assert_eq!(t.classify(205, 255), Occupancy::Unknown);
        assert_eq!(t.classify(0, 255), Occupancy::Occupied);
        assert_eq!(t.classify(254, 0), Occupancy::Unknown);
        let n = Thresholds { negate: true, ..t };
        assert_eq!(n.classify(0, 255), Occupancy::Free);
        assert_eq!(n.classify(254, 255), Occupancy::Occupied);
        let r = Thresholds {
            mode: MapMode::Raw,
            ..t
        };
        assert_eq!(r.classify(0, 255), Occupancy::Free);
        assert_eq!(r.classify(100, 255), Occupancy::Occupied);
        assert_eq!(r.classify(255, 255), Occupancy::Unknown);
        assert!(Thresholds { free: 0.7, ..t }.checked().is_err());
    }

    #[test]
    fn pgm_decodes_and_big_headers_are_refused() {
        // 3 x 2 binary PGM: free, unknown, occupied / occupied, free, free.
        let mut pgm = b"P5\n3 2\n255\n".to_vec();
        pgm.extend([254, 205, 0, 0, 254, 254]);
        let rows = decode_cells(&pgm, &Thresholds::default(), 100).expect("pgm");
        assert_eq!(
            rows,
            vec![
                vec![Occupancy::Free, Occupancy::Unknown, Occupancy::Occupied],
                vec![Occupancy::Occupied, Occupancy::Free, Occupancy::Free]
            ]
        );
        let e = decode_occupancy(&pgm, &Thresholds::default(), 5).expect_err("limit");
        assert!(e.to_string().contains("too large"), "{e}");
        // A header announcing 100 000 x 100 000 pixels is refused without allocating them.
        let bomb = b"P5\n100000 100000\n255\n".to_vec();
        let e = decode_occupancy(&bomb, &Thresholds::default(), 4_000_000).expect_err("bomb");
        assert!(e.to_string().contains("too large"), "{e}");
        assert!(decode_occupancy(b"P5\n3 2\n255\n\x01", &Thresholds::default(), 100).is_err());
        assert!(
            decode_occupancy(b"secret text", &Thresholds::default(), 100)
                .expect_err("text")
                .to_string()
                .find("secret")
                .is_none()
        );
    }
}
