//! The pure core between a source and the bus: range checks, the acceleration between consecutive
//! readings, and the repetition of the latest reading for late joiners. Time is passed in.

use std::time::{Duration, Instant};

use transhumus_proto::room::{Wind, MAX_WIND_M_S};
use transhumus_proto::Timestamp;
use transhumus_weather_protocol::WindReading;

/// Readings closer than this (source time) share the previous acceleration rather than dividing by a
/// near-zero interval (serial lines read in one chunk carry the same reception time).
pub const MIN_INTERVAL_S: f64 = 0.01;

/// Why a reading is not pushed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    /// Speed NaN, infinite or outside [0, 75] m/s.
    #[error("speed {0} m/s is outside [0, {MAX_WIND_M_S}]")]
    Speed(f64),
    /// Direction NaN, infinite or outside [0, 360] degrees.
    #[error("direction {0}° is outside [0, 360]")]
    Direction(f64),
    /// The source time is not a finite number.
    #[error("reading time {0} s is not a finite number")]
    Time(f64),
}

/// Checks a reading against the ranges of the wire contract (`room.wind`); NaN is refused.
pub fn check(reading: &WindReading) -> Result<(), Refusal> {
    if !(0.0..=MAX_WIND_M_S).contains(&reading.speed) {
        return Err(Refusal::Speed(reading.speed));
    }
    if !(0.0..=360.0).contains(&reading.direction) {
        return Err(Refusal::Direction(reading.direction));
    }
    if !reading.at_s.is_finite() {
        return Err(Refusal::Time(reading.at_s));
    }
    Ok(())
}

/// Change of speed per second between consecutive readings (source time).
#[derive(Debug, Clone, Default)]
pub struct Acceleration {
    /// The reading the next interval is measured from: (time s, speed m/s).
    reference: Option<(f64, f64)>,
    last: f64,
}

impl Acceleration {
    /// No reading seen yet.
    pub fn new() -> Acceleration {
        Acceleration::default()
    }

    /// The acceleration of a reading at `at_s` with `speed`, m/s²: 0 for the first reading;
    /// `(speed − previous speed) / (at_s − previous at_s)` otherwise. A reading less than
    /// [`MIN_INTERVAL_S`] after the reference (or before it) gets the previous acceleration and
    /// leaves the reference where it was, so the result is always finite.
    pub fn update(&mut self, at_s: f64, speed: f64) -> f64 {
        match self.reference {
            None => {
                self.reference = Some((at_s, speed));
                self.last = 0.0;
            }
            Some((then, before)) => {
                let dt = at_s - then;
                if dt >= MIN_INTERVAL_S {
                    self.last = (speed - before) / dt;
                    self.reference = Some((at_s, speed));
                }
            }
        }
        self.last
    }
}

/// What has been pushed: the latest reading and when, for the periodic repetition.
#[derive(Debug, Clone)]
pub struct Feed {
    acceleration: Acceleration,
    latest: Option<Wind>,
    last_push: Option<Instant>,
    repeat: Duration,
}

impl Feed {
    /// A feed repeating its latest reading when nothing was pushed for `repeat`.
    pub fn new(repeat: Duration) -> Feed {
        Feed {
            acceleration: Acceleration::new(),
            latest: None,
            last_push: None,
            repeat,
        }
    }

    /// Takes a new reading stamped `at` (the sender's wall clock) and pushed at `now`: the room field
    /// to push, or why not (a refused reading changes nothing, not even the acceleration).
    pub fn reading(
        &mut self,
        reading: &WindReading,
        at: Timestamp,
        now: Instant,
    ) -> Result<Wind, Refusal> {
        check(reading)?;
        let acceleration_m_s2 = self.acceleration.update(reading.at_s, reading.speed);
        let wind = Wind {
            speed_m_s: reading.speed,
            direction_deg: reading.direction,
            acceleration_m_s2,
            at,
        };
        self.latest = Some(wind);
        self.last_push = Some(now);
        Ok(wind)
    }

    /// The latest reading again (same `at`, so receivers still judge its freshness) when nothing was
    /// pushed for the repeat period; `None` otherwise or before the first reading.
    pub fn repeat_due(&mut self, now: Instant) -> Option<Wind> {
        let due = self.next_repeat()?;
        if now < due {
            return None;
        }
        self.last_push = Some(now);
        self.latest
    }

    /// When the next repetition is due (`None` before the first reading).
    pub fn next_repeat(&self) -> Option<Instant> {
        self.latest?;
        self.last_push.map(|t| t + self.repeat)
    }

    /// The latest reading pushed.
    pub fn latest(&self) -> Option<Wind> {
        self.latest
    }
}

