//! End-to-end planning on the synthetic maps of the corpus (services/planners/lemon/corpus/synthetic) and on a
//! Fields2Cover-style rectangle.

use std::path::PathBuf;
use transhumus_lemon::bitmap::{Bitmap, REACHABLE};
use transhumus_lemon::geom::pose;
use transhumus_lemon::geom::Point;
use transhumus_lemon::output::PlanDocument;
use transhumus_lemon::robot::RobotConfig;
use transhumus_lemon::{build_bitmap, input, plan, MapSource, Plan, PlanRequest};

fn maps_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("corpus/synthetic")
}

fn read_map(name: &str) -> String {
    let p = maps_dir().join(name);
    std::fs::read_to_string(&p)
        .unwrap_or_else(|e| panic!("the corpus map {} is missing: {e}", p.display()))
}

/// Every path sample is collision-free, samples are at most 5 cm apart, and the document
/// serialises.
fn check_path(plan: &Plan) -> PlanDocument {
    let doc = PlanDocument::new(plan, None);
    assert!(!doc.path.is_empty());
    for w in doc.path.windows(2) {
        let d = (w[0].0 - w[1].0).hypot(w[0].1 - w[1].1);
        assert!(d <= 0.05 + 2e-4, "samples {d} m apart");
    }
    for (k, s) in doc.path.iter().enumerate().step_by(3) {
        let q = pose(s.0, s.1, s.2);
        assert!(
            plan.bitmap.footprint_free_with_margin(&q, &plan.robot, 0.0),
            "sample {k} {q:?} collides"
        );
    }
    let json = serde_json::to_string(&doc).unwrap();
    assert!(json.contains("\"path\""));
    doc
}

/// Plans a point map at 5 cm with no time limit.
fn plan_points(points: Vec<Point>, req: &PlanRequest) -> Plan {
    let bm = build_bitmap(
        &MapSource::Points {
            points,
            resolution: 0.05,
        },
        &[],
    )
    .unwrap();
    plan(
        bm,
        req,
        &mut |_, _| {},
        &transhumus_lemon::budget::Unlimited,
    )
    .unwrap()
}

#[test]
fn room_pillars_is_covered() {
    let text = read_map("room_pillars.points.txt");
    let pts = input::parse_points(&text).unwrap();
    let req = PlanRequest {
        pillar_radii: vec![0.3],
        start: Some(pose(3.0, 3.0, 0.0)),
        ..Default::default()
    };
    let plan = plan_points(pts, &req);
    let doc = check_path(&plan);
    let m = &doc.metrics;
    println!("room_pillars: {m:?}");
    assert!(m.coverage >= 0.95, "coverage {}", m.coverage);
    assert_eq!(m.dropped_lanes, 0);
    assert_eq!(m.circles_found, 2, "two pillars of radius 0.3 m");
    assert!(m.pillar_lanes >= 2);
    // The reachable area is close to the map's free area (241 m² in maps.csv; the point
    // cloud marks only wall surfaces, so a little more is free here).
    assert!(
        m.reachable_area_m2 > 230.0 && m.reachable_area_m2 < 260.0,
        "{}",
        m.reachable_area_m2
    );
}

