//! `sim-batch sweep`: N parameter sets on the same inputs, spread over the cores, as one table and
//! one chart.
//!
//! A parameter set is an [`Overrides`] text (`speed-limit=12,separation=6`, the `compare` syntax).
//! [`parse_sets`] reads a file of them, one per line; [`run_all`] simulates each set on its own
//! thread (the sets are independent, so the numbers are those of `sim-batch run` with the same
//! flags); [`table`] and [`chart`] present the [`Summary`]s. Nothing here touches the file system.

use std::fmt::Write as _;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use transhumus_proto::geometry::pt;

use crate::exhibition::{BatchError, Exhibition, RunConfig};
use crate::overrides::{OverrideError, Overrides};
use crate::plot::{Colour, Figure, Shape};
use crate::sapflow::SapflowSource;
use crate::summary::Summary;

/// Why a file of parameter sets cannot be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SweepError {
    /// A line is not a parameter set.
    #[error("line {line}: {error}")]
    Line {
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        error: OverrideError,
    },
    /// No parameter set at all.
    #[error("no parameter set: give --set key=value,... (repeatable) or --sets FILE")]
    Empty,
}

/// The keyword of a line (or `--set`) that keeps the site's own parameters.
pub const SITE_DEFAULTS: &str = "site";

/// One parameter set per line: `key=value,key=value` as `compare -a`; `site` (or an empty set
/// written as `site`) for the site file's own parameters; blank lines and `#` comments skipped.
pub fn parse_sets(text: &str) -> Result<Vec<Overrides>, SweepError> {
    let mut sets = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        sets.push(parse_set(line).map_err(|error| SweepError::Line { line: i + 1, error })?);
    }
    if sets.is_empty() {
        return Err(SweepError::Empty);
    }
    Ok(sets)
}

/// One set: `site` or `key=value,...`.
pub fn parse_set(text: &str) -> Result<Overrides, OverrideError> {
    if text.trim() == SITE_DEFAULTS {
        return Ok(Overrides::default());
    }
    text.parse()
}

/// Simulates every run to its end, at most `threads` at a time; the summaries in the runs' order.
/// `runs` are the sets' configurations with their sources.
pub fn run_all(
    runs: Vec<(RunConfig, SapflowSource)>,
    threads: usize,
) -> Result<Vec<Summary>, BatchError> {
    let count = runs.len();
    let jobs: Vec<Mutex<Option<(RunConfig, SapflowSource)>>> =
        runs.into_iter().map(|r| Mutex::new(Some(r))).collect();
    let results: Vec<Mutex<Option<Result<Summary, BatchError>>>> =
        (0..count).map(|_| Mutex::new(None)).collect();
    let next = AtomicUsize::new(0);
    let worker = || loop {
        let i = next.fetch_add(1, Ordering::Relaxed);
        let Some(job) = jobs.get(i) else {
            return;
        };
        // A poisoned lock means another worker panicked: that panic is propagated by the scope.
        let Some((config, source)) = job.lock().ok().and_then(|mut j| j.take()) else {
            continue;
        };
        // One thread per set: the sets are the parallel work.
        let result = Exhibition::with_threads(config, source, 1).map(|mut run| {
            run.run();
            Summary::of(&run)
        });
        if let Ok(mut slot) = results[i].lock() {
            *slot = Some(result);
        }
    };
    std::thread::scope(|scope| {
        for _ in 1..threads.clamp(1, count.max(1)) {
            scope.spawn(worker);
        }
        worker();
    });
    results
        .into_iter()
        .map(|slot| {
            slot.into_inner()
                .ok()
                .flatten()
                .unwrap_or_else(|| unreachable!("every set was run by a worker"))
        })
        .collect()
}

