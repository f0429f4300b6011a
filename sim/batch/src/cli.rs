//! The flags of `sim-batch` and how they become a [`RunConfig`] and a [`SapflowSource`].

use std::path::PathBuf;

use chrono::NaiveDate;
use clap::{Args, Parser, Subcommand};
use transhumus_granier::cli::RANDOM_RANGE;
use transhumus_granier_protocol::ProbeRange;
use transhumus_proto::site::{Site, SiteError};
use transhumus_trajectory::Strategy;

use crate::calendar::{Calendar, CalendarError};
use crate::exhibition::{RunConfig, DEFAULT_ALERT_AFTER, DEFAULT_DT};
use crate::metrics::OperatorAlert;
use crate::overrides::Overrides;
use crate::sapflow::{LoggedDays, RandomProbes, SapflowError, SapflowSource};

/// Default smallest distance between two stored trace points, metres.
pub const DEFAULT_TRACE_STEP: f64 = 0.05;

/// Whole days and seasons of the trees in virtual time: the trajectory and simulator cores in lockstep,
/// with the paths, wheel marks, coverage and sap-flow maps, and a summary.
#[derive(Debug, Parser)]
#[command(name = "sim-batch", version)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Simulate a run and write its outputs (summary.json, summary.txt, SVG and PNG figures).
    Run {
        /// The run.
        #[command(flatten)]
        run: RunArgs,
        /// Overrides of the site's parameters.
        #[command(flatten)]
        overrides: Overrides,
        /// Output folder (created if needed).
        #[arg(long, short, default_value = "batch-out")]
        out: PathBuf,
        /// Also record the run to this MCAP file (never overwritten), as `record` records the live
        /// bus: channel `state` (one state per step) and `patches` (every patch merged or refused,
        /// `client` naming the module that would have pushed it), in simulated time, so `replay`
        /// plays the simulated days.
        #[arg(long)]
        record: Option<PathBuf>,
        /// Also write this JSON-lines file (never overwritten): once per simulated second
        /// `{"t": <simulated seconds since the start>, "state": <the frame the live trajectory would
        /// publish>}`, for any tool to check the run (the state validates against the published
        /// frame of proto/schema/transhumus.schema.json).
        #[arg(long)]
        trace: Option<PathBuf>,
    },
    /// Simulate two parameter sets on the same inputs and print their summaries side by side.
    Compare {
        /// The run (shared by both sets).
        #[command(flatten)]
        run: RunArgs,
        /// Parameter set A: `key=value,...` (speed-limit, wheel-limit, separation, border-margin,
        /// goal-reached, wait, slew, ramp-v, ramp-t, ramp-w); empty for the site's.
        #[arg(short = 'a', long = "set-a", default_value = "")]
        a: Overrides,
        /// Parameter set B, as set A.
        #[arg(short = 'b', long = "set-b", default_value = "")]
        b: Overrides,
        /// Also write each run's outputs into OUT/a and OUT/b.
        #[arg(long, short)]
        out: Option<PathBuf>,
    },
    /// Simulate N parameter sets on the same inputs, spread over the cores, and print one table
    /// (distance, coverage per day, cusps, waits, invariant margins); write it with a chart.
    Sweep {
        /// The run (shared by every set).
        #[command(flatten)]
        run: RunArgs,
        /// A parameter set: `key=value,...` as `compare -a`, or `site` for the site's own
        /// parameters. Repeat for more sets; they come before those of --sets.
        #[arg(long = "set", value_parser = parse_set_arg)]
        sets: Vec<Overrides>,
        /// A file of parameter sets: one per line as --set, `#` starts a comment, blank lines skipped.
        #[arg(long = "sets")]
        sets_file: Option<PathBuf>,
        /// Output folder (created if needed): sweep.txt, sweep.json, coverage.svg, coverage.png.
        #[arg(long, short, default_value = "sweep-out")]
        out: PathBuf,
    },
}

fn parse_set_arg(text: &str) -> Result<Overrides, String> {
    crate::sweep::parse_set(text).map_err(|e| e.to_string())
}

