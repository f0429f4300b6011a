//! The four pictures of a run, over the site's zones: the trees' paths (figure D-10), the wheels'
//! marks (figure D-12), the coverage map and the sap-flow map as the trees learned it.

use transhumus_proto::geometry::{pt, Point};
use transhumus_proto::site::Site;

use crate::exhibition::Exhibition;
use crate::plot::{ramp, Colour, Figure, Shape};

/// Pixels per metre of every figure.
pub const SCALE: f64 = 25.0;

/// One colour per tree, in site order (cycled).
pub const TREE_COLOURS: [Colour; 3] = [[27, 120, 55], [217, 95, 2], [49, 54, 149]];

const INK: Colour = [40, 40, 40];
const ZONE_FILL: Colour = [236, 231, 215];
const OBSTACLE: Colour = [150, 150, 150];
const COURT: Colour = [214, 96, 77];
const UNVISITED: Colour = [245, 245, 245];

fn bounds(site: &Site) -> (Point, Point) {
    let mut lo = pt(f64::INFINITY, f64::INFINITY);
    let mut hi = pt(f64::NEG_INFINITY, f64::NEG_INFINITY);
    for zone in &site.zones {
        let (a, b) = zone.polygon.bounds();
        lo = pt(lo.x.min(a.x), lo.y.min(a.y));
        hi = pt(hi.x.max(b.x), hi.y.max(b.y));
    }
    (lo, hi)
}

/// Metres between two ticks of the axes (and the scale bar's length).
pub const TICK: f64 = 5.0;

/// Room around the zones for the title (above), the axes (left, below) and the legend (below).
fn room(trees: usize) -> (Point, Point) {
    (pt(3.0, 5.0 + 1.0 * trees as f64), pt(1.0, 2.5))
}

/// The run's site and dates, for the titles: `venice-2015, 2015-05-05 to 2015-05-07 (3 opening days)`.
pub fn when(run: &Exhibition) -> String {
    let config = run.config();
    let done = run.days_done().clamp(1, config.days.len());
    let (first, last) = (config.days[0].date, config.days[done - 1].date);
    let span = if first == last {
        first.to_string()
    } else {
        format!("{first} to {last}")
    };
    format!(
        "{}, {span} ({} opening day{})",
        config.site.name,
        run.days_done(),
        if run.days_done() == 1 { "" } else { "s" }
    )
}

/// The site's zones, obstacles and translation-only regions, with the title, the axes in metres and a
/// scale bar around them.
fn base(run: &Exhibition, what: &str, zone_fill: bool) -> Figure {
    let site = &run.config().site;
    let (lo, hi) = bounds(site);
    let (below, above) = room(site.agvs.len());
    let title = format!("{}: {what}", when(run));
    let mut f = Figure::new(&title, lo - below, hi + above, SCALE);
    for zone in &site.zones {
        f.add(Shape::Polygon {
            points: zone.polygon.vertices().to_vec(),
            fill: zone_fill.then_some((ZONE_FILL, 1.0)),
            stroke: None,
            width: 0.0,
        });
    }
    for region in &site.translation_only {
        f.add(Shape::Polygon {
            points: region.polygon.vertices().to_vec(),
            fill: Some((COURT, 0.15)),
            stroke: Some(COURT),
            width: 1.0,
        });
    }
    for obstacle in &site.obstacles {
        f.add(Shape::Polygon {
            points: obstacle.polygon.vertices().to_vec(),
            fill: Some((OBSTACLE, 1.0)),
            stroke: None,
            width: 0.0,
        });
    }
    f.add(Shape::Text {
        at: pt(lo.x - 2.5, hi.y + 2.0),
        text: title,
        colour: INK,
    });
    axes(&mut f, lo, hi);
    f
}

/// Multiples of `step` from `lo` to `hi`.
fn ticks(lo: f64, hi: f64, step: f64) -> impl Iterator<Item = f64> {
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(move |k| k as f64 * step)
}

