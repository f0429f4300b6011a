//! When each reading of a replayed record is due: the record's timestamps divided by the speed
//! factor, laps joined end to end when looping. Pure.

use std::time::Duration;

use transhumus_weather_protocol::WindReading;

/// Why a replay cannot be paced.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PacingError {
    /// The speed factor must be a finite number > 0.
    #[error("--speed must be a finite number > 0, got {0}")]
    Speed(f64),
    /// No reading to replay.
    #[error("the record holds no reading")]
    Empty,
}

/// One reading and when it is due.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Due {
    /// Wall time after the start of the replay.
    pub after: Duration,
    /// The reading, its `at_s` on a continuous record time (seconds since the first reading of the
    /// first lap), so the acceleration across a lap boundary is measured on a real interval.
    pub reading: WindReading,
}

/// The schedule of a replay (an iterator of [`Due`], endless when looping).
#[derive(Debug, Clone)]
pub struct Schedule {
    readings: Vec<WindReading>,
    speed: f64,
    looping: bool,
    lap_s: f64,
    index: u64,
}

impl Schedule {
    /// Paces `readings` (increasing times, as `parse_replay` returns them) at `speed` times their
    /// own pace. A lap lasts the record plus one mean interval (1 s for a single reading), so the
    /// first reading comes back as long after the last as readings usually follow each other.
    pub fn new(
        readings: Vec<WindReading>,
        speed: f64,
        looping: bool,
    ) -> Result<Schedule, PacingError> {
        if !(speed.is_finite() && speed > 0.0) {
            return Err(PacingError::Speed(speed));
        }
        let (Some(first), Some(last)) = (readings.first(), readings.last()) else {
            return Err(PacingError::Empty);
        };
        let span = last.at_s - first.at_s;
        let gap = if readings.len() > 1 {
            span / (readings.len() - 1) as f64
        } else {
            1.0
        };
        Ok(Schedule {
            lap_s: span + gap,
            readings,
            speed,
            looping,
            index: 0,
        })
    }

    /// Record seconds of one lap (record span plus one mean interval).
    pub fn lap_s(&self) -> f64 {
        self.lap_s
    }
}

impl Iterator for Schedule {
    type Item = Due;

    fn next(&mut self) -> Option<Due> {
        let n = self.readings.len() as u64;
        if !self.looping && self.index >= n {
            return None;
        }
        let lap = self.index / n;
        let reading = self.readings[(self.index % n) as usize];
        self.index += 1;
        let at_s = lap as f64 * self.lap_s + (reading.at_s - self.readings[0].at_s);
        let after = Duration::try_from_secs_f64(at_s / self.speed).unwrap_or(Duration::MAX);
        Some(Due {
            after,
            reading: WindReading { at_s, ..reading },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record() -> Vec<WindReading> {
        [(5.0, 1.0), (6.0, 2.0), (8.0, 4.0)]
            .into_iter()
            .map(|(at_s, speed)| WindReading {
                at_s,
                speed,
                direction: 90.0,
            })
            .collect()
    }

    #[test]
    fn timestamps_are_divided_by_the_speed_factor() {
        let due: Vec<Due> = Schedule::new(record(), 2.0, false)
            .expect("valid")
            .collect();
        let after: Vec<f64> = due.iter().map(|d| d.after.as_secs_f64()).collect();
        assert_eq!(after, vec![0.0, 0.5, 1.5]);
        let at: Vec<f64> = due.iter().map(|d| d.reading.at_s).collect();
        assert_eq!(
            at,
            vec![0.0, 1.0, 3.0],
            "record time from the first reading"
        );
        assert_eq!(due[2].reading.speed, 4.0);
    }

    #[test]
    fn looping_joins_laps_one_mean_interval_apart() {
        let schedule = Schedule::new(record(), 1.0, true).expect("valid");
        assert_eq!(schedule.lap_s(), 4.5, "span 3 s + mean interval 1.5 s");
        let due: Vec<Due> = schedule.take(7).collect();
        let at: Vec<f64> = due.iter().map(|d| d.reading.at_s).collect();
        assert_eq!(at, vec![0.0, 1.0, 3.0, 4.5, 5.5, 7.5, 9.0]);
        assert_eq!(due[3].reading.speed, 1.0, "the first reading again");
        assert!(at.windows(2).all(|w| w[1] > w[0]), "strictly increasing");
        let single = Schedule::new(record()[..1].to_vec(), 4.0, true).expect("valid");
        let after: Vec<f64> = single.take(3).map(|d| d.after.as_secs_f64()).collect();
        assert_eq!(after, vec![0.0, 0.25, 0.5]);
    }

    #[test]
    fn bad_factors_and_empty_records_are_refused() {
        for speed in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                Schedule::new(record(), speed, false),
                Err(PacingError::Speed(_))
            ));
        }
        assert_eq!(
            Schedule::new(Vec::new(), 1.0, false).err(),
            Some(PacingError::Empty)
        );
        // A tiny factor saturates instead of panicking.
        let slow: Vec<Due> = Schedule::new(record(), 1e-300, false)
            .expect("valid")
            .collect();
        assert_eq!(slow[1].after, Duration::MAX);
    }
}