/// The main brush runs on the links' forward motions only (`RobotConfig::link_brush`): in the
/// document, every path step of a link whose two ends carry a brush is driven forward, some are,
/// every step of every lane is brushed, and the same plan with links that clean nothing covers
/// less.
#[test]
fn links_brush_forward_only() {
    let text = read_map("room_pillars.points.txt");
    let pts = input::parse_points(&text).unwrap();
    let run = |link_brush: bool| {
        let bm = build_bitmap(
            &MapSource::Points {
                points: pts.clone(),
                resolution: 0.05,
            },
            &[],
        )
        .unwrap();
        let req = PlanRequest {
            robot: RobotConfig {
                link_brush,
                ..Default::default()
            },
            pillar_radii: vec![0.3],
            start: Some(pose(3.0, 3.0, 0.0)),
            ..Default::default()
        };
        let p = plan(
            bm,
            &req,
            &mut |_, _| {},
            &transhumus_lemon::budget::Unlimited,
        )
        .unwrap();
        PlanDocument::new(&p, None)
    };
    let (with, without) = (run(true), run(false));
    let none = transhumus_lemon::Brush::None;
    let (mut forward, mut reverse) = (0, 0);
    for seg in with.segments.iter().filter(|s| {
        matches!(s.kind, transhumus_lemon::output::SegmentKind::Link)
            && s.brush != transhumus_lemon::Brush::Side
    }) {
        for k in seg.first_sample + 1..=seg.last_sample {
            let (a, b) = (with.path[k - 1], with.path[k]);
            if a.3 == none || b.3 == none {
                continue;
            }
            let along = (b.0 - a.0) * a.2.cos() + (b.1 - a.1) * a.2.sin();
            if along > 0.0 {
                forward += 1;
            } else {
                reverse += 1;
            }
        }
    }
    assert!(forward > 100, "{forward} brushed link steps");
    assert_eq!(reverse, 0, "brushed reversing steps");
    // Every lane's steps are swept, its first and last ones too (the joint with the next piece
    // carries the wider of the two brushes).
    for seg in with
        .segments
        .iter()
        .filter(|s| !matches!(s.kind, transhumus_lemon::output::SegmentKind::Link))
    {
        for k in seg.first_sample + 1..=seg.last_sample {
            assert!(
                with.path[k - 1].3 != none && with.path[k].3 != none,
                "lane step {k} not brushed"
            );
        }
    }
    // Same lanes and links, more floor swept.
    assert_eq!(with.path.len(), without.path.len());
    assert!(
        with.metrics.coverage > without.metrics.coverage,
        "{} <= {}",
        with.metrics.coverage,
        without.metrics.coverage
    );
}

/// Obstacle rows of a floor plan, downsampled by `f` (a block is an obstacle if any of its
/// pixels is).
fn downsample(rows: &[Vec<bool>], f: usize) -> Vec<Vec<bool>> {
    let h = rows.len() / f;
    let w = rows[0].len() / f;
    (0..h)
        .map(|j| {
            (0..w)
                .map(|i| (0..f).any(|dj| (0..f).any(|di| rows[j * f + dj][i * f + di])))
                .collect()
        })
        .collect()
}

#[test]
fn big_nonconvex_reaches_the_other_half() {
    let p = maps_dir().join("big_nonconvex.png");
    let bytes = std::fs::read(&p)
        .unwrap_or_else(|e| panic!("the corpus map {} is missing: {e}", p.display()));
    // Downsampled to 0.2 m per pixel to keep the debug-build test short; the full-size map
    // is exercised by the benchmark.
    let rows = downsample(&input::decode_floor_plan(&bytes).unwrap(), 4);
    let bm = build_bitmap(
        &MapSource::Occupancy {
            rows,
            scale: 0.2,
            origin: transhumus_lemon::geom::Point::new(0.0, 0.0),
            yaw: 0.0,
        },
        &[],
    )
    .unwrap();
    let req = PlanRequest {
        start: Some(pose(20.0, 20.0, 0.0)),
        ..Default::default()
    };
    let plan = plan(
        bm,
        &req,
        &mut |_, _| {},
        &transhumus_lemon::budget::Unlimited,
    )
    .unwrap();
    let doc = check_path(&plan);
    println!("big_nonconvex (0.2 m/px): {:?}", doc.metrics);
    // The wall is at x = 100 m: the path must clean the right half too.
    let right = doc.path.iter().filter(|s| s.0 > 105.0).count();
    assert!(
        right > doc.path.len() / 3,
        "only {right} of {} samples in the right half",
        doc.path.len()
    );
    assert!(
        doc.metrics.coverage >= 0.95,
        "coverage {}",
        doc.metrics.coverage
    );
    assert_eq!(doc.metrics.dropped_lanes, 0);
}