/// Axes in metres (site frame) along the bottom and the left of the zones, and a scale bar.
fn axes(f: &mut Figure, lo: Point, hi: Point) {
    let (x0, y0) = (lo.x - 0.8, lo.y - 0.8);
    let line = |f: &mut Figure, a: Point, b: Point, width: f64| {
        f.add(Shape::Polyline {
            points: vec![a, b],
            colour: INK,
            opacity: 1.0,
            width,
        })
    };
    line(f, pt(x0, y0), pt(hi.x, y0), 1.0);
    line(f, pt(x0, y0), pt(x0, hi.y), 1.0);
    for x in ticks(lo.x, hi.x, TICK) {
        line(f, pt(x, y0), pt(x, y0 - 0.3), 1.0);
        f.add(Shape::Text {
            at: pt(x - 0.3, y0 - 1.0),
            text: format!("{x:.0}"),
            colour: INK,
        });
    }
    for y in ticks(lo.y, hi.y, TICK) {
        line(f, pt(x0, y), pt(x0 - 0.3, y), 1.0);
        f.add(Shape::Text {
            at: pt(x0 - 1.9, y - 0.2),
            text: format!("{y:.0}"),
            colour: INK,
        });
    }
    f.add(Shape::Text {
        at: pt((lo.x + hi.x) / 2.0 - 0.5, y0 - 1.9),
        text: "x (m)".to_owned(),
        colour: INK,
    });
    f.add(Shape::Text {
        at: pt(x0 - 1.9, hi.y + 0.5),
        text: "y (m)".to_owned(),
        colour: INK,
    });
    // The scale bar, under the right end of the x axis.
    let (bx, by) = (hi.x - TICK, y0 - 2.0);
    line(f, pt(bx, by), pt(bx + TICK, by), 3.0);
    line(f, pt(bx, by - 0.2), pt(bx, by + 0.2), 2.0);
    line(f, pt(bx + TICK, by - 0.2), pt(bx + TICK, by + 0.2), 2.0);
    f.add(Shape::Text {
        at: pt(bx + TICK / 2.0 - 0.5, by - 0.8),
        text: format!("{TICK:.0} m"),
        colour: INK,
    });
}

/// Half the side of the square marking where a tree ended, metres.
const END_MARK: f64 = 0.3;

/// The legend under the axes: each tree's colour and name, the start (disc) and end (square) marks.
fn legend(f: &mut Figure, run: &Exhibition, line: &str) {
    let site = &run.config().site;
    let (lo, _) = bounds(site);
    let top = lo.y - 4.3;
    for (k, tree) in run.trees().iter().enumerate() {
        let colour = TREE_COLOURS[k % TREE_COLOURS.len()];
        let y = top - k as f64;
        f.add(Shape::Polyline {
            points: vec![pt(lo.x, y), pt(lo.x + 1.5, y)],
            colour,
            opacity: 1.0,
            width: 3.0,
        });
        f.add(Shape::Text {
            at: pt(lo.x + 2.0, y - 0.2),
            text: format!("tree {} {} ({}): {line}", tree.host, tree.name, tree.zone),
            colour: INK,
        });
    }
    let y = top - run.trees().len() as f64;
    f.add(Shape::Dot {
        at: pt(lo.x + 0.4, y),
        radius: 5.0,
        colour: INK,
    });
    f.add(Shape::Rect {
        min: pt(lo.x + 1.0 - END_MARK, y - END_MARK),
        max: pt(lo.x + 1.0 + END_MARK, y + END_MARK),
        fill: INK,
    });
    f.add(Shape::Text {
        at: pt(lo.x + 2.0, y - 0.2),
        text: "disc: start of the run; square: where the tree stood at the end".to_owned(),
        colour: INK,
    });
}

/// Each tree's end position, a square of its colour.
fn ends(f: &mut Figure, run: &Exhibition) {
    for (k, tree) in run.trees().iter().enumerate() {
        let Some(end) = run.platform(tree.host).map(|p| pt(p.pose.x, p.pose.y)) else {
            continue;
        };
        let colour = TREE_COLOURS[k % TREE_COLOURS.len()];
        f.add(Shape::Rect {
            min: pt(end.x - END_MARK - 0.08, end.y - END_MARK - 0.08),
            max: pt(end.x + END_MARK + 0.08, end.y + END_MARK + 0.08),
            fill: INK,
        });
        f.add(Shape::Rect {
            min: pt(end.x - END_MARK, end.y - END_MARK),
            max: pt(end.x + END_MARK, end.y + END_MARK),
            fill: colour,
        });
    }
}

fn outlines_and_labels(f: &mut Figure, site: &Site) {
    for zone in &site.zones {
        f.add(Shape::Polygon {
            points: zone.polygon.vertices().to_vec(),
            fill: None,
            stroke: Some(INK),
            width: 2.0,
        });
        let (lo, hi) = zone.polygon.bounds();
        f.add(Shape::Text {
            at: pt(lo.x + 0.2, hi.y + 0.3),
            text: zone.name.clone(),
            colour: INK,
        });
    }
}

fn starts(f: &mut Figure, site: &Site) {
    for (k, agv) in site.agvs.iter().enumerate() {
        let s = agv.start_pose();
        f.add(Shape::Dot {
            at: pt(s.x, s.y),
            radius: 5.0,
            colour: TREE_COLOURS[k % TREE_COLOURS.len()],
        });
        f.add(Shape::Text {
            at: pt(s.x + 0.4, s.y + 0.4),
            text: format!("{} {}", agv.host, agv.name),
            colour: INK,
        });
    }
}

