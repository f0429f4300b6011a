//! Where the independent checker finds floor missed on a generated floor of the corpus.
//!
//! Plans `floors::generate(SEED)` as `lemon bench` does (default start, the time limit on the wall
//! clock), checks the plan with [`check_plan_pixels`], and sorts every missed pixel by the
//! non-floor component nearest to it (8-connected, 4-neighbour distance): a *speck* (at most
//! [`SPECK_MAX_PIXELS`] pixels, as the wall stage's specks), a *small* component (at most 400
//! pixels: furniture, racks, wall stubs) or a *wall* (anything larger), and by that distance.
//! Before that table it counts the missed pixels that no collision-free pose of the body brushes
//! (pose centres on the reachable floor's pixel centres, headings every 10°, turning radius and
//! connectivity ignored: floor out of this robot's reach; since the checker judges reachability
//! from the body's poses, these are few), which are left out of the table, and the missed pixels
//! that the planner's own bitmap counts swept or not reachable.
//!
//! ```text
//! cargo run --release -p transhumus-lemon --example misses -- SEED [PRESET] [TIME_LIMIT_S]
//! ```
//!
//! `PRESET` is `scrubber` or `home` (default `home`), the time limit defaults to 10 s.

use std::collections::VecDeque;
use std::time::Instant;
use transhumus_lemon::bitmap::{CLEANED, NEIGHBOURS_8, REACHABLE};
use transhumus_lemon::budget::Fraction;
use transhumus_lemon::check::{check_plan_pixels, CheckGrid, PixelVerdict};
use transhumus_lemon::geom::pose;
use transhumus_lemon::lanes::{brush_band, LaneKind, SPECK_MAX_PIXELS};
use transhumus_lemon::output::PlanDocument;
use transhumus_lemon::robot::RobotConfig;
use transhumus_lemon::{build_bitmap, floors, plan, PlanRequest};

