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
use transhumus_proto::geometry::{pt, Point, Polygon, Pose};
use transhumus_proto::kinematics::TurretGeometry;
use transhumus_proto::site::Site;
use transhumus_proto::wire::{Field, WireValue};
use transhumus_proto::{AgvState, HostId, Patch, Timestamp};
use transhumus_sim::platform::measured_orientation;
use transhumus_sim::{AgvCommand, Platform, PoseNoise, Reading, SimError, Simulator};
use transhumus_trajectory::goal::ZoneGrid;
use transhumus_trajectory::{Strategy, Trajectory};

use crate::calendar::OpeningDay;
use crate::metrics::{Closest, DailyCoverage, Keepouts, OperatorAlert, TreeMetrics, TreeSample};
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
    /// Its place in the site file's list of AGVs (0-based): its colour in the figures, its sap-flow day.
    pub index: usize,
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
    /// Its turrets' positions in the platform frame, metres (`TurretLayout::position`).
    turrets: [(f64, f64); 3],
    /// Its turret layout's geometry, for the one-ICR residual at every step.
    geometry: TurretGeometry,
    /// Radius of its footprint, metres (`AgvConfig::footprint_radius`).
    pub footprint_radius: f64,
}

/// What a run publishes, for a recorder (`sim-batch run --record`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Published {
    /// The state after a step: the bytes the live trajectory would publish.
    State,
    /// A patch merged or refused: an audit message (`transhumus_proto::audit`) whose `client` names
    /// the live module that would have pushed it (`granier`, `normaliser`, `sim`).
    Patch,
}

/// Receives what a run publishes, with the simulated time (UTC).
pub type PublishSink = Box<dyn FnMut(Published, chrono::NaiveDateTime, Vec<u8>)>;

/// Merges `patch` into `host` as `source` would push it, counting a refusal, and tells `sink`.
fn merge(
    trajectory: &mut Trajectory,
    sink: &mut Option<&mut PublishSink>,
    rejected: &mut u64,
    at: chrono::NaiveDateTime,
    source: &'static str,
    host: HostId,
    patch: &Map<String, Value>,
) {
    let result = trajectory.apply_patch(host, patch);
    if result.is_err() {
        *rejected += 1;
    }
    let Some(sink) = sink.as_mut() else {
        return;
    };
    let frame = transhumus_proto::wire::encode_push(host, &Patch(patch.clone()));
    let sender = transhumus_proto::audit::Sender {
        peer: None,
        client: Some(source.to_owned()),
    };
    let seconds = at.and_utc().timestamp_micros() as f64 / 1e6;
    let record = match &result {
        Ok(accepted) => transhumus_proto::audit::AuditRecord::encode_accepted(
            &frame,
            seconds,
            &sender,
            accepted.urgent,
        ),
        Err(rejection) => transhumus_proto::audit::AuditRecord::refused(
            &frame,
            seconds,
            &sender,
            rejection.kind(),
            rejection.to_string(),
        )
        .encode(),
    };
    sink(Published::Patch, at, record);
}

/// Where a run is in its calendar: the same for every shard.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Clock {
    /// Index in `RunConfig::days` of the day being simulated.
    day: usize,
    /// Steps done today.
    tick_of_day: u64,
    /// Steps done since the start of the run.
    ticks: u64,
    /// Simulated opening seconds since the start of the run.
    elapsed: f64,
}

/// What every shard reads and never changes: the run's configuration and the site's regions.
struct Frame<'a> {
    config: &'a RunConfig,
    zones: &'a [Polygon],
    translation_only: &'a [Polygon],
    obstacles: &'a [Polygon],
    ticks_per_day: u64,
}

/// The trees of one or more zones with their own cores: trees of different zones never meet (the
/// other-tree check, the daily coverage and the closest pairs are per zone), the normaliser and the
/// sap-flow sources are per tree, so a shard steps on its own and gives the numbers it would have
/// given stepped with the rest of the site. Only the random strategy couples zones (one generator
/// for every tree), so it always runs as one shard.
///
/// A shard is its cores ([`Core`]: what the live mesh runs) and what the batch measures of them
/// ([`Measurer`]): the measurements never feed back into the cores, so on more than one thread the
/// measurer follows the cores on a thread of its own, a batch of steps behind.
struct Shard {
    core: Core,
    measurer: Measurer,
    /// The one step [`Shard::step`] measures at once, its buffers kept from step to step.
    scratch: Observed,
}