/// Figure D-10: the path of each tree's centre over the run.
pub fn paths(run: &Exhibition) -> Figure {
    let site = &run.config().site;
    let mut f = base(run, "paths of the trees (figure D-10)", true);
    for (k, tree) in run.trees().iter().enumerate() {
        f.add(Shape::Polyline {
            points: tree.centre.points().collect(),
            colour: TREE_COLOURS[k % TREE_COLOURS.len()],
            opacity: 0.6,
            width: 1.5,
        });
    }
    outlines_and_labels(&mut f, site);
    starts(&mut f, site);
    ends(&mut f, run);
    legend(&mut f, run, "trunk path");
    f
}

/// Figure D-12: the marks each wheel leaves on the ground, with the trunk's path.
pub fn wheels(run: &Exhibition) -> Figure {
    let site = &run.config().site;
    let mut f = base(run, "wheel traces (figure D-12), trunk paths in grey", true);
    for (k, tree) in run.trees().iter().enumerate() {
        let colour = TREE_COLOURS[k % TREE_COLOURS.len()];
        for wheel in &tree.wheels {
            f.add(Shape::Polyline {
                points: wheel.points().collect(),
                colour,
                opacity: 0.35,
                width: 1.0,
            });
        }
        f.add(Shape::Polyline {
            points: tree.centre.points().collect(),
            colour: INK,
            opacity: 0.5,
            width: 1.0,
        });
    }
    outlines_and_labels(&mut f, site);
    starts(&mut f, site);
    ends(&mut f, run);
    legend(&mut f, run, "its three wheels");
    f
}

/// Each zone's goal cells as the trees of that zone remember them (the most recent visit among them
/// wins); `colour` maps a cell's (visit time, s3) to a colour.
fn cell_map(run: &Exhibition, title: &str, colour: impl Fn(f64, f64) -> Colour) -> Figure {
    let site = &run.config().site;
    let mut f = base(run, title, false);
    for zone_index in 0..site.zones.len() {
        let hosts: Vec<u32> = run
            .trees()
            .iter()
            .filter(|t| t.zone_index == zone_index)
            .map(|t| t.host)
            .collect();
        let Some(grid) = hosts
            .first()
            .and_then(|h| run.trajectory_of(*h).and_then(|t| t.grid(*h)))
        else {
            continue;
        };
        for cell in 0..grid.len() {
            if !grid.candidate[cell] {
                continue;
            }
            // The most recent visit among the zone's trees, with the s3 seen then.
            let latest = hosts
                .iter()
                .filter_map(|h| run.trajectory_of(*h).and_then(|t| t.memory(*h)))
                .filter_map(|m| {
                    Some((
                        m.visited.get(cell).copied()??,
                        m.sapflow.get(cell).copied()??,
                    ))
                })
                .max_by(|a, b| a.0.total_cmp(&b.0));
            let fill = latest.map_or(UNVISITED, |(time, s3)| colour(time, s3));
            let c = grid.centre(cell);
            let half = grid.cell / 2.0;
            f.add(Shape::Rect {
                min: pt(c.x - half, c.y - half),
                max: pt(c.x + half, c.y + half),
                fill,
            });
        }
    }
    outlines_and_labels(&mut f, site);
    starts(&mut f, site);
    ends(&mut f, run);
    legend(&mut f, run, "start and end marks in its colour");
    f
}

/// The coverage map: dark where a tree passed recently, pale where long ago, blank where never.
pub fn coverage(run: &Exhibition) -> Figure {
    let now = run.mission_time();
    let horizon = run.config().seconds_open as f64 * 3.0;
    cell_map(
        run,
        &format!(
            "coverage (dark: visited recently; pale: {:.0} opening hours ago or more; blank: never)",
            horizon / 3600.0
        ),
        |time, _| {
            let age = ((now - time) / horizon).clamp(0.0, 1.0);
            ramp(age, [0, 68, 27], [116, 196, 118], [229, 245, 224])
        },
    )
}

/// The sap-flow map as learned: the last normalised s3 seen in each cell (orange: low s3, fast sap,
/// the sun; blue: high s3, the shade).
pub fn sapflow(run: &Exhibition) -> Figure {
    cell_map(
        run,
        "sap-flow map as learned (orange: low s3, sun; blue: high s3, shade)",
        |_, s3| ramp(s3, [230, 97, 1], [247, 247, 247], [33, 102, 172]),
    )
}
