//! Plots over the site's zones, drawn twice from one list of shapes: as SVG text (our own writer) and
//! as a PNG raster (`image`).
//!
//! A [`Figure`] is a list of shapes in site coordinates (metres, y up). [`Figure::svg`] writes them as
//! plain SVG; [`Figure::png`] rasterises them (point-in-polygon fills, anti-aliasing-free lines with
//! alpha) and encodes the PNG. Both are pure: the output depends only on the shapes.

use std::fmt::Write as _;

use image::{ImageEncoder, Rgb, RgbImage};
use transhumus_proto::geometry::{pt, Point, Polygon};

/// An sRGB colour.
pub type Colour = [u8; 3];

/// One thing to draw, in site coordinates.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A filled and/or outlined polygon.
    Polygon {
        /// Vertices, metres.
        points: Vec<Point>,
        /// Fill colour and opacity, if filled.
        fill: Option<(Colour, f64)>,
        /// Outline colour, if outlined.
        stroke: Option<Colour>,
        /// Outline width, pixels.
        width: f64,
    },
    /// An open path.
    Polyline {
        /// Points, metres.
        points: Vec<Point>,
        /// Colour.
        colour: Colour,
        /// Opacity in (0, 1].
        opacity: f64,
        /// Width, pixels.
        width: f64,
    },
    /// An axis-aligned rectangle (a grid cell).
    Rect {
        /// Lower-left corner, metres.
        min: Point,
        /// Upper-right corner, metres.
        max: Point,
        /// Fill colour.
        fill: Colour,
    },
    /// A small disc (a start position).
    Dot {
        /// Centre, metres.
        at: Point,
        /// Radius, pixels.
        radius: f64,
        /// Colour.
        colour: Colour,
    },
    /// A label (SVG only: the PNG carries no font).
    Text {
        /// Anchor (left of the baseline), metres.
        at: Point,
        /// The text.
        text: String,
        /// Colour.
        colour: Colour,
    },
}

/// A picture of a part of the site.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// Title (SVG `<title>` and caption).
    pub title: String,
    min: Point,
    max: Point,
    scale: f64,
    shapes: Vec<Shape>,
}

/// Background colour.
pub const PAPER: Colour = [255, 255, 255];

impl Figure {
    /// A figure showing `[min, max]` (plus a margin) at `scale` pixels per metre.
    pub fn new(title: &str, min: Point, max: Point, scale: f64) -> Figure {
        let margin = pt(1.0, 1.0);
        Figure {
            title: title.to_owned(),
            min: min - margin,
            max: max + margin,
            scale,
            shapes: Vec::new(),
        }
    }

    /// Adds a shape on top of the previous ones.
    pub fn add(&mut self, shape: Shape) {
        self.shapes.push(shape);
    }

    /// Size in pixels.
    pub fn size(&self) -> (u32, u32) {
        let w = ((self.max.x - self.min.x) * self.scale).ceil().max(1.0) as u32;
        let h = ((self.max.y - self.min.y) * self.scale).ceil().max(1.0) as u32;
        (w, h)
    }

    /// Site coordinates to pixel coordinates (y down).
    fn px(&self, p: Point) -> (f64, f64) {
        (
            (p.x - self.min.x) * self.scale,
            (self.max.y - p.y) * self.scale,
        )
    }

