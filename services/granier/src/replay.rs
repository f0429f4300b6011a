//! A recorded log as a stream of samples: the valid lines, where to start, and looping.
//!
//! [`read_log`] keeps every valid line and reports the refused ones with their line numbers;
//! [`Replay`] yields the samples from the start offset on, and with looping starts over at the first
//! line forever, shifting the times by one cycle each round so they keep increasing.

use std::time::Duration;

use chrono::{NaiveDateTime, TimeDelta};

use transhumus_granier_protocol::logger::{parse_line, LineError, ProbeRange, Sample};

/// A line of the log that was refused.
#[derive(Debug, Clone, PartialEq)]
pub struct Rejected {
    /// 1-based line number in the file.
    pub line: usize,
    /// Why it was refused.
    pub error: LineError,
}

/// What a log file held.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LogContents {
    /// The valid samples, in file order.
    pub samples: Vec<Sample>,
    /// The refused lines (blank lines are neither).
    pub rejected: Vec<Rejected>,
}

/// Parses a whole log (lossy UTF-8 is fine: a garbled line is only refused).
pub fn read_log(text: &str, range: &ProbeRange) -> LogContents {
    let mut contents = LogContents::default();
    for (index, line) in text.split('\n').enumerate() {
        match parse_line(line, range) {
            Ok(Some(sample)) => contents.samples.push(sample),
            Ok(None) => {}
            Err(error) => contents.rejected.push(Rejected {
                line: index + 1,
                error,
            }),
        }
    }
    contents
}

/// Why a log cannot be replayed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplayError {
    /// Not one line of the log was valid.
    #[error("no valid line in the log ({rejected} refused)")]
    Empty {
        /// How many lines were refused.
        rejected: usize,
    },
    /// The start offset skips the whole log.
    #[error("start offset {offset:?} is beyond the end of the log, which spans {span:?}")]
    OffsetBeyondEnd {
        /// The requested offset.
        offset: Duration,
        /// Time from the first to the last valid sample.
        span: Duration,
    },
}

/// The samples of a log in replay order.
#[derive(Debug, Clone)]
pub struct Replay {
    samples: Vec<Sample>,
    start: usize,
    next: usize,
    round: i32,
    looping: bool,
    cycle: TimeDelta,
    step: Duration,
}

/// The typical recording interval: the (lower) median of the positive gaps (1 s when there is none).
fn typical_step(samples: &[Sample]) -> Duration {
    let mut gaps: Vec<Duration> = samples
        .windows(2)
        .filter_map(|w| (w[1].time - w[0].time).to_std().ok())
        .filter(|gap| !gap.is_zero())
        .collect();
    gaps.sort_unstable();
    gaps.get(gaps.len().saturating_sub(1) / 2)
        .copied()
        .unwrap_or(Duration::from_secs(1))
}

impl Replay {
    /// Starts at the first sample recorded at least `offset` after the first one.
    pub fn new(
        samples: Vec<Sample>,
        offset: Duration,
        looping: bool,
    ) -> Result<Replay, ReplayError> {
        let (Some(first), Some(last)) = (samples.first(), samples.last()) else {
            return Err(ReplayError::Empty { rejected: 0 });
        };
        let span = (last.time - first.time).to_std().unwrap_or(Duration::ZERO);
        let offset_delta = TimeDelta::from_std(offset).unwrap_or(TimeDelta::MAX);
        let origin = first.time;
        let start = samples
            .iter()
            .position(|s| s.time.signed_duration_since(origin) >= offset_delta)
            .ok_or(ReplayError::OffsetBeyondEnd { offset, span })?;
        let step = typical_step(&samples);
        // One round later, the first line comes one typical step after the last one.
        let cycle =
            (last.time - first.time) + TimeDelta::from_std(step).unwrap_or(TimeDelta::zero());
        Ok(Replay {
            samples,
            start,
            next: start,
            round: 0,
            looping,
            cycle: cycle.max(TimeDelta::seconds(1)),
            step,
        })
    }

