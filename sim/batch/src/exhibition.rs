//! The lockstep loop: the live mesh's cores in one process, in virtual time.
//!
//! Each step of `dt` simulated seconds does what the live mesh does over its sockets, in the same order
//! and through the same functions:
//! 1. the sap-flow source's values go in as a `granier` patch (what `granier` pushes) and, when they
//!    changed, the normaliser's [`Tracker`] reads the published state and its `{gmi, gma, gm}` patch is
//!    merged (what `normaliser` pushes);
//! 2. every simulated platform's [`transhumus_sim::Reading::to_patch`], stamped with the virtual clock,
//!    is merged with [`Trajectory::apply_patch`] (what `sim` pushes);
//! 3. [`Trajectory::tick`] runs `inside → process_speed → smooth → turret targets`;
//! 4. every published state becomes an [`AgvCommand::from_state`] and [`Simulator::step`] moves the
//!    platforms (what `sim` does with what it receives).
//!
//! Nothing reads the wall clock: the timestamps are the calendar day's opening time plus the simulated
//! seconds, so two runs with the same inputs are identical. At closing time the trees are left where
//! they are and the next opening day continues from there (the night is not simulated).

use std::collections::BTreeMap;

use chrono::Timelike;
use serde_json::{Map, Value};
use transhumus_normaliser::{Tracker, DEFAULT_MIN_RANGE, DEFAULT_PERIOD};
use transhumus_proto::geometry::{pt, Point, Polygon};
use transhumus_proto::site::Site;
use transhumus_proto::{HostId, Patch, Timestamp};
use transhumus_sim::{AgvCommand, PoseNoise, SimError, Simulator};
use transhumus_trajectory::{Strategy, Trajectory};

use crate::calendar::OpeningDay;
use crate::metrics::{Closest, DailyCoverage, OperatorAlert, TreeMetrics, TreeSample};
use crate::overrides::Overrides;
use crate::sapflow::SapflowSource;
use crate::trace::Trace;

/// Default simulated seconds per step (see [`RunConfig::dt`]).
pub const DEFAULT_DT: f64 = 1.0;

/// Default seconds of waiting before the operator alert fires.
pub const DEFAULT_ALERT_AFTER: f64 = 600.0;

/// Why a run cannot start.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// The simulator refused the site.
    #[error("simulator: {0}")]
    Sim(#[from] SimError),
    /// No opening day to simulate.
    #[error("no opening day to simulate")]
    NoDays,
    /// The step is not a positive finite number of seconds.
    #[error("step must be a positive number of seconds, got {0}")]
    Step(f64),
}

/// Everything a run needs besides its sap-flow source.
#[derive(Debug, Clone)]
pub struct RunConfig {
    /// The site, with the overrides already applied.
    pub site: Site,
    /// The overrides applied (reported in the summary).
    pub overrides: Overrides,
    /// The opening days to simulate.
    pub days: Vec<OpeningDay>,
    /// Seconds open per day.
    pub seconds_open: u64,
    /// Simulated seconds per trajectory tick. 1 s is what the live trajectory does at `--speed 10`
    /// (a 100 ms period); the platforms still integrate in sub-steps of `transhumus_sim::MAX_SUBSTEP`,
    /// the ramps are per second, and a tree moves at most 16.5 mm per step, far below the 1 m at which
    /// a goal counts as reached, so a finer step changes nothing but the run time.
    pub dt: f64,
    /// Seed of the trajectory's random strategy (and recorded with the sap-flow seed).
    pub seed: u64,
    /// Goal strategy.
    pub strategy: Strategy,
    /// The operator alert rule checked against deadlock waits.
    pub alert: OperatorAlert,
    /// Smallest distance between two stored trace points, metres.
    pub trace_step: f64,
}

/// One tree as the batch follows it.
#[derive(Debug, Clone)]
pub struct Tree {
    /// Its host id.
    pub host: HostId,
    /// Its name in the site file.
    pub name: String,
    /// Its zone's name.
    pub zone: String,
    /// Index of its zone in `site.zones`.
    pub zone_index: usize,
    /// What was measured.
    pub metrics: TreeMetrics,
    /// The trunk's path.
    pub centre: Trace,
    /// Each wheel's path.
    pub wheels: [Trace; 3],
    last_granier: Option<[f64; 3]>,
}

