//! Map inputs: obstacle point files and floor-plan images.

use crate::error::{LemonError, Result};
use crate::geom::Point;
use crate::MapSource;

/// A ROS `map_server` map: parses the YAML text, reads its image through `read_image` (given the
/// YAML's `image` value: the caller decides where names point and what may be read) and decodes
/// it with the YAML's thresholds; images above `max_pixels` are refused from their header.
pub fn ros_map(
    yaml_text: &str,
    read_image: &mut dyn FnMut(&str) -> Result<Vec<u8>>,
    max_pixels: usize,
) -> Result<MapSource> {
    let yaml = crate::rosmap::parse_map_yaml(yaml_text)?;
    let bytes = read_image(&yaml.image)?;
    let rows = crate::rosmap::decode_occupancy(&bytes, &yaml.thresholds, max_pixels)?;
    Ok(MapSource::Occupancy {
        rows,
        scale: yaml.resolution,
        origin: yaml.origin_point(),
        yaw: yaml.origin[2],
    })
}

/// Parses an obstacle point list: two numbers (metres) per line, separated by spaces,
/// tabs, commas or semicolons. Empty lines and lines starting with `#` are skipped.
pub fn parse_points(text: &str) -> Result<Vec<Point>> {
    let mut pts = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line
            .split(|c: char| c.is_whitespace() || c == ',' || c == ';')
            .filter(|s| !s.is_empty())
            .collect();
        if fields.len() != 2 {
            return Err(LemonError::BadPointLine {
                line: n + 1,
                reason: format!("expected two numbers, found {} fields", fields.len()),
            });
        }
        let mut xy = [0.0; 2];
        for (k, f) in fields.iter().enumerate() {
            // The messages never quote the line: the file may not be a points file at all.
            let v: f64 = f.parse().map_err(|_| LemonError::BadPointLine {
                line: n + 1,
                reason: format!("field {} is not a number", k + 1),
            })?;
            if !v.is_finite() {
                return Err(LemonError::BadPointLine {
                    line: n + 1,
                    reason: format!("field {} is not a finite number", k + 1),
                });
            }
            xy[k] = v;
        }
        pts.push(Point::new(xy[0], xy[1]));
    }
    if pts.is_empty() {
        return Err(LemonError::EmptyMap(
            "the points file holds no obstacle point".into(),
        ));
    }
    Ok(pts)
}

/// Decodes a floor-plan image (PNG or PGM) into occupancy rows, top row first, `true` = not
/// floor, with the default thresholds of [`crate::rosmap::Thresholds`]: only light pixels (grey
/// above 205, ROS's "unknown") are floor; grey, dark and transparent pixels are not.
pub fn decode_floor_plan(bytes: &[u8]) -> Result<Vec<Vec<bool>>> {
    crate::rosmap::decode_occupancy(
        bytes,
        &crate::rosmap::Thresholds::default(),
        crate::bitmap::MAX_PIXELS,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn good_and_bad_point_lines() {
        let pts = parse_points("# comment\n1.0 2.0\n\n3,4\n5;6\n").unwrap();
        assert_eq!(pts.len(), 3);
        assert_eq!(pts[2], Point::new(5.0, 6.0));
        let e = parse_points("1 2\n3 x\n").unwrap_err();
        assert!(e.to_string().contains("line 2"), "{e}");
        let e = parse_points("1 2\n3 4 5\n").unwrap_err();
        assert!(
            e.to_string().contains("line 2") && e.to_string().contains("3 fields"),
            "{e}"
        );
        let e = parse_points("NaN 2\n").unwrap_err();
        assert!(e.to_string().contains("line 1"), "{e}");
        assert!(parse_points("\n# nothing\n").is_err());
    }

    #[test]
    fn floor_plan_png_round_trip() {
        let mut img = image::GrayImage::from_pixel(4, 3, image::Luma([255]));
        img.put_pixel(0, 0, image::Luma([0]));
        let mut buf = std::io::Cursor::new(Vec::new());
        img.write_to(&mut buf, image::ImageFormat::Png).unwrap();
        let rows = decode_floor_plan(buf.get_ref()).unwrap();
        assert_eq!(rows.len(), 3);
        assert!(rows[0][0] && !rows[0][1] && !rows[2][3]);
        assert!(decode_floor_plan(b"not an image").is_err());
    }
}