/// One set's line of the sweep table.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SweepRow {
    /// 1-based set number.
    pub set: usize,
    /// The overrides, as given (`site` for none).
    pub parameters: String,
    /// Distance driven by all trees together, metres.
    pub distance_m: f64,
    /// Mean over zones and days of the fraction of goal cells visited per day.
    pub coverage_mean: f64,
    /// Lowest fraction of one zone's goal cells visited on one day.
    pub coverage_min: f64,
    /// Direction reversals (cusps) of all trees.
    pub cusps: u64,
    /// Times the motion guard began to brake a tree, all trees.
    pub guard_brakes: u64,
    /// D-3 waits (no reachable goal; consecutive looks count as one) of all trees.
    pub waits: u64,
    /// Goal searches that found no reachable goal, all trees.
    pub no_goal: u64,
    /// Smallest margin of a trunk's speed under its limit, percent of the limit (negative: over).
    pub speed_margin_pct: f64,
    /// Smallest margin of a turret's slew under the smoothing limit, percent (negative: over).
    pub slew_margin_pct: f64,
    /// Highest trunk acceleration of any tree, mm/s² (the smoothing ramps and the wheels' traction acceleration both limit it).
    pub max_accel_mm_s2: f64,
    /// Smallest distance between two trees of a zone minus the separation, metres (`None`: no pair).
    pub separation_margin_m: Option<f64>,
    /// Smallest distance from any trunk to its zone's border, metres (negative: one was outside;
    /// `None`: no tree observed).
    pub border_margin_m: Option<f64>,
    /// Names of the invariants violated (empty: all held).
    pub violated: Vec<String>,
}

impl SweepRow {
    /// The row of set number `set`.
    pub fn of(set: usize, s: &Summary) -> SweepRow {
        let per_day: Vec<f64> = s
            .zones
            .iter()
            .flat_map(|z| z.visited_per_day.iter().copied())
            .collect();
        let coverage_mean = if per_day.is_empty() {
            0.0
        } else {
            per_day.iter().sum::<f64>() / per_day.len() as f64
        };
        let margin = |value: f64, limit: f64| (limit - value) / limit * 100.0;
        let i = &s.invariants;
        let violated = [
            ("trunk inside", i.trunk_inside),
            ("separation", i.separation),
            ("trunk speed", i.trunk_speed),
            ("slew", i.slew),
            ("one ICR", i.one_icr),
            (
                "no rotation (translation only)",
                i.no_rotation_translation_only,
            ),
            (
                "footprint clear of obstacles",
                i.footprint_clear_of_obstacles,
            ),
            ("footprints apart", i.footprints_apart),
            ("long waits alerted", i.deadlock_alerted),
        ]
        .iter()
        .filter(|(_, held)| !held)
        .map(|(name, _)| (*name).to_owned())
        .collect();
        SweepRow {
            set,
            parameters: if s.overrides.is_empty() {
                SITE_DEFAULTS.to_owned()
            } else {
                s.overrides.to_string()
            },
            distance_m: s.trees.iter().map(|t| t.distance_m).sum(),
            coverage_mean,
            coverage_min: per_day
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min)
                .min(1.0),
            cusps: s.trees.iter().map(|t| t.cusps).sum(),
            guard_brakes: s.trees.iter().map(|t| t.guard_brakes).sum(),
            waits: s.trees.iter().map(|t| t.deadlock_waits).sum(),
            no_goal: s.trees.iter().map(|t| t.no_goal_searches).sum(),
            speed_margin_pct: s
                .trees
                .iter()
                .map(|t| margin(t.max_trunk_speed_m_per_min, t.trunk_limit_m_per_min))
                .fold(f64::INFINITY, f64::min),
            slew_margin_pct: s
                .trees
                .iter()
                .map(|t| margin(t.max_slew_rad_s, t.slew_limit_rad_s))
                .fold(f64::INFINITY, f64::min),
            max_accel_mm_s2: s
                .trees
                .iter()
                .map(|t| t.max_trunk_accel_mm_s2)
                .fold(0.0, f64::max),
            separation_margin_m: s
                .pairs
                .iter()
                .map(|p| p.min_distance_m - p.separation_m)
                .reduce(f64::min),
            border_margin_m: s
                .trees
                .iter()
                .filter_map(|t| t.min_border_distance_m)
                .reduce(f64::min),
            violated,
        }
    }
}