/// A whole run: the cores, the clock, and what was measured.
pub struct Exhibition {
    config: RunConfig,
    source: SapflowSource,
    trajectory: Trajectory,
    simulator: Simulator,
    normaliser: Tracker,
    trees: Vec<Tree>,
    zones: Vec<Polygon>,
    translation_only: Vec<Polygon>,
    coverage: BTreeMap<usize, DailyCoverage>,
    closest: Vec<Closest>,
    day: usize,
    tick_of_day: u64,
    ticks_per_day: u64,
    ticks: u64,
    elapsed: f64,
    rejected: u64,
}

impl Exhibition {
    /// Every tree of the site at its start pose, nothing driven yet.
    pub fn new(config: RunConfig, source: SapflowSource) -> Result<Exhibition, BatchError> {
        if config.days.is_empty() {
            return Err(BatchError::NoDays);
        }
        if !(config.dt.is_finite() && config.dt > 0.0) {
            return Err(BatchError::Step(config.dt));
        }
        let site = &config.site;
        let simulator = Simulator::new(site, &[], PoseNoise::none())?;
        let trajectory = Trajectory::new(site.clone(), config.strategy, config.seed);
        let hosts = site.hosts();
        let normaliser = Tracker::new(&hosts, DEFAULT_MIN_RANGE, DEFAULT_PERIOD);
        let zone_index = |name: &str| site.zones.iter().position(|z| z.name == name).unwrap_or(0);
        let trees: Vec<Tree> = site
            .agvs
            .iter()
            .map(|a| Tree {
                host: a.host,
                name: a.name.clone(),
                zone: a.zone.clone(),
                zone_index: zone_index(&a.zone),
                metrics: TreeMetrics::new(),
                centre: Trace::new(config.trace_step),
                wheels: std::array::from_fn(|_| Trace::new(config.trace_step)),
                last_granier: None,
            })
            .collect();
        let mut coverage = BTreeMap::new();
        for tree in &trees {
            if let Some(grid) = trajectory.grid(tree.host) {
                coverage
                    .entry(tree.zone_index)
                    .or_insert_with(|| DailyCoverage::new(grid.candidate.clone()));
            }
        }
        let mut closest = Vec::new();
        for (i, a) in trees.iter().enumerate() {
            for b in &trees[i + 1..] {
                if a.zone_index == b.zone_index {
                    closest.push(Closest::new((a.host, b.host)));
                }
            }
        }
        let ticks_per_day = ((config.seconds_open as f64 / config.dt) - 1e-9)
            .ceil()
            .max(1.0) as u64;
        Ok(Exhibition {
            zones: site.zones.iter().map(|z| z.polygon.clone()).collect(),
            translation_only: site
                .translation_only
                .iter()
                .map(|r| r.polygon.clone())
                .collect(),
            config,
            source,
            trajectory,
            simulator,
            normaliser,
            trees,
            coverage,
            closest,
            day: 0,
            tick_of_day: 0,
            ticks_per_day,
            ticks: 0,
            elapsed: 0.0,
            rejected: 0,
        })
    }

    /// Steps of the whole run.
    pub fn total_ticks(&self) -> u64 {
        self.ticks_per_day * self.config.days.len() as u64
    }

    /// Steps done so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Whether every day has been simulated.
    pub fn finished(&self) -> bool {
        self.day >= self.config.days.len()
    }

    /// Runs at most `ticks` steps (fewer at the end of the run); returns how many were run.
    pub fn advance(&mut self, ticks: u64) -> u64 {
        let mut done = 0;
        while done < ticks && !self.finished() {
            self.step();
            done += 1;
        }
        done
    }

    /// Runs to the end.
    pub fn run(&mut self) {
        while !self.finished() {
            self.step();
        }
    }

