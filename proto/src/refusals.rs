//! Counting refused input so that a flood of bad input costs one log line per reason per interval.
//!
//! Every edge of the mesh refuses input (a wrong token, a garbage serial line, a patch that names an
//! operator field from a module): logging each refusal would let whoever sends garbage fill the disk
//! and bury the one line that matters. A [`RefusalTally`] reports the first refusal of a kind at once
//! and then at most one summary per interval ("37 refused tokens from 10.0.0.5 in the last 60 s").
//!
//! It is pure: time is passed in, nothing is logged here (the bus crate's `RefusalLog` writes the
//! lines). The number of distinct kinds it remembers is bounded, so keys made from hostile input (one
//! per source address) cannot grow it without limit.

use std::collections::HashMap;
use std::time::{Duration, Instant};

/// How many distinct refusal kinds a tally remembers; beyond it new kinds share one "other" entry.
pub const DEFAULT_MAX_KINDS: usize = 256;

/// The key under which refusals of kinds beyond the cap are counted.
pub const OVERFLOW_KIND: &str = "other kinds (too many distinct ones to list)";

/// What a tally says should be logged now.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RefusalReport {
    /// The kind of refusal ("refused token from 10.0.0.5").
    pub kind: String,
    /// How many refusals of this kind happened since the previous report (≥ 1).
    pub count: u64,
    /// The span those refusals cover: zero for the first report of a kind, else the time since the
    /// previous report.
    pub window: Duration,
    /// A sample reason for the latest refusal (the message of the last one counted).
    pub last_reason: String,
}

impl std::fmt::Display for RefusalReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.window.is_zero() {
            write!(f, "{}: {}", self.kind, self.last_reason)
        } else {
            write!(
                f,
                "{} × {} in the last {:.0} s (latest: {})",
                self.count,
                self.kind,
                self.window.as_secs_f64(),
                self.last_reason
            )
        }
    }
}

#[derive(Debug)]
struct Kind {
    /// Refusals counted since the last report.
    pending: u64,
    /// When the last report of this kind was made.
    reported_at: Instant,
    /// The reason of the latest refusal counted.
    last_reason: String,
}

/// Counts refusals per kind and decides when a line is due.
#[derive(Debug)]
pub struct RefusalTally {
    interval: Duration,
    max_kinds: usize,
    kinds: HashMap<String, Kind>,
}

impl RefusalTally {
    /// A tally that reports each kind at most once per `interval`.
    pub fn new(interval: Duration) -> RefusalTally {
        RefusalTally::with_max_kinds(interval, DEFAULT_MAX_KINDS)
    }

    /// A tally remembering at most `max_kinds` kinds (at least 1).
    pub fn with_max_kinds(interval: Duration, max_kinds: usize) -> RefusalTally {
        RefusalTally {
            interval,
            max_kinds: max_kinds.max(1),
            kinds: HashMap::new(),
        }
    }

    /// Records one refusal of `kind` for `reason` at `now`. Returns a report when a line is due: the
    /// first refusal of a kind, or the first one after `interval` since the kind's last report.
    pub fn refuse(&mut self, kind: &str, reason: &str, now: Instant) -> Option<RefusalReport> {
        let key = if self.kinds.contains_key(kind) || self.kinds.len() < self.max_kinds {
            kind
        } else {
            OVERFLOW_KIND
        };
        match self.kinds.get_mut(key) {
            None => {
                self.kinds.insert(
                    key.to_owned(),
                    Kind {
                        pending: 0,
                        reported_at: now,
                        last_reason: reason.to_owned(),
                    },
                );
                Some(RefusalReport {
                    kind: key.to_owned(),
                    count: 1,
                    window: Duration::ZERO,
                    last_reason: reason.to_owned(),
                })
            }
            Some(entry) => {
                entry.pending += 1;
                reason.clone_into(&mut entry.last_reason);
                let since = now.saturating_duration_since(entry.reported_at);
                if since < self.interval {
                    return None;
                }
                let count = std::mem::take(&mut entry.pending);
                entry.reported_at = now;
                Some(RefusalReport {
                    kind: key.to_owned(),
                    count,
                    window: since,
                    last_reason: entry.last_reason.clone(),
                })
            }
        }
    }