/// A margin as the table prints it: `+1.2 %` under the limit, `over by 0.3 %` over it.
fn margin_text(pct: f64) -> String {
    if !pct.is_finite() {
        "-".to_owned()
    } else if pct < 0.0 {
        format!("over by {:.2} %", -pct)
    } else {
        format!("+{pct:.2} %")
    }
}

/// The sweep table: a header and one line per set, columns separated by two spaces.
pub fn table(summaries: &[Summary]) -> String {
    let header = [
        "set",
        "parameters",
        "distance m",
        "coverage/day mean",
        "coverage/day min",
        "cusps",
        "brakes",
        "waits",
        "no goal",
        "speed margin",
        "slew margin",
        "max accel mm/s²",
        "separation margin",
        "border margin",
        "invariants",
    ];
    let rows: Vec<Vec<String>> = summaries
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let r = SweepRow::of(k + 1, s);
            vec![
                r.set.to_string(),
                r.parameters,
                format!("{:.1}", r.distance_m),
                format!("{:.1} %", r.coverage_mean * 100.0),
                format!("{:.1} %", r.coverage_min * 100.0),
                r.cusps.to_string(),
                r.guard_brakes.to_string(),
                r.waits.to_string(),
                r.no_goal.to_string(),
                margin_text(r.speed_margin_pct),
                margin_text(r.slew_margin_pct),
                format!("{:.3}", r.max_accel_mm_s2),
                r.separation_margin_m
                    .map_or("-".to_owned(), |m| format!("{m:+.2} m")),
                r.border_margin_m
                    .map_or("-".to_owned(), |m| format!("{m:+.2} m")),
                if r.violated.is_empty() {
                    "ok".to_owned()
                } else {
                    format!("VIOLATED: {}", r.violated.join(", "))
                },
            ]
        })
        .collect();
    let widths: Vec<usize> = (0..header.len())
        .map(|c| {
            rows.iter()
                .map(|r| r[c].chars().count())
                .chain([header[c].chars().count()])
                .max()
                .unwrap_or(0)
        })
        .collect();
    let mut out = String::new();
    let line = |out: &mut String, cells: &[&str]| {
        let text: Vec<String> = cells
            .iter()
            .zip(&widths)
            .map(|(c, w)| format!("{c:<w$}"))
            .collect();
        let _ = writeln!(out, "{}", text.join("  ").trim_end());
    };
    line(&mut out, &header);
    for r in &rows {
        let cells: Vec<&str> = r.iter().map(String::as_str).collect();
        line(&mut out, &cells);
    }
    out
}

/// One colour per set (cycled).
pub const SET_COLOURS: [Colour; 6] = [
    [27, 120, 55],
    [217, 95, 2],
    [49, 54, 149],
    [231, 41, 138],
    [102, 166, 30],
    [166, 118, 29],
];

const INK: Colour = [40, 40, 40];
const GRID: Colour = [210, 210, 210];

/// Chart width and height in chart units (25 pixels each).
const CHART_W: f64 = 32.0;
const CHART_H: f64 = 16.0;

