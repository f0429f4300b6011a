//! Rate-limited warnings for refused input, over [`transhumus_proto::refusals::RefusalTally`].
//!
//! Every service that refuses input from outside (patches, tokens, serial lines, TCP records) logs
//! through a [`RefusalLog`], so a flood of bad input costs one line per kind per interval, with the
//! count, instead of one line per refusal.

use std::time::{Duration, Instant};

use transhumus_proto::refusals::{RefusalReport, RefusalTally};

/// Default interval between two lines about the same kind of refusal.
pub const DEFAULT_REFUSAL_INTERVAL: Duration = Duration::from_secs(60);

/// Logs refusals with `tracing::warn!`, at most one line per kind per interval.
#[derive(Debug)]
pub struct RefusalLog {
    tally: RefusalTally,
    last_flush: Instant,
}

impl Default for RefusalLog {
    fn default() -> Self {
        RefusalLog::new(DEFAULT_REFUSAL_INTERVAL)
    }
}

impl RefusalLog {
    /// A log writing at most one line per kind per `interval`.
    pub fn new(interval: Duration) -> RefusalLog {
        RefusalLog {
            tally: RefusalTally::new(interval),
            last_flush: Instant::now(),
        }
    }

    /// Counts one refusal of `kind` (e.g. `"refused token from 10.0.0.5"`) and logs it if a line is
    /// due; `reason` says what was wrong with this input. Also sums up kinds whose burst has stopped
    /// (at most once a second), so no count is lost when the flood ends.
    pub fn refuse(&mut self, kind: &str, reason: impl std::fmt::Display) {
        let now = Instant::now();
        if let Some(report) = self.tally.refuse(kind, &reason.to_string(), now) {
            emit(&report);
        }
        self.flush_at(now);
    }

    /// Sums up pending refusals whose interval has passed; call it from a loop's idle tick.
    pub fn flush(&mut self) {
        self.flush_at(Instant::now());
    }

    fn flush_at(&mut self, now: Instant) {
        if now.saturating_duration_since(self.last_flush) < Duration::from_secs(1) {
            return;
        }
        self.last_flush = now;
        for report in self.tally.flush(now) {
            emit(&report);
        }
    }
}

fn emit(report: &RefusalReport) {
    tracing::warn!(
        kind = %report.kind,
        count = report.count,
        window_s = report.window.as_secs(),
        "refused: {report}"
    );
}
