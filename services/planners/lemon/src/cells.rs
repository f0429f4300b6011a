//! Decomposition of the surface into cells, each swept in its own direction (beyond the
//! thesis, after its section C.8.2): the lanes of the dominant direction are grouped into
//! boustrophedon cells (a cell ends where a lane line splits or merges), and each cell is
//! re-swept along whichever candidate direction needs the least estimated time without
//! losing coverage.

use crate::bitmap::{Bitmap, CLEANED, REACHABLE};
use crate::curves::{dubins, reeds_shepp};
use crate::geom::pose;
use crate::geom::{Point, Pose};
use crate::lanes::{surface_lanes, Lane};
use crate::robot::RobotConfig;
use std::f64::consts::PI;

/// Summary of one cell.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CellInfo {
    /// Cell number.
    pub id: usize,
    /// Sweep direction chosen, in the map frame (rad, modulo pi).
    pub direction: f64,
    /// Lanes of the cell.
    pub lanes: usize,
    /// Estimated sweep time of the cell with the chosen direction (s).
    pub estimated_time: f64,
    /// Same with the dominant direction (s).
    pub dominant_time: f64,
}

/// Groups lanes of one direction into boustrophedon cells: returns the cell index of each
/// lane. Lanes are first sorted by their offset across the sweep direction.
pub fn group_cells(lanes: &[Lane], dir: f64, spacing: f64) -> Vec<usize> {
    let (s, c) = dir.sin_cos();
    // (line index, along start, along end, lane index)
    let mut items: Vec<(i64, f64, f64, usize)> = lanes
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let a = l.start();
            let b = l.end();
            let off = -a.x * s + a.y * c;
            let (u0, u1) = (a.x * c + a.y * s, b.x * c + b.y * s);
            ((off / spacing).round() as i64, u0.min(u1), u0.max(u1), k)
        })
        .collect();
    items.sort_by(|x, y| x.0.cmp(&y.0).then(x.1.total_cmp(&y.1)));
    let mut cell_of = vec![usize::MAX; lanes.len()];
    let mut n_cells = 0;
    // Previous line's segments with their cell.
    let mut prev: Vec<(f64, f64, usize)> = Vec::new();
    let mut prev_line = i64::MIN;
    let mut i = 0;
    while i < items.len() {
        let line = items[i].0;
        let mut cur: Vec<(f64, f64, usize)> = Vec::new();
        let mut j = i;
        while j < items.len() && items[j].0 == line {
            j += 1;
        }
        let adjacent = line == prev_line + 1;
        for it in &items[i..j] {
            let overl = |a: &(f64, f64, usize)| a.0 < it.2 && it.1 < a.1;
            let ups: Vec<&(f64, f64, usize)> = if adjacent {
                prev.iter().filter(|p| overl(p)).collect()
            } else {
                Vec::new()
            };
            // Unique overlap in both directions keeps the cell going, unless the extent
            // changes sharply (the shape of the area changes, so may its best direction).
            let cell = if ups.len() == 1 {
                let up = ups[0];
                let downs = items[i..j]
                    .iter()
                    .filter(|o| up.0 < o.2 && o.1 < up.1)
                    .count();
                let overlap = up.1.min(it.2) - up.0.max(it.1);
                let longest = (up.1 - up.0).max(it.2 - it.1);
                if downs == 1 && overlap >= 0.6 * longest {
                    up.2
                } else {
                    n_cells += 1;
                    n_cells - 1
                }
            } else {
                n_cells += 1;
                n_cells - 1
            };
            cell_of[it.3] = cell;
            cur.push((it.1, it.2, cell));
        }
        prev = cur;
        prev_line = line;
        i = j;
    }
    cell_of
}

fn turn_time(robot: &RobotConfig, spacing: f64) -> f64 {
    let a = pose(0.0, 0.0, 0.0);
    let b = pose(0.0, spacing, PI);
    let du = dubins(&a, &b, robot.turning_radius).length() / robot.speed;
    let rs = reeds_shepp(&a, &b, robot.turning_radius);
    let rt = rs.length() / robot.speed + rs.cusps() as f64 * robot.effective_cusp_time();
    du.min(rt)
}

fn sweep_time(lanes: &[Lane], robot: &RobotConfig, turn: f64) -> f64 {
    lanes.iter().map(|l| l.length() / robot.speed).sum::<f64>() + turn * lanes.len() as f64
}