fn rectangle_points(w: f64, h: f64) -> Vec<Point> {
    let mut pts = Vec::new();
    let n = (w / 0.02) as usize;
    for k in 0..=n {
        pts.push(Point::new(k as f64 * 0.02, 0.0));
        pts.push(Point::new(k as f64 * 0.02, h));
    }
    let n = (h / 0.02) as usize;
    for k in 0..=n {
        pts.push(Point::new(0.0, k as f64 * 0.02));
        pts.push(Point::new(w, k as f64 * 0.02));
    }
    pts
}

/// Fields2Cover 2.1.0 (README of the shared data): 50 m x 30 m, width 0.8 m, radius 0.5 m:
/// 31 lanes, 1475.4 m with Dubins turns, coverage 0.988 counting three 0.8 m headland rings
/// that its path length does not include (driving them adds about 451 m).
#[test]
fn fields2cover_rectangle_comparison() {
    let robot = RobotConfig {
        width: 0.8,
        length: 1.0,
        turning_radius: 0.5,
        main_brush_width: 0.8,
        side_brush_reach: 0.1,
        ..Default::default()
    };
    let bm: Bitmap = build_bitmap(
        &MapSource::Points {
            points: rectangle_points(50.0, 30.0),
            resolution: 0.05,
        },
        &[],
    )
    .unwrap();
    let req = PlanRequest {
        robot,
        start: Some(pose(25.0, 15.0, 0.0)),
        ..Default::default()
    };
    let plan = plan(
        bm,
        &req,
        &mut |_, _| {},
        &transhumus_lemon::budget::Unlimited,
    )
    .unwrap();
    let doc = check_path(&plan);
    let m = &doc.metrics;
    println!("fields2cover rectangle: {m:?}");
    let reach = plan.bitmap.count(REACHABLE) as f64 * 0.0025;
    assert!((reach - 1500.0).abs() < 10.0, "reachable {reach}");
    assert!(
        m.coverage >= 0.988,
        "coverage {} below Fields2Cover's 0.988",
        m.coverage
    );
    // Lanes run along the long side.
    assert!(
        m.surface_lanes >= 31 && m.surface_lanes <= 42,
        "{} surface lanes",
        m.surface_lanes
    );
    // Full-coverage driving distance of Fields2Cover: 1475.4 m + rings (about 451 m).
    let f2c_full = 1475.4 + 451.2;
    assert!(
        m.path_length_m < 1.15 * f2c_full,
        "path {} m",
        m.path_length_m
    );
}