    /// Reports the refusals still pending whose interval has passed, and forgets kinds that have
    /// been quiet for a whole interval (so the cap only counts recent kinds). Call it now and then
    /// (e.g. once a second) so a burst that stopped is still summed up.
    pub fn flush(&mut self, now: Instant) -> Vec<RefusalReport> {
        let interval = self.interval;
        let mut reports = Vec::new();
        self.kinds.retain(|kind, entry| {
            let since = now.saturating_duration_since(entry.reported_at);
            if since < interval {
                return true;
            }
            if entry.pending == 0 {
                return false;
            }
            reports.push(RefusalReport {
                kind: kind.clone(),
                count: std::mem::take(&mut entry.pending),
                window: since,
                last_reason: entry.last_reason.clone(),
            });
            entry.reported_at = now;
            true
        });
        reports.sort_by(|a, b| a.kind.cmp(&b.kind));
        reports
    }

    /// How many kinds are remembered now.
    pub fn kinds(&self) -> usize {
        self.kinds.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINUTE: Duration = Duration::from_secs(60);

    #[test]
    fn the_first_refusal_of_a_kind_is_reported_at_once() {
        let t0 = Instant::now();
        let mut tally = RefusalTally::new(MINUTE);
        let report = tally.refuse("token from 10.0.0.5", "wrong token", t0);
        assert_eq!(
            report,
            Some(RefusalReport {
                kind: "token from 10.0.0.5".into(),
                count: 1,
                window: Duration::ZERO,
                last_reason: "wrong token".into()
            })
        );
    }

    #[test]
    fn a_flood_costs_one_line_per_interval_with_its_count() {
        let t0 = Instant::now();
        let mut tally = RefusalTally::new(MINUTE);
        let mut lines = 0;
        let mut counted = 0;
        for i in 0..10_000u64 {
            let now = t0 + Duration::from_millis(i * 13);
            if let Some(report) = tally.refuse("garbage line", &format!("line {i}"), now) {
                lines += 1;
                counted += report.count;
            }
        }
        counted += tally
            .flush(t0 + Duration::from_secs(3600))
            .iter()
            .map(|r| r.count)
            .sum::<u64>();
        // 130 s of refusals: the first line, then one per minute.
        assert_eq!(lines, 3);
        assert_eq!(counted, 10_000, "every refusal is counted in some line");
    }

    #[test]
    fn a_burst_that_stopped_is_summed_up_by_flush() {
        let t0 = Instant::now();
        let mut tally = RefusalTally::new(MINUTE);
        assert!(tally.refuse("bad", "x", t0).is_some());
        for _ in 0..36 {
            assert!(tally
                .refuse("bad", "y", t0 + Duration::from_secs(1))
                .is_none());
        }
        assert!(tally.flush(t0 + Duration::from_secs(30)).is_empty());
        let reports = tally.flush(t0 + MINUTE);
        assert_eq!(reports.len(), 1);
        assert_eq!(reports[0].count, 36);
        assert_eq!(reports[0].last_reason, "y");
        assert!(reports[0]
            .to_string()
            .starts_with("36 × bad in the last 60 s"));
        // Quiet for a whole interval: forgotten.
        assert!(tally.flush(t0 + 2 * MINUTE).is_empty());
        assert_eq!(tally.kinds(), 0);
    }

    #[test]
    fn hostile_keys_cannot_grow_the_tally_without_bound() {
        let t0 = Instant::now();
        let mut tally = RefusalTally::with_max_kinds(MINUTE, 8);
        let mut overflow_lines = 0;
        for i in 0..100_000 {
            if let Some(r) = tally.refuse(&format!("from 10.0.{}.{}", i / 256, i % 256), "x", t0) {
                if r.kind == OVERFLOW_KIND {
                    overflow_lines += 1;
                }
            }
        }
        assert_eq!(tally.kinds(), 9, "8 kinds and the overflow entry");
        assert_eq!(overflow_lines, 1);
    }
}
