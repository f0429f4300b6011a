//! The loop shared by every source: read, check, derive the acceleration, push, repeat.
//!
//! Skipped lines, refused readings and refused pushes are logged through a [`RefusalLog`]: one line
//! per kind per minute, with the count.

use std::time::{Duration, Instant};

use transhumus_bus::{RefusalLog, Shutdown};
use transhumus_proto::room::Wind;
use transhumus_proto::Timestamp;
use transhumus_weather_protocol::WindLineError;

use crate::feed::Feed;
use crate::source::{Event, Source};

/// Longest wait for a source before the loop looks at the stop flag again.
const MAX_WAIT: Duration = Duration::from_secs(1);

/// What the loop did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// New readings pushed.
    pub pushed: u64,
    /// Repetitions of the latest reading.
    pub repeated: u64,
    /// Readings refused for their range (never pushed).
    pub refused: u64,
    /// Serial lines that were not readings (garbage, wrong field count, overlong).
    pub bad_lines: u64,
    /// Pushes the bus did not take (queue full).
    pub not_sent: u64,
}

/// A parser error without the `wind line 0:` prefix the offroad parser gives serial lines (which
/// have no line number).
fn serial_message(e: &WindLineError) -> String {
    let text = e.to_string();
    match text.strip_prefix("wind line 0: ") {
        Some(rest) => format!("serial line: {rest}"),
        None => text,
    }
}