/// The chart: each set's coverage per day (mean over its zones), one line per set, with axes, the
/// days on x and the percentage on y, and a legend naming each set's parameters.
pub fn chart(summaries: &[Summary]) -> Figure {
    let days = summaries
        .iter()
        .map(|s| {
            s.zones
                .iter()
                .map(|z| z.visited_per_day.len())
                .max()
                .unwrap_or(0)
        })
        .max()
        .unwrap_or(0)
        .max(1);
    let title = match summaries.first() {
        Some(s) => format!(
            "{}, {} to {}: coverage per day of {} parameter sets",
            s.site,
            s.from,
            s.to,
            summaries.len()
        ),
        None => "no parameter set".to_owned(),
    };
    let legend_h = 1.0 + summaries.len() as f64 * 0.8;
    let mut f = Figure::new(
        &title,
        pt(-3.0, -2.5 - legend_h),
        pt(CHART_W + 1.0, CHART_H + 2.0),
        25.0,
    );
    let x_of = |day: f64| {
        if days > 1 {
            (day - 1.0) / (days - 1) as f64 * CHART_W
        } else {
            0.0
        }
    };
    let y_of = |fraction: f64| fraction * CHART_H;
    f.add(Shape::Text {
        at: pt(-2.5, CHART_H + 1.5),
        text: title.clone(),
        colour: INK,
    });
    // Grid and y axis: 0, 25, 50, 75, 100 %.
    for k in 0..=4 {
        let y = y_of(k as f64 / 4.0);
        f.add(Shape::Polyline {
            points: vec![pt(0.0, y), pt(CHART_W, y)],
            colour: if k == 0 { INK } else { GRID },
            opacity: 1.0,
            width: 1.0,
        });
        f.add(Shape::Text {
            at: pt(-2.5, y - 0.2),
            text: format!("{} %", k * 25),
            colour: INK,
        });
    }
    f.add(Shape::Polyline {
        points: vec![pt(0.0, 0.0), pt(0.0, CHART_H)],
        colour: INK,
        opacity: 1.0,
        width: 1.0,
    });
    // x axis: up to ten day ticks.
    let step = days.div_ceil(10).max(1);
    for day in (1..=days).step_by(step) {
        let x = x_of(day as f64);
        f.add(Shape::Polyline {
            points: vec![pt(x, 0.0), pt(x, -0.3)],
            colour: INK,
            opacity: 1.0,
            width: 1.0,
        });
        f.add(Shape::Text {
            at: pt(x - 0.2, -1.0),
            text: day.to_string(),
            colour: INK,
        });
    }
    f.add(Shape::Text {
        at: pt(CHART_W / 2.0 - 3.0, -1.9),
        text: "opening day (y: goal cells visited that day, mean over the zones)".to_owned(),
        colour: INK,
    });
    for (k, s) in summaries.iter().enumerate() {
        let colour = SET_COLOURS[k % SET_COLOURS.len()];
        let points: Vec<_> = (0..days)
            .filter_map(|d| {
                let values: Vec<f64> = s
                    .zones
                    .iter()
                    .filter_map(|z| z.visited_per_day.get(d).copied())
                    .collect();
                (!values.is_empty()).then(|| {
                    let mean = values.iter().sum::<f64>() / values.len() as f64;
                    pt(x_of(d as f64 + 1.0), y_of(mean))
                })
            })
            .collect();
        for p in &points {
            f.add(Shape::Dot {
                at: *p,
                radius: 3.0,
                colour,
            });
        }
        f.add(Shape::Polyline {
            points,
            colour,
            opacity: 0.9,
            width: 2.0,
        });
        let y = -2.8 - k as f64 * 0.8;
        f.add(Shape::Polyline {
            points: vec![pt(0.0, y + 0.2), pt(1.5, y + 0.2)],
            colour,
            opacity: 1.0,
            width: 3.0,
        });
        let row = SweepRow::of(k + 1, s);
        f.add(Shape::Text {
            at: pt(2.0, y),
            text: format!(
                "set {}: {} (mean {:.1} %)",
                k + 1,
                row.parameters,
                row.coverage_mean * 100.0
            ),
            colour: INK,
        });
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_of_sets_skips_comments_and_names_the_bad_line() {
        let sets = parse_sets("# speeds\nsite\n\nspeed-limit=12 # slower\nseparation=6,wait=20\n")
            .expect("sets");
        assert_eq!(sets.len(), 3);
        assert!(sets[0].is_empty());
        assert_eq!(sets[1].speed_limit, Some(12.0));
        assert_eq!((sets[2].separation, sets[2].wait), (Some(6.0), Some(20.0)));
        let err = parse_sets("site\nspeed=3\n").expect_err("bad key");
        assert!(
            err.to_string()
                .starts_with("line 2: unknown parameter `speed`"),
            "{err}"
        );
        assert_eq!(parse_sets("# nothing\n"), Err(SweepError::Empty));
    }

    #[test]
    fn margins_say_over_by_when_over() {
        assert_eq!(margin_text(1.234), "+1.23 %");
        assert_eq!(margin_text(-0.3), "over by 0.30 %");
        assert_eq!(margin_text(f64::INFINITY), "-");
    }
}