    /// One lockstep step of `dt` simulated seconds.
    fn step(&mut self) {
        let dt = self.config.dt;
        let day = self.config.days[self.day];
        let second = self.tick_of_day as f64 * dt;
        let now = Timestamp(day.at(second));
        let second_of_day = day.opens.time().num_seconds_from_midnight() + second as u32;

        // 1. Probes, as `granier` pushes them, and `normaliser` on the published state.
        let values = self
            .source
            .values(self.trees.len(), day.index, second_of_day, self.elapsed);
        let mut fresh = false;
        for (tree, value) in self.trees.iter_mut().zip(values) {
            if tree.last_granier != Some(value) {
                tree.last_granier = Some(value);
                let patch = Patch::new().with("granier", value);
                if self.trajectory.apply_patch(tree.host, &patch.0).is_err() {
                    self.rejected += 1;
                }
                fresh = true;
            }
        }
        if fresh {
            for (host, normalised) in self.normaliser.observe(&self.trajectory.snapshot()) {
                if self
                    .trajectory
                    .apply_patch(host, &normalised.patch().0)
                    .is_err()
                {
                    self.rejected += 1;
                }
            }
        }
        // 2. What the platforms and the localisation report.
        for reading in self.simulator.readings() {
            let patch: Map<String, Value> = reading.to_patch(now).0;
            if self.trajectory.apply_patch(reading.host, &patch).is_err() {
                self.rejected += 1;
            }
        }
        // 3. The central loop.
        self.trajectory.tick(dt);
        // 4. The platforms execute the published targets.
        let commands: BTreeMap<HostId, AgvCommand> = self
            .trees
            .iter()
            .filter_map(|t| {
                self.trajectory
                    .state(t.host)
                    .map(|s| (t.host, AgvCommand::from_state(s, false)))
            })
            .collect();
        self.simulator.step(&commands, dt);

        self.measure(dt);
        self.ticks += 1;
        self.elapsed += dt;
        self.tick_of_day += 1;
        if self.tick_of_day >= self.ticks_per_day {
            self.tick_of_day = 0;
            self.day += 1;
            for coverage in self.coverage.values_mut() {
                coverage.end_day();
            }
            if self.finished() {
                for tree in &mut self.trees {
                    tree.metrics.deadlocks.close(&self.config.alert);
                }
            }
        }
    }

    fn measure(&mut self, dt: f64) {
        let courts: Vec<&Polygon> = self.translation_only.iter().collect();
        let mut centres: BTreeMap<HostId, Point> = BTreeMap::new();
        for tree in &mut self.trees {
            let (Some(platform), Some(state)) = (
                self.simulator.platform(tree.host),
                self.trajectory.state(tree.host),
            ) else {
                continue;
            };
            let pose = platform.pose;
            let wheels: [Point; 3] = std::array::from_fn(|i| {
                let (x, y) = pose.turret_position(&platform.layout, i);
                pt(x, y)
            });
            let sample = TreeSample {
                centre: pt(pose.x, pose.y),
                heading: pose.a,
                wheels,
                orientation: platform.orientation,
                reversed: platform.reversed,
                direction: state.t,
                commanded_w: state.w,
                waiting: state.waiting,
            };
            tree.metrics.observe(
                &sample,
                dt,
                &self.zones[tree.zone_index],
                &courts,
                &self.config.alert,
            );
            tree.centre.push(sample.centre);
            for (trace, wheel) in tree.wheels.iter_mut().zip(wheels) {
                trace.push(wheel);
            }
            if let (Some(coverage), Some(grid)) = (
                self.coverage.get_mut(&tree.zone_index),
                self.trajectory.grid(tree.host),
            ) {
                if let Some(cell) = grid.cell_of(sample.centre) {
                    coverage.visit(cell);
                }
            }
            centres.insert(tree.host, sample.centre);
        }
        for pair in &mut self.closest {
            if let (Some(a), Some(b)) = (centres.get(&pair.pair.0), centres.get(&pair.pair.1)) {
                pair.observe(*a, *b);
            }
        }
    }

    /// The configuration of the run.
    pub fn config(&self) -> &RunConfig {
        &self.config
    }

    /// The sap-flow source.
    pub fn source(&self) -> &SapflowSource {
        &self.source
    }

    /// The trajectory core (its maps and states, for plots).
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// The simulator core (true platform states).
    pub fn simulator(&self) -> &Simulator {
        &self.simulator
    }

    /// The trees, in site order.
    pub fn trees(&self) -> &[Tree] {
        &self.trees
    }

    /// Each zone's daily coverage, by zone index.
    pub fn coverage(&self) -> &BTreeMap<usize, DailyCoverage> {
        &self.coverage
    }

    /// The closest approach of each pair of trees sharing a zone.
    pub fn closest(&self) -> &[Closest] {
        &self.closest
    }

    /// Simulated opening seconds so far.
    pub fn elapsed(&self) -> f64 {
        self.elapsed
    }

    /// Opening days completed.
    pub fn days_done(&self) -> usize {
        self.day
    }

    /// Patches the trajectory refused (0 unless a core changed its contract).
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
}
