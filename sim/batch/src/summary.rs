//! What a run amounts to: the numbers an artist compares, and the invariants of the specification.
//!
//! [`Summary::of`] reads a finished [`Exhibition`]; [`Summary::table`] is the human-readable form and
//! [`side_by_side`] the `compare` output. The JSON form is the serde serialisation. Nothing here depends
//! on the wall clock, so equal runs give byte-identical summaries.

use std::fmt::Write as _;

use serde::Serialize;

use crate::exhibition::Exhibition;
use crate::overrides::Overrides;

/// Tolerance on measured limits: the integration's own rounding, not a margin on the limit.
pub const LIMIT_TOLERANCE: f64 = 1e-6;

/// The specification's trunk limit, m/s: 1 m/min. The site files round it to 16.5 mm/s; the invariant is
/// the specification's (or the configured limit, when an override raises it above).
pub const SPEC_TRUNK_LIMIT: f64 = 1.0 / 60.0;

/// Largest residual of the wheels' least-squares twist (a fraction of their velocities) that still
/// counts as one instantaneous centre of rotation (issue 15: coordinated turrets, D.4.3).
pub const ONE_ICR_RESIDUAL: f64 = 0.01;

/// Separation tolerance, metres: two trees must stay at least `separation` apart.
pub const SEPARATION_TOLERANCE: f64 = 0.0;

/// Largest rotation rate counted as "not rotating" in a translation-only region, rad/s: the least-squares
/// twist of three wheels still settling their orientation.
pub const STILL_ROTATION: f64 = 1e-6;

/// A measured maximum against its limit, as the summary prints it: `0.991 m/min (limit 0.990, over by
/// 0.10 %)` when over, `0.985 m/min (limit 0.990)` otherwise. `digits` decimals for both figures.
pub fn against_max(value: f64, limit: f64, unit: &str, digits: usize) -> String {
    let mut text = format!("{value:.digits$} {unit} (limit {limit:.digits$}");
    if value > limit && limit > 0.0 {
        let over = (value - limit) / limit * 100.0;
        text.push_str(&format!(", over by {over:.2} %"));
    }
    text.push(')');
    text
}

/// A measured minimum against the least it may be: `4.80 m (keep 5 m, short by 4.00 %)` when short.
pub fn against_min(value: f64, least: f64, unit: &str) -> String {
    let mut text = format!("{value:.2} {unit} (keep {least} {unit}");
    if value < least && least > 0.0 {
        let short = (least - value) / least * 100.0;
        text.push_str(&format!(", short by {short:.2} %"));
    }
    text.push(')');
    text
}

/// A gap between footprints, or between a footprint and an obstacle: `1.23 m`, or `-0.40 m —
/// OVERLAP` when they met.
pub fn gap_text(gap: f64) -> String {
    if gap > 0.0 {
        format!("{gap:.2} m")
    } else {
        format!("{gap:.2} m — OVERLAP")
    }
}

/// The summary of one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Site name.
    pub site: String,
    /// The overrides of the site's parameters.
    pub overrides: Overrides,
    /// Goal strategy.
    pub strategy: String,
    /// Sap-flow source.
    pub sapflow: String,
    /// Seed.
    pub seed: u64,
    /// Simulated seconds per step.
    pub dt_s: f64,
    /// Opening days simulated.
    pub days: usize,
    /// First day simulated.
    pub from: String,
    /// Last day simulated.
    pub to: String,
    /// Simulated opening seconds.
    pub simulated_s: f64,
    /// Lockstep steps.
    pub steps: u64,
    /// Patches the trajectory refused (0 when the cores agree on the contract).
    pub rejected_patches: u64,
    /// Per tree.
    pub trees: Vec<TreeSummary>,
    /// Per zone.
    pub zones: Vec<ZoneSummary>,
    /// Closest approach of each pair of trees sharing a zone.
    pub pairs: Vec<PairSummary>,
    /// Seconds of waiting before the operator alert fires.
    pub alert_after_s: f64,
    /// The invariants of the specification over the whole run.
    pub invariants: Invariants,
}

