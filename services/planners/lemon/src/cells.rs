//! Decomposition of the surface into cells, each swept in its own direction (beyond the
//! thesis, after its section C.8.2): the lanes of the dominant direction are grouped into
//! boustrophedon cells (a cell ends where a lane line splits or merges), and each cell is
//! re-swept along whichever candidate direction needs the least estimated time without
//! losing coverage.

use crate::bitmap::{band_offsets, Bitmap, CLEANED, REACHABLE};
use crate::curves::{dubins, reeds_shepp};
use crate::geom::pose;
use crate::geom::{HeadingTrig, Point, Pose};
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
    let lats = band_offsets(band.0, band.1, bm.res);
    let mut trig = HeadingTrig::default();
    for l in lanes {
        for q in l.poses.iter().step_by(2) {
            let (s, c) = trig.of(q.heading);
            for &lat in &lats {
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
/// are directions in the grid frame. The chosen lanes are marked CLEANED only where a later cell's
/// trial of other directions reads the floor near them (see `Deferred`), so CLEANED is left
/// incomplete: the caller sweeps the final path afresh. Once `budget` is exhausted the remaining
/// cells keep the dominant direction; the returned flag says whether that happened.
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
    let mut deferred = Deferred::default();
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
                &mut out,
                &mut infos,
                &mut deferred,
                cell,
                (base_time, dominant_local, owned),
                base_time,
                bm.angle,
            );
            continue;
        }
        // The poses whose sweep can flag a pixel the trials below read. The mask's pixels lie
        // within half a body length (the extensions) and half a spacing and two pixels of the
        // lanes' poses, its box one pixel more; the trials read CLEANED within half a brush and a
        // pixel of stations in that box, and a pose flags pixels within half a brush and a pixel.
        let half_brush = band.1.max(-band.0);
        let reach = robot.length / 2.0 + bm.res + spacing / 2.0 + 2.0 * half_brush + 6.0 * bm.res;
        let region = members
            .iter()
            .map(|l| Bounds::of(&l.poses))
            .reduce(Bounds::union)
            .map(|b| b.grown(reach));
        if let Some(region) = region {
            deferred.sweep_near(bm, &out, region, band);
        }
        // Centre positions allowed in this cell: the strips between its lanes.
        let mut mask = vec![false; bm.width * bm.height];
        let ext = (robot.length / 2.0 / (bm.res / 2.0)).ceil() as i64;
        // Across each pose: a spacing and a pixel either side, in steps of about half a pixel.
        let n = (spacing / bm.res).ceil() as usize * 2;
        let mask_lats: Vec<f64> = (0..=n)
            .map(|t| -spacing / 2.0 - bm.res + (spacing + 2.0 * bm.res) * t as f64 / n as f64)
            .collect();
        let mut trig = HeadingTrig::default();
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
                let (s, c) = trig.of(q.heading);
                for &lat in &mask_lats {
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
        push_cell(
            &mut out,
            &mut infos,
            &mut deferred,
            cell,
            best,
            base_time,
            bm.angle,
        );
    }
    (out, infos, cut)
}

/// Keeps the lanes chosen for a cell (their sweep deferred) and its description.
#[allow(clippy::too_many_arguments)]
fn push_cell(
    out: &mut Vec<Lane>,
    infos: &mut Vec<CellInfo>,
    deferred: &mut Deferred,
    cell: usize,
    (t, d, lanes): (f64, f64, Vec<Lane>),
    base_time: f64,
    grid_angle: f64,
) {
    infos.push(CellInfo {
        id: cell,
        direction: (d + grid_angle).rem_euclid(PI),
        lanes: lanes.len(),
        estimated_time: t,
        dominant_time: base_time,
    });
    for mut l in lanes {
        l.cell = Some(cell);
        deferred.push(&l);
        out.push(l);
    }
}

/// An axis-aligned box of the map frame (m).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bounds {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
}

impl Bounds {
    /// The box of the poses' positions (an empty box, which meets nothing, for no pose).
    fn of(poses: &[Pose]) -> Bounds {
        let empty = Bounds {
            x0: f64::INFINITY,
            x1: f64::NEG_INFINITY,
            y0: f64::INFINITY,
            y1: f64::NEG_INFINITY,
        };
        poses.iter().fold(empty, |b, q| Bounds {
            x0: b.x0.min(q.x),
            x1: b.x1.max(q.x),
            y0: b.y0.min(q.y),
            y1: b.y1.max(q.y),
        })
    }

    /// The smallest box holding both.
    fn union(self, o: Bounds) -> Bounds {
        Bounds {
            x0: self.x0.min(o.x0),
            x1: self.x1.max(o.x1),
            y0: self.y0.min(o.y0),
            y1: self.y1.max(o.y1),
        }
    }

    /// The box grown by `m` on every side.
    fn grown(self, m: f64) -> Bounds {
        Bounds {
            x0: self.x0 - m,
            x1: self.x1 + m,
            y0: self.y0 - m,
            y1: self.y1 + m,
        }
    }

    /// True when the point is inside (or on the edge).
    fn holds(&self, x: f64, y: f64) -> bool {
        self.x0 <= x && x <= self.x1 && self.y0 <= y && y <= self.y1
    }

