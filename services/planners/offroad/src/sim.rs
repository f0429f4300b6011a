//! Virtual-time simulation: the planner drives simulated pianos (exact differential-drive
//! integration of the wheel orders), visitors walk deterministic loops, contacts are detected on
//! the outlines and fed back as shocks. Walls are *not* made solid here: leaving the room is
//! counted, so a test can check that the safety layer alone keeps the pianos in.

use crate::planner::{PianoObservation, Planner, PlannerInput, Restraint, Visitor};
use std::fmt;
use transhumus_proto::footprint::inside_clearance_near;
use transhumus_proto::footprint::outline_clearance_near;
use transhumus_proto::footprint::polygon_clearance_near;
use transhumus_proto::footprint::Outline;
use transhumus_proto::footprint::Ring;
use transhumus_proto::geometry::Pose;
use transhumus_proto::geometry::{pt, Point};
use transhumus_proto::site::OffroadSite;
use transhumus_weather_protocol::WindSource;

/// Two outlines closer than this are in contact (a shock), metres.
pub const CONTACT_GAP_M: f64 = 0.05;

/// How a simulation runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimOptions {
    /// Virtual seconds to simulate.
    pub duration_s: f64,
    /// Virtual seconds per step (the planner's period too).
    pub step_s: f64,
    /// Seconds between two recorded trace points.
    pub trace_every_s: f64,
    /// Simulated visitors walking in the room.
    pub visitors: usize,
}

/// Per-piano results.
#[derive(Debug, Clone, PartialEq)]
pub struct PianoSummary {
    /// Site name of the piano.
    pub name: String,
    /// Metres travelled by O.
    pub distance_m: f64,
    /// Number of times the outline came within [`CONTACT_GAP_M`] of a wall.
    pub wall_contacts: u32,
    /// Steps at the end of which the outline overlapped a forbidden area (must be 0).
    pub forbidden_entries: u32,
    /// Steps at the end of which the outline was not inside the room (must be 0).
    pub room_exits: u32,
    /// Fastest tail-tip speed measured from its displacement, m/s.
    pub max_tail_tip_speed_m_s: f64,
    /// Steps in which the safety layer stopped the piano (blocked).
    pub blocked_steps: u32,
}

/// What a simulation reports.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSummary {
    /// Virtual seconds simulated.
    pub duration_s: f64,
    /// The configured tail-tip speed bound, m/s.
    pub tail_tip_bound_m_s: f64,
    /// One entry per piano.
    pub pianos: Vec<PianoSummary>,
    /// Number of piano–piano shocks (contacts starting).
    pub shocks: u32,
    /// Steps at the end of which two outlines overlapped.
    pub piano_overlaps: u32,
    /// Longest time two pianos stayed in contact, seconds.
    pub longest_contact_s: f64,
    /// Poses every `trace_every_s`, one row per trace time, one pose per piano.
    pub trace: Vec<Vec<Pose>>,
}

/// A visitor walking a Lissajous loop, a pure function of time (never enters the staircase of
/// `abattoirs-2014`: the loops stay in the room's southern part).
pub fn visitor_at(index: usize, at_s: f64) -> Visitor {
    let k = index as f64;
    let (cx, cy) = (6.0 + 5.5 * k % 18.0, 5.0 + (k * 1.3) % 3.0);
    let phase = k * 1.7;
    Visitor {
        id: index as u32 + 1,
        position: pt(
            cx + 4.0 * (at_s / (90.0 + 13.0 * k) + phase).sin(),
            cy + 3.0 * (at_s / (70.0 + 7.0 * k) + 2.0 * phase).cos(),
        ),
    }
}