    /// The recorded gap before the first replayed sample (the typical step at the top of the log):
    /// how long to wait before pushing it, as a logger switched on just after the previous record.
    pub fn lead_in(&self) -> Duration {
        match self.start.checked_sub(1).map(|i| &self.samples[i]) {
            Some(previous) => (self.samples[self.start].time - previous.time)
                .to_std()
                .unwrap_or(Duration::ZERO),
            None => self.step,
        }
    }

    /// Index in the valid samples of the first replayed one.
    pub fn start_index(&self) -> usize {
        self.start
    }
}

impl Iterator for Replay {
    type Item = Sample;

    fn next(&mut self) -> Option<Sample> {
        if self.next >= self.samples.len() {
            if !self.looping {
                return None;
            }
            self.next = 0;
            self.round = self.round.saturating_add(1);
        }
        let mut sample = *self.samples.get(self.next)?;
        self.next += 1;
        let shift = self.cycle.checked_mul(self.round).unwrap_or(TimeDelta::MAX);
        sample.time = sample
            .time
            .checked_add_signed(shift)
            .unwrap_or(NaiveDateTime::MAX);
        Some(sample)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn range() -> ProbeRange {
        ProbeRange::new(0.0, 50.0).expect("valid")
    }

    const LOG: &str = "25-07-16;00:00:00;1;2;3\r\n\
                       25-07-16;00:10:00;1.1;2;3\n\
                       \n\
                       25-07-16;00:20:00;1.2;99;3\n\
                       garbage\n\
                       25-07-16;00:30:00;1.3;2;3\n";

    #[test]
    fn bad_lines_are_counted_with_their_numbers() {
        let log = read_log(LOG, &range());
        assert_eq!(log.samples.len(), 3);
        let lines: Vec<usize> = log.rejected.iter().map(|r| r.line).collect();
        assert_eq!(lines, vec![4, 5]);
        assert!(matches!(
            log.rejected[0].error,
            LineError::OutOfRange { probe: 2, .. }
        ));
    }

    #[test]
    fn an_empty_log_cannot_be_replayed() {
        let log = read_log("garbage\n\n", &range());
        assert!(matches!(
            Replay::new(log.samples, Duration::ZERO, false),
            Err(ReplayError::Empty { .. })
        ));
    }

    #[test]
    fn plays_once_in_order() {
        let log = read_log(LOG, &range());
        let replay = Replay::new(log.samples, Duration::ZERO, false).expect("replayable");
        assert_eq!(replay.lead_in(), Duration::from_secs(600));
        let firsts: Vec<f64> = replay.map(|s| s.values[0]).collect();
        assert_eq!(firsts, vec![1.0, 1.1, 1.3]);
    }

    #[test]
    fn start_offset_skips_the_beginning() {
        let log = read_log(LOG, &range());
        let replay =
            Replay::new(log.samples.clone(), Duration::from_secs(15 * 60), false).expect("ok");
        assert_eq!(replay.start_index(), 2);
        assert_eq!(replay.lead_in(), Duration::from_secs(20 * 60));
        assert_eq!(replay.map(|s| s.values[0]).collect::<Vec<_>>(), vec![1.3]);
        assert!(matches!(
            Replay::new(log.samples, Duration::from_secs(3_600), false),
            Err(ReplayError::OffsetBeyondEnd { .. })
        ));
    }

    #[test]
    fn looping_keeps_times_increasing() {
        let log = read_log(LOG, &range());
        let replay = Replay::new(log.samples, Duration::from_secs(25 * 60), true).expect("ok");
        let played: Vec<Sample> = replay.take(7).collect();
        assert_eq!(
            played.iter().map(|s| s.values[0]).collect::<Vec<_>>(),
            vec![1.3, 1.0, 1.1, 1.3, 1.0, 1.1, 1.3]
        );
        assert!(played.windows(2).all(|w| w[0].time < w[1].time));
        // The first line of round two comes one typical step (10 min) after the last line.
        assert_eq!(played[1].time - played[0].time, TimeDelta::minutes(10));
    }
}