/// Runs `source` until it ends or a stop is requested, handing every room field to `push`
/// (`repeat` is true for a repetition). `push` returns an error message when the bus refused it.
pub fn run(
    source: &mut dyn Source,
    feed: &mut Feed,
    shutdown: &Shutdown,
    mut push: impl FnMut(&Wind, bool) -> Result<(), String>,
) -> Counters {
    let mut counters = Counters::default();
    let mut warnings = RefusalLog::default();
    let mut send = |wind: &Wind,
                    repeat: bool,
                    counters: &mut Counters,
                    warnings: &mut RefusalLog| match push(wind, repeat) {
        Ok(()) if repeat => counters.repeated += 1,
        Ok(()) => counters.pushed += 1,
        Err(e) => {
            counters.not_sent += 1;
            warnings.refuse("wind not pushed", e);
        }
    };
    while !shutdown.requested() {
        let now = Instant::now();
        let deadline = feed
            .next_repeat()
            .map_or(now + MAX_WAIT, |t| t.min(now + MAX_WAIT));
        match source.next(deadline, shutdown) {
            Event::End => break,
            Event::Idle => {}
            Event::Readings(readings) => {
                for reading in readings {
                    let refused = match reading {
                        Ok(reading) => {
                            match feed.reading(&reading, Timestamp::now_local(), Instant::now()) {
                                Ok(wind) => {
                                    send(&wind, false, &mut counters, &mut warnings);
                                    continue;
                                }
                                Err(refusal) => refusal.to_string(),
                            }
                        }
                        Err(e @ WindLineError::OutOfRange { .. }) => serial_message(&e),
                        Err(e) => {
                            counters.bad_lines += 1;
                            warnings.refuse("weather station line skipped", serial_message(&e));
                            continue;
                        }
                    };
                    counters.refused += 1;
                    warnings.refuse("wind reading refused, not pushed", refused);
                }
            }
        }
        if let Some(wind) = feed.repeat_due(Instant::now()) {
            send(&wind, true, &mut counters, &mut warnings);
        }
        warnings.flush();
    }
    counters
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pacing::Schedule;
    use crate::source::Replay;
    use transhumus_weather_protocol::{parse_replay, WindReading};

    /// A source handing out fixed events, then ending.
    struct Script(Vec<Event>);

    impl Source for Script {
        fn next(&mut self, _deadline: Instant, _shutdown: &Shutdown) -> Event {
            if self.0.is_empty() {
                Event::End
            } else {
                self.0.remove(0)
            }
        }
    }

    fn reading(at_s: f64, speed: f64) -> Result<WindReading, WindLineError> {
        Ok(WindReading {
            at_s,
            speed,
            direction: 180.0,
        })
    }

    #[test]
    fn bad_lines_and_refusals_are_counted_and_never_pushed() {
        let mut source = Script(vec![
            Event::Readings(vec![
                reading(0.0, 2.0),
                Err(WindLineError::BadTag { line: 0 }),
            ]),
            Event::Idle,
            Event::Readings(vec![
                reading(1.0, 99.0),
                reading(1.5, f64::NAN),
                Err(WindLineError::OutOfRange {
                    line: 0,
                    field: "speed",
                    value: 80.0,
                }),
                Err(WindLineError::TooLong),
                reading(2.0, 3.0),
            ]),
        ]);
        let mut feed = Feed::new(Duration::from_secs(60));
        let mut pushed = Vec::new();
        let counters = run(
            &mut source,
            &mut feed,
            &Shutdown::manual(),
            |wind, repeat| {
                pushed.push((*wind, repeat));
                Ok(())
            },
        );
        assert_eq!(
            counters,
            Counters {
                pushed: 2,
                repeated: 0,
                refused: 3,
                bad_lines: 2,
                not_sent: 0
            }
        );
        let speeds: Vec<(f64, f64)> = pushed
            .iter()
            .map(|(w, _)| (w.speed_m_s, w.acceleration_m_s2))
            .collect();
        assert_eq!(speeds, vec![(2.0, 0.0), (3.0, 0.5)]);
    }

    #[test]
    fn a_fast_replay_pushes_the_record_in_order_and_repeats_while_waiting() {
        let readings = parse_replay("0;1;10\n1;2;20\n3;4;30\n").expect("valid");
        // 1 record second = 0.2 wall second; repeat after 300 ms: only the 2 s gap gets one.
        let mut source = Replay::new(Schedule::new(readings, 5.0, false).expect("valid"));
        let mut feed = Feed::new(Duration::from_millis(300));
        let mut pushed = Vec::new();
        let started = Instant::now();
        let counters = run(
            &mut source,
            &mut feed,
            &Shutdown::manual(),
            |wind, repeat| {
                pushed.push((*wind, repeat, started.elapsed()));
                Ok(())
            },
        );
        let elapsed = started.elapsed();
        assert!(
            elapsed >= Duration::from_millis(600) && elapsed < Duration::from_secs(3),
            "paced at 5x: {elapsed:?}"
        );
        let fresh: Vec<(f64, f64, f64)> = pushed
            .iter()
            .filter(|(_, repeat, _)| !repeat)
            .map(|(w, _, _)| (w.speed_m_s, w.direction_deg, w.acceleration_m_s2))
            .collect();
        assert_eq!(
            fresh,
            vec![(1.0, 10.0, 0.0), (2.0, 20.0, 1.0), (4.0, 30.0, 1.0)]
        );
        assert_eq!(counters.pushed, 3);
        assert_eq!(counters.repeated, 1, "{counters:?}");
        for (wind, repeat, _) in &pushed {
            if *repeat {
                assert_eq!(wind.speed_m_s, 2.0, "only the 1 s..3 s gap is long enough");
            }
        }
        let third = pushed
            .iter()
            .find(|(w, _, _)| w.speed_m_s == 4.0)
            .expect("third");
        assert!(
            third.2 >= Duration::from_millis(590),
            "due at 0.6 s, pushed at {:?}",
            third.2
        );
    }

    #[test]
    fn a_bus_refusal_is_counted() {
        let mut source = Script(vec![Event::Readings(vec![reading(0.0, 2.0)])]);
        let mut feed = Feed::new(Duration::from_secs(60));
        let counters = run(&mut source, &mut feed, &Shutdown::manual(), |_, _| {
            Err("queue full".to_owned())
        });
        assert_eq!((counters.pushed, counters.not_sent), (0, 1));
    }
}
