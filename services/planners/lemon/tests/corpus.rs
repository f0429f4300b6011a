//! The corpus through the real `lemon bench` binary: every map answered within its time limit, the
//! plan continuous and judged by the independent checker.
//!
//! A debug build (`cargo test`) runs a subset of small maps; `cargo test --release -p
//! transhumus-lemon --test corpus` runs the whole corpus (four ROS maps, five synthetic maps, 30
//! generated floors). No path sample may touch an occupied cell on any map. The other targets of
//! issue 14 (checker coverage ≥ 0.98, ≤ 2 s) are not all met yet: they are asserted on the maps
//! that meet them today, and on all maps by the ignored test `every_map_meets_the_targets`
//! (`-- --ignored`), which fails and lists them. Times are the planning thread's CPU time (`lemon
//! bench`'s clock), so a loaded machine does not change the plans.

use std::process::Command;

/// One line of the table: name, seconds, planner coverage, checker coverage, collisions, cut.
#[derive(Debug)]
struct Line {
    name: String,
    seconds: f64,
    planner: f64,
    checker: f64,
    collisions: usize,
}

const LIMIT: f64 = 10.0;

fn bench(only: Option<&str>, seeds: u64) -> Vec<Line> {
    bench_preset(only, seeds, "scrubber")
}

fn bench_preset(only: Option<&str>, seeds: u64, preset: &str) -> Vec<Line> {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_lemon"));
    cmd.args([
        "bench",
        "--seeds",
        &seeds.to_string(),
        "--time-limit",
        &LIMIT.to_string(),
        "--preset",
        preset,
    ]);
    if let Some(o) = only {
        cmd.args(["--only", o]);
    }
    let out = cmd.output().expect("run lemon bench");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).expect("utf-8");
    assert!(!text.contains("error:"), "{text}");
    text.lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| map"))
        .map(|l| {
            let c: Vec<&str> = l.split('|').map(str::trim).collect();
            let num = |k: usize| c[k].parse::<f64>().unwrap_or_else(|_| panic!("{l}"));
            Line {
                name: c[1].to_string(),
                seconds: num(3),
                planner: num(4),
                checker: num(5),
                collisions: num(6) as usize,
            }
        })
        .collect()
}

fn corpus() -> Vec<Line> {
    if cfg!(debug_assertions) {
        let mut lines = Vec::new();
        for only in [
            "turtlebot3_world",
            "diagonal_room",
            "room_pillars",
            "floor-5 ",
        ] {
            lines.extend(bench(Some(only), 5));
        }
        lines
    } else {
        bench(None, 30)
    }
}

#[test]
fn every_map_is_planned_within_its_time_limit_and_checked() {
    let lines = corpus();
    let expected = if cfg!(debug_assertions) { 4 } else { 39 };
    assert_eq!(lines.len(), expected, "{lines:?}");
    // The stages ask the budget at their loops' heads; what follows the links (sampling the path,
    // the document) is linear. A debug build is much slower at that, hence its larger slack.
    let slack = if cfg!(debug_assertions) { 8.0 } else { 2.0 };
    for l in &lines {
        assert!(
            l.seconds <= LIMIT + slack,
            "{} took {} s",
            l.name,
            l.seconds
        );
        // The checker's reachability is the body's (poses of the rectangle joined to the start),
        // the planner's a disc of the body width, so the checker leaves out floor that the
        // planner counts (up to 0.11 of a map's coverage with the scrubber, 0.04 the other way
        // with the home robot on the TurtleBot arenas); a larger gap means one of them paints or
        // reaches wrong (a checker that let the body through gaps narrower than itself found
        // 0.47 on floor 1, where the planner found 0.89).
        assert!(
            l.checker > l.planner - 0.07 && l.checker < l.planner + 0.15,
            "{}: planner {} checker {}",
            l.name,
            l.planner,
            l.checker
        );
        assert_eq!(l.collisions, 0, "{l:?}");
    }
    if !cfg!(debug_assertions) {
        // Links between rooms door by door (the room/door graph): the generated floors' mean
        // checker coverage was 0.651 before it, 0.728 with it, 0.825–0.828 after the eighth
        // session, 0.876 with the main brush on the links' forward motions and three tries into
        // a room (ninth session; BENCHMARKS.md); 0.91 with the checker's reachability from the
        // body's poses (tenth session); 0.932 with configuration-space routes and partial arcs
        // round specks (thirteenth session).
        let floors: Vec<f64> = lines
            .iter()
            .filter(|l| l.name.starts_with("floor-"))
            .map(|l| l.checker)
            .collect();
        let mean = floors.iter().sum::<f64>() / floors.len() as f64;
        assert!(
            floors.len() == 30 && mean >= 0.92,
            "mean {mean}: {lines:#?}"
        );
    }
    // The maps that meet the targets today keep meeting them.
    for l in lines.iter().filter(|l| {
        [
            "room_pillars",
            "diagonal_room",
            "l_corridor",
            "metro_platform",
            "big_nonconvex",
        ]
        .iter()
        .any(|n| l.name.contains(n))
    }) {
        assert!(l.checker >= 0.98 && l.collisions == 0, "{l:?}");
    }
}

#[test]
#[ignore = "the targets of issue 14 are not met on every map yet (see BENCHMARKS.md)"]
fn every_map_meets_the_targets() {
    let failing: Vec<Line> = corpus()
        .into_iter()
        .filter(|l| l.checker < 0.98 || l.collisions > 0 || l.seconds > 2.0)
        .collect();
    assert!(
        failing.is_empty(),
        "{} maps miss the targets: {failing:#?}",
        failing.len()
    );
}

/// The home robot on the first ten generated floors (offices and warehouses): every one at ≥ 0.975
/// of its reachable floor by the checker (0.165–0.957 before the room/door graph, 0.939–0.969
/// with it, 0.981–0.995 since the twelfth session's wall ends; the margin for the plans a loaded
/// machine's time limit cuts), no collision. Release build only: a debug build does a fraction of
/// the work in the same CPU time.
#[test]
#[cfg_attr(debug_assertions, ignore = "release build only (cargo test --release)")]
fn the_home_robot_covers_the_generated_floors() {
    let lines = bench_preset(Some("floor-"), 10, "home");
    assert_eq!(lines.len(), 10, "{lines:?}");
    for l in &lines {
        assert!(l.checker >= 0.975 && l.collisions == 0, "{l:?}");
        assert!(l.seconds <= LIMIT + 2.0, "{l:?}");
    }
}

/// Floor 25 with the scrubber: a surface lane ends in a pocket under a door (the body 2.5 cm from
/// the wall above, 0.8 m from the wall ahead) that a link search leaves only after a long search
/// or by backing out. Each failed search used up its lane's slice of the time, so the back-out was
/// never tried and every later lane was dropped from that one pose (checker coverage 0.066, 315
/// lanes dropped, in every run of that code). With the back-out on its own slice the robot backs out
/// and goes on: 0.46–0.62 in the runs measured (the plans the time limit cuts move with the load
/// of the machine, hence the margin). Release build only, like the corpus' other coverage tests.
#[test]
#[cfg_attr(debug_assertions, ignore = "release build only (cargo test --release)")]
fn the_scrubber_backs_out_of_the_pocket_of_floor_25() {
    let lines = bench(Some("floor-25 "), 25);
    assert_eq!(lines.len(), 1, "{lines:?}");
    let l = &lines[0];
    assert!(l.checker >= 0.3 && l.collisions == 0, "{l:?}");
}
