//! Map inputs: obstacle point files and floor-plan images.

use crate::error::{LemonError, Result};
use crate::geom::Point;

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
                reason: format!(
                    "expected two numbers, found {} fields in {:?}",
                    fields.len(),
                    truncate(line)
                ),
            });
        }
        let mut xy = [0.0; 2];
        for (k, f) in fields.iter().enumerate() {
            let v: f64 = f.parse().map_err(|_| LemonError::BadPointLine {
                line: n + 1,
                reason: format!("{:?} is not a number", truncate(f)),
            })?;
            if !v.is_finite() {
                return Err(LemonError::BadPointLine {
                    line: n + 1,
                    reason: format!("{f} is not a finite number"),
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

fn truncate(s: &str) -> String {
    s.chars().take(40).collect()
}

/// Decodes a floor-plan image (any format the `image` crate reads with its enabled
/// features, PNG here) into occupancy rows, top row first: dark pixels (luma < 128) are
/// obstacles, and so are transparent ones.
pub fn decode_floor_plan(bytes: &[u8]) -> Result<Vec<Vec<bool>>> {
    let img = image::load_from_memory(bytes).map_err(|e| LemonError::Image(e.to_string()))?;
    let rgba = img.to_rgba8();
    let (w, h) = rgba.dimensions();
    if w == 0 || h == 0 {
        return Err(LemonError::EmptyMap("the image has no pixel".into()));
    }
    let mut rows = Vec::with_capacity(h as usize);
    for y in 0..h {
        let mut row = Vec::with_capacity(w as usize);
        for x in 0..w {
            let p = rgba.get_pixel(x, y).0;
            let luma = 0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64;
            row.push(luma < 128.0 || p[3] < 128);
        }
        rows.push(row);
    }
    Ok(rows)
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