/// The live mesh's cores for a shard's trees: trajectory, simulator, normaliser, sap-flow source.
struct Core {
    trajectory: Trajectory,
    simulator: Simulator,
    normaliser: Tracker,
    source: SapflowSource,
    /// The shard's hosts, in site order.
    hosts: Vec<HostId>,
    /// Their site indices (the sap-flow source's tree numbers).
    indices: Vec<usize>,
    /// The probe values pushed last, per tree.
    last_granier: Vec<Option<[f64; 3]>>,
    rejected: u64,
    /// The platforms' readings merged at the last step (see `Reading::to_patch_since`).
    last_readings: Vec<Reading>,
}

/// What the batch measures of a shard's trees, step after step.
struct Measurer {
    /// The shard's trees, in site order.
    trees: Vec<Tree>,
    /// Each tree's zone grid (for the daily coverage), in the order of `trees`.
    grids: Vec<Option<ZoneGrid>>,
    coverage: BTreeMap<usize, DailyCoverage>,
    closest: Vec<Closest>,
}

/// What the measurer reads of one tree after a step: the platform's true state and what the
/// trajectory published.
#[derive(Debug, Clone, Copy)]
struct Observation {
    pose: Pose,
    orientation: [f64; 3],
    speed: [f64; 3],
    reversed: [bool; 3],
    direction: f64,
    commanded_w: f64,
    waiting: f64,
    braked: bool,
}

/// Where a step left the calendar, for the measurer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum DayMark {
    /// The step was within an opening day.
    Open,
    /// The step closed an opening day.
    DayEnded,
    /// The step closed the run's last day.
    RunEnded,
}

/// Steps the cores ran and the measurer has not read yet: for each step, one observation per tree
/// (or none for a tree the cores no longer know) and its day mark.
#[derive(Debug, Default)]
struct Observed {
    observations: Vec<Option<Observation>>,
    marks: Vec<DayMark>,
}

/// Steps per batch handed from the cores to the measurer's thread.
const OBSERVED_BATCH: usize = 2048;

