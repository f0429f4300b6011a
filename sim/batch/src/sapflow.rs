//! Where the trees' raw Granier values come from during a batch run.
//!
//! Two sources, the two the live `granier` has:
//! - [`LoggedDays`]: logger files (parsed by the live [`transhumus_granier::read_log`]), chained end to end
//!   and cut into calendar days; exhibition day `d` of tree `k` replays logged day `(d + 2k) mod n` at the
//!   same clock time (the launcher gives each tree a log 48 h apart in the same way), so the diurnal
//!   cycle of the logs lines up with the opening hours;
//! - [`RandomProbes`]: the live seeded random walk ([`transhumus_granier::RandomWalk`]), one per tree,
//!   stepped every [`RANDOM_PERIOD`] simulated seconds of opening time.
//!
//! Pure: file contents come in as text, time comes in as (day, second of the day).

use chrono::{NaiveDate, Timelike};
use transhumus_granier::{read_log, RandomWalk};
use transhumus_granier_protocol::ProbeRange;
use transhumus_proto::wire::N_PROBES;

/// Simulated seconds between two steps of the random walk (the live `granier random` period).
pub const RANDOM_PERIOD: f64 = 25.0;

/// Logged days between two trees of a replay (the launcher's 48 h offset).
pub const TREE_DAY_OFFSET: usize = 2;

/// Why a sap-flow source cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SapflowError {
    /// Not one valid line in all the logs.
    #[error("no valid sample in the sap-flow logs ({rejected} lines refused)")]
    Empty {
        /// Lines refused over all files.
        rejected: usize,
    },
}

/// One logged day: the samples of one date, as (second of the day, values), in time order.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedDay {
    /// The logger's date.
    pub date: NaiveDate,
    /// (second of the day, probe values), sorted by time.
    pub samples: Vec<(u32, [f64; N_PROBES])>,
}

impl LoggedDay {
    /// The value held at `second` of the day: the last sample at or before it (the first sample of
    /// the day when it starts later).
    pub fn at(&self, second: u32) -> [f64; N_PROBES] {
        let after = self.samples.partition_point(|(s, _)| *s <= second);
        self.samples[after.saturating_sub(1)].1
    }
}

/// Logger files chained into a list of days.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggedDays {
    days: Vec<LoggedDay>,
    rejected: usize,
}

impl LoggedDays {
    /// Parses logs (in chaining order) with the live parser; refused lines are counted, not fatal.
    pub fn parse<'a>(
        texts: impl IntoIterator<Item = &'a str>,
        range: &ProbeRange,
    ) -> Result<LoggedDays, SapflowError> {
        let mut days: Vec<LoggedDay> = Vec::new();
        let mut rejected = 0;
        for text in texts {
            let contents = read_log(text, range);
            rejected += contents.rejected.len();
            for sample in contents.samples {
                let date = sample.time.date();
                let second = sample.time.time().num_seconds_from_midnight();
                match days.last_mut() {
                    Some(day) if day.date == date => day.samples.push((second, sample.values)),
                    _ => days.push(LoggedDay {
                        date,
                        samples: vec![(second, sample.values)],
                    }),
                }
            }
        }
        if days.is_empty() {
            return Err(SapflowError::Empty { rejected });
        }
        for day in &mut days {
            // A clock set back inside a day: keep the replay a function of time.
            day.samples.sort_by_key(|(s, _)| *s);
        }
        Ok(LoggedDays { days, rejected })
    }

    /// The chained days.
    pub fn days(&self) -> &[LoggedDay] {
        &self.days
    }

    /// Lines refused while parsing.
    pub fn rejected(&self) -> usize {
        self.rejected
    }

    /// The logged day tree `tree` (0-based, site order) lives on exhibition day `day`.
    pub fn day_for(&self, day: usize, tree: usize) -> &LoggedDay {
        &self.days[(day + TREE_DAY_OFFSET * tree) % self.days.len()]
    }
}

/// One seeded random walk per tree.
#[derive(Debug, Clone)]
pub struct RandomProbes {
    walks: Vec<RandomWalk>,
    /// Simulated opening seconds since the start of the run, per tree, at the next step.
    next_step: f64,
}

impl RandomProbes {
    /// `trees` walks over `range`; tree `k`'s walk is seeded with `seed + k`.
    pub fn new(trees: usize, range: ProbeRange, seed: u64) -> RandomProbes {
        RandomProbes {
            walks: (0..trees)
                .map(|k| RandomWalk::new(range, seed.wrapping_add(k as u64)))
                .collect(),
            next_step: 0.0,
        }
    }

