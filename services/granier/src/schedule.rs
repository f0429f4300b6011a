//! Pacing: when, on the wall clock, each recorded sample is due, and durations written by humans.
//!
//! [`Pacer`] turns the recorded sample times into offsets from the start of the replay, divided by the
//! speed factor. Offsets accumulate from the recorded gaps (not from the wall clock), so a slow push
//! never shifts the following samples; a timestamp that goes backwards (logger clock reset) is a zero
//! gap, not a panic.

use std::time::Duration;

use chrono::NaiveDateTime;

/// Why a duration or speed given on the command line cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DurationError {
    /// The text is not a number followed by an optional unit.
    #[error("`{0}` is not a duration: write a number and a unit, e.g. 600s, 90m, 36h, 2d, 250ms")]
    Syntax(String),
    /// The unit is not one of ms, s, m, h, d.
    #[error("unknown unit `{unit}` in `{text}`: use ms, s, m, h or d")]
    Unit {
        /// The unit found.
        unit: String,
        /// The whole text.
        text: String,
    },
    /// Negative, NaN, or too large.
    #[error("`{0}` must be a finite, non-negative duration")]
    Range(String),
}

/// Parses `600s`, `90m`, `36h`, `2d`, `250ms` or a bare number of seconds (`0.5`).
pub fn parse_duration(text: &str) -> Result<Duration, DurationError> {
    let trimmed = text.trim();
    // The unit is the trailing run of letters (so `1e3s` is a thousand seconds).
    let number = trimmed.trim_end_matches(|c: char| c.is_ascii_alphabetic());
    let unit = &trimmed[number.len()..];
    let number: f64 = number
        .trim()
        .parse()
        .map_err(|_| DurationError::Syntax(text.to_owned()))?;
    let scale = match unit {
        "" | "s" => 1.0,
        "ms" => 1e-3,
        "m" | "min" => 60.0,
        "h" => 3_600.0,
        "d" => 86_400.0,
        other => {
            return Err(DurationError::Unit {
                unit: other.to_owned(),
                text: text.to_owned(),
            })
        }
    };
    Duration::try_from_secs_f64(number * scale).map_err(|_| DurationError::Range(text.to_owned()))
}

/// Divides a recorded duration by the speed factor (`speed` > 0, checked by `transhumus_bus::parse_positive`).
pub fn scaled(recorded: Duration, speed: f64) -> Duration {
    Duration::try_from_secs_f64(recorded.as_secs_f64() / speed).unwrap_or(Duration::MAX)
}

/// Wall-clock offsets of successive samples from the start of a replay.
#[derive(Debug, Clone)]
pub struct Pacer {
    speed: f64,
    previous: Option<NaiveDateTime>,
    due: Duration,
}

impl Pacer {
    /// A pacer at `speed` × real time whose first sample is due `first_delay` after the start.
    pub fn new(speed: f64, first_delay: Duration) -> Pacer {
        Pacer {
            speed,
            previous: None,
            due: first_delay,
        }
    }

    /// The offset from the start at which the sample recorded at `time` is due. Call in sample order.
    pub fn due(&mut self, time: NaiveDateTime) -> Duration {
        if let Some(previous) = self.previous {
            // A negative gap (clock set back) is no gap: push at once rather than wait or panic.
            let gap = (time - previous).to_std().unwrap_or(Duration::ZERO);
            self.due = self.due.saturating_add(scaled(gap, self.speed));
        }
        self.previous = Some(time);
        self.due
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(text: &str) -> NaiveDateTime {
        NaiveDateTime::parse_from_str(text, "%Y-%m-%d %H:%M:%S").expect("test literal")
    }

    #[test]
    fn durations_with_units() {
        assert_eq!(parse_duration("600s"), Ok(Duration::from_secs(600)));
        assert_eq!(parse_duration("90m"), Ok(Duration::from_secs(5_400)));
        assert_eq!(parse_duration("36h"), Ok(Duration::from_secs(129_600)));
        assert_eq!(parse_duration("2d"), Ok(Duration::from_secs(172_800)));
        assert_eq!(parse_duration("250ms"), Ok(Duration::from_millis(250)));
        assert_eq!(parse_duration("0.5"), Ok(Duration::from_millis(500)));
        assert_eq!(parse_duration(" 1.5h "), Ok(Duration::from_secs(5_400)));
    }

    #[test]
    fn bad_durations_are_refused() {
        assert!(matches!(
            parse_duration("soon"),
            Err(DurationError::Syntax(_))
        ));
        assert!(matches!(parse_duration(""), Err(DurationError::Syntax(_))));
        assert!(matches!(
            parse_duration("3w"),
            Err(DurationError::Unit { .. })
        ));
        assert!(matches!(
            parse_duration("-1s"),
            Err(DurationError::Range(_))
        ));
        assert!(matches!(
            parse_duration("NaNs"),
            Err(DurationError::Range(_)) | Err(DurationError::Syntax(_))
        ));
        assert!(matches!(
            parse_duration("1e300d"),
            Err(DurationError::Range(_))
        ));
    }

    #[test]
    fn recorded_gaps_are_divided_by_the_speed() {
        let mut pacer = Pacer::new(600.0, Duration::ZERO);
        assert_eq!(pacer.due(at("2016-07-25 00:00:00")), Duration::ZERO);
        assert_eq!(pacer.due(at("2016-07-25 00:10:00")), Duration::from_secs(1));
        assert_eq!(pacer.due(at("2016-07-25 00:20:00")), Duration::from_secs(2));
        // A one-hour hole in the log is six seconds at 600×.
        assert_eq!(pacer.due(at("2016-07-25 01:20:00")), Duration::from_secs(8));
    }

    #[test]
    fn first_delay_and_real_time() {
        let mut pacer = Pacer::new(1.0, Duration::from_secs(600));
        assert_eq!(
            pacer.due(at("2016-07-25 00:00:00")),
            Duration::from_secs(600)
        );
        assert_eq!(
            pacer.due(at("2016-07-25 00:10:00")),
            Duration::from_secs(1_200)
        );
    }

    #[test]
    fn a_clock_going_back_is_a_zero_gap() {
        let mut pacer = Pacer::new(2.0, Duration::ZERO);
        pacer.due(at("2016-07-25 12:00:00"));
        assert_eq!(pacer.due(at("2016-07-25 11:00:00")), Duration::ZERO);
        assert_eq!(
            pacer.due(at("2016-07-25 11:00:20")),
            Duration::from_secs(10)
        );
    }

    proptest::proptest! {
        #[test]
        fn arbitrary_duration_text_never_panics(text in "\\PC{0,16}") {
            let _ = parse_duration(&text);
        }

        #[test]
        fn offsets_never_decrease(gaps in proptest::collection::vec(-1_000i64..100_000, 1..50), speed in 0.01f64..1e6) {
            let mut pacer = Pacer::new(speed, Duration::ZERO);
            let mut time = at("2016-07-25 00:00:00");
            let mut last = pacer.due(time);
            for gap in gaps {
                time += chrono::TimeDelta::seconds(gap);
                let due = pacer.due(time);
                proptest::prop_assert!(due >= last);
                last = due;
            }
        }
    }
}