    /// The figure as an SVG document.
    pub fn svg(&self) -> String {
        let (w, h) = self.size();
        let mut s = String::new();
        let _ = writeln!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}">"#
        );
        let _ = writeln!(s, "<title>{}</title>", escape(&self.title));
        let _ = writeln!(
            s,
            r#"<rect width="{w}" height="{h}" fill="{}"/>"#,
            hex(PAPER)
        );
        for shape in &self.shapes {
            match shape {
                Shape::Polygon {
                    points,
                    fill,
                    stroke,
                    width,
                } => {
                    let _ = write!(s, r#"<polygon points="{}""#, self.coords(points));
                    match fill {
                        Some((c, o)) => {
                            let _ = write!(s, r#" fill="{}" fill-opacity="{o}""#, hex(*c));
                        }
                        None => s.push_str(r#" fill="none""#),
                    }
                    if let Some(c) = stroke {
                        let _ = write!(s, r#" stroke="{}" stroke-width="{width}""#, hex(*c));
                    }
                    s.push_str("/>\n");
                }
                Shape::Polyline {
                    points,
                    colour,
                    opacity,
                    width,
                } => {
                    if points.len() < 2 {
                        continue;
                    }
                    let _ = writeln!(
                        s,
                        r#"<polyline points="{}" fill="none" stroke="{}" stroke-opacity="{opacity}" stroke-width="{width}" stroke-linejoin="round"/>"#,
                        self.coords(points),
                        hex(*colour)
                    );
                }
                Shape::Rect { min, max, fill } => {
                    let (x0, y1) = self.px(*min);
                    let (x1, y0) = self.px(*max);
                    let _ = writeln!(
                        s,
                        r#"<rect x="{x0:.1}" y="{y0:.1}" width="{:.1}" height="{:.1}" fill="{}"/>"#,
                        x1 - x0,
                        y1 - y0,
                        hex(*fill)
                    );
                }
                Shape::Dot { at, radius, colour } => {
                    let (x, y) = self.px(*at);
                    let _ = writeln!(
                        s,
                        r#"<circle cx="{x:.1}" cy="{y:.1}" r="{radius}" fill="{}"/>"#,
                        hex(*colour)
                    );
                }
                Shape::Text { at, text, colour } => {
                    let (x, y) = self.px(*at);
                    let _ = writeln!(
                        s,
                        r#"<text x="{x:.1}" y="{y:.1}" font-family="sans-serif" font-size="12" fill="{}">{}</text>"#,
                        hex(*colour),
                        escape(text)
                    );
                }
            }
        }
        s.push_str("</svg>\n");
        s
    }

    fn coords(&self, points: &[Point]) -> String {
        let mut out = String::with_capacity(points.len() * 14);
        for (i, p) in points.iter().enumerate() {
            let (x, y) = self.px(*p);
            if i > 0 {
                out.push(' ');
            }
            let _ = write!(out, "{x:.1},{y:.1}");
        }
        out
    }

    /// The figure as a raster.
    pub fn raster(&self) -> RgbImage {
        let (w, h) = self.size();
        let mut img = RgbImage::from_pixel(w, h, Rgb(PAPER));
        for shape in &self.shapes {
            match shape {
                Shape::Polygon {
                    points,
                    fill,
                    stroke,
                    width,
                } => {
                    if let Some((c, o)) = fill {
                        self.fill_polygon(&mut img, points, *c, *o);
                    }
                    if let Some(c) = stroke {
                        let mut closed = points.clone();
                        if let Some(first) = points.first() {
                            closed.push(*first);
                        }
                        self.polyline(&mut img, &closed, *c, 1.0, *width);
                    }
                }
                Shape::Polyline {
                    points,
                    colour,
                    opacity,
                    width,
                } => self.polyline(&mut img, points, *colour, *opacity, *width),
                Shape::Rect { min, max, fill } => {
                    let (x0, y1) = self.px(*min);
                    let (x1, y0) = self.px(*max);
                    for y in (y0.round() as i64)..(y1.round() as i64) {
                        for x in (x0.round() as i64)..(x1.round() as i64) {
                            blend(&mut img, x, y, *fill, 1.0);
                        }
                    }
                }
                Shape::Dot { at, radius, colour } => {
                    let (cx, cy) = self.px(*at);
                    disc(&mut img, cx, cy, *radius, *colour, 1.0);
                }
                Shape::Text { .. } => {}
            }
        }
        img
    }

    /// The figure as PNG bytes.
    pub fn png(&self) -> Vec<u8> {
        let img = self.raster();
        let mut out = Vec::new();
        image::codecs::png::PngEncoder::new(&mut out)
            .write_image(
                img.as_raw(),
                img.width(),
                img.height(),
                image::ExtendedColorType::Rgb8,
            )
            .unwrap_or_else(|e| unreachable!("encoding an in-memory RGB image cannot fail: {e}"));
        out
    }

    fn fill_polygon(&self, img: &mut RgbImage, points: &[Point], colour: Colour, opacity: f64) {
        let Ok(polygon) = Polygon::new(points.to_vec()) else {
            return;
        };
        let (lo, hi) = polygon.bounds();
        let (x0, y0) = self.px(pt(lo.x, hi.y));
        let (x1, y1) = self.px(pt(hi.x, lo.y));
        for y in (y0.floor() as i64)..=(y1.ceil() as i64) {
            for x in (x0.floor() as i64)..=(x1.ceil() as i64) {
                let site = pt(
                    self.min.x + (x as f64 + 0.5) / self.scale,
                    self.max.y - (y as f64 + 0.5) / self.scale,
                );
                if polygon.contains(site) {
                    blend(img, x, y, colour, opacity);
                }
            }
        }
    }

    fn polyline(
        &self,
        img: &mut RgbImage,
        points: &[Point],
        colour: Colour,
        opacity: f64,
        width: f64,
    ) {
        let radius = (width / 2.0).max(0.5);
        for pair in points.windows(2) {
            let (ax, ay) = self.px(pair[0]);
            let (bx, by) = self.px(pair[1]);
            let steps = (bx - ax).abs().max((by - ay).abs()).ceil().max(1.0) as usize;
            // Each pixel of a segment is stamped once, except the shared end point of the next one.
            for k in 0..steps {
                let f = k as f64 / steps as f64;
                let (x, y) = (ax + (bx - ax) * f, ay + (by - ay) * f);
                if radius <= 0.75 {
                    blend(img, x.floor() as i64, y.floor() as i64, colour, opacity);
                } else {
                    disc(img, x, y, radius, colour, opacity);
                }
            }
        }
    }
}

fn disc(img: &mut RgbImage, cx: f64, cy: f64, r: f64, colour: Colour, opacity: f64) {
    for y in ((cy - r).floor() as i64)..=((cy + r).ceil() as i64) {
        for x in ((cx - r).floor() as i64)..=((cx + r).ceil() as i64) {
            let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
            if dx * dx + dy * dy <= r * r {
                blend(img, x, y, colour, opacity);
            }
        }
    }
}

fn blend(img: &mut RgbImage, x: i64, y: i64, colour: Colour, opacity: f64) {
    if x < 0 || y < 0 || x >= i64::from(img.width()) || y >= i64::from(img.height()) {
        return;
    }
    let p = img.get_pixel_mut(x as u32, y as u32);
    for (channel, target) in p.0.iter_mut().zip(colour) {
        let mixed = f64::from(*channel) * (1.0 - opacity) + f64::from(target) * opacity;
        *channel = mixed.round().clamp(0.0, 255.0) as u8;
    }
}

fn hex(c: Colour) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// A colour between `a` (t = 0) and `b` (t = 1), through `mid` at t = 0.5.
pub fn ramp(t: f64, a: Colour, mid: Colour, b: Colour) -> Colour {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (from, to, f) = if t < 0.5 {
        (a, mid, t * 2.0)
    } else {
        (mid, b, (t - 0.5) * 2.0)
    };
    std::array::from_fn(|i| {
        (f64::from(from[i]) + (f64::from(to[i]) - f64::from(from[i])) * f).round() as u8
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figure() -> Figure {
        let mut f = Figure::new("test & <check>", pt(0.0, 0.0), pt(8.0, 4.0), 10.0);
        f.add(Shape::Polygon {
            points: vec![pt(0.0, 0.0), pt(8.0, 0.0), pt(8.0, 4.0), pt(0.0, 4.0)],
            fill: Some(([200, 230, 200], 1.0)),
            stroke: Some([0, 0, 0]),
            width: 1.0,
        });
        f.add(Shape::Polyline {
            points: vec![pt(1.0, 1.0), pt(7.0, 1.0)],
            colour: [255, 0, 0],
            opacity: 1.0,
            width: 3.0,
        });
        f.add(Shape::Rect {
            min: pt(2.0, 2.0),
            max: pt(3.0, 3.0),
            fill: [0, 0, 255],
        });
        f
    }

    #[test]
    fn svg_is_well_formed_and_escaped() {
        let svg = figure().svg();
        assert!(svg.starts_with("<svg "));
        assert!(svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("<title>test &amp; &lt;check&gt;</title>"));
        assert_eq!(svg.matches("<polygon").count(), 1);
        assert_eq!(svg.matches("<polyline").count(), 1);
        // 10 px per metre plus a 1 m margin on each side.
        assert!(svg.contains(r#"width="100" height="60""#));
        // Site y up is SVG y down: the line at y = 1 m is 4 m below the top (3 m of zone plus the margin).
        assert!(svg.contains("20.0,40.0 80.0,40.0"));
    }

    #[test]
    fn raster_has_fills_lines_and_cells_where_expected() {
        let img = figure().raster();
        assert_eq!(img.dimensions(), (100, 60));
        assert_eq!(img.get_pixel(2, 2).0, PAPER, "margin stays paper");
        assert_eq!(img.get_pixel(50, 20).0, [200, 230, 200], "zone fill");
        assert_eq!(img.get_pixel(50, 40).0, [255, 0, 0], "the trace");
        assert_eq!(img.get_pixel(50, 50).0, [0, 0, 0], "the outline");
        assert_eq!(img.get_pixel(35, 25).0, [0, 0, 255], "the cell");
        let png = figure().png();
        assert_eq!(&png[1..4], b"PNG");
        assert_eq!(png, figure().png(), "encoding is deterministic");
    }

    #[test]
    fn ramp_ends_and_middle() {
        let (a, m, b) = ([0, 0, 0], [100, 100, 100], [200, 0, 255]);
        assert_eq!(ramp(0.0, a, m, b), a);
        assert_eq!(ramp(0.5, a, m, b), m);
        assert_eq!(ramp(1.0, a, m, b), b);
        assert_eq!(ramp(f64::NAN, a, m, b), a);
    }
}