/// One tree's numbers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TreeSummary {
    /// Host id.
    pub host: u32,
    /// Name in the site file.
    pub name: String,
    /// Zone.
    pub zone: String,
    /// Distance driven by the trunk, metres.
    pub distance_m: f64,
    /// Distance rolled by each wheel, metres.
    pub wheel_distance_m: [f64; 3],
    /// Highest trunk speed over a step, m/min.
    pub max_trunk_speed_m_per_min: f64,
    /// The trunk limit, m/min.
    pub trunk_limit_m_per_min: f64,
    /// Highest turret slew over a step, rad/s.
    pub max_slew_rad_s: f64,
    /// The smoothing slew limit, rad/s.
    pub slew_limit_rad_s: f64,
    /// Highest acceleration of the trunk between two steps, mm/s² (the smoothing ramps and the wheels' traction acceleration both limit it).
    pub max_trunk_accel_mm_s2: f64,
    /// Largest residual of the wheels' least-squares twist, percent (one ICR: below
    /// [`ONE_ICR_RESIDUAL`]).
    pub max_twist_residual_pct: f64,
    /// Times the trunk left its zone.
    pub trunk_exits: u64,
    /// Seconds the trunk spent outside its zone.
    pub trunk_outside_s: f64,
    /// Smallest distance from the trunk to its zone's border, metres (negative: it was outside;
    /// `None`: never observed).
    pub min_border_distance_m: Option<f64>,
    /// Times each wheel left the zone.
    pub wheel_exits: [u64; 3],
    /// Direction reversals (cusps).
    pub cusps: u64,
    /// Wheel reversals.
    pub wheel_reversals: u64,
    /// Times the trajectory's motion guard began to brake the tree.
    pub guard_brakes: u64,
    /// Seconds the guard braked it.
    pub braked_s: f64,
    /// Deadlock waits: count.
    pub deadlock_waits: u64,
    /// Longest deadlock wait, seconds.
    pub deadlock_longest_s: f64,
    /// Time spent waiting, seconds.
    pub deadlock_total_s: f64,
    /// Operator alerts fired.
    pub alerts: u64,
    /// Waits longer than the alert threshold without an alert (must be 0).
    pub unalerted_waits: u64,
    /// Goal searches that found no reachable goal (the first of each wait, then one per `wait` s).
    pub no_goal_searches: u64,
    /// Seconds the footprint spent reaching translation-only regions.
    pub translation_only_s: f64,
    /// Rotation while the footprint reached a translation-only region, radians.
    pub rotation_translation_only_rad: f64,
    /// Largest |w| published while in a translation-only region.
    pub max_w_translation_only: f64,
    /// Radius of the platform's footprint, metres.
    pub footprint_radius_m: f64,
    /// Smallest gap between the footprint and any obstacle, metres (`None`: no obstacle on the
    /// site; negative: they overlapped).
    pub min_obstacle_gap_m: Option<f64>,
    /// Fraction of its zone's goal cells the tree remembers having visited.
    pub explored: f64,
}

/// One zone's coverage.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ZoneSummary {
    /// Zone name.
    pub name: String,
    /// Hosts living there.
    pub hosts: Vec<u32>,
    /// Fraction of its goal cells visited on each day.
    pub visited_per_day: Vec<f64>,
    /// Mean of `visited_per_day`.
    pub visited_mean: f64,
}

/// Closest approach of two trees of one zone.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairSummary {
    /// The two hosts.
    pub hosts: [u32; 2],
    /// Minimum centre distance, metres.
    pub min_distance_m: f64,
    /// The separation they must keep, metres.
    pub separation_m: f64,
    /// Smallest gap between their footprints, metres (negative: they overlapped).
    pub footprint_gap_m: f64,
}

/// The specification's invariants: `true` when they held throughout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Invariants {
    /// No trunk ever left its zone.
    pub trunk_inside: bool,
    /// No two trees of a zone came closer than the separation.
    pub separation: bool,
    /// No trunk exceeded 1 m/min (or its configured limit, when raised above).
    pub trunk_speed: bool,
    /// No turret slewed faster than the smoothing limit.
    pub slew: bool,
    /// The three wheel vectors stayed one rigid twist (residual below [`ONE_ICR_RESIDUAL`]).
    pub one_icr: bool,
    /// No rotation while the footprint reached a translation-only region (no wheel on the court
    /// while turning).
    pub no_rotation_translation_only: bool,
    /// No footprint ever reached a permanent obstacle.
    pub footprint_clear_of_obstacles: bool,
    /// No two footprints ever overlapped.
    pub footprints_apart: bool,
    /// Every wait longer than the alert threshold raised the operator alert.
    pub deadlock_alerted: bool,
}