fn gain(bm: &Bitmap, lanes: &[Lane], band: (f64, f64)) -> usize {
    // The distinct pixels, sorted and deduplicated (a hash set before: the same count).
    let mut seen = Vec::new();
    for l in lanes {
        for q in l.poses.iter().step_by(2) {
            let n = ((band.1 - band.0) / bm.res).ceil() as usize;
            let (s, c) = q.heading.sin_cos();
            for t in 0..=n {
                let lat = band.0 + (band.1 - band.0) * t as f64 / n as f64;
                // `q.local_to_world(0.0, lat)`, the sine and cosine taken once.
                if let Some((i, j)) = bm.world_to_pixel(&Point::new(q.x - lat * s, q.y + lat * c)) {
                    let lab = bm.label(i, j);
                    if lab & REACHABLE != 0 && lab & CLEANED == 0 {
                        seen.push(bm.idx(i, j));
                    }
                }
            }
        }
    }
    seen.sort_unstable();
    seen.dedup();
    seen.len()
}

/// Surface lanes with a per-cell sweep direction. `dominant_local` and `candidates_local`
/// are directions in the grid frame. Marks the chosen lanes CLEANED. Once `budget` is exhausted the
/// remaining cells keep the dominant direction; the returned flag says whether that happened.
pub fn cellular_surface_lanes(
    bm: &mut Bitmap,
    robot: &RobotConfig,
    dominant_local: f64,
    candidates_local: &[f64],
    budget: &dyn crate::budget::Budget,
) -> (Vec<Lane>, Vec<CellInfo>, bool) {
    let mut cut = false;
    let spacing = (robot.main_brush_width - bm.res).max(bm.res);
    let base = surface_lanes(bm, robot, dominant_local, None, false);
    let dir_world = dominant_local + bm.angle;
    let cell_of = group_cells(&base, dir_world, spacing);
    let n_cells = cell_of
        .iter()
        .copied()
        .filter(|&c| c != usize::MAX)
        .max()
        .map(|m| m + 1)
        .unwrap_or(0);
    let turn = turn_time(robot, spacing);
    let band = (-robot.main_brush_width / 2.0, robot.main_brush_width / 2.0);
    let mut dirs: Vec<f64> = vec![dominant_local, dominant_local + PI / 2.0];
    for &d in candidates_local.iter().take(4) {
        let close = dirs.iter().any(|&e| {
            let diff = (e - d).rem_euclid(PI);
            diff.min(PI - diff) < 5f64.to_radians()
        });
        if !close {
            dirs.push(d);
        }
    }
    let mut out = Vec::new();
    let mut infos = Vec::new();
    // Each lane of the dominant sweep is moved into its cell, not copied: on the 200 m × 80 m
    // split map the home robot's lanes hold 2 million poses, and a copy of them all was a sixth of
    // the peak memory.
    let mut base: Vec<Option<Lane>> = base.into_iter().map(Some).collect();
    for cell in 0..n_cells {
        let owned: Vec<Lane> = base
            .iter_mut()
            .zip(&cell_of)
            .filter(|(_, &c)| c == cell)
            .filter_map(|(l, _)| l.take())
            .collect();
        let members = &owned;
        let base_time = sweep_time(&owned, robot, turn);
        if members.len() < 3 || cut || budget.exhausted() {
            cut |= members.len() >= 3;
            push_cell(
                bm,
                &mut out,
                &mut infos,
                cell,
                (base_time, dominant_local, owned),
                base_time,
                band,
            );
            continue;
        }
        // Centre positions allowed in this cell: the strips between its lanes.
        let mut mask = vec![false; bm.width * bm.height];
        let ext = (robot.length / 2.0 / (bm.res / 2.0)).ceil() as i64;
        for l in members {
            // The lane extended at both ends by half a body length.
            let (a, b) = (l.start(), l.end());
            let step = bm.res / 2.0;
            let ahead: Vec<Pose> = (1..=ext)
                .map(|k| {
                    crate::curves::advance(
                        &b,
                        crate::curves::SegKind::Straight,
                        k as f64 * step,
                        1.0,
                    )
                })
                .chain((1..=ext).map(|k| {
                    crate::curves::advance(
                        &a,
                        crate::curves::SegKind::Straight,
                        -(k as f64) * step,
                        1.0,
                    )
                }))
                .collect();
            for q in l.poses.iter().chain(ahead.iter()) {
                let n = (spacing / bm.res).ceil() as usize * 2;
                let (s, c) = q.heading.sin_cos();
                for t in 0..=n {
                    let lat =
                        -spacing / 2.0 - bm.res + (spacing + 2.0 * bm.res) * t as f64 / n as f64;
                    let p = Point::new(q.x - lat * s, q.y + lat * c);
                    if let Some((i, j)) = bm.world_to_pixel(&p) {
                        mask[bm.idx(i, j)] = true;
                    }
                }
            }
        }
        // The dominant lanes' gain is counted only when a candidate is fast enough to need it
        // (on the 200 m × 80 m split map none is, and the count was a sixth of the cells' time).
        let mut base_gain: Option<usize> = None;
        let mut best = (base_time, dominant_local, owned);
        for &d in dirs.iter().skip(1) {
            if budget.exhausted() {
                cut = true;
                break;
            }
            let cand = surface_lanes(bm, robot, d, Some(&mask), false);
            if cand.is_empty() {
                continue;
            }
            let t = sweep_time(&cand, robot, turn);
            if t < 0.9 * best.0 {
                // Still the dominant lanes in `best`: a candidate replaces them only after the
                // gain is counted.
                let base_gain = *base_gain.get_or_insert_with(|| gain(bm, &best.2, band));
                if gain(bm, &cand, band) as f64 >= 0.95 * base_gain as f64 {
                    best = (t, d, cand);
                }
            }
        }
        push_cell(bm, &mut out, &mut infos, cell, best, base_time, band);
    }
    (out, infos, cut)
}

