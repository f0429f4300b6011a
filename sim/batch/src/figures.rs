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

/// The site's zones, obstacles and translation-only regions, with their names.
fn base(site: &Site, title: &str, zone_fill: bool) -> Figure {
    let (lo, hi) = bounds(site);
    let mut f = Figure::new(title, lo, hi, SCALE);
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
    f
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
    let mut f = base(site, &format!("{}: paths of the trees", site.name), true);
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
    f
}

/// Figure D-12: the marks each wheel leaves on the ground, with the trunk's path.
pub fn wheels(run: &Exhibition) -> Figure {
    let site = &run.config().site;
    let mut f = base(site, &format!("{}: wheel traces", site.name), true);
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
    f
}

/// Each zone's goal cells as the trees of that zone remember them (the most recent visit among them
/// wins); `colour` maps a cell's (visit time, s3) to a colour.
fn cell_map(run: &Exhibition, title: &str, colour: impl Fn(f64, f64) -> Colour) -> Figure {
    let site = &run.config().site;
    let mut f = base(site, title, false);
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
    f
}

/// The coverage map: dark where a tree passed recently, pale where long ago, blank where never.
pub fn coverage(run: &Exhibition) -> Figure {
    let now = run.mission_time();
    let horizon = run.config().seconds_open as f64 * 3.0;
    let site = &run.config().site;
    cell_map(
        run,
        &format!(
            "{}: coverage (dark: visited recently; pale: up to {:.0} h ago or more; blank: never)",
            site.name,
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
    let site = &run.config().site;
    cell_map(
        run,
        &format!(
            "{}: sap-flow map as learned (orange: low s3, sun; blue: high s3, shade)",
            site.name
        ),
        |_, s3| ramp(s3, [230, 97, 1], [247, 247, 247], [33, 102, 172]),
    )
}