impl Invariants {
    /// Whether every invariant held.
    pub fn all(&self) -> bool {
        self.trunk_inside
            && self.separation
            && self.trunk_speed
            && self.slew
            && self.one_icr
            && self.no_rotation_translation_only
            && self.footprint_clear_of_obstacles
            && self.footprints_apart
            && self.deadlock_alerted
    }
}

fn round(x: f64, digits: i32) -> f64 {
    let scale = 10f64.powi(digits);
    (x * scale).round() / scale
}

impl Summary {
    /// The summary of a run (finished or not: it covers the steps done).
    pub fn of(run: &Exhibition) -> Summary {
        let config = run.config();
        let site = &config.site;
        let trees: Vec<TreeSummary> = run
            .trees()
            .iter()
            .map(|t| {
                let m = &t.metrics;
                let limits = site.agv(t.host).map(|a| a.limits).unwrap_or_default();
                TreeSummary {
                    host: t.host,
                    name: t.name.clone(),
                    zone: t.zone.clone(),
                    distance_m: round(m.distance, 3),
                    wheel_distance_m: m.wheel_distance.map(|d| round(d, 3)),
                    max_trunk_speed_m_per_min: round(m.max_speed * 60.0, 6),
                    trunk_limit_m_per_min: limits.trunk * 60.0 / 1000.0,
                    max_slew_rad_s: round(m.max_slew, 6),
                    slew_limit_rad_s: site.motion.slew.smooth,
                    max_trunk_accel_mm_s2: round(m.max_accel * 1000.0, 4),
                    max_twist_residual_pct: round(m.max_twist_residual * 100.0, 6),
                    trunk_exits: m.trunk_exits,
                    trunk_outside_s: m.trunk_outside_s,
                    min_border_distance_m: m
                        .min_border_distance
                        .is_finite()
                        .then(|| round(m.min_border_distance, 4)),
                    wheel_exits: m.wheel_exits,
                    cusps: m.cusps,
                    wheel_reversals: m.wheel_reversals,
                    guard_brakes: m.guard_brakes,
                    braked_s: round(m.braked_s, 3),
                    deadlock_waits: m.deadlocks.count,
                    deadlock_longest_s: round(m.deadlocks.longest_s, 3),
                    deadlock_total_s: round(m.deadlocks.total_s, 3),
                    alerts: m.deadlocks.alerts,
                    unalerted_waits: m.deadlocks.unalerted,
                    no_goal_searches: m.deadlocks.no_goal,
                    translation_only_s: m.translation_only_s,
                    rotation_translation_only_rad: round(m.rotation_translation_only, 9),
                    max_w_translation_only: m.max_w_translation_only,
                    footprint_radius_m: t.footprint_radius,
                    min_obstacle_gap_m: m
                        .min_obstacle_gap
                        .is_finite()
                        .then(|| round(m.min_obstacle_gap, 4)),
                    explored: round(run.state(t.host).map_or(0.0, |s| s.explored), 4),
                }
            })
            .collect();
        let zones = run
            .coverage()
            .iter()
            .map(|(&index, coverage)| {
                let per_day: Vec<f64> = coverage.per_day.iter().map(|f| round(*f, 4)).collect();
                let mean = if per_day.is_empty() {
                    0.0
                } else {
                    coverage.per_day.iter().sum::<f64>() / per_day.len() as f64
                };
                ZoneSummary {
                    name: site.zones[index].name.clone(),
                    hosts: run
                        .trees()
                        .iter()
                        .filter(|t| t.zone_index == index)
                        .map(|t| t.host)
                        .collect(),
                    visited_per_day: per_day,
                    visited_mean: round(mean, 4),
                }
            })
            .collect();
        let pairs: Vec<PairSummary> = run
            .closest()
            .iter()
            .map(|c| PairSummary {
                hosts: [c.pair.0, c.pair.1],
                min_distance_m: round(c.distance, 4),
                separation_m: site.motion.separation,
                footprint_gap_m: round(
                    c.distance
                        - [c.pair.0, c.pair.1]
                            .iter()
                            .filter_map(|h| site.agv(*h))
                            .map(|a| a.footprint_radius())
                            .sum::<f64>(),
                    4,
                ),
            })
            .collect();
        let invariants = Invariants {
            trunk_inside: trees.iter().all(|t| t.trunk_exits == 0),
            separation: run
                .closest()
                .iter()
                .all(|c| c.distance >= site.motion.separation - SEPARATION_TOLERANCE),
            trunk_speed: run.trees().iter().all(|t| {
                let configured = site.agv(t.host).map_or(0.0, |a| a.limits.trunk) / 1000.0;
                t.metrics.max_speed <= configured.max(SPEC_TRUNK_LIMIT) + LIMIT_TOLERANCE
            }),
            slew: run
                .trees()
                .iter()
                .all(|t| t.metrics.max_slew <= site.motion.slew.smooth + LIMIT_TOLERANCE),
            one_icr: run
                .trees()
                .iter()
                .all(|t| t.metrics.max_twist_residual < ONE_ICR_RESIDUAL),
            no_rotation_translation_only: run.trees().iter().all(|t| {
                t.metrics.max_w_translation_only == 0.0
                    && t.metrics.rotation_translation_only
                        <= STILL_ROTATION * t.metrics.translation_only_s.max(1.0)
            }),
            deadlock_alerted: trees.iter().all(|t| t.unalerted_waits == 0),
            footprint_clear_of_obstacles: trees
                .iter()
                .all(|t| t.min_obstacle_gap_m.is_none_or(|gap| gap > 0.0)),
            footprints_apart: pairs.iter().all(|p| p.footprint_gap_m > 0.0),
        };
        let days = &config.days[..run.days_done().max(1).min(config.days.len())];
        Summary {
            site: site.name.clone(),
            overrides: config.overrides.clone(),
            strategy: run.strategy().name().to_owned(),
            sapflow: run.source().describe(),
            seed: config.seed,
            dt_s: config.dt,
            days: run.days_done(),
            from: days[0].date.to_string(),
            to: days[days.len() - 1].date.to_string(),
            simulated_s: run.elapsed(),
            steps: run.ticks(),
            rejected_patches: run.rejected(),
            trees,
            zones,
            pairs,
            alert_after_s: config.alert.after,
            invariants,
        }
    }