/// Keeps the lanes chosen for a cell (sweeping them CLEANED) and its description.
fn push_cell(
    bm: &mut Bitmap,
    out: &mut Vec<Lane>,
    infos: &mut Vec<CellInfo>,
    cell: usize,
    (t, d, lanes): (f64, f64, Vec<Lane>),
    base_time: f64,
    band: (f64, f64),
) {
    infos.push(CellInfo {
        id: cell,
        direction: (d + bm.angle).rem_euclid(PI),
        lanes: lanes.len(),
        estimated_time: t,
        dominant_time: base_time,
    });
    for mut l in lanes {
        l.cell = Some(cell);
        bm.sweep_band(&l.poses, band.0, band.1, CLEANED, 0);
        out.push(l);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Point;
    use crate::lanes::{LaneKind, LaneShape};

    fn lane(y: f64, x0: f64, x1: f64) -> Lane {
        Lane {
            kind: LaneKind::Surface,
            shape: LaneShape::Line,
            poses: vec![pose(x0, y, 0.0), pose(x1, y, 0.0)],
            reversible: true,
            cell: None,
        }
    }

    #[test]
    fn split_around_an_obstacle_makes_cells() {
        // Lines 0-2 full width, lines 3-5 split in two by an obstacle, lines 6-7 full.
        let mut lanes = Vec::new();
        for k in 0..3 {
            lanes.push(lane(k as f64, 0.0, 10.0));
        }
        for k in 3..6 {
            lanes.push(lane(k as f64, 0.0, 4.0));
            lanes.push(lane(k as f64, 6.0, 10.0));
        }
        for k in 6..8 {
            lanes.push(lane(k as f64, 0.0, 10.0));
        }
        let cells = group_cells(&lanes, 0.0, 1.0);
        // Bottom, left, right, top.
        let distinct: std::collections::HashSet<usize> = cells.iter().copied().collect();
        assert_eq!(distinct.len(), 4, "{cells:?}");
        assert_eq!(cells[0], cells[2]);
        assert_eq!(cells[3], cells[5]);
        assert_ne!(cells[3], cells[4]);
        assert_ne!(cells[0], cells[9]);
        assert_eq!(cells[9], cells[10]);
        // A sharp change of extent also starts a cell.
        let lanes = vec![
            lane(0.0, 0.0, 10.0),
            lane(1.0, 0.0, 10.0),
            lane(2.0, 0.0, 3.0),
            lane(3.0, 0.0, 3.0),
        ];
        let cells = group_cells(&lanes, 0.0, 1.0);
        assert_eq!(cells[0], cells[1]);
        assert_eq!(cells[2], cells[3]);
        assert_ne!(cells[1], cells[2]);
        let _ = Point::new(0.0, 0.0);
    }
}
