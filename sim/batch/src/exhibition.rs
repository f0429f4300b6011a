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
    sink: &mut Option<PublishSink>,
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
    sink: Option<PublishSink>,
}

impl Exhibition {
    /// Hands every published state and every merged or refused patch to `sink` from now on.
    pub fn publish_to(&mut self, sink: PublishSink) {
        self.sink = Some(sink);
    }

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
            sink: None,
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
                let patch = Patch::new().granier(value);
                merge(
                    &mut self.trajectory,
                    &mut self.sink,
                    &mut self.rejected,
                    now.0,
                    "granier",
                    tree.host,
                    &patch.0,
                );
                fresh = true;
            }
        }
        if fresh {
            for (host, normalised) in self.normaliser.observe(&self.trajectory.snapshot()) {
                merge(
                    &mut self.trajectory,
                    &mut self.sink,
                    &mut self.rejected,
                    now.0,
                    "normaliser",
                    host,
                    &normalised.patch().0,
                );
            }
        }
        // 2. What the platforms and the localisation report.
        for reading in self.simulator.readings() {
            let patch: Map<String, Value> = reading.to_patch(now).0;
            merge(
                &mut self.trajectory,
                &mut self.sink,
                &mut self.rejected,
                now.0,
                "sim",
                reading.host,
                &patch,
            );
        }
        // 3. The central loop.
        self.trajectory.tick(dt);
        if let Some(sink) = self.sink.as_mut() {
            sink(
                Published::State,
                day.at(second + dt),
                self.trajectory.snapshot().encode(),
            );
        }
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
                heading: pose.heading,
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

#[cfg(test)]
mod tests {
    use std::cell::RefCell;
    use std::rc::Rc;

    use super::*;
    use crate::calendar::Calendar;
    use crate::sapflow::RandomProbes;
    use transhumus_granier_protocol::ProbeRange;
    use transhumus_proto::audit::{AuditRecord, Verdict};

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
