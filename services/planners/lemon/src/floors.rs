//! Seeded generated floors that look like real ones, for the benchmark corpus.
//!
//! [`generate`] draws a floor from a seed, deterministically: an office (rooms on both sides of a
//! corridor, 0.8–1.2 m doors, furniture, sometimes doors between rooms) or a warehouse (racks in rows
//! and pillars), inside a building surrounded by grey unknown, with ragged and broken walls and
//! speckle noise, and one floor in three turned by an odd angle. Grey values follow the ROS
//! convention: 254 free, 0 occupied, 205 unknown; 5 cm per pixel.

use crate::geom::Point;
use crate::MapSource;

/// Metres per pixel of the generated floors.
pub const SCALE: f64 = 0.05;
const FREE: u8 = 254;
const WALL: u8 = 0;
const UNKNOWN: u8 = 205;

/// A generated floor.
#[derive(Debug, Clone)]
pub struct Floor {
    /// What it is, e.g. `office 14 rooms, turned 23°`.
    pub description: String,
    /// Grey rows, top row first.
    pub rows: Vec<Vec<u8>>,
    /// Rooms (offices: rooms plus the corridor; warehouses: 1).
    pub rooms: usize,
    /// Doors drawn.
    pub doors: usize,
}

/// splitmix64: a small, well-mixed, seedable generator (no dependency, stable across versions).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [a, b).
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn chance(&mut self, p: f64) -> bool {
        self.range(0.0, 1.0) < p
    }
}

struct Canvas {
    w: usize,
    h: usize,
    px: Vec<u8>,
}

impl Canvas {
    fn px(m: f64) -> i64 {
        (m / SCALE).round() as i64
    }
    /// Fills the rectangle [x0, x1) × [y0, y1) in metres (y up from the bottom row).
    fn rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, v: u8) {
        let (i0, i1) = (
            Self::px(x0.min(x1)).max(0),
            Self::px(x0.max(x1)).min(self.w as i64),
        );
        let (j0, j1) = (
            Self::px(y0.min(y1)).max(0),
            Self::px(y0.max(y1)).min(self.h as i64),
        );
        for j in j0..j1 {
            for i in i0..i1 {
                self.px[j as usize * self.w + i as usize] = v;
            }
        }
    }
    fn rows(&self) -> Vec<Vec<u8>> {
        (0..self.h)
            .rev()
            .map(|j| self.px[j * self.w..(j + 1) * self.w].to_vec())
            .collect()
    }
}

/// A wall from (x0, y0) to (x1, y1), axis-aligned, `t` m thick, with door gaps `(from, to)` along it.
fn wall(c: &mut Canvas, (x0, y0): (f64, f64), (x1, y1): (f64, f64), t: f64, gaps: &[(f64, f64)]) {
    let horizontal = (y1 - y0).abs() < 1e-9;
    let (a, b) = if horizontal {
        (x0.min(x1), x0.max(x1))
    } else {
        (y0.min(y1), y0.max(y1))
    };
    let mut cuts: Vec<(f64, f64)> = gaps.to_vec();
    cuts.sort_by(|p, q| p.0.total_cmp(&q.0));
    let mut from = a;
    for (g0, g1) in cuts.into_iter().chain(std::iter::once((b, b))) {
        if g0 > from {
            if horizontal {
                c.rect(from, y0 - t / 2.0, g0, y0 + t / 2.0, WALL);
            } else {
                c.rect(x0 - t / 2.0, from, x0 + t / 2.0, g0, WALL);
            }
        }
        from = from.max(g1);
    }
}