    /// The JSON form (pretty, with a final newline).
    pub fn to_json(&self) -> String {
        let mut text = serde_json::to_string_pretty(self)
            .unwrap_or_else(|e| unreachable!("a summary of plain numbers serialises: {e}"));
        text.push('\n');
        text
    }

    /// The rows of the human-readable table: (label, value).
    pub fn rows(&self) -> Vec<(String, String)> {
        let mut rows: Vec<(String, String)> = vec![
            ("site".into(), self.site.clone()),
            ("parameters".into(), self.overrides.to_string()),
            ("sap flow".into(), self.sapflow.clone()),
            ("seed".into(), self.seed.to_string()),
            (
                "days".into(),
                format!("{} ({} to {})", self.days, self.from, self.to),
            ),
            (
                "simulated".into(),
                format!(
                    "{:.1} h in steps of {} s",
                    self.simulated_s / 3600.0,
                    self.dt_s
                ),
            ),
        ];
        for t in &self.trees {
            let p = format!("tree {} ({})", t.host, t.zone);
            rows.push((format!("{p} distance"), format!("{:.1} m", t.distance_m)));
            rows.push((
                format!("{p} max trunk speed"),
                against_max(
                    t.max_trunk_speed_m_per_min,
                    t.trunk_limit_m_per_min,
                    "m/min",
                    3,
                ),
            ));
            rows.push((
                format!("{p} max one-ICR residual"),
                against_max(t.max_twist_residual_pct, ONE_ICR_RESIDUAL * 100.0, "%", 4),
            ));
            rows.push((
                format!("{p} max turret slew"),
                against_max(t.max_slew_rad_s, t.slew_limit_rad_s, "rad/s", 4),
            ));
            rows.push((
                format!("{p} max trunk acceleration"),
                format!("{:.3} mm/s²", t.max_trunk_accel_mm_s2),
            ));
            rows.push((
                format!("{p} zone exits"),
                format!(
                    "trunk {}, wheels {}/{}/{}",
                    t.trunk_exits, t.wheel_exits[0], t.wheel_exits[1], t.wheel_exits[2]
                ),
            ));
            if let Some(d) = t.min_border_distance_m {
                rows.push((
                    format!("{p} trunk to zone border"),
                    if d >= 0.0 {
                        format!("closest {d:.2} m")
                    } else {
                        format!("{:.2} m outside at worst", -d)
                    },
                ));
            }
            rows.push((
                format!("{p} cusps"),
                format!("{} ({} wheel reversals)", t.cusps, t.wheel_reversals),
            ));
            rows.push((
                format!("{p} guard brakes"),
                format!("{} ({:.1} min braked)", t.guard_brakes, t.braked_s / 60.0),
            ));
            rows.push((
                format!("{p} D-3 waits"),
                format!(
                    "{} (no reachable goal; {:.0} s in all, longest {:.0} s, {} alerts)",
                    t.deadlock_waits, t.deadlock_total_s, t.deadlock_longest_s, t.alerts
                ),
            ));
            rows.push((
                format!("{p} no reachable goal"),
                format!("{} goal searches found none", t.no_goal_searches),
            ));
            if let Some(gap) = t.min_obstacle_gap_m {
                rows.push((
                    format!("{p} footprint to obstacles"),
                    format!("{} (disc of {} m)", gap_text(gap), t.footprint_radius_m),
                ));
            }
            rows.push((
                format!("{p} explored"),
                format!("{:.1} %", t.explored * 100.0),
            ));
        }
        for z in &self.zones {
            let min = z
                .visited_per_day
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
            rows.push((
                format!("zone {} visited per day", z.name),
                format!(
                    "mean {:.1} %, min {:.1} %",
                    z.visited_mean * 100.0,
                    if min.is_finite() { min * 100.0 } else { 0.0 }
                ),
            ));
        }
        for p in &self.pairs {
            rows.push((
                format!("min distance {}–{}", p.hosts[0], p.hosts[1]),
                against_min(p.min_distance_m, p.separation_m, "m"),
            ));
            rows.push((
                format!("min footprint gap {}–{}", p.hosts[0], p.hosts[1]),
                gap_text(p.footprint_gap_m),
            ));
        }
        let i = &self.invariants;
        let ok = |b: bool| if b { "ok" } else { "VIOLATED" }.to_owned();
        rows.push(("invariant: trunk inside".into(), ok(i.trunk_inside)));
        rows.push(("invariant: separation".into(), ok(i.separation)));
        rows.push(("invariant: trunk speed".into(), ok(i.trunk_speed)));
        rows.push(("invariant: turret slew".into(), ok(i.slew)));
        rows.push(("invariant: one ICR".into(), ok(i.one_icr)));
        rows.push((
            "invariant: no rotation (translation only)".into(),
            ok(i.no_rotation_translation_only),
        ));
        rows.push((
            "invariant: footprint clear of obstacles".into(),
            ok(i.footprint_clear_of_obstacles),
        ));
        rows.push(("invariant: footprints apart".into(), ok(i.footprints_apart)));
        rows.push((
            "invariant: long waits alerted".into(),
            ok(i.deadlock_alerted),
        ));
        rows
    }