/// Largest component counted as small (pixels).
const SMALL_MAX_PIXELS: usize = 400;
/// Upper ends (m) of the distance bins; the last bin is everything beyond.
const DIST_BINS_M: [f64; 3] = [0.1, 0.3, 0.6];

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "usage: misses SEED [scrubber|home] [TIME_LIMIT_S]";
    let seed: u64 = args.get(1).ok_or_else(|| anyhow::anyhow!(usage))?.parse()?;
    let preset = args.get(2).map(String::as_str).unwrap_or("home");
    let limit: f64 = match args.get(3) {
        Some(s) => s.parse()?,
        None => 10.0,
    };
    let robot = RobotConfig::preset(preset).ok_or_else(|| anyhow::anyhow!(usage))?;

    let floor = floors::generate(seed);
    let src = floor.source();
    let t0 = Instant::now();
    let budget = Fraction(|| t0.elapsed().as_secs_f64() / limit);
    let bm = build_bitmap(&src, &[])?;
    let req = PlanRequest {
        robot,
        ..Default::default()
    };
    let p = plan(bm, &req, &mut |_, _| {}, &budget)?;
    let secs = t0.elapsed().as_secs_f64();
    let doc = PlanDocument::new(&p, Some(secs));
    let grid = CheckGrid::from_source(&src)?;
    let (report, verdicts) = check_plan_pixels(&serde_json::to_value(&doc)?, &grid)?;

    let (w, h) = (grid.width, grid.height);
    let neighbours4 = |k: usize| {
        let (i, j) = (k % w, k / w);
        [
            (i > 0).then(|| k - 1),
            (i + 1 < w).then(|| k + 1),
            (j > 0).then(|| k - w),
            (j + 1 < h).then(|| k + w),
        ]
        .into_iter()
        .flatten()
    };
    // Non-floor components (8-connected) and their sizes.
    let mut comp = vec![usize::MAX; w * h];
    let mut sizes = Vec::new();
    for k0 in 0..w * h {
        if grid.free[k0] || comp[k0] != usize::MAX {
            continue;
        }
        let id = sizes.len();
        comp[k0] = id;
        let mut stack = vec![k0];
        let mut n = 0;
        while let Some(k) = stack.pop() {
            n += 1;
            let (i, j) = ((k % w) as isize, (k / w) as isize);
            for (di, dj) in NEIGHBOURS_8 {
                let (a, b) = (i + di, j + dj);
                if a < 0 || b < 0 || a >= w as isize || b >= h as isize {
                    continue;
                }
                let m = b as usize * w + a as usize;
                if !grid.free[m] && comp[m] == usize::MAX {
                    comp[m] = id;
                    stack.push(m);
                }
            }
        }
        sizes.push(n);
    }
    // Nearest non-floor component of every pixel and the distance to it (breadth first).
    let mut nearest = comp.clone();
    let mut dist = vec![u32::MAX; w * h];
    let mut queue = VecDeque::new();
    for (k, d) in dist.iter_mut().enumerate() {
        if !grid.free[k] {
            *d = 0;
            queue.push_back(k);
        }
    }
    while let Some(k) = queue.pop_front() {
        for m in neighbours4(k) {
            if dist[m] == u32::MAX {
                dist[m] = dist[k] + 1;
                nearest[m] = nearest[k];
                queue.push_back(m);
            }
        }
    }
    let specks = sizes.iter().filter(|&&s| s <= SPECK_MAX_PIXELS).count();

    // Missed pixels that no collision-free pose of the body brushes (centres on the pixel centres
    // of the floor the checker finds reachable, headings every 10°, the widest strip: from the
    // side brush's tip to the main brush's left edge), turning radius and connectivity ignored:
    // floor that this robot's brushes cannot reach at all (the checker's reachability, from the
    // body's poses too, counts little of it).
    let bm = build_bitmap(&src, &[])?;
    let (a, b) = brush_band(Some(LaneKind::Wall), &req.robot, bm.res).expect("a wall band");
    let centre = |k: usize| {
        let (u, v) = (
            ((k % w) as f64 + 0.5) * grid.res,
            ((k / w) as f64 + 0.5) * grid.res,
        );
        let (sy, cy) = grid.yaw.sin_cos();
        (
            grid.origin.x + u * cy - v * sy,
            grid.origin.y + u * sy + v * cy,
        )
    };
    let pixel_of = |x: f64, y: f64| -> Option<usize> {
        let (dx, dy) = (x - grid.origin.x, y - grid.origin.y);
        let (sy, cy) = grid.yaw.sin_cos();
        let (u, v) = (dx * cy + dy * sy, -dx * sy + dy * cy);
        let (i, j) = ((u / grid.res).floor(), (v / grid.res).floor());
        (i >= 0.0 && j >= 0.0 && (i as usize) < w && (j as usize) < h)
            .then(|| j as usize * w + i as usize)
    };
    // Only centres within reach of a missed pixel: a box of the strip's reach around them.
    let reach_px = (a.abs().max(b.abs()) / grid.res).ceil() as usize + 1;
    let mut near_missed = vec![false; w * h];
    for k in (0..w * h).filter(|&k| verdicts[k] == PixelVerdict::Missed) {
        let (i, j) = (k % w, k / w);
        for jj in j.saturating_sub(reach_px)..(j + reach_px + 1).min(h) {
            for ii in i.saturating_sub(reach_px)..(i + reach_px + 1).min(w) {
                near_missed[jj * w + ii] = true;
            }
        }
    }
    let mut brushable = vec![false; w * h];
    let steps = ((b - a) / (grid.res / 2.0)).ceil() as usize;
    for k in (0..w * h).filter(|&k| {
        near_missed[k] && matches!(verdicts[k], PixelVerdict::Missed | PixelVerdict::Cleaned)
    }) {
        let (x, y) = centre(k);
        for t in 0..36 {
            let heading = t as f64 * 10f64.to_radians();
            let q = pose(x, y, heading);
            if !bm.footprint_free(&q, &req.robot) {
                continue;
            }
            let (sn, cs) = heading.sin_cos();
            for s in 0..=steps {
                let off = a + (b - a) * s as f64 / steps as f64;
                if let Some(m) = pixel_of(x - sn * off, y + cs * off) {
                    brushable[m] = true;
                }
            }
        }
    }
    // What the planner's own bitmap says of the pixels the checker found missed.
    let (mut planner_swept, mut planner_unreachable) = (0usize, 0usize);
    for k in (0..w * h).filter(|&k| verdicts[k] == PixelVerdict::Missed) {
        let (x, y) = centre(k);
        match p
            .bitmap
            .world_to_pixel(&transhumus_lemon::geom::Point::new(x, y))
        {
            Some((i, j)) => {
                let l = p.bitmap.label(i, j);
                if l & REACHABLE == 0 {
                    planner_unreachable += 1;
                } else if l & CLEANED != 0 {
                    planner_swept += 1;
                }
            }
            None => planner_unreachable += 1,
        }
    }
    let mut table = [[0usize; DIST_BINS_M.len() + 1]; 3];
    let mut missed = 0;
    let mut out_of_reach = 0;
    for k in (0..w * h).filter(|&k| verdicts[k] == PixelVerdict::Missed) {
        missed += 1;
        if !brushable[k] {
            out_of_reach += 1;
            continue;
        }
        let class = match nearest.get(k).and_then(|&c| sizes.get(c)) {
            Some(&s) if s <= SPECK_MAX_PIXELS => 0,
            Some(&s) if s <= SMALL_MAX_PIXELS => 1,
            _ => 2,
        };
        let d = dist[k] as f64 * grid.res;
        let bin = DIST_BINS_M
            .iter()
            .position(|&b| d <= b)
            .unwrap_or(DIST_BINS_M.len());
        table[class][bin] += 1;
    }
    println!(
        "floor {seed}, {preset}: {secs:.2} s, checker {:.4}, planner {:.4}, missed {missed} px \
         ({:.1} m²), {specks} specks, cut {:?}",
        report.coverage,
        doc.metrics.coverage,
        missed as f64 * grid.res * grid.res,
        doc.metrics.cut
    );
    println!(
        "  of which no free pose brushes {out_of_reach} px ({:.1} %, {:.4} of the reachable floor); \
         the others by nearest non-floor:",
        100.0 * out_of_reach as f64 / missed.max(1) as f64,
        out_of_reach as f64 * grid.res * grid.res / report.reachable_area_m2.max(1e-9)
    );
    println!(
        "  the planner counts {planner_swept} of the missed px swept and {planner_unreachable} not \
         reachable"
    );
    println!(
        "missed pixels by nearest non-floor: d <= {} m | <= {} m | <= {} m | beyond | share",
        DIST_BINS_M[0], DIST_BINS_M[1], DIST_BINS_M[2]
    );
    for (name, row) in ["speck", "small", "wall"].iter().zip(table) {
        let share = 100.0 * row.iter().sum::<usize>() as f64 / missed.max(1) as f64;
        println!(
            "  {name:6} {:7} {:7} {:7} {:7}  {share:5.1} %",
            row[0], row[1], row[2], row[3]
        );
    }
    Ok(())
}