/// What both subcommands share: the site, the days, the sap flow, the step.
#[derive(Debug, Clone, Args)]
pub struct RunArgs {
    /// Built-in site name (venice-2015, mona-2017, lemon-demo) or path of a site file.
    #[arg(long, default_value = "venice-2015")]
    pub site: String,
    /// Number of opening days to simulate (default: to the end of the exhibition).
    #[arg(long)]
    pub days: Option<usize>,
    /// First day to simulate, YYYY-MM-DD (default: the opening, 2015-05-05).
    #[arg(long)]
    pub from: Option<NaiveDate>,
    /// Hours open per day, from 10:00 (default 8).
    #[arg(long)]
    pub hours: Option<f64>,
    /// Simulated seconds per trajectory tick (1 s: the live trajectory at --speed 10).
    #[arg(long, default_value_t = DEFAULT_DT)]
    pub dt: f64,
    /// Seed of the random sap-flow source and of the random strategy.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Goal strategy: sapflow (algorithm D-3), random or destination.
    #[arg(long, default_value = "sapflow", value_parser = parse_strategy)]
    pub strategy: StrategyArg,
    /// Sap-flow logger file to replay (repeat to chain several; each tree lives a logged day two days
    /// after the previous tree's, looping). Without it, the seeded random walk is used.
    #[arg(long = "log")]
    pub logs: Vec<PathBuf>,
    /// Seconds of waiting (no reachable goal) before the operator alert fires.
    #[arg(long, default_value_t = DEFAULT_ALERT_AFTER)]
    pub alert_after: f64,
    /// Smallest distance between two stored trace points, metres.
    #[arg(long, default_value_t = DEFAULT_TRACE_STEP)]
    pub trace_step: f64,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Threads to use (default: the machine's cores): zones of a run, or the sets of a sweep, in
    /// parallel. The numbers do not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
}

/// A parsed `--strategy`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StrategyArg(pub Strategy);

fn parse_strategy(text: &str) -> Result<StrategyArg, String> {
    match text {
        "sapflow" => Ok(StrategyArg(Strategy::Sapflow)),
        "random" => Ok(StrategyArg(Strategy::Random)),
        "destination" => Ok(StrategyArg(Strategy::Destination)),
        other => Err(format!(
            "unknown strategy `{other}`: use sapflow, random or destination"
        )),
    }
}

/// Why the flags do not make a run.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The site cannot be loaded.
    #[error(transparent)]
    Site(#[from] SiteError),
    /// The calendar overrides are wrong.
    #[error(transparent)]
    Calendar(#[from] CalendarError),
    /// A log cannot be read.
    #[error("cannot read sap-flow log {path}: {source}")]
    Log {
        /// The path given.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The logs hold nothing usable.
    #[error(transparent)]
    Sapflow(#[from] SapflowError),
    /// A number out of range.
    #[error("{0}")]
    Value(String),
    /// The overridden site no longer passes the site checks.
    #[error("site after overrides: {0}")]
    Overridden(SiteError),
}

impl RunArgs {
    /// `--threads`, or the machine's cores.
    pub fn threads(&self) -> usize {
        self.threads
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
            .max(1)
    }

    /// The run these flags describe, with `overrides` applied to the site.
    pub fn config(&self, overrides: &Overrides) -> Result<RunConfig, CliError> {
        let mut site = Site::load(&self.site)?;
        overrides.apply(&mut site);
        // The overridden site must still be a valid site (e.g. trunk ≤ wheel).
        check_limits(&site).map_err(CliError::Overridden)?;
        let mut calendar = Calendar::venice_2015();
        if let Some(from) = self.from {
            calendar = calendar.starting(from)?;
        }
        if let Some(hours) = self.hours {
            calendar = calendar.with_hours(hours)?;
        }
        if self.days == Some(0) {
            return Err(CliError::Value("--days must be at least 1".into()));
        }
        if !(self.alert_after.is_finite() && self.alert_after > 0.0) {
            return Err(CliError::Value(format!(
                "--alert-after must be a positive number of seconds, got {}",
                self.alert_after
            )));
        }
        if !(self.trace_step.is_finite() && self.trace_step > 0.0) {
            return Err(CliError::Value(format!(
                "--trace-step must be a positive number of metres, got {}",
                self.trace_step
            )));
        }
        Ok(RunConfig {
            days: calendar.days(self.days),
            seconds_open: calendar.seconds_open,
            site,
            overrides: overrides.clone(),
            dt: self.dt,
            seed: self.seed,
            strategy: self.strategy.0,
            alert: OperatorAlert {
                after: self.alert_after,
            },
            trace_step: self.trace_step,
        })
    }

    /// The sap-flow source: the logs chained, or the random walk seeded with `--seed`.
    pub fn source(&self, site: &Site) -> Result<SapflowSource, CliError> {
        if self.logs.is_empty() {
            let range = ProbeRange::new(RANDOM_RANGE[0], RANDOM_RANGE[1])
                .map_err(|e| CliError::Value(e.to_string()))?;
            return Ok(SapflowSource::Random(RandomProbes::new(
                site.agvs.len(),
                range,
                self.seed,
            )));
        }
        let mut texts = Vec::with_capacity(self.logs.len());
        for path in &self.logs {
            let bytes = std::fs::read(path).map_err(|source| CliError::Log {
                path: path.clone(),
                source,
            })?;
            texts.push(String::from_utf8_lossy(&bytes).into_owned());
        }
        let range = ProbeRange::new(site.probe_range[0], site.probe_range[1])
            .map_err(|e| CliError::Value(e.to_string()))?;
        let days = LoggedDays::parse(texts.iter().map(String::as_str), &range)?;
        if days.rejected() > 0 {
            tracing::warn!(rejected = days.rejected(), "sap-flow log lines refused");
        }
        Ok(SapflowSource::Replay(days))
    }
}

/// Re-checks what an override can break in a site: 0 < trunk ≤ wheel.
fn check_limits(site: &Site) -> Result<(), SiteError> {
    for agv in &site.agvs {
        if !(agv.limits.trunk > 0.0 && agv.limits.wheel >= agv.limits.trunk) {
            return Err(SiteError::Invalid {
                name: site.name.clone(),
                reason: format!(
                    "AGV {}: limits need 0 < trunk <= wheel, got trunk {} wheel {}",
                    agv.host, agv.limits.trunk, agv.limits.wheel
                ),
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_parse_into_a_run() {
        let cli = Cli::try_parse_from([
            "sim-batch",
            "run",
            "--days",
            "2",
            "--from",
            "2015-07-04",
            "--speed-limit",
            "10",
            "--out",
            "x",
        ])
        .expect("valid flags");
        let Command::Run { run, overrides, .. } = cli.command else {
            panic!("run subcommand");
        };
        let config = run.config(&overrides).expect("config");
        assert_eq!(config.days.len(), 2);
        assert_eq!(config.days[0].date.to_string(), "2015-07-04");
        assert!(config.site.agvs.iter().all(|a| a.limits.trunk == 10.0));
        assert!(matches!(
            run.source(&config.site),
            Ok(SapflowSource::Random(_))
        ));
    }

    #[test]
    fn compare_sets_and_bad_values() {
        let cli = Cli::try_parse_from([
            "sim-batch",
            "compare",
            "-a",
            "speed-limit=8",
            "-b",
            "speed-limit=16.5,separation=6",
        ])
        .expect("valid");
        let Command::Compare { a, b, .. } = cli.command else {
            panic!("compare");
        };
        assert_eq!(a.speed_limit, Some(8.0));
        assert_eq!(b.separation, Some(6.0));
        assert!(Cli::try_parse_from(["sim-batch", "compare", "-a", "speed=1"]).is_err());
        assert!(Cli::try_parse_from(["sim-batch", "run", "--strategy", "fast"]).is_err());
        let cli = Cli::try_parse_from(["sim-batch", "run", "--days", "0"]).expect("parses");
        let Command::Run { run, overrides, .. } = cli.command else {
            panic!("run");
        };
        assert!(run.config(&overrides).is_err());
    }
}
