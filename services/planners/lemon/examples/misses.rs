//! Where the independent checker finds floor missed on a generated floor of the corpus.
//!
//! Plans `floors::generate(SEED)` as `lemon bench` does (default start, the time limit on the wall
//! clock), checks the plan with [`check_plan_pixels`], and sorts every missed pixel by the
//! non-floor component nearest to it (8-connected, 4-neighbour distance): a *speck* (at most
//! [`SPECK_MAX_PIXELS`] pixels, as the wall stage's specks), a *small* component (at most 400
//! pixels: furniture, racks, wall stubs) or a *wall* (anything larger), and by that distance.
//!
//! ```text
//! cargo run --release -p transhumus-lemon --example misses -- SEED [PRESET] [TIME_LIMIT_S]
//! ```
//!
//! `PRESET` is `scrubber` or `home` (default `home`), the time limit defaults to 10 s.

use std::collections::VecDeque;
use std::time::Instant;
use transhumus_lemon::budget::Fraction;
use transhumus_lemon::check::{check_plan_pixels, CheckGrid, PixelVerdict};
use transhumus_lemon::lanes::SPECK_MAX_PIXELS;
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
            let (i, j) = ((k % w) as i64, (k / w) as i64);
            for (di, dj) in [
                (-1, -1),
                (0, -1),
                (1, -1),
                (-1, 0),
                (1, 0),
                (-1, 1),
                (0, 1),
                (1, 1),
            ] {
                let (a, b) = (i + di, j + dj);
                if a < 0 || b < 0 || a >= w as i64 || b >= h as i64 {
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
    let mut table = [[0usize; DIST_BINS_M.len() + 1]; 3];
    let mut missed = 0;
    for k in (0..w * h).filter(|&k| verdicts[k] == PixelVerdict::Missed) {
        missed += 1;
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
    let specks = sizes.iter().filter(|&&s| s <= SPECK_MAX_PIXELS).count();
    println!(
        "floor {seed}, {preset}: {secs:.2} s, checker {:.4}, planner {:.4}, missed {missed} px \
         ({:.1} m²), {specks} specks, cut {:?}",
        report.coverage,
        doc.metrics.coverage,
        missed as f64 * grid.res * grid.res,
        doc.metrics.cut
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