/// A deterministic stream of numbers in [0, 1) from `seed` (a 64-bit linear congruential
/// generator's top 53 bits): the same pseudo-random floors on every run.
fn uniform(mut seed: u64) -> impl FnMut() -> f64 {
    move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Deterministic pseudo-random rooms with an inner block and a forbidden disc: planning
/// succeeds from a random free start, every sample is collision-free, nothing is dropped.
#[test]
fn random_rooms_plan_safely() {
    let mut rnd = uniform(0x5eed_1e40);
    for case in 0..4 {
        let (w, h) = (6.0 + 6.0 * rnd(), 5.0 + 4.0 * rnd());
        let mut pts = rectangle_points(w, h);
        // An inner block of 1 m x 1 m somewhere in the middle third.
        let (bx, by) = (w / 3.0 + rnd() * w / 3.0, h / 3.0 + rnd() * h / 3.0);
        for k in 0..=50 {
            let t = k as f64 * 0.02;
            pts.extend([
                Point::new(bx + t, by),
                Point::new(bx + t, by + 1.0),
                Point::new(bx, by + t),
                Point::new(bx + 1.0, by + t),
            ]);
        }
        let zone = transhumus_lemon::bitmap::ForbiddenZone::Circle {
            center: Point::new(1.2, h - 1.2),
            radius: 0.4,
        };
        let bm = build_bitmap(
            &MapSource::Points {
                points: pts,
                resolution: 0.05,
            },
            std::slice::from_ref(&zone),
        )
        .unwrap();
        let start = pose(1.2, 1.2, rnd() * 6.0 - 3.0);
        let req = PlanRequest {
            start: Some(start),
            forbidden: vec![zone],
            ..Default::default()
        };
        let plan = plan(
            bm,
            &req,
            &mut |_, _| {},
            &transhumus_lemon::budget::Unlimited,
        )
        .unwrap();
        let doc = check_path(&plan);
        println!(
            "case {case}: {w:.1} x {h:.1} m, block at ({bx:.1}, {by:.1}): {:?}",
            doc.metrics
        );
        assert_eq!(doc.metrics.dropped_lanes, 0, "case {case}");
        // The forbidden disc 1.2 m from a corner leaves a pocket no lane reaches (the disc
        // is no wall to follow), hence a lower bound than on the shared maps.
        assert!(
            doc.metrics.coverage > 0.85,
            "case {case}: coverage {}",
            doc.metrics.coverage
        );
        // The forbidden disc is never entered by the robot centre.
        assert!(
            doc.path
                .iter()
                .all(|s| (s.0 - 1.2).hypot(s.1 - (h - 1.2)) > 0.4),
            "case {case}"
        );
    }
}

/// Plans an empty 8 m × 6 m room of 5 cm pixels (walls two pixels thick) from its middle with
/// `req` (its start replaced), and checks the plan: its metrics and the checker's report.
fn plan_empty_room(
    req: PlanRequest,
) -> (
    transhumus_lemon::output::Metrics,
    transhumus_lemon::check::CheckReport,
) {
    use transhumus_lemon::check::{check_plan, CheckGrid};
    let (w, h) = (160, 120);
    let rows: Vec<Vec<bool>> = (0..h)
        .map(|j| {
            (0..w)
                .map(|i| i < 2 || j < 2 || i >= w - 2 || j >= h - 2)
                .collect()
        })
        .collect();
    let source = MapSource::Occupancy {
        rows,
        scale: 0.05,
        origin: Point::new(0.0, 0.0),
        yaw: 0.0,
    };
    let grid = CheckGrid::from_source(&source).unwrap();
    let req = PlanRequest {
        start: Some(pose(4.0, 3.0, 0.0)),
        ..req
    };
    let p = plan(
        build_bitmap(&source, &[]).unwrap(),
        &req,
        &mut |_, _| {},
        &transhumus_lemon::budget::Unlimited,
    )
    .unwrap();
    let doc = check_path(&p);
    let report = check_plan(&serde_json::to_value(&doc).unwrap(), &grid).unwrap();
    (doc.metrics, report)
}

/// Thesis C.6: in an empty 8 m × 6 m room the four wall corners are cut by brushing Dubins curves
/// (no cusp at a corner), the independent checker finds no collision and about the coverage of the
/// plan without the shortcut (within half a point); `no_corner_shortcut` gives the manoeuvres back.
/// (Without the corner pokes, which the planner prefers to the shortcut at inner corners: see the
/// next test.)
#[test]
fn corner_shortcut_removes_the_cusps_at_wall_corners() {
    let run = |off: bool| {
        plan_empty_room(PlanRequest {
            no_corner_shortcut: off,
            no_corner_poke: true,
            ..Default::default()
        })
    };
    let (with, with_check) = run(false);
    let (without, without_check) = run(true);
    println!("with: {with:?} {with_check:?}\nwithout: {without:?} {without_check:?}");
    assert!(with.wall_corners >= 3, "{with:?}");
    assert_eq!(with.corner_shortcuts, with.wall_corners);
    assert_eq!(with.wall_corner_cusps, 0);
    assert_eq!(with.cusps_per_wall_corner, 0.0);
    assert_eq!(without.corner_shortcuts, 0);
    assert!(without.wall_corner_cusps > 0, "{without:?}");
    assert_eq!(with_check.collision_samples, 0);
    assert_eq!(without_check.collision_samples, 0);
    // The cut corner is swept by the curve's side strip, all but a little of it (0.1 point here).
    assert!(
        with_check.coverage + 0.005 >= without_check.coverage,
        "{} vs {}",
        with_check.coverage,
        without_check.coverage
    );
    assert!(with.cusps < without.cusps);
}

/// Corner pokes: in the empty 8 m × 6 m room every inner corner between wall lanes is driven into
/// (the body turned, its side brush reaching the corner's floor that neither lane's brush does),
/// and the independent checker finds more of the room swept than with the C.6 shortcut alone, with
/// no collision; the pokes cost cusps.
#[test]
fn corner_pokes_sweep_the_corners_the_lanes_leave() {
    let run = |off: bool| {
        plan_empty_room(PlanRequest {
            no_corner_poke: off,
            ..Default::default()
        })
    };
    let (with, with_check) = run(false);
    let (without, without_check) = run(true);
    println!("with: {with:?} {with_check:?}\nwithout: {without:?} {without_check:?}");
    assert!(with.wall_corners >= 3, "{with:?}");
    assert_eq!(with.corner_pokes, with.wall_corners, "{with:?}");
    assert_eq!(without.corner_pokes, 0);
    assert_eq!(with_check.collision_samples, 0);
    assert_eq!(without_check.collision_samples, 0);
    // Each corner's reachable triangle not swept by the lanes is about 0.06 m² (of the room's
    // 44 m² reachable): the pokes sweep most of it.
    let gained = (with_check.coverage - without_check.coverage) * with_check.reachable_area_m2;
    assert!(
        gained >= 0.04 * with.corner_pokes as f64,
        "{gained} m² more swept: {} vs {}",
        with_check.coverage,
        without_check.coverage
    );
    assert!(with.cusps > without.cusps);
}

/// The home robot (which takes no corner shortcut that loses floor) turns between two wall lanes
/// round a corner with the side brush out: on the shipped `turtlebot3_world` scan those links are
/// labelled `side` in the plan document, and the independent checker finds more floor swept with
/// them than with the same path's turns labelled `none`. Without the corner shortcut and the corner
/// pokes, so that every corner is such a turn (with them, the lanes round this arena now follow one
/// another and every corner is cut by a shortcut that loses no floor).
#[test]
fn corner_turns_between_wall_lanes_brush_the_corner() {
    use transhumus_lemon::check::{check_plan, CheckGrid};
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("corpus/ros");
    let yaml = std::fs::read_to_string(dir.join("turtlebot3_world.yaml")).unwrap();
    let source = input::ros_map(
        &yaml,
        &mut |name| Ok(std::fs::read(dir.join(name)).unwrap()),
        usize::MAX,
    )
    .unwrap();
    let grid = CheckGrid::from_source(&source).unwrap();
    let req = PlanRequest {
        robot: RobotConfig::preset("home").unwrap(),
        no_corner_shortcut: true,
        no_corner_poke: true,
        ..Default::default()
    };
    let p = plan(
        build_bitmap(&source, &[]).unwrap(),
        &req,
        &mut |_, _| {},
        &transhumus_lemon::budget::Unlimited,
    )
    .unwrap();
    let doc = serde_json::to_value(check_path(&p)).unwrap();
    let turns: Vec<(usize, usize)> = doc["segments"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["kind"] == "link" && s["brush"] == "side" && s["method"] != "corner_shortcut")
        .map(|s| {
            (
                s["first_sample"].as_u64().unwrap() as usize,
                s["last_sample"].as_u64().unwrap() as usize,
            )
        })
        .collect();
    assert!(!turns.is_empty());
    let with = check_plan(&doc, &grid).unwrap();
    let mut without = doc.clone();
    for &(a, b) in &turns {
        // The end samples are shared with the lanes on either side.
        for k in a + 1..b {
            without["path"][k][3] = "none".into();
        }
    }
    let without = check_plan(&without, &grid).unwrap();
    println!(
        "{} corner turns: {} vs {}",
        turns.len(),
        with.coverage,
        without.coverage
    );
    assert_eq!(with.collision_samples, 0);
    assert!(
        with.coverage > without.coverage + 0.002,
        "{} vs {}",
        with.coverage,
        without.coverage
    );
}

/// Three 5 m × 5 m rooms in a row joined by 1 m doors: the plan's door crossings are counted along
/// its sampled path and reported with the bound of a plan visiting the rooms one by one.
#[test]
fn door_crossings_are_counted_on_rooms_in_a_row() {
    let mut pts = Vec::new();
    let step = 0.05;
    let (w, h) = (15.0, 5.0);
    for k in 0..=(w / step) as usize {
        let x = k as f64 * step;
        pts.push(Point::new(x, 0.0));
        pts.push(Point::new(x, h));
    }
    for k in 0..=(h / step) as usize {
        let y = k as f64 * step;
        pts.push(Point::new(0.0, y));
        pts.push(Point::new(w, y));
        // The inner walls, each with a door from y = 2 to 3.
        if !(2.0..=3.0).contains(&y) {
            pts.push(Point::new(5.0, y));
            pts.push(Point::new(10.0, y));
        }
    }
    let req = PlanRequest {
        start: Some(pose(2.5, 2.5, 0.0)),
        robot: RobotConfig::preset("home").unwrap(),
        ..Default::default()
    };
    let plan = plan_points(pts, &req);
    let doc = check_path(&plan);
    let m = &doc.metrics;
    assert_eq!(m.rooms, 3, "{m:?}");
    assert_eq!(m.door_crossing_bound, 4);
    // Every room is cleaned, so the path goes through both doors at least once each. The surface
    // lanes line up with both doors and run through them (a lane's room is its start's), so the
    // path goes back and forth: 10 crossings on 24 December 2026, above the bound (BENCHMARKS.md).
    assert!(m.door_crossings >= 2, "{m:?}");
    assert!(m.room_changes >= 2, "{m:?}");
}

/// Floors no one would draw: a room with pseudo-random speckle over 3 % of its pixels, the same
/// over one pixel in 200, and a 1 cm map with 0.04 m² blocks (400 pixels each: the swerve's speck
/// test floods components of up to 1000 pixels there). The scrubber's start in the dense speckle,
/// where no 0.7 m body fits, is refused by name; the home robot plans the other two, every sample
/// collision-free by the planner and by the independent checker, lanes swerving round the speckle
/// and the blocks.
#[test]
fn hostile_floors_are_planned_safely_or_refused_by_name() {
    use transhumus_lemon::check::{check_plan, CheckGrid};
    let mut rnd = uniform(0x5bec_c1e5);
    // 10 m × 10 m at 5 cm, walls two pixels thick, speckle over a share of the pixels.
    let mut speckle = |share: f64| -> Vec<Vec<bool>> {
        (0..200)
            .map(|j| {
                (0..200)
                    .map(|i| i < 2 || j < 2 || i >= 198 || j >= 198 || rnd() < share)
                    .collect()
            })
            .collect()
    };
    let (dense, sparse) = (speckle(0.03), speckle(0.005));
    // 4 m × 4 m at 1 cm with nine 20 × 20 pixel blocks.
    let blocks: Vec<Vec<bool>> = (0..400)
        .map(|j| {
            (0..400)
                .map(|i| {
                    let block = (i % 120 >= 60 && i % 120 < 80) && (j % 120 >= 60 && j % 120 < 80);
                    i < 3 || j < 3 || i >= 397 || j >= 397 || block
                })
                .collect()
        })
        .collect();
    let source = |rows: Vec<Vec<bool>>, scale: f64| MapSource::Occupancy {
        rows,
        scale,
        origin: Point::new(0.0, 0.0),
        yaw: 0.0,
    };
    let Err(err) = plan(
        build_bitmap(&source(dense, 0.05), &[]).unwrap(),
        &PlanRequest::default(),
        &mut |_, _| {},
        &transhumus_lemon::budget::Unlimited,
    ) else {
        panic!("no place for the scrubber");
    };
    let err = err.to_string();
    assert!(err.contains("start pose"), "{err}");
    for map in [source(sparse, 0.05), source(blocks, 0.01)] {
        let req = PlanRequest {
            robot: RobotConfig::preset("home").unwrap(),
            ..Default::default()
        };
        let p = plan(
            build_bitmap(&map, &[]).unwrap(),
            &req,
            &mut |_, _| {},
            &transhumus_lemon::budget::Unlimited,
        )
        .unwrap();
        let doc = check_path(&p);
        let value = serde_json::to_value(&doc).unwrap();
        let report = check_plan(&value, &CheckGrid::from_source(&map).unwrap()).unwrap();
        assert_eq!(report.collision_samples, 0, "{report:?}");
        assert!(report.coverage > 0.5, "{report:?}");
        let swerving = value["segments"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|s| s["shape"]["shape"] == "swerve")
            .count();
        // Both are specks to the swerve (0.04 m² blocks: at most 0.1 m²).
        assert!(swerving > 0, "{swerving} swerving lanes");
    }
}

/// The scrubber in a speckled room split by a wall with a 0.85 m door, on a budget that runs out
/// during the links (a deterministic count of the budget's questions): the plan still comes back,
/// says what was cut, and no path sample touches an occupied cell. (A plan that ran out of time
/// once kept searching configuration-space routes for every lane left: 39.5 s for a 10 s limit.)
#[test]
fn the_scrubber_on_a_budget_in_a_speckled_room_with_a_door() {
    use transhumus_lemon::check::{check_plan, CheckGrid};
    let mut rnd = uniform(0x0d00_25ec);
    // 10 m × 6 m at 5 cm, walls two pixels thick, a wall at x = 5 m with the door at y = 2–2.85 m,
    // and 30 single-pixel specks, the body's stances joined through the door.
    let mut rows: Vec<Vec<bool>> = (0..120)
        .map(|j| {
            (0..200)
                .map(|i| {
                    let door = (40..57).contains(&j);
                    i < 2 || j < 2 || i >= 198 || j >= 118 || ((100..102).contains(&i) && !door)
                })
                .collect()
        })
        .collect();
    // (None within 1.5 m of the door: three specks before it would close it to the body.)
    let mut specks = 0;
    while specks < 30 {
        let (i, j) = (4 + (rnd() * 190.0) as usize, 4 + (rnd() * 110.0) as usize);
        if i.abs_diff(100) > 30 || !(10..87).contains(&j) {
            rows[j][i] = true;
            specks += 1;
        }
    }
    let map = MapSource::Occupancy {
        rows,
        scale: 0.05,
        origin: Point::new(0.0, 0.0),
        yaw: 0.0,
    };
    let req = PlanRequest {
        start: Some(pose(1.0, 1.0, 0.0)),
        ..Default::default()
    };
    let budget = transhumus_lemon::budget::Steps::new(BUDGET_QUESTIONS);
    let p = plan(
        build_bitmap(&map, &[]).unwrap(),
        &req,
        &mut |_, _| {},
        &budget,
    )
    .unwrap();
    let doc = check_path(&p);
    assert!(
        !doc.metrics.cut.is_empty() && doc.metrics.dropped_lanes > 0,
        "the budget ran out during the links: {:?}",
        doc.metrics
    );
    let value = serde_json::to_value(&doc).unwrap();
    let report = check_plan(&value, &CheckGrid::from_source(&map).unwrap()).unwrap();
    assert_eq!(report.collision_samples, 0, "{report:?}");
    assert!(report.coverage > 0.25, "{report:?}");
    // Both rooms are the robot's (56 m² of floor): what was cut lies beyond the door too.
    assert!(report.reachable_area_m2 > 45.0, "{report:?}");
}

/// Questions the budget of the test above answers before it runs out.
const BUDGET_QUESTIONS: u64 = 1_500;