    /// The human-readable table.
    pub fn table(&self) -> String {
        let rows = self.rows();
        let width = rows
            .iter()
            .map(|(k, _)| k.chars().count())
            .max()
            .unwrap_or(0);
        let mut out = String::new();
        for (k, v) in rows {
            let _ = writeln!(out, "{k:<width$}  {v}");
        }
        out
    }
}

/// Two summaries side by side (the `compare` output), rows matched by label.
pub fn side_by_side(a: &Summary, b: &Summary) -> String {
    let (ra, rb) = (a.rows(), b.rows());
    let width = ra.iter().map(|(k, _)| k.chars().count()).max().unwrap_or(0);
    let vwidth = ra
        .iter()
        .map(|(_, v)| v.chars().count())
        .max()
        .unwrap_or(0)
        .max(1);
    let mut out = String::new();
    let _ = writeln!(out, "{:<width$}  {:<vwidth$}  B", "", "A");
    for (k, va) in &ra {
        let vb = rb
            .iter()
            .find(|(kb, _)| kb == k)
            .map_or("-", |(_, v)| v.as_str());
        let mark = if va == vb { " " } else { "*" };
        let _ = writeln!(out, "{k:<width$}{mark} {va:<vwidth$}  {vb}");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_figure_over_its_limit_says_by_how_much() {
        assert_eq!(
            against_max(0.991, 0.990, "m/min", 3),
            "0.991 m/min (limit 0.990, over by 0.10 %)"
        );
        assert_eq!(
            against_max(0.985, 0.990, "m/min", 3),
            "0.985 m/min (limit 0.990)"
        );
        assert_eq!(
            against_max(0.990, 0.990, "m/min", 3),
            "0.990 m/min (limit 0.990)"
        );
        assert_eq!(
            against_min(4.8, 5.0, "m"),
            "4.80 m (keep 5 m, short by 4.00 %)"
        );
        assert_eq!(against_min(6.1, 5.0, "m"), "6.10 m (keep 5 m)");
    }
    use crate::calendar::Calendar;
    use crate::exhibition::RunConfig;
    use crate::metrics::OperatorAlert;
    use crate::sapflow::{RandomProbes, SapflowSource};
    use transhumus_granier_protocol::ProbeRange;
    use transhumus_proto::site::Site;
    use transhumus_trajectory::Strategy;

    /// Two opening days of six minutes on Venice, random probes.
    fn tiny(overrides: Overrides) -> Summary {
        let mut site = Site::load("venice-2015").expect("site");
        overrides.apply(&mut site);
        let calendar = Calendar::venice_2015().with_hours(0.1).expect("hours");
        let config = RunConfig {
            days: calendar.days(Some(2)),
            seconds_open: calendar.seconds_open,
            site,
            overrides,
            dt: 1.0,
            seed: 5,
            strategy: Strategy::Sapflow,
            alert: OperatorAlert { after: 600.0 },
            trace_step: 0.05,
        };
        let range = ProbeRange::new(0.0, 5.0).expect("range");
        let source = SapflowSource::Random(RandomProbes::new(3, range, 5));
        let mut run = Exhibition::new(config, source).expect("run");
        assert_eq!(run.total_ticks(), 720);
        run.run();
        Summary::of(&run)
    }

    #[test]
    fn a_tiny_run_is_summarised_deterministically() {
        let s = tiny(Overrides::default());
        assert_eq!((s.days, s.steps, s.simulated_s), (2, 720, 720.0));
        assert_eq!(
            (s.from.as_str(), s.to.as_str()),
            ("2015-05-05", "2015-05-06")
        );
        assert_eq!(s.trees.len(), 3);
        assert!(s.trees.iter().all(|t| t.distance_m > 0.5), "{:?}", s.trees);
        assert_eq!(s.zones.len(), 2);
        assert!(s.zones.iter().all(|z| z.visited_per_day.len() == 2));
        assert_eq!(s.pairs.len(), 1, "only the esplanade has two trees");
        assert_eq!(s.rejected_patches, 0);
        assert!(s.invariants.all(), "{:?}", s.invariants);
        assert_eq!(s.to_json(), tiny(Overrides::default()).to_json());
        assert!(s.table().contains("invariant: separation"));
    }

    #[test]
    fn compare_marks_the_rows_that_differ() {
        let slow = Overrides {
            speed_limit: Some(8.0),
            ..Overrides::default()
        };
        let (a, b) = (tiny(slow), tiny(Overrides::default()));
        assert!(a.trees[0].distance_m < b.trees[0].distance_m);
        let table = side_by_side(&a, &b);
        let row = |label: &str| {
            table
                .lines()
                .find(|l| l.starts_with(label))
                .unwrap_or_else(|| panic!("{label} in {table}"))
                .to_owned()
        };
        assert!(row("parameters").contains('*'));
        assert!(row("site ").contains("venice-2015"));
        assert!(!row("site ").contains('*'));
    }
}