    /// Advances every walk to `elapsed` simulated opening seconds since the start of the run.
    pub fn advance_to(&mut self, elapsed: f64) {
        while self.next_step <= elapsed {
            for walk in &mut self.walks {
                walk.step();
            }
            self.next_step += RANDOM_PERIOD;
        }
    }

    /// The current values of tree `tree`.
    pub fn values(&self, tree: usize) -> [f64; N_PROBES] {
        self.walks[tree].values()
    }
}

/// The source of a run.
#[derive(Debug, Clone)]
pub enum SapflowSource {
    /// Logged days, replayed at the same clock time.
    Replay(LoggedDays),
    /// Seeded random walks.
    Random(RandomProbes),
}

impl SapflowSource {
    /// Every tree's raw values at `second` of exhibition day `day`, `elapsed` opening seconds after the
    /// start of the run.
    pub fn values(
        &mut self,
        trees: usize,
        day: usize,
        second: u32,
        elapsed: f64,
    ) -> Vec<[f64; N_PROBES]> {
        match self {
            SapflowSource::Replay(days) => (0..trees)
                .map(|k| days.day_for(day, k).at(second))
                .collect(),
            SapflowSource::Random(walks) => {
                walks.advance_to(elapsed);
                (0..trees).map(|k| walks.values(k)).collect()
            }
        }
    }

    /// As [`SapflowSource::values`], for the trees numbered `trees` (site indices) only.
    pub fn values_of(
        &mut self,
        trees: &[usize],
        day: usize,
        second: u32,
        elapsed: f64,
    ) -> Vec<[f64; N_PROBES]> {
        match self {
            SapflowSource::Replay(days) => trees
                .iter()
                .map(|&k| days.day_for(day, k).at(second))
                .collect(),
            SapflowSource::Random(walks) => {
                walks.advance_to(elapsed);
                trees.iter().map(|&k| walks.values(k)).collect()
            }
        }
    }

    /// A short description for the summary (`replay of 7 logged days`, `random walk`).
    pub fn describe(&self) -> String {
        match self {
            SapflowSource::Replay(days) => format!(
                "replay of {} logged days ({} to {})",
                days.days.len(),
                days.days[0].date,
                days.days[days.days.len() - 1].date
            ),
            SapflowSource::Random(_) => format!("random walk (step every {RANDOM_PERIOD} s)"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn range() -> ProbeRange {
        ProbeRange::new(0.0, 50.0).expect("range")
    }

    const LOG_A: &str =
        "25-07-16;10:00:00;1;2;3\n25-07-16;10:10:00;4;5;6\ngarbage\n26-07-16;09:00:00;7;8;9\n";
    const LOG_B: &str = "27-07-16;10:00:00;10;11;12\n";

    #[test]
    fn days_are_chained_and_held_between_samples() {
        let days = LoggedDays::parse([LOG_A, LOG_B], &range()).expect("valid");
        assert_eq!(days.days().len(), 3);
        assert_eq!(days.rejected(), 1);
        let first = &days.days()[0];
        assert_eq!(first.at(0), [1.0, 2.0, 3.0], "before the first sample");
        assert_eq!(first.at(36_000 + 599), [1.0, 2.0, 3.0]);
        assert_eq!(first.at(36_600), [4.0, 5.0, 6.0]);
        assert_eq!(first.at(80_000), [4.0, 5.0, 6.0]);
        // Tree 1 lives two logged days later, looping.
        assert_eq!(days.day_for(0, 1).date, days.days()[2].date);
        assert_eq!(days.day_for(2, 1).date, days.days()[1].date);
        assert!(matches!(
            LoggedDays::parse(["nothing\n"], &range()),
            Err(SapflowError::Empty { rejected: 1 })
        ));
    }

    #[test]
    fn random_source_is_seeded_and_steps_every_period() {
        let r = ProbeRange::new(0.0, 5.0).expect("range");
        let mut a = SapflowSource::Random(RandomProbes::new(3, r, 9));
        let mut b = SapflowSource::Random(RandomProbes::new(3, r, 9));
        let first = a.values(3, 0, 0, 0.0);
        assert_eq!(first, b.values(3, 0, 0, 0.0));
        assert_ne!(first[0], first[1], "trees have their own walks");
        assert_eq!(a.values(3, 0, 24, 24.0), first, "no step before 25 s");
        assert_ne!(a.values(3, 0, 25, 25.0), first);
    }
}
