//! The two source loops: they own the timing and hand each reading to a `push` callback.
//!
//! They are the only part of the crate that sleeps. Both return when the shutdown flag is set; the
//! replay also returns at the end of the log when it does not loop.

use std::path::Path;
use std::time::{Duration, Instant};

use transhumus_bus::Shutdown;
use transhumus_proto::wire::N_PROBES;

use crate::random::RandomWalk;
use crate::replay::{read_log, LogContents, Replay, ReplayError};
use crate::schedule::{scaled, Pacer};
use transhumus_granier_protocol::logger::ProbeRange;

/// Period of the original simulated probe (code source 2-13), seconds of real time at speed 1.
pub const RANDOM_PERIOD: Duration = Duration::from_secs(25);

/// How a loop ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Outcome {
    /// Readings handed to `push`.
    pub pushed: u64,
    /// True when the shutdown flag stopped the loop (false: end of the log).
    pub stopped: bool,
}

/// Why a log file cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// The file cannot be read.
    #[error("cannot read log {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file holds nothing to replay from the requested offset.
    #[error("log {path}: {source}")]
    Unusable {
        /// The file.
        path: String,
        /// What is wrong with its contents.
        source: ReplayError,
    },
}

/// Reads a log file (bytes that are not UTF-8 only spoil their own line).
pub fn load_log(path: &Path, range: &ProbeRange) -> Result<LogContents, LoadError> {
    let bytes = std::fs::read(path).map_err(|source| LoadError::Read {
        path: path.display().to_string(),
        source,
    })?;
    Ok(read_log(&String::from_utf8_lossy(&bytes), range))
}

/// Refused lines of a log that are logged one by one; the rest are summed up in one line.
pub const SHOWN_REJECTED: usize = 10;

/// Reads a log, logs its first [`SHOWN_REJECTED`] refused lines (line number and reason) and how many
/// more were refused, and prepares its replay.
pub fn prepare_replay(
    path: &Path,
    range: &ProbeRange,
    offset: Duration,
    looping: bool,
) -> Result<Replay, LoadError> {
    let log = load_log(path, range)?;
    let shown = path.display().to_string();
    for rejected in log.rejected.iter().take(SHOWN_REJECTED) {
        tracing::warn!(path = %shown, line = rejected.line, "line skipped: {}", rejected.error);
    }
    if let Some(more) = log
        .rejected
        .len()
        .checked_sub(SHOWN_REJECTED)
        .filter(|n| *n > 0)
    {
        tracing::warn!(path = %shown, more, "and {more} more lines skipped");
    }
    let (valid, skipped) = (log.samples.len(), log.rejected.len());
    tracing::info!(path = %shown, valid, skipped, "log read");
    Replay::new(log.samples, offset, looping).map_err(|source| LoadError::Unusable {
        path: shown,
        source: match source {
            ReplayError::Empty { .. } => ReplayError::Empty { rejected: skipped },
            other => other,
        },
    })
}

/// Pushes a step of the random walk every `period` (already divided by the speed), the first at once.
pub fn run_random(
    mut walk: RandomWalk,
    period: Duration,
    shutdown: &Shutdown,
    mut push: impl FnMut([f64; N_PROBES]),
) -> Outcome {
    let mut pushed = 0;
    let start = Instant::now();
    loop {
        push(walk.step());
        pushed += 1;
        // Due times count from the start, so a slow push does not make the walk drift.
        let due = start + period.saturating_mul(u32::try_from(pushed).unwrap_or(u32::MAX));
        if shutdown.sleep(due.saturating_duration_since(Instant::now())) {
            return Outcome {
                pushed,
                stopped: true,
            };
        }
    }
}

/// Pushes the samples of `replay` at their recorded pace divided by `speed`.
///
/// With `first_now` the first sample goes at once; otherwise after its recorded lead-in (the gap from
/// the line before it), scaled like every other gap.
pub fn run_replay(
    replay: Replay,
    speed: f64,
    first_now: bool,
    shutdown: &Shutdown,
    mut push: impl FnMut([f64; N_PROBES]),
) -> Outcome {
    let first_delay = if first_now {
        Duration::ZERO
    } else {
        scaled(replay.lead_in(), speed)
    };
    let mut pacer = Pacer::new(speed, first_delay);
    let start = Instant::now();
    let mut pushed = 0;
    for sample in replay {
        let due = start + pacer.due(sample.time);
        if shutdown.sleep(due.saturating_duration_since(Instant::now())) {
            return Outcome {
                pushed,
                stopped: true,
            };
        }
        push(sample.values);
        pushed += 1;
    }
    Outcome {
        pushed,
        stopped: shutdown.requested(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replay_pushes_in_order_then_ends() {
        let range = ProbeRange::new(0.0, 50.0).expect("valid");
        let log = read_log(
            "25-07-16;00:00:00;1;2;3\n25-07-16;00:00:01;4;5;6\n25-07-16;00:00:02;7;8;9\n",
            &range,
        );
        let replay = Replay::new(log.samples, Duration::ZERO, false).expect("ok");
        let mut seen = Vec::new();
        let t0 = Instant::now();
        let outcome = run_replay(replay, 100.0, true, &Shutdown::manual(), |v| seen.push(v));
        assert_eq!(
            outcome,
            Outcome {
                pushed: 3,
                stopped: false
            }
        );
        assert_eq!(
            seen,
            vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]]
        );
        // Two recorded seconds at 100× take about 20 ms.
        assert!(t0.elapsed() >= Duration::from_millis(19));
        assert!(t0.elapsed() < Duration::from_secs(2));
    }

    #[test]
    fn shutdown_stops_the_random_walk() {
        let range = ProbeRange::new(0.0, 5.0).expect("valid");
        let shutdown = Shutdown::manual();
        let mut count = 0;
        let outcome = run_random(
            RandomWalk::new(range, 1),
            Duration::from_millis(1),
            &shutdown,
            |_| {
                count += 1;
                if count == 5 {
                    shutdown.trigger();
                }
            },
        );
        assert_eq!(
            outcome,
            Outcome {
                pushed: 5,
                stopped: true
            }
        );
    }
}
