//! The trajectory's loop on real sockets and the wall clock: drain, tick, publish, save.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use transhumus_bus::{BusError, Hub, Shutdown};
use transhumus_proto::wire::Target;

use crate::persist;
use crate::trajectory::{Rejection, Trajectory};

/// How the loop runs.
#[derive(Debug, Clone)]
pub struct LoopConfig {
    /// Publish period (wall clock).
    pub period: Duration,
    /// Simulated seconds per wall second (1 on site; the simulator's `--speed` in simulation).
    pub speed: f64,
    /// Where the maps and state are kept; `None` keeps nothing.
    pub state_file: Option<PathBuf>,
    /// How often the state file is rewritten (wall clock).
    pub save_every: Duration,
}

/// Counters of one run, for logs and benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LoopStats {
    /// Frames merged.
    pub accepted: u64,
    /// Frames refused.
    pub rejected: u64,
    /// Periodic publications.
    pub ticks: u64,
    /// Extra publications for safety commands.
    pub urgent: u64,
}

/// Logs refused frames without letting a flood of them flood the log: the first of each kind at once,
/// then at most one line per kind per second with the number suppressed.
#[derive(Default)]
struct RejectLog {
    kinds: HashMap<String, (Instant, u64)>,
}

impl RejectLog {
    fn reject(&mut self, rejection: &Rejection) {
        let now = Instant::now();
        let entry = self
            .kinds
            .entry(rejection.kind())
            .or_insert((now - Duration::from_secs(2), 0));
        if now.duration_since(entry.0) >= Duration::from_secs(1) {
            let suppressed = entry.1;
            *entry = (now, 0);
            match rejection {
                Rejection::Patch { host, .. } | Rejection::DestinationOutside { host, .. } => {
                    tracing::warn!(host, suppressed, "rejected patch: {rejection}")
                }
                Rejection::UnknownHost(host) => {
                    tracing::warn!(host, suppressed, "rejected patch: {rejection}")
                }
                Rejection::Frame(_) => tracing::warn!(suppressed, "rejected frame: {rejection}"),
                Rejection::Room(_) => {
                    tracing::warn!(suppressed, "rejected room patch: {rejection}")
                }
            }
        } else {
            entry.1 += 1;
        }
        if self.kinds.len() > 10_000 {
            self.kinds.clear();
        }
    }
}

/// Saves the state file, logging (not failing) on error: the loop must go on.
pub fn save_state(trajectory: &Trajectory, config: &LoopConfig) {
    if let Some(path) = &config.state_file {
        if let Err(e) = persist::save(path, &trajectory.saved()) {
            tracing::error!("cannot save state: {e}");
        }
    }
}

/// Runs the central loop until `shutdown`, then saves the state one last time.
///
/// Every period: the frames that arrived are merged (all of them, however many), the strategy runs, and
/// the state is published. A `stop` or a change of `is_up` is published as soon as it is merged, not at
/// the next period.
pub fn run(
    trajectory: &mut Trajectory,
    hub: &Hub,
    config: &LoopConfig,
    shutdown: &Shutdown,
) -> Result<LoopStats, BusError> {
    let mut stats = LoopStats::default();
    let mut rejects = RejectLog::default();
    let mut last_tick = Instant::now();
    let mut next_tick = last_tick + config.period;
    let mut last_save = last_tick;
    hub.publish(&trajectory.snapshot().encode())?;
    while !shutdown.requested() {
        let now = Instant::now();
        if now >= next_tick {
            let elapsed = now.duration_since(last_tick).min(config.period * 5);
            last_tick = now;
            trajectory.tick(elapsed.as_secs_f64() * config.speed);
            hub.publish(&trajectory.snapshot().encode())?;
            stats.ticks += 1;
            next_tick += config.period;
            if next_tick <= now {
                next_tick = now + config.period;
            }
            if now.duration_since(last_save) >= config.save_every {
                save_state(trajectory, config);
                last_save = now;
            }
            continue;
        }
        if !hub.wait_input((next_tick - now).min(Duration::from_millis(50)))? {
            continue;
        }
        let mut drained = 0u32;
        while let Some(frame) = hub.try_recv()? {
            match trajectory.handle_frame(&frame) {
                Ok(accepted) => {
                    stats.accepted += 1;
                    if let (true, Target::Host(host)) = (accepted.urgent, accepted.target) {
                        hub.publish(&trajectory.snapshot().encode())?;
                        stats.urgent += 1;
                        let state = trajectory.state(host);
                        tracing::info!(
                            host,
                            stop = state.is_some_and(|s| s.stop),
                            is_up = state.is_some_and(|s| s.is_up),
                            "safety change published at once"
                        );
                    }
                }
                Err(rejection) => {
                    stats.rejected += 1;
                    rejects.reject(&rejection);
                }
            }
            drained += 1;
            if drained.is_multiple_of(256) && Instant::now() >= next_tick {
                break;
            }
        }
    }
    save_state(trajectory, config);
    Ok(stats)
}