/// The room patch carrying `wind`.
pub fn room_patch(wind: &Wind) -> transhumus_proto::Patch {
    transhumus_proto::Patch::new().with_json("wind", serde_json::to_value(wind).unwrap_or_default())
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::room::RoomState;

    fn reading(at_s: f64, speed: f64, direction: f64) -> WindReading {
        WindReading {
            at_s,
            speed,
            direction,
        }
    }

    #[test]
    fn acceleration_is_the_change_of_speed_over_the_interval() {
        let mut a = Acceleration::new();
        assert_eq!(a.update(10.0, 3.0), 0.0, "first reading");
        assert_eq!(a.update(12.0, 4.0), 0.5);
        assert_eq!(a.update(12.5, 3.0), -2.0);
        // Same reception time (one serial chunk): previous value, reference kept.
        assert_eq!(a.update(12.5, 9.0), -2.0);
        assert_eq!(
            a.update(13.5, 4.0),
            1.0,
            "measured from the reference (12.5 s, 3 m/s)"
        );
        // Time going backwards never gives an infinite or negative-interval value.
        assert_eq!(a.update(1.0, 70.0), 1.0);
        assert!(a.update(13.5 + MIN_INTERVAL_S, 75.0).is_finite());
    }

    #[test]
    fn ranges_are_those_of_the_wire_contract() {
        for ok in [
            reading(0.0, 0.0, 0.0),
            reading(1.0, 75.0, 360.0),
            reading(2.0, 3.4, 271.0),
        ] {
            assert_eq!(check(&ok), Ok(()));
        }
        assert_eq!(check(&reading(0.0, -0.1, 0.0)), Err(Refusal::Speed(-0.1)));
        assert_eq!(check(&reading(0.0, 75.5, 0.0)), Err(Refusal::Speed(75.5)));
        assert_eq!(
            check(&reading(0.0, 1.0, 360.5)),
            Err(Refusal::Direction(360.5))
        );
        assert_eq!(
            check(&reading(0.0, 1.0, -1.0)),
            Err(Refusal::Direction(-1.0))
        );
        assert!(matches!(
            check(&reading(0.0, f64::NAN, 1.0)),
            Err(Refusal::Speed(_))
        ));
        assert!(matches!(
            check(&reading(0.0, 1.0, f64::NAN)),
            Err(Refusal::Direction(_))
        ));
        assert!(matches!(
            check(&reading(f64::NAN, 1.0, 1.0)),
            Err(Refusal::Time(_))
        ));
        let message = Refusal::Speed(99.0).to_string();
        assert!(
            message.contains("99") && message.contains("75"),
            "{message}"
        );
    }

    #[test]
    fn refused_readings_are_not_pushed_and_do_not_move_the_acceleration() {
        let t0 = Instant::now();
        let at = Timestamp::parse("2014-06-01 10:00:00").expect("timestamp");
        let mut feed = Feed::new(Duration::from_secs(1));
        assert!(
            feed.repeat_due(t0 + Duration::from_secs(5)).is_none(),
            "nothing yet"
        );
        let first = feed
            .reading(&reading(0.0, 2.0, 90.0), at, t0)
            .expect("valid");
        assert_eq!(first.acceleration_m_s2, 0.0);
        assert!(feed.reading(&reading(1.0, 80.0, 90.0), at, t0).is_err());
        assert!(feed.reading(&reading(1.0, f64::NAN, 90.0), at, t0).is_err());
        assert_eq!(feed.latest(), Some(first));
        let second = feed
            .reading(&reading(2.0, 3.0, 91.0), at, t0)
            .expect("valid");
        assert_eq!(second.acceleration_m_s2, 0.5, "(3 - 2) / (2 - 0)");
        // The trajectory accepts what the feed makes.
        let mut room = RoomState::default();
        room.apply(&room_patch(&second).0)
            .expect("accepted by the room");
        assert_eq!(room.wind, Some(second));
    }

    #[test]
    fn the_latest_reading_is_repeated_when_the_source_is_slower() {
        let t0 = Instant::now();
        let second = Duration::from_secs(1);
        let at = Timestamp::parse("2014-06-01 10:00:00").expect("timestamp");
        let mut feed = Feed::new(second);
        let wind = feed
            .reading(&reading(0.0, 2.0, 90.0), at, t0)
            .expect("valid");
        assert_eq!(feed.next_repeat(), Some(t0 + second));
        assert_eq!(feed.repeat_due(t0 + second / 2), None);
        assert_eq!(
            feed.repeat_due(t0 + second),
            Some(wind),
            "same reading, same `at`"
        );
        assert_eq!(
            feed.repeat_due(t0 + second * 3 / 2),
            None,
            "repeat restarts the period"
        );
        assert_eq!(feed.repeat_due(t0 + second * 2), Some(wind));
        let later = Timestamp::parse("2014-06-01 10:00:03").expect("timestamp");
        feed.reading(&reading(3.0, 2.0, 90.0), later, t0 + second * 3)
            .expect("valid");
        assert_eq!(
            feed.repeat_due(t0 + second * 7 / 2),
            None,
            "a fresh reading resets it"
        );
    }
}