    /// True when the boxes share a point.
    fn meets(&self, o: &Bounds) -> bool {
        self.x0 <= o.x1 && o.x0 <= self.x1 && self.y0 <= o.y1 && o.y0 <= self.y1
    }

    /// True when `o` lies inside.
    fn contains(&self, o: &Bounds) -> bool {
        self.x0 <= o.x0 && o.x1 <= self.x1 && self.y0 <= o.y0 && o.y1 <= self.y1
    }
}

/// The chosen lanes' CLEANED sweeps, put off until a later cell's trial reads the floor near them.
/// Only those trials (the candidate lanes' gains and the lazily counted dominant gain) read CLEANED
/// before the planner clears it for the final path's sweep, and a sweep flags only pixels within
/// half a brush of the poses swept, so sweeping, before each trial, the poses within reach of the
/// cell leaves every pixel the trial reads as it was when all lanes were swept at once (sweeps
/// commute). On the 200 m × 80 m split map that skips most of the sweeps: its few cells meet
/// only along their borders.
#[derive(Debug, Default)]
struct Deferred {
    /// Index in the output of each lane not yet swept whole, with the box of its poses.
    pending: Vec<(usize, Bounds)>,
    /// Lanes pushed so far (the next lane's index in the output).
    pushed: usize,
}

impl Deferred {
    /// Records the next lane of the output.
    fn push(&mut self, lane: &Lane) {
        self.pending.push((self.pushed, Bounds::of(&lane.poses)));
        self.pushed += 1;
    }

    /// Sweeps (CLEANED, the band `band`) the pending lanes' poses inside `region`; a lane inside
    /// it is swept whole and no longer pending.
    fn sweep_near(&mut self, bm: &mut Bitmap, out: &[Lane], region: Bounds, band: (f64, f64)) {
        self.pending.retain(|&(k, b)| {
            if !region.meets(&b) {
                return true;
            }
            let poses = &out[k].poses;
            if region.contains(&b) {
                bm.sweep_band(poses, band.0, band.1, CLEANED, 0);
                return false;
            }
            let inside: Vec<Pose> = poses
                .iter()
                .filter(|q| region.holds(q.x, q.y))
                .copied()
                .collect();
            bm.sweep_band(&inside, band.0, band.1, CLEANED, 0);
            true
        });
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
    fn bounds_of_poses_grow_meet_and_contain() {
        let b = Bounds::of(&[pose(1.0, 2.0, 0.0), pose(3.0, -1.0, 1.0)]);
        assert_eq!(
            b,
            Bounds {
                x0: 1.0,
                x1: 3.0,
                y0: -1.0,
                y1: 2.0
            }
        );
        let g = b.grown(0.5);
        assert!(g.holds(0.5, 2.5) && !g.holds(0.4, 0.0));
        assert!(g.contains(&b) && !b.contains(&g));
        let far = Bounds::of(&[pose(3.6, 0.0, 0.0)]);
        assert!(g.meets(&far.grown(0.1)) && !g.meets(&far));
        assert_eq!(b.union(far).x1, 3.6);
        // No pose: meets nothing.
        assert!(!g.meets(&Bounds::of(&[])));
    }

    #[test]
    fn deferred_sweeps_leave_the_region_as_sweeping_everything() {
        // Ten horizontal lanes across a 12 m × 8 m room; a region over the room's left part.
        let (mut all, _) = crate::bitmap::tests_support::box_room(12.0, 8.0);
        let mut part = all.clone();
        let band = (-0.4, 0.4);
        let lanes: Vec<Lane> = (0..10)
            .map(|k| {
                let y = 0.6 + 0.7 * k as f64;
                let poses = (0..=400).map(|s| pose(1.0 + 0.025 * s as f64, y, 0.0));
                Lane {
                    poses: poses.collect(),
                    ..lane(y, 0.0, 1.0)
                }
            })
            .collect();
        let mut deferred = Deferred::default();
        for l in &lanes {
            all.sweep_band(&l.poses, band.0, band.1, CLEANED, 0);
            deferred.push(l);
        }
        // A region across the room's lower part holds four lanes, swept whole; one over the
        // upper left cuts the other six.
        let lower = Bounds {
            x0: -1.0,
            x1: 13.0,
            y0: -1.0,
            y1: 3.0,
        };
        deferred.sweep_near(&mut part, &lanes, lower, band);
        assert_eq!(deferred.pending.len(), 6);
        let upper_left = Bounds {
            x0: -1.0,
            x1: 5.0,
            y0: 3.0,
            y1: 9.0,
        };
        deferred.sweep_near(&mut part, &lanes, upper_left, band);
        assert_eq!(deferred.pending.len(), 6);
        let (mut same, mut swept) = (0, 0);
        for region in [lower, upper_left] {
            let inner = region.grown(-0.4 - 0.05);
            for j in 0..all.height {
                for i in 0..all.width {
                    let c = all.pixel_center(i, j);
                    if inner.holds(c.x, c.y) {
                        assert_eq!(all.label(i, j), part.label(i, j), "pixel ({i}, {j})");
                        same += 1;
                        swept += usize::from(all.label(i, j) & CLEANED != 0);
                    }
                }
            }
        }
        assert!(same > 1000 && swept > 500, "{same} {swept}");
        // The rest of the floor is left for later.
        assert!(part.count(CLEANED) < all.count(CLEANED));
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