impl Shard {
    /// The trees of `site` whose index is in `indices` (site order), at their start poses.
    fn new(
        config: &RunConfig,
        indices: Vec<usize>,
        source: SapflowSource,
    ) -> Result<Shard, BatchError> {
        let full = &config.site;
        let mut site = full.clone();
        site.agvs = indices.iter().map(|&i| full.agvs[i].clone()).collect();
        let simulator = Simulator::new(&site, &[], PoseNoise::none())?;
        let hosts = site.hosts();
        let trajectory = Trajectory::new(site, config.strategy, config.seed);
        let normaliser = Tracker::new(&hosts, DEFAULT_MIN_RANGE, DEFAULT_PERIOD);
        let zone_index = |name: &str| full.zones.iter().position(|z| z.name == name).unwrap_or(0);
        let trees: Vec<Tree> = indices
            .iter()
            .map(|&index| {
                let a = &full.agvs[index];
                Tree {
                    host: a.host,
                    name: a.name.clone(),
                    index,
                    zone: a.zone.clone(),
                    zone_index: zone_index(&a.zone),
                    metrics: TreeMetrics::with_wait(full.motion.wait),
                    centre: Trace::new(config.trace_step),
                    wheels: std::array::from_fn(|_| Trace::new(config.trace_step)),
                    turrets: std::array::from_fn(|i| a.turrets.position(i)),
                    geometry: TurretGeometry::new(&a.turrets),
                    footprint_radius: a.footprint_radius(),
                }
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
        let grids = trees
            .iter()
            .map(|t| trajectory.grid(t.host).cloned())
            .collect();
        Ok(Shard {
            core: Core {
                trajectory,
                simulator,
                normaliser,
                source,
                hosts: trees.iter().map(|t| t.host).collect(),
                last_granier: vec![None; trees.len()],
                indices,
                rejected: 0,
                last_readings: Vec::new(),
            },
            measurer: Measurer {
                trees,
                grids,
                coverage,
                closest,
            },
            scratch: Observed::default(),
        })
    }

    /// One lockstep step of `dt` simulated seconds, measured at once; moves `clock` on.
    fn step(&mut self, frame: &Frame<'_>, clock: &mut Clock, sink: &mut Option<&mut PublishSink>) {
        self.scratch.observations.clear();
        self.scratch.marks.clear();
        self.core.step(frame, clock, sink, &mut self.scratch);
        self.measurer.read(frame, &self.scratch);
    }
}

impl Core {
    /// Runs `steps` steps from `clock` (the caller keeps them within the run), handing what they
    /// left to `measurer` in batches.
    fn run(
        &mut self,
        frame: &Frame<'_>,
        mut clock: Clock,
        steps: u64,
        measurer: &std::sync::mpsc::SyncSender<Observed>,
    ) {
        let mut observed = Observed::default();
        for _ in 0..steps {
            self.step(frame, &mut clock, &mut None, &mut observed);
            if observed.marks.len() >= OBSERVED_BATCH {
                // The measurer's thread only ends with this one: it cannot have hung up.
                let _ = measurer.send(std::mem::take(&mut observed));
            }
        }
        if !observed.marks.is_empty() {
            let _ = measurer.send(observed);
        }
    }

    /// One lockstep step of `dt` simulated seconds; moves `clock` on and appends what the
    /// measurer reads of it to `observed`.
    fn step(
        &mut self,
        frame: &Frame<'_>,
        clock: &mut Clock,
        sink: &mut Option<&mut PublishSink>,
        observed: &mut Observed,
    ) {
        let config = frame.config;
        let dt = config.dt;
        let day = config.days[clock.day];
        let second = clock.tick_of_day as f64 * dt;
        let now = Timestamp(day.at(second));
        let second_of_day = day.opens.time().num_seconds_from_midnight() + second as u32;

        // 1. Probes, as `granier` pushes them, and `normaliser` on the published state.
        let values = self
            .source
            .values_of(&self.indices, day.index, second_of_day, clock.elapsed);
        let mut fresh = false;
        for ((host, last), value) in self.hosts.iter().zip(&mut self.last_granier).zip(values) {
            if *last != Some(value) {
                *last = Some(value);
                let patch = Patch::new().granier(value);
                merge(
                    &mut self.trajectory,
                    sink,
                    &mut self.rejected,
                    now.0,
                    "granier",
                    *host,
                    &patch.0,
                );
                fresh = true;
            }
        }
        if fresh {
            for (host, normalised) in self.normaliser.observe(&self.trajectory.snapshot()) {
                merge(
                    &mut self.trajectory,
                    sink,
                    &mut self.rejected,
                    now.0,
                    "normaliser",
                    host,
                    &normalised.patch().0,
                );
            }
        }
        // 2. What the platforms and the localisation report.
        let readings = self.simulator.readings();
        if sink.is_some() {
            // The patch `sim` pushes, recorded.
            let stamp = now.to_wire();
            for reading in &readings {
                merge(
                    &mut self.trajectory,
                    sink,
                    &mut self.rejected,
                    now.0,
                    "sim",
                    reading.host,
                    &reading.to_patch_stamped(&stamp).0,
                );
            }
        } else {
            // Nothing records the patches: only what changed since the last reading, as typed
            // fields (`Reading::report_since`, `Trajectory::apply_fields`: the same state after
            // merging as the JSON patch, without building or reading JSON).
            for reading in &readings {
                let previous = self.last_readings.iter().find(|r| r.host == reading.host);
                let mut fields = reading.report_since(previous);
                fields.push(Field::last_seen_agv(now));
                if self.trajectory.apply_fields(reading.host, &fields).is_err() {
                    self.rejected += 1;
                }
            }
        }
        self.last_readings = readings;
        // 3. The central loop.
        self.trajectory.tick(dt);
        if let Some(sink) = sink.as_mut() {
            sink(
                Published::State,
                day.at(second + dt),
                self.trajectory.snapshot().encode(),
            );
        }
        // 4. The platforms execute the published targets.
        let commands: BTreeMap<HostId, AgvCommand> = self
            .hosts
            .iter()
            .filter_map(|&host| {
                self.trajectory
                    .state(host)
                    .map(|s| (host, AgvCommand::from_state(s, false)))
            })
            .collect();
        self.simulator.step(&commands, dt);

        for &host in &self.hosts {
            let observation = match (self.simulator.platform(host), self.trajectory.state(host)) {
                (Some(platform), Some(state)) => Some(Observation {
                    pose: platform.pose,
                    orientation: platform.orientation,
                    speed: platform.speed,
                    reversed: platform.reversed,
                    direction: state.t,
                    commanded_w: state.w,
                    waiting: state.waiting,
                    braked: state.restraint.is_some(),
                }),
                _ => None,
            };
            observed.observations.push(observation);
        }
        clock.ticks += 1;
        clock.elapsed += dt;
        clock.tick_of_day += 1;
        let mut mark = DayMark::Open;
        if clock.tick_of_day >= frame.ticks_per_day {
            clock.tick_of_day = 0;
            clock.day += 1;
            mark = if clock.day >= config.days.len() {
                DayMark::RunEnded
            } else {
                DayMark::DayEnded
            };
        }
        observed.marks.push(mark);
    }
}

impl Measurer {
    /// Reads every batch `batches` sends until it hangs up.
    fn follow(&mut self, frame: &Frame<'_>, batches: &std::sync::mpsc::Receiver<Observed>) {
        while let Ok(observed) = batches.recv() {
            self.read(frame, &observed);
        }
    }

    /// Measures the steps of `observed`, in order.
    fn read(&mut self, frame: &Frame<'_>, observed: &Observed) {
        let n = self.trees.len();
        for (k, mark) in observed.marks.iter().enumerate() {
            self.measure(frame, &observed.observations[k * n..(k + 1) * n]);
            if *mark != DayMark::Open {
                for coverage in self.coverage.values_mut() {
                    coverage.end_day();
                }
            }
            if *mark == DayMark::RunEnded {
                for tree in &mut self.trees {
                    tree.metrics.deadlocks.close(&frame.config.alert);
                }
            }
        }
    }

    /// One step's observations, one per tree in the order of `trees`.
    fn measure(&mut self, frame: &Frame<'_>, observations: &[Option<Observation>]) {
        let dt = frame.config.dt;
        let courts: Vec<&Polygon> = frame.translation_only.iter().collect();
        let obstacles: Vec<&Polygon> = frame.obstacles.iter().collect();
        let mut centres: BTreeMap<HostId, Point> = BTreeMap::new();
        for ((tree, grid), observation) in self.trees.iter_mut().zip(&self.grids).zip(observations)
        {
            let Some(o) = observation else {
                continue;
            };
            let pose = o.pose;
            // `Pose::turret_position` for the three turrets, with one sin_cos (the same numbers).
            let (s, c) = pose.heading.sin_cos();
            let wheels: [Point; 3] = std::array::from_fn(|i| {
                let (tx, ty) = tree.turrets[i];
                pt(pose.x + c * tx - s * ty, pose.y + s * tx + c * ty)
            });
            let sample = TreeSample {
                centre: pt(pose.x, pose.y),
                heading: pose.heading,
                wheels,
                orientation: o.orientation,
                reversed: o.reversed,
                direction: o.direction,
                commanded_w: o.commanded_w,
                waiting: o.waiting,
                footprint_radius: tree.footprint_radius,
                twist_residual: tree
                    .geometry
                    .residual(o.speed, measured_orientation(&o.orientation)),
                braked: o.braked,
            };
            tree.metrics.observe(
                &sample,
                dt,
                &frame.zones[tree.zone_index],
                &Keepouts {
                    obstacles: &obstacles,
                    translation_only: &courts,
                },
                &frame.config.alert,
            );
            tree.centre.push(sample.centre);
            for (trace, wheel) in tree.wheels.iter_mut().zip(wheels) {
                trace.push(wheel);
            }
            if let (Some(coverage), Some(grid)) = (self.coverage.get_mut(&tree.zone_index), grid) {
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
}

/// The site's trees grouped into independent shards (site indices, site order within each): one
/// shard per zone, or a single one for the random strategy and for `threads <= 1`.
fn shard_plan(config: &RunConfig, threads: usize) -> Vec<Vec<usize>> {
    let all: Vec<usize> = (0..config.site.agvs.len()).collect();
    if threads <= 1 || config.strategy == Strategy::Random {
        return vec![all];
    }
    let mut by_zone: BTreeMap<&str, Vec<usize>> = BTreeMap::new();
    for (i, agv) in config.site.agvs.iter().enumerate() {
        by_zone.entry(agv.zone.as_str()).or_default().push(i);
    }
    let mut shards: Vec<Vec<usize>> = by_zone.into_values().collect();
    shards.sort_by_key(|s| s[0]);
    shards
}

/// Spreads shards (by their tree counts) over at most `threads` groups, heaviest first, each to the
/// lightest group so far; returns the shard indices of each non-empty group.
fn thread_plan(trees: &[usize], threads: usize) -> Vec<Vec<usize>> {
    let mut order: Vec<usize> = (0..trees.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(trees[i]));
    let mut groups: Vec<(usize, Vec<usize>)> = vec![(0, Vec::new()); threads.max(1)];
    for i in order {
        if let Some(lightest) = groups.iter_mut().min_by_key(|g| g.0) {
            lightest.0 += trees[i];
            lightest.1.push(i);
        }
    }
    groups
        .into_iter()
        .map(|g| g.1)
        .filter(|g| !g.is_empty())
        .collect()
}

/// A whole run: the cores, the clock, and what was measured.
pub struct Exhibition {
    config: RunConfig,
    /// The source as given, to rebuild the run as one shard (see [`Exhibition::publish_to`]).
    source: SapflowSource,
    shards: Vec<Shard>,
    /// Threads the shards are spread over.
    threads: usize,
    zones: Vec<Polygon>,
    translation_only: Vec<Polygon>,
    obstacles: Vec<Polygon>,
    clock: Clock,
    ticks_per_day: u64,
    sink: Option<PublishSink>,
}

impl Exhibition {
    /// Every tree of the site at its start pose, nothing driven yet; zones run in parallel over the
    /// machine's cores (see [`Exhibition::with_threads`]).
    pub fn new(config: RunConfig, source: SapflowSource) -> Result<Exhibition, BatchError> {
        let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
        Exhibition::with_threads(config, source, threads)
    }

    /// As [`Exhibition::new`], with the zones spread over at most `threads` threads (1: everything on
    /// the calling thread, in the order the live mesh runs it). Zones are independent (see the
    /// crate's README), so the numbers do not depend on `threads`.
    pub fn with_threads(
        config: RunConfig,
        source: SapflowSource,
        threads: usize,
    ) -> Result<Exhibition, BatchError> {
        if config.days.is_empty() {
            return Err(BatchError::NoDays);
        }
        if !(config.dt.is_finite() && config.dt > 0.0) {
            return Err(BatchError::Step(config.dt));
        }
        let shards = shard_plan(&config, threads)
            .into_iter()
            .map(|indices| Shard::new(&config, indices, source.clone()))
            .collect::<Result<Vec<_>, _>>()?;
        let ticks_per_day = ((config.seconds_open as f64 / config.dt) - 1e-9)
            .ceil()
            .max(1.0) as u64;
        Ok(Exhibition {
            zones: config
                .site
                .zones
                .iter()
                .map(|z| z.polygon.clone())
                .collect(),
            translation_only: config
                .site
                .translation_only
                .iter()
                .map(|r| r.polygon.clone())
                .collect(),
            obstacles: config
                .site
                .obstacles
                .iter()
                .map(|o| o.polygon.clone())
                .collect(),
            threads: threads.max(1),
            config,
            source,
            shards,
            clock: Clock {
                day: 0,
                tick_of_day: 0,
                ticks: 0,
                elapsed: 0.0,
            },
            ticks_per_day,
            sink: None,
        })
    }

    /// Hands every published state and every merged or refused patch to `sink` from now on.
    ///
    /// A sink sees the whole site's state after every step, so a run with a sink is stepped as one
    /// shard on the calling thread; a run not started yet is rebuilt so (the same numbers). Call it
    /// before the first step: a sharded run already started keeps its shards, and each state it
    /// publishes then covers one shard's trees only.
    pub fn publish_to(&mut self, sink: PublishSink) {
        if self.shards.len() > 1 && self.clock.ticks == 0 {
            let all = (0..self.config.site.agvs.len()).collect();
            // The same inputs as when `self` was built, so the same shard builds again.
            if let Ok(shard) = Shard::new(&self.config, all, self.source.clone()) {
                self.shards = vec![shard];
            }
        }
        self.sink = Some(sink);
    }

    /// How many shards (groups of zones stepped independently) the run has.
    pub fn shards(&self) -> usize {
        self.shards.len()
    }

    /// Steps of the whole run.
    pub fn total_ticks(&self) -> u64 {
        self.ticks_per_day * self.config.days.len() as u64
    }

    /// Steps done so far.
    pub fn ticks(&self) -> u64 {
        self.clock.ticks
    }

    /// Whether every day has been simulated.
    pub fn finished(&self) -> bool {
        self.clock.day >= self.config.days.len()
    }

    /// Runs at most `ticks` steps (fewer at the end of the run); returns how many were run.
    pub fn advance(&mut self, ticks: u64) -> u64 {
        let steps = ticks.min(self.total_ticks() - self.clock.ticks);
        if steps == 0 {
            return 0;
        }
        let frame = Frame {
            config: &self.config,
            zones: &self.zones,
            translation_only: &self.translation_only,
            obstacles: &self.obstacles,
            ticks_per_day: self.ticks_per_day,
        };
        let start = self.clock;
        if self.threads <= 1 || self.sink.is_some() {
            let mut sink = self.sink.as_mut();
            for _ in 0..steps {
                let mut clock = self.clock;
                for shard in &mut self.shards {
                    clock = self.clock;
                    shard.step(&frame, &mut clock, &mut sink);
                }
                self.clock = clock;
            }
            return steps;
        }
        let sizes: Vec<usize> = self.shards.iter().map(|s| s.measurer.trees.len()).collect();
        let groups = thread_plan(&sizes, self.threads);
        let mut cores = Vec::new();
        let mut measurers = Vec::new();
        for shard in &mut self.shards {
            let (batches, follow) = std::sync::mpsc::sync_channel::<Observed>(4);
            cores.push(Some((&mut shard.core, batches)));
            measurers.push((&mut shard.measurer, follow));
        }
        let work: Vec<Vec<_>> = groups
            .iter()
            .map(|g| g.iter().filter_map(|&i| cores[i].take()).collect())
            .collect();
        std::thread::scope(|scope| {
            let frame = &frame;
            // Each measurer follows its cores a batch behind, on a thread of its own: the
            // measurements never feed back, and they are a tenth of a shard's work.
            for (measurer, follow) in measurers {
                scope.spawn(move || measurer.follow(frame, &follow));
            }
            let mut work = work.into_iter();
            let mine = work.next();
            for group in work {
                scope.spawn(move || {
                    for (core, batches) in group {
                        core.run(frame, start, steps, &batches);
                    }
                });
            }
            for (core, batches) in mine.into_iter().flatten() {
                core.run(frame, start, steps, &batches);
            }
        });
        for _ in 0..steps {
            self.clock.ticks += 1;
            self.clock.elapsed += self.config.dt;
            self.clock.tick_of_day += 1;
            if self.clock.tick_of_day >= self.ticks_per_day {
                self.clock.tick_of_day = 0;
                self.clock.day += 1;
            }
        }
        steps
    }

    /// Runs to the end.
    pub fn run(&mut self) {
        while self.advance(u64::MAX) > 0 {}
    }

    /// The configuration of the run.
    pub fn config(&self) -> &RunConfig {
        &self.config
    }

    /// The sap-flow source, as given (a shard's own copy is the one that advances).
    pub fn source(&self) -> &SapflowSource {
        &self.source
    }

    /// The goal strategy.
    pub fn strategy(&self) -> Strategy {
        self.config.strategy
    }

    /// Simulated mission time of the trajectory cores, seconds (the same in every shard).
    pub fn mission_time(&self) -> f64 {
        self.shards
            .first()
            .map_or(0.0, |s| s.core.trajectory.mission_time())
    }

    /// The trajectory core driving `host` (its maps and state, for plots).
    pub fn trajectory_of(&self, host: HostId) -> Option<&Trajectory> {
        self.shard_of(host).map(|s| &s.core.trajectory)
    }

    /// The published state of `host`.
    pub fn state(&self, host: HostId) -> Option<&AgvState> {
        self.trajectory_of(host).and_then(|t| t.state(host))
    }

    /// The true simulated platform of `host`.
    pub fn platform(&self, host: HostId) -> Option<&Platform> {
        self.shard_of(host)
            .and_then(|s| s.core.simulator.platform(host))
    }

    fn shard_of(&self, host: HostId) -> Option<&Shard> {
        self.shards.iter().find(|s| s.core.hosts.contains(&host))
    }

    /// The trees, in site order.
    pub fn trees(&self) -> Vec<&Tree> {
        let mut trees: Vec<&Tree> = self.shards.iter().flat_map(|s| &s.measurer.trees).collect();
        trees.sort_by_key(|t| t.index);
        trees
    }

    /// Each zone's daily coverage, by zone index.
    pub fn coverage(&self) -> BTreeMap<usize, &DailyCoverage> {
        self.shards
            .iter()
            .flat_map(|s| s.measurer.coverage.iter().map(|(&k, v)| (k, v)))
            .collect()
    }

    /// The closest approach of each pair of trees sharing a zone.
    pub fn closest(&self) -> Vec<&Closest> {
        self.shards
            .iter()
            .flat_map(|s| &s.measurer.closest)
            .collect()
    }

    /// Simulated opening seconds so far.
    pub fn elapsed(&self) -> f64 {
        self.clock.elapsed
    }

    /// Opening days completed.
    pub fn days_done(&self) -> usize {
        self.clock.day
    }

    /// Patches the trajectory refused (0 unless a core changed its contract).
    pub fn rejected(&self) -> u64 {
        self.shards.iter().map(|s| s.core.rejected).sum()
    }
}

#[cfg(test)]
mod tests {
    use std::cell::RefCell;
    use std::rc::Rc;

    use super::*;
    use crate::calendar::Calendar;
    use crate::sapflow::RandomProbes;
    use crate::summary::Summary;
    use transhumus_granier_protocol::ProbeRange;
    use transhumus_proto::audit::{AuditRecord, Verdict};

    fn short_config(strategy: Strategy, hours: f64, days: usize) -> RunConfig {
        let site = Site::load("venice-2015").expect("site");
        let calendar = Calendar::venice_2015().with_hours(hours).expect("hours");
        RunConfig {
            days: calendar.days(Some(days)),
            seconds_open: calendar.seconds_open,
            site,
            overrides: Overrides::default(),
            dt: 1.0,
            seed: 5,
            strategy,
            alert: OperatorAlert { after: 600.0 },
            trace_step: 0.05,
        }
    }

    fn random_source() -> SapflowSource {
        let range = ProbeRange::new(0.0, 5.0).expect("range");
        SapflowSource::Random(RandomProbes::new(3, range, 5))
    }

    #[test]
    fn zones_in_parallel_give_the_numbers_of_one_thread() {
        for strategy in [Strategy::Sapflow, Strategy::Random] {
            let config = short_config(strategy, 0.5, 2);
            let mut one =
                Exhibition::with_threads(config.clone(), random_source(), 1).expect("one");
            let mut two = Exhibition::with_threads(config, random_source(), 2).expect("two");
            assert_eq!(one.shards(), 1);
            // Venice has two zones; the random strategy's one generator keeps them together.
            let expected = if strategy == Strategy::Random { 1 } else { 2 };
            assert_eq!(two.shards(), expected, "{strategy:?}");
            one.run();
            // In uneven chunks, across a day's end.
            while two.advance(1_234) > 0 {}
            // In one go: the measurers get full batches (OBSERVED_BATCH steps) and a last short one.
            let mut whole =
                Exhibition::with_threads(short_config(strategy, 0.5, 2), random_source(), 2)
                    .expect("whole");
            assert!(whole.total_ticks() > OBSERVED_BATCH as u64);
            whole.run();
            assert_eq!(one.ticks(), two.ticks());
            assert_eq!(one.ticks(), whole.ticks());
            assert_eq!(one.days_done(), 2);
            let (a, b) = (Summary::of(&one), Summary::of(&two));
            assert!(a.trees.iter().any(|t| t.distance_m > 1.0), "{a:?}");
            assert_eq!(a.to_json(), b.to_json());
            assert_eq!(a.to_json(), Summary::of(&whole).to_json());
            for ((ta, tb), tw) in one.trees().iter().zip(two.trees()).zip(whole.trees()) {
                assert_eq!(ta.centre.points().count(), tb.centre.points().count());
                assert!(ta.centre.points().eq(tb.centre.points()));
                assert!(ta.centre.points().eq(tw.centre.points()));
                for (wa, ww) in ta.wheels.iter().zip(&tw.wheels) {
                    assert!(wa.points().eq(ww.points()));
                }
            }
        }
    }

    #[test]
    fn a_run_with_a_sink_gives_the_numbers_of_one_without() {
        // With a sink the platforms push their full patches; without, only what changed.
        let config = short_config(Strategy::Sapflow, 0.3, 2);
        let mut quiet = Exhibition::with_threads(config.clone(), random_source(), 1).expect("run");
        let mut heard = Exhibition::with_threads(config, random_source(), 1).expect("run");
        heard.publish_to(Box::new(|_, _, _| {}));
        quiet.run();
        heard.run();
        assert_eq!(Summary::of(&quiet).to_json(), Summary::of(&heard).to_json());
        for (a, b) in quiet.trees().iter().zip(heard.trees()) {
            assert!(a.centre.points().eq(b.centre.points()));
            assert_eq!(quiet.state(a.host), heard.state(b.host));
        }
    }

    #[test]
    fn a_sink_puts_a_sharded_run_back_on_one_thread() {
        let config = short_config(Strategy::Sapflow, 0.05, 1);
        let mut run = Exhibition::with_threads(config, random_source(), 2).expect("run");
        assert_eq!(run.shards(), 2);
        run.publish_to(Box::new(|_, _, _| {}));
        assert_eq!(run.shards(), 1);
    }

    #[test]
    fn a_sink_gets_one_state_per_step_and_every_patch_in_simulated_time() {
        let site = Site::load("venice-2015").expect("site");
        let calendar = Calendar::venice_2015().with_hours(0.05).expect("hours");
        let config = RunConfig {
            days: calendar.days(Some(1)),
            seconds_open: calendar.seconds_open,
            site,
            overrides: Overrides::default(),
            dt: 1.0,
            seed: 5,
            strategy: Strategy::Sapflow,
            alert: OperatorAlert { after: 600.0 },
            trace_step: 0.05,
        };
        let opens = config.days[0].opens;
        let range = ProbeRange::new(0.0, 5.0).expect("range");
        let source = SapflowSource::Random(RandomProbes::new(3, range, 5));
        let mut run = Exhibition::new(config, source).expect("run");
        let seen = Rc::new(RefCell::new(Vec::new()));
        let sink = seen.clone();
        run.publish_to(Box::new(move |what, at, bytes| {
            sink.borrow_mut().push((what, at, bytes))
        }));
        run.run();
        let seen = seen.borrow();
        let states: Vec<_> = seen.iter().filter(|s| s.0 == Published::State).collect();
        assert_eq!(states.len() as u64, run.total_ticks());
        assert_eq!(states[0].1, opens + chrono::TimeDelta::seconds(1));
        assert!(states.windows(2).all(|w| w[1].1 > w[0].1));
        let snapshot = transhumus_proto::Snapshot::decode(&states[9].2).expect("state");
        assert_eq!(snapshot.agvs.len(), 3);
        let clients: std::collections::BTreeSet<String> = seen
            .iter()
            .filter(|s| s.0 == Published::Patch)
            .map(|s| {
                let record = AuditRecord::decode(&s.2).expect("audit");
                assert_eq!(record.verdict, Verdict::Accepted);
                record.client.expect("client")
            })
            .collect();
        assert_eq!(
            clients.into_iter().collect::<Vec<_>>(),
            ["granier", "normaliser", "sim"]
        );
    }
}
