//! Virtual-time simulation: the planner drives simulated pianos, visitors walk deterministic
//! loops, contacts are fed back as shocks. The pianos are the one piano model of
//! `transhumus-piano-model` (eq. B-1 wheels, solid walls and neighbours, the staircase a hole,
//! shocks with hysteresis), the very model the live simulator runs on the bus. Walls and pianos are
//! solid there, so the safety properties are counted as what the solids had to do: a *solid stop*
//! (a wall or a piano had to stop a piano) means the safety layer let it get too close.

use crate::planner::{PianoObservation, Planner, PlannerInput, Restraint, Visitor};
use std::fmt;
pub use transhumus_piano_model::CONTACT_GAP_M;
use transhumus_piano_model::{visitor_position, PianoBodies, PianoEvent};
use transhumus_proto::geometry::{Point, Pose};
use transhumus_proto::site::OffroadSite;
use transhumus_weather_protocol::WindSource;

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
    /// Number of times the outline came within [`CONTACT_GAP_M`] of a wall (with the model's
    /// release hysteresis: pressing on is not a new contact).
    pub wall_contacts: u32,
    /// The forbidden area the piano fell into, if it did (must never happen).
    pub fell_into: Option<String>,
    /// Steps in which a wall or another piano had to stop it (must be 0: the safety layer keeps
    /// its clearance before the solids have to).
    pub solid_stops: u32,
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
    /// Longest time two pianos stayed in contact, seconds.
    pub longest_contact_s: f64,
    /// Poses every `trace_every_s`, one row per trace time, one pose per piano.
    pub trace: Vec<Vec<Pose>>,
}

/// A visitor walking a Lissajous loop, a pure function of time (never enters the staircase of
/// `abattoirs-2014`: the loops stay in the room's southern part).
pub fn visitor_at(index: usize, at_s: f64) -> Visitor {
    let (id, position) = visitor_position(index, at_s);
    Visitor { id, position }
}

/// Runs the planner on `site` with `wind` for `options.duration_s` virtual seconds.
pub fn simulate(site: &OffroadSite, wind: &mut dyn WindSource, options: &SimOptions) -> SimSummary {
    let mut planner = Planner::new(site.clone());
    let tip_local = planner.footprint().tail_tip();
    let mut bodies = PianoBodies::new(site, &[]).expect("every piano of the site is known");
    let hosts: Vec<_> = site.pianos.iter().map(|p| p.host).collect();
    let index_of = |host| hosts.iter().position(|h| *h == host).unwrap_or(0);
    let poses =
        |bodies: &PianoBodies| -> Vec<Pose> { bodies.pianos().iter().map(|p| p.pose).collect() };
    let mut pianos: Vec<PianoSummary> = site
        .pianos
        .iter()
        .map(|p| PianoSummary {
            name: p.name.clone(),
            distance_m: 0.0,
            wall_contacts: 0,
            fell_into: None,
            solid_stops: 0,
            max_tail_tip_speed_m_s: 0.0,
            blocked_steps: 0,
        })
        .collect();
    let mut contact_since: Vec<Vec<Option<f64>>> = vec![vec![None; hosts.len()]; hosts.len()];
    let mut shocks_now: Vec<(usize, usize)> = Vec::new();
    let (mut shocks, mut longest) = (0u32, 0.0f64);
    let mut trace = vec![poses(&bodies)];
    let mut next_trace_s = options.trace_every_s;
    let steps = (options.duration_s / options.step_s).round() as u64;
    for step in 0..steps {
        let now_s = step as f64 * options.step_s;
        let sample = wind.sample_at(now_s);
        let visitors: Vec<Visitor> = (0..options.visitors)
            .map(|i| visitor_at(i, now_s))
            .collect();
        let before = poses(&bodies);
        let observations: Vec<PianoObservation> = before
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
        let targets: Vec<_> = orders.iter().map(|order| order.wheels).collect();
        for (summary, order) in pianos.iter_mut().zip(&orders) {
            if order.restraint == Restraint::Blocked {
                summary.blocked_steps += 1;
            }
        }
        for event in bodies.step(&targets, options.step_s) {
            match event {
                PianoEvent::WallShock { host } => pianos[index_of(host)].wall_contacts += 1,
                PianoEvent::PianoShock { a, b } => {
                    shocks += 1;
                    shocks_now.push((index_of(a), index_of(b)));
                }
                PianoEvent::Fell { host, area } => pianos[index_of(host)].fell_into = Some(area),
            }
        }
        for (index, (summary, body)) in pianos.iter_mut().zip(bodies.pianos()).enumerate() {
            let from = before[index];
            summary.distance_m += (body.pose.origin() - from.origin()).norm();
            let tip_speed =
                (body.pose.to_site(tip_local) - from.to_site(tip_local)).norm() / options.step_s;
            summary.max_tail_tip_speed_m_s = summary.max_tail_tip_speed_m_s.max(tip_speed);
            summary.solid_stops = body.solid_stops;
        }
        let end_s = now_s + options.step_s;
        for (a, row) in contact_since.iter_mut().enumerate() {
            for (b, since) in row.iter_mut().enumerate().skip(a + 1) {
                if bodies.in_contact(a, b) {
                    longest = longest.max(end_s - *since.get_or_insert(now_s));
                } else {
                    *since = None;
                }
            }
        }
        if end_s + 1e-9 >= next_trace_s {
            trace.push(poses(&bodies));
            next_trace_s += options.trace_every_s;
        }
    }
    SimSummary {
        duration_s: steps as f64 * options.step_s,
        tail_tip_bound_m_s: site.limits.tail_tip_speed_m_s,
        pianos,
        shocks,
        longest_contact_s: longest,
        trace,
    }
}

impl fmt::Display for SimSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "simulated {:.2} h", self.duration_s / 3600.0)?;
        writeln!(
            f,
            "{:<10} {:>12} {:>13} {:>12} {:>11} {:>22} {:>8}",
            "piano",
            "distance_m",
            "wall_contacts",
            "fell_into",
            "solid_stops",
            "max_tail_tip_m_s",
            "blocked"
        )?;
        for piano in &self.pianos {
            writeln!(
                f,
                "{:<10} {:>12.1} {:>13} {:>12} {:>11} {:>10.3} (≤ {:.3}) {:>8}",
                piano.name,
                piano.distance_m,
                piano.wall_contacts,
                piano.fell_into.as_deref().unwrap_or("-"),
                piano.solid_stops,
                piano.max_tail_tip_speed_m_s,
                self.tail_tip_bound_m_s,
                piano.blocked_steps
            )?;
        }
        writeln!(f, "shocks between pianos: {}", self.shocks)?;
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