fn office(
    c: &mut Canvas,
    rng: &mut Rng,
    (bx0, by0, bx1, by1): (f64, f64, f64, f64),
) -> (usize, usize) {
    let t = rng.range(0.1, 0.25);
    let corridor = rng.range(1.6, 2.6);
    let cy = rng.range(by0 + 0.4 * (by1 - by0), by0 + 0.6 * (by1 - by0));
    let (c0, c1) = (cy - corridor / 2.0, cy + corridor / 2.0);
    let mut rooms = 1;
    let mut doors = 0;
    for (side, y_in, y_out) in [(0, c0, by0), (1, c1, by1)] {
        let mut x = bx0;
        let mut door_gaps = Vec::new();
        let mut prev_x: Option<f64> = None;
        while x < bx1 - 2.5 {
            let width = rng.range(3.0, 6.5).min(bx1 - x);
            let x_end = if bx1 - (x + width) < 2.5 {
                bx1
            } else {
                x + width
            };
            let door = rng.range(0.8, 1.2);
            let d0 = rng.range(x + 0.4, (x_end - door - 0.4).max(x + 0.4));
            door_gaps.push((d0, d0 + door));
            doors += 1;
            rooms += 1;
            if x_end < bx1 {
                // The wall between this room and the next, sometimes with a door.
                let gaps = if rng.chance(0.3) {
                    doors += 1;
                    let (lo, hi) = (y_in.min(y_out), y_in.max(y_out));
                    let d = rng.range(0.8, 1.2);
                    let g0 = rng.range(lo + 0.5, (hi - d - 0.5).max(lo + 0.5));
                    vec![(g0, g0 + d)]
                } else {
                    Vec::new()
                };
                wall(c, (x_end, y_in), (x_end, y_out), t, &gaps);
            }
            // Furniture: desks and cupboards away from the door.
            let (lo, hi) = (y_in.min(y_out), y_in.max(y_out));
            for _ in 0..(rng.next() % 3) {
                let (fw, fh) = (rng.range(0.5, 1.6), rng.range(0.4, 0.9));
                let fx = rng.range(x + 0.3, (x_end - fw - 0.3).max(x + 0.3));
                let near_wall = if rng.chance(0.5) {
                    lo + 0.15
                } else {
                    hi - fh - 0.15
                };
                let fy = if side == 0 {
                    near_wall.min(hi - fh - 1.2)
                } else {
                    near_wall.max(lo + 1.2)
                };
                c.rect(fx, fy, fx + fw, fy + fh, WALL);
            }
            prev_x = Some(x_end);
            x = x_end;
        }
        let _ = prev_x;
        wall(c, (bx0, y_in), (bx1, y_in), t, &door_gaps);
    }
    (rooms, doors)
}

fn warehouse(
    c: &mut Canvas,
    rng: &mut Rng,
    (bx0, by0, bx1, by1): (f64, f64, f64, f64),
) -> (usize, usize) {
    let aisle = rng.range(2.4, 3.6);
    let depth = rng.range(0.9, 1.3);
    let margin = rng.range(2.5, 4.0);
    let mut y = by0 + margin;
    while y + depth < by1 - margin {
        // A row of racks, broken into bays with cross aisles.
        let mut x = bx0 + margin;
        while x < bx1 - margin - 2.0 {
            let len = rng.range(6.0, 14.0).min(bx1 - margin - x);
            c.rect(x, y, x + len, y + depth, WALL);
            x += len + rng.range(2.4, 3.5);
        }
        y += depth + aisle;
    }
    for _ in 0..(rng.next() % 6) {
        let (px, py) = (
            rng.range(bx0 + 1.0, bx1 - 1.0),
            rng.range(by0 + 0.6, by0 + margin - 0.8),
        );
        c.rect(px - 0.2, py - 0.2, px + 0.2, py + 0.2, WALL);
    }
    (1, 0)
}

/// The floor of `seed`: seeds ≡ 0 (mod 4) are warehouses, the others offices; seeds ≡ 2 (mod 3) are
/// turned by an odd angle.
pub fn generate(seed: u64) -> Floor {
    let mut rng = Rng(seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ 0x5EED);
    let is_warehouse = seed.is_multiple_of(4);
    let (bw, bh) = if is_warehouse {
        (rng.range(30.0, 55.0), rng.range(20.0, 40.0))
    } else {
        (rng.range(18.0, 50.0), rng.range(11.0, 22.0))
    };
    let pad = rng.range(1.0, 3.0);
    let (w, h) = ((bw + 2.0 * pad) / SCALE, (bh + 2.0 * pad) / SCALE);
    let mut c = Canvas {
        w: w as usize,
        h: h as usize,
        px: vec![UNKNOWN; w as usize * h as usize],
    };
    let b = (pad, pad, pad + bw, pad + bh);
    c.rect(b.0, b.1, b.2, b.3, FREE);
    let (rooms, doors) = if is_warehouse {
        warehouse(&mut c, &mut rng, b)
    } else {
        office(&mut c, &mut rng, b)
    };
    // Outer walls, with short breaks where the scan saw through (too narrow to drive through).
    let t = rng.range(0.15, 0.3);
    for (a, z) in [
        ((b.0, b.1), (b.2, b.1)),
        ((b.0, b.3), (b.2, b.3)),
        ((b.0, b.1), (b.0, b.3)),
        ((b.2, b.1), (b.2, b.3)),
    ] {
        let len = (z.0 - a.0).abs().max((z.1 - a.1).abs());
        let gaps: Vec<(f64, f64)> = (0..(rng.next() % 4))
            .map(|_| {
                let g =
                    rng.range(0.0, len - 0.2) + if (z.1 - a.1).abs() < 1e-9 { a.0 } else { a.1 };
                (g, g + rng.range(0.05, 0.15))
            })
            .collect();
        wall(&mut c, a, z, t, &gaps);
    }
    // Ragged walls: wall pixels bleed into their neighbours; speckle in the free space.
    let (cw, ch) = (c.w, c.h);
    let snapshot = c.px.clone();
    for j in 1..ch - 1 {
        for i in 1..cw - 1 {
            let k = j * cw + i;
            if snapshot[k] == WALL && rng.chance(0.08) {
                let n = [k - 1, k + 1, k - cw, k + cw][(rng.next() % 4) as usize];
                c.px[n] = WALL;
            } else if snapshot[k] == FREE && rng.chance(0.0008) {
                c.px[k] = if rng.chance(0.5) { WALL } else { UNKNOWN };
            }
        }
    }
    let mut rows = c.rows();
    let mut description = if is_warehouse {
        format!("warehouse {bw:.0} m x {bh:.0} m")
    } else {
        format!("office {bw:.0} m x {bh:.0} m, {} rooms", rooms - 1)
    };
    if seed % 3 == 2 {
        let angle = rng.range(10.0, 40.0);
        rows = turn(&rows, angle.to_radians());
        description += &format!(", turned {angle:.0} deg");
    }
    Floor {
        description,
        rows,
        rooms,
        doors,
    }
}