/// Runs the planner on `site` with `wind` for `options.duration_s` virtual seconds.
pub fn simulate(site: &OffroadSite, wind: &mut dyn WindSource, options: &SimOptions) -> SimSummary {
    let mut planner = Planner::new(site.clone());
    let footprint = planner.footprint().clone();
    let tip_local = footprint.tail_tip();
    let n = site.pianos.len();
    let room = Ring::from(&site.room);
    let forbidden: Vec<Ring> = site.forbidden_rings();
    let mut poses: Vec<Pose> = site.pianos.iter().map(|p| p.start_pose()).collect();
    let mut pianos: Vec<PianoSummary> = site
        .pianos
        .iter()
        .map(|p| PianoSummary {
            name: p.name.clone(),
            distance_m: 0.0,
            wall_contacts: 0,
            forbidden_entries: 0,
            room_exits: 0,
            max_tail_tip_speed_m_s: 0.0,
            blocked_steps: 0,
        })
        .collect();
    let mut wall_contact = vec![false; n];
    let mut contact_since: Vec<Vec<Option<f64>>> = vec![vec![None; n]; n];
    let mut shocks_now: Vec<(usize, usize)> = Vec::new();
    let (mut shocks, mut overlaps, mut longest) = (0u32, 0u32, 0.0f64);
    let mut trace = vec![poses.clone()];
    let mut next_trace_s = options.trace_every_s;
    let steps = (options.duration_s / options.step_s).round() as u64;
    for step in 0..steps {
        let now_s = step as f64 * options.step_s;
        let sample = wind.sample_at(now_s);
        let visitors: Vec<Visitor> = (0..options.visitors)
            .map(|i| visitor_at(i, now_s))
            .collect();
        let observations: Vec<PianoObservation> = poses
            .iter()
            .map(|pose| PianoObservation {
                pose: *pose,
                pose_at_s: now_s,
            })
            .collect();
        let orders = planner.step(&PlannerInput {
            now_s,
            wind: sample,
            pianos: &observations,
            visitors: &visitors,
            shocks: &shocks_now,
            operator_stop: false,
            period_s: options.step_s,
        });
        shocks_now.clear();
        for (index, order) in orders.iter().enumerate() {
            // The piano executes its wheel speeds (eq. B-1 back to the body).
            let body = site.drive.body_velocity(order.wheels);
            let next = poses[index].advanced(body, options.step_s);
            let summary = &mut pianos[index];
            summary.distance_m += (next.origin() - poses[index].origin()).norm();
            let tip_speed =
                (next.to_site(tip_local) - poses[index].to_site(tip_local)).norm() / options.step_s;
            summary.max_tail_tip_speed_m_s = summary.max_tail_tip_speed_m_s.max(tip_speed);
            if order.restraint == Restraint::Blocked {
                summary.blocked_steps += 1;
            }
            poses[index] = next;
        }
        let end_s = now_s + options.step_s;
        let outlines: Vec<Outline> = poses.iter().map(|p| footprint.outline(p)).collect();
        for (index, outline) in outlines.iter().enumerate() {
            let summary = &mut pianos[index];
            let walls = inside_clearance_near(&room, outline, CONTACT_GAP_M);
            if walls <= 0.0 {
                summary.room_exits += 1;
            }
            let touching = walls < CONTACT_GAP_M;
            if touching && !wall_contact[index] {
                summary.wall_contacts += 1;
            }
            wall_contact[index] = touching;
            if forbidden
                .iter()
                .any(|area| polygon_clearance_near(outline, area, CONTACT_GAP_M) <= 0.0)
            {
                summary.forbidden_entries += 1;
            }
        }
        for a in 0..n {
            for b in (a + 1)..n {
                let gap = outline_clearance_near(&outlines[a], &outlines[b], CONTACT_GAP_M);
                if gap <= 0.0 {
                    overlaps += 1;
                }
                if gap < CONTACT_GAP_M {
                    let since = *contact_since[a][b].get_or_insert_with(|| {
                        shocks += 1;
                        shocks_now.push((a, b));
                        now_s
                    });
                    longest = longest.max(end_s - since);
                } else {
                    contact_since[a][b] = None;
                }
            }
        }
        if end_s + 1e-9 >= next_trace_s {
            trace.push(poses.clone());
            next_trace_s += options.trace_every_s;
        }
    }
    SimSummary {
        duration_s: steps as f64 * options.step_s,
        tail_tip_bound_m_s: site.limits.tail_tip_speed_m_s,
        pianos,
        shocks,
        piano_overlaps: overlaps,
        longest_contact_s: longest,
        trace,
    }
}

