//! Benchmark of the whole planner on the 200 m x 80 m shared map at 5 cm per pixel.
//!
//! Run with `cargo bench -p transhumus-lemon --bench big_map`. Prints the wall time of whole
//! runs (parse, bitmap, plan, document) and the peak resident memory of the process (Linux
//! `VmHWM`). `LEMON_BENCH_INPUT=points` or `image` runs one input only (so the memory peak
//! is that input's), `LEMON_BENCH_RUNS` sets the number of runs (default 3).

use std::time::Instant;
use transhumus_lemon::bitmap::BOUNDARY;
use transhumus_lemon::hough::LineAccumulator;
use transhumus_lemon::output::PlanDocument;
use transhumus_lemon::{build_bitmap, input, plan, MapSource, PlanRequest};

fn peak_rss_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

fn main() {
    let dir =
        std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../../shared/data/maps");
    let runs: usize = std::env::var("LEMON_BENCH_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let only = std::env::var("LEMON_BENCH_INPUT").ok();
    for (label, file) in [
        ("points", "big_nonconvex.points.txt"),
        ("image", "big_nonconvex.png"),
    ] {
        if only.as_deref().map(|o| o != label).unwrap_or(false) {
            continue;
        }
        let path = dir.join(file);
        let Ok(bytes) = std::fs::read(&path) else {
            println!("skipping: {} is absent", path.display());
            return;
        };
        let mut times = Vec::new();
        let mut last = None;
        for _ in 0..runs {
            let t0 = Instant::now();
            let source = if label == "points" {
                let pts = input::parse_points(std::str::from_utf8(&bytes).expect("utf-8"))
                    .expect("points");
                MapSource::Points {
                    points: pts,
                    resolution: 0.05,
                }
            } else {
                MapSource::Occupancy {
                    rows: input::decode_floor_plan(&bytes).expect("png"),
                    scale: 0.05,
                    origin: transhumus_lemon::geom::Point::new(0.0, 0.0),
                    yaw: 0.0,
                }
            };
            let bm = build_bitmap(&source, &[]).expect("bitmap");
            let p = plan(
                bm,
                &PlanRequest::default(),
                &mut |_, _| {},
                &transhumus_lemon::budget::Unlimited,
            )
            .expect("plan");
            let dt = t0.elapsed().as_secs_f64();
            times.push(dt);
            last = Some(PlanDocument::new(&p, Some(dt)).metrics);
        }
        times.sort_by(f64::total_cmp);
        if label == "image" {
            hough_only(&bytes);
        }
        let m = last.expect("at least one run");
        println!(
            "big_nonconvex [{label}]: median {:.2} s (min {:.2}, max {:.2}, {} runs); coverage {:.4}, path {:.0} m, \
             cusps {}, estimated time {:.0} s, lanes {}+{}+{}, dropped {}, peak RSS {:.0} MiB",
            times[times.len() / 2],
            times[0],
            times[times.len() - 1],
            runs,
            m.coverage,
            m.path_length_m,
            m.cusps,
            m.estimated_time_s,
            m.wall_lanes,
            m.pillar_lanes,
            m.surface_lanes,
            m.dropped_lanes,
            peak_rss_mib().unwrap_or(f64::NAN)
        );
    }
}

/// One full line Hough transform (1 pixel, 1 degree, as OpenCV's reference figure) over
/// every BOUNDARY pixel of the map, plus one peak search.
fn hough_only(png: &[u8]) {
    let source = MapSource::Occupancy {
        rows: input::decode_floor_plan(png).expect("png"),
        scale: 0.05,
        origin: transhumus_lemon::geom::Point::new(0.0, 0.0),
        yaw: 0.0,
    };
    let bm = build_bitmap(&source, &[]).expect("bitmap");
    let pts: Vec<(f64, f64)> = (0..bm.height)
        .flat_map(|j| (0..bm.width).map(move |i| (i, j)))
        .filter(|&(i, j)| bm.label(i, j) & BOUNDARY != 0)
        .map(|(i, j)| (i as f64 + 0.5, j as f64 + 0.5))
        .collect();
    let mut best = f64::MAX;
    for _ in 0..5 {
        let t0 = Instant::now();
        let mut acc = LineAccumulator::new(bm.width, bm.height, 180);
        for p in &pts {
            acc.vote(p.0, p.1, 1);
        }
        let peak = acc.best();
        best = best.min(t0.elapsed().as_secs_f64());
        assert!(peak.is_some());
    }
    println!(
        "hough only: {} x {} px, {} boundary pixels, 180 theta bins: best of 5 {:.1} ms (vote + peak search)",
        bm.width,
        bm.height,
        pts.len(),
        best * 1e3
    );
}