/// The grey rows turned by `angle` about their centre onto a canvas that holds them (nearest
/// neighbour; the new corners are unknown).
fn turn(rows: &[Vec<u8>], angle: f64) -> Vec<Vec<u8>> {
    let (h, w) = (rows.len() as f64, rows[0].len() as f64);
    let (s, c) = angle.sin_cos();
    let (nw, nh) = (
        (w * c.abs() + h * s.abs()).ceil(),
        (w * s.abs() + h * c.abs()).ceil(),
    );
    (0..nh as usize)
        .map(|r| {
            (0..nw as usize)
                .map(|q| {
                    let (x, y) = (q as f64 + 0.5 - nw / 2.0, r as f64 + 0.5 - nh / 2.0);
                    let (u, v) = (c * x + s * y + w / 2.0, -s * x + c * y + h / 2.0);
                    if u >= 0.0 && v >= 0.0 && u < w && v < h {
                        rows[v as usize][u as usize]
                    } else {
                        UNKNOWN
                    }
                })
                .collect()
        })
        .collect()
}

impl Floor {
    /// The floor as a map source (unknown and occupied are not floor), origin at (0, 0).
    pub fn source(&self) -> MapSource {
        let t = crate::rosmap::Thresholds::default();
        MapSource::Occupancy {
            rows: self
                .rows
                .iter()
                .map(|r| {
                    r.iter()
                        .map(|&v| t.classify(v, 255) != crate::rosmap::Occupancy::Free)
                        .collect()
                })
                .collect(),
            scale: SCALE,
            origin: Point::new(0.0, 0.0),
            yaw: 0.0,
        }
    }

    /// The floor as a binary PGM (P5) image.
    pub fn pgm(&self) -> Vec<u8> {
        let (w, h) = (self.rows.first().map_or(0, Vec::len), self.rows.len());
        let mut out = format!("P5\n{w} {h}\n255\n").into_bytes();
        for r in &self.rows {
            out.extend_from_slice(r);
        }
        out
    }

    /// The ROS YAML that goes with [`Floor::pgm`] saved as `image`.
    pub fn yaml(&self, image: &str) -> String {
        format!("image: {image}\nmode: trinary\nresolution: {SCALE}\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floors_are_deterministic_varied_and_realistic() {
        let a = generate(7);
        assert_eq!(a.rows, generate(7).rows);
        assert_ne!(a.rows, generate(8).rows);
        for seed in 1..=30 {
            let f = generate(seed);
            let (w, h) = (f.rows[0].len(), f.rows.len());
            assert!(w <= 1500 && h <= 1500, "{seed}: {w} x {h}");
            let count = |v: u8| f.rows.iter().flatten().filter(|&&p| p == v).count();
            let (free, unknown, wall) = (count(FREE), count(UNKNOWN), count(WALL));
            assert!(free > w * h / 5, "{seed}: {free} free of {}", w * h);
            assert!(unknown > 0 && wall > 0, "{seed}");
            if !seed.is_multiple_of(4) {
                assert!(
                    f.rooms >= 4 && f.doors >= f.rooms - 1,
                    "{seed}: {} rooms {} doors",
                    f.rooms,
                    f.doors
                );
            }
        }
        // The PGM decodes back to the same classes.
        let f = generate(3);
        let rows = crate::rosmap::decode_occupancy(&f.pgm(), &Default::default(), usize::MAX)
            .expect("pgm");
        match f.source() {
            MapSource::Occupancy { rows: r, .. } => assert_eq!(rows, r),
            other => panic!("{other:?}"),
        }
    }
}