impl fmt::Display for SimSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "simulated {:.2} h", self.duration_s / 3600.0)?;
        writeln!(
            f,
            "{:<10} {:>12} {:>13} {:>17} {:>10} {:>22} {:>8}",
            "piano",
            "distance_m",
            "wall_contacts",
            "forbidden_entries",
            "room_exits",
            "max_tail_tip_m_s",
            "blocked"
        )?;
        for piano in &self.pianos {
            writeln!(
                f,
                "{:<10} {:>12.1} {:>13} {:>17} {:>10} {:>10.3} (≤ {:.3}) {:>8}",
                piano.name,
                piano.distance_m,
                piano.wall_contacts,
                piano.forbidden_entries,
                piano.room_exits,
                piano.max_tail_tip_speed_m_s,
                self.tail_tip_bound_m_s,
                piano.blocked_steps
            )?;
        }
        writeln!(f, "shocks between pianos: {}", self.shocks)?;
        writeln!(f, "steps with overlapping pianos: {}", self.piano_overlaps)?;
        writeln!(
            f,
            "longest contact between two pianos: {:.1} s",
            self.longest_contact_s
        )
    }
}

/// A plain SVG picture of the room, the forbidden areas, the trajectories and the final outlines
/// (1 m = 20 px, y up).
pub fn trajectories_svg(site: &OffroadSite, summary: &SimSummary) -> String {
    const SCALE: f64 = 20.0;
    const COLOURS: [&str; 6] = [
        "#c0392b", "#2471a3", "#229954", "#b7950b", "#7d3c98", "#555",
    ];
    let (low, high) = site.room.bounds();
    let (width, height) = ((high.x - low.x) * SCALE, (high.y - low.y) * SCALE);
    let map = |p: Point| ((p.x - low.x) * SCALE, (high.y - p.y) * SCALE);
    let points = |vertices: &[Point]| {
        vertices
            .iter()
            .map(|p| {
                let (x, y) = map(*p);
                format!("{x:.1},{y:.1}")
            })
            .collect::<Vec<_>>()
            .join(" ")
    };
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w:.0}\" height=\"{h:.0}\" \
         viewBox=\"-10 -10 {vw:.0} {vh:.0}\">\n<title>{name}: {hours:.1} h</title>\n",
        w = width + 20.0,
        h = height + 20.0,
        vw = width + 20.0,
        vh = height + 20.0,
        name = site.name,
        hours = summary.duration_s / 3600.0
    );
    svg.push_str(&format!(
        "<polygon points=\"{}\" fill=\"#fbfbf7\" stroke=\"black\" stroke-width=\"3\"/>\n",
        points(site.room.vertices())
    ));
    for area in &site.forbidden {
        svg.push_str(&format!(
            "<polygon points=\"{}\" fill=\"#f5b7b1\" stroke=\"#922b21\"><title>{}</title></polygon>\n",
            points(area.outline.vertices()),
            area.name
        ));
    }
    let footprint = site.footprint();
    for (index, piano) in site.pianos.iter().enumerate() {
        let colour = COLOURS[index % COLOURS.len()];
        let path: Vec<Point> = summary
            .trace
            .iter()
            .filter_map(|row| row.get(index))
            .map(|p| p.origin())
            .collect();
        svg.push_str(&format!(
            "<polyline points=\"{}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"1\" \
             stroke-opacity=\"0.6\"><title>{}</title></polyline>\n",
            points(&path),
            piano.name
        ));
        if let Some(last) = summary.trace.last().and_then(|row| row.get(index)) {
            svg.push_str(&format!(
                "<polygon points=\"{}\" fill=\"{colour}\" fill-opacity=\"0.4\" stroke=\"{colour}\"/>\n",
                points(&footprint.placed(last))
            ));
        }
    }
    svg.push_str("</svg>\n");
    svg
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_weather_protocol::GustyWind;

    #[test]
    fn a_short_run_moves_the_pianos_and_draws_them() {
        let site = OffroadSite::abattoirs_2014();
        let options = SimOptions {
            duration_s: 600.0,
            step_s: 0.5,
            trace_every_s: 10.0,
            visitors: 3,
        };
        let summary = simulate(&site, &mut GustyWind::new(1, 5.0), &options);
        assert!(
            summary.pianos.iter().all(|p| p.distance_m > 1.0),
            "{summary}"
        );
        assert_eq!(summary.trace.len(), 61);
        let svg = trajectories_svg(&site, &summary);
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>\n"));
        assert_eq!(svg.matches("<polyline").count(), 3);
    }
}
