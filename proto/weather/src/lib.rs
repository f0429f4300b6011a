//! transhumus-weather-protocol: the wind, *offroad*'s only source of variety, as data — samples, the
//! weather station's line formats and the sources (replay, seeded gusts) that produce readings. Used
//! by the offroad planner (it reads [`WindSample`]s), the `wind` input service and the
//! `weather-station-emulator`. Pure: no clock, no IO.
//!
//! Two line formats:
//! - replay files, one reading per line: `timestamp;speed_m_s;direction_deg` (seconds since the
//!   start of the record, increasing; m/s ≥ 0; degrees in [0, 360), the direction the wind comes
//!   from, clockwise from north); blank lines and lines starting with `#` are ignored;
//! - the weather station's serial line (vane + anemometer read by a microcontroller, 9600 8N1):
//!   `W <speed_m_s> <direction_deg>\n`, e.g. `W 3.4 271`; a trailing `\r` is accepted; the time is
//!   the reception time, given by the caller.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// What the planner reads from the wind at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WindSample {
    /// m/s, ≥ 0.
    pub speed: f64,
    /// Degrees in [0, 360): where the wind comes from, clockwise from north.
    pub direction: f64,
    /// m/s², the rate of change of `speed` over the last reading interval.
    pub acceleration: f64,
}

/// One reading of the anemometer and the vane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindReading {
    /// Seconds since the start of the record (replay) or since the service started (serial).
    pub at_s: f64,
    /// m/s, ≥ 0.
    pub speed: f64,
    /// Degrees in [0, 360).
    pub direction: f64,
}

/// Why a wind line could not be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WindLineError {
    /// Not the expected number of fields.
    #[error("wind line {line}: expected {expected} fields, got {got}")]
    FieldCount {
        /// 1-based line number (0 for the serial line).
        line: usize,
        /// Fields the format has.
        expected: usize,
        /// Fields found.
        got: usize,
    },
    /// A field is not a finite number.
    #[error("wind line {line}: {field} {text:?} is not a finite number")]
    NotANumber {
        /// 1-based line number (0 for the serial line).
        line: usize,
        /// Which field.
        field: &'static str,
        /// What was there (truncated to 32 characters).
        text: String,
    },
    /// A number out of its range.
    #[error("wind line {line}: {field} {value} is out of range")]
    OutOfRange {
        /// 1-based line number (0 for the serial line).
        line: usize,
        /// Which field.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// The serial line does not start with `W `.
    #[error("wind line {line}: expected a line starting with \"W \"")]
    BadTag {
        /// 1-based line number (0 for the serial line).
        line: usize,
    },
    /// Timestamps must increase.
    #[error("wind line {line}: timestamp {at_s} does not follow {previous_s}")]
    NotIncreasing {
        /// 1-based line number.
        line: usize,
        /// This line's timestamp.
        at_s: f64,
        /// The previous one.
        previous_s: f64,
    },
    /// The serial line grew past [`MAX_SERIAL_LINE`] bytes without a newline.
    #[error("wind serial line longer than {MAX_SERIAL_LINE} bytes")]
    TooLong,
    /// A replay with no reading at all.
    #[error("wind replay holds no reading")]
    Empty,
}

/// Fastest wind accepted, m/s (above, the anemometer is broken or the museum has other problems).
pub const MAX_WIND_SPEED_M_S: f64 = 75.0;

/// Longest serial line accepted, bytes.
pub const MAX_SERIAL_LINE: usize = 64;

fn number(line: usize, field: &'static str, text: &str) -> Result<f64, WindLineError> {
    match text.trim().parse::<f64>() {
        Ok(value) if value.is_finite() => Ok(value),
        _ => Err(WindLineError::NotANumber {
            line,
            field,
            text: text.chars().take(32).collect(),
        }),
    }
}

fn speed_and_direction(
    line: usize,
    speed: &str,
    direction: &str,
) -> Result<(f64, f64), WindLineError> {
    let speed_value = number(line, "speed", speed)?;
    if !(0.0..=MAX_WIND_SPEED_M_S).contains(&speed_value) {
        return Err(WindLineError::OutOfRange {
            line,
            field: "speed",
            value: speed_value,
        });
    }
    let direction_value = number(line, "direction", direction)?;
    if !(0.0..=360.0).contains(&direction_value) {
        return Err(WindLineError::OutOfRange {
            line,
            field: "direction",
            value: direction_value,
        });
    }
    Ok((speed_value, direction_value % 360.0))
}

/// Parses one replay line `timestamp;speed_m_s;direction_deg` (`line` numbers the errors).
pub fn parse_replay_line(line: usize, text: &str) -> Result<WindReading, WindLineError> {
    let fields: Vec<&str> = text.trim().split(';').collect();
    if fields.len() != 3 {
        return Err(WindLineError::FieldCount {
            line,
            expected: 3,
            got: fields.len(),
        });
    }
    let at_s = number(line, "timestamp", fields[0])?;
    if at_s < 0.0 {
        return Err(WindLineError::OutOfRange {
            line,
            field: "timestamp",
            value: at_s,
        });
    }
    let (speed, direction) = speed_and_direction(line, fields[1], fields[2])?;
    Ok(WindReading {
        at_s,
        speed,
        direction,
    })
}

/// Parses a whole replay file (comments and blank lines skipped, timestamps increasing).
pub fn parse_replay(text: &str) -> Result<Vec<WindReading>, WindLineError> {
    let mut readings: Vec<WindReading> = Vec::new();
    for (index, raw) in text.lines().enumerate() {
        let trimmed = raw.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let reading = parse_replay_line(index + 1, trimmed)?;
        if let Some(previous) = readings.last() {
            if reading.at_s <= previous.at_s {
                return Err(WindLineError::NotIncreasing {
                    line: index + 1,
                    at_s: reading.at_s,
                    previous_s: previous.at_s,
                });
            }
        }
        readings.push(reading);
    }
    if readings.is_empty() {
        return Err(WindLineError::Empty);
    }
    Ok(readings)
}

/// The station's serial line for one reading: `W <speed_m_s> <direction_deg>\r\n` (2 and 1
/// decimals), what [`parse_serial_line`] and [`SerialWindParser`] read back.
pub fn station_line(speed: f64, direction: f64) -> String {
    format!("W {speed:.2} {direction:.1}\r\n")
}

/// Writes readings in the replay format (what [`parse_replay`] reads back).
pub fn format_replay(readings: &[WindReading]) -> String {
    let mut text = String::from("# timestamp;speed_m_s;direction_deg\n");
    for reading in readings {
        text.push_str(&format!(
            "{};{};{}\n",
            reading.at_s, reading.speed, reading.direction
        ));
    }
    text
}

/// Parses one serial line `W <speed_m_s> <direction_deg>` (without its newline) received at `at_s`.
pub fn parse_serial_line(text: &str, at_s: f64) -> Result<WindReading, WindLineError> {
    let text = text.strip_suffix('\r').unwrap_or(text);
    let Some(rest) = text.strip_prefix("W ") else {
        return Err(WindLineError::BadTag { line: 0 });
    };
    let fields: Vec<&str> = rest.split_whitespace().collect();
    if fields.len() != 2 {
        return Err(WindLineError::FieldCount {
            line: 0,
            expected: 2,
            got: fields.len(),
        });
    }
    let (speed, direction) = speed_and_direction(0, fields[0], fields[1])?;
    Ok(WindReading {
        at_s,
        speed,
        direction,
    })
}

/// Incremental parser of the weather station's byte stream: bytes in, readings out.
#[derive(Debug, Default)]
pub struct SerialWindParser {
    pending: Vec<u8>,
    discarding: bool,
}

impl SerialWindParser {
    /// A parser at the start of a line.
    pub fn new() -> SerialWindParser {
        SerialWindParser::default()
    }

    /// Feeds bytes received at `at_s`; returns one result per completed line. An overlong line is
    /// reported once and skipped up to its newline; invalid UTF-8 is reported as a bad line.
    pub fn push(&mut self, bytes: &[u8], at_s: f64) -> Vec<Result<WindReading, WindLineError>> {
        let mut out = Vec::new();
        for &byte in bytes {
            if byte == b'\n' {
                if self.discarding {
                    self.discarding = false;
                } else {
                    let line = std::mem::take(&mut self.pending);
                    match std::str::from_utf8(&line) {
                        Ok(text) if text.trim().is_empty() => {}
                        Ok(text) => out.push(parse_serial_line(text, at_s)),
                        Err(_) => out.push(Err(WindLineError::BadTag { line: 0 })),
                    }
                }
                self.pending.clear();
                continue;
            }
            if self.discarding {
                continue;
            }
            if self.pending.len() >= MAX_SERIAL_LINE {
                self.pending.clear();
                self.discarding = true;
                out.push(Err(WindLineError::TooLong));
                continue;
            }
            self.pending.push(byte);
        }
        out
    }
}

/// Something that tells the wind at a (non-decreasing) virtual time.
pub trait WindSource {
    /// The wind at `at_s` seconds; calls must come with non-decreasing times.
    fn sample_at(&mut self, at_s: f64) -> WindSample;
}

/// Replays recorded readings, holding each one until the next (and the last one forever).
#[derive(Debug, Clone)]
pub struct WindReplay {
    readings: Vec<WindReading>,
    next: usize,
}

impl WindReplay {
    /// Replays `readings` (non-empty, increasing times, as [`parse_replay`] returns them).
    pub fn new(readings: Vec<WindReading>) -> Result<WindReplay, WindLineError> {
        if readings.is_empty() {
            return Err(WindLineError::Empty);
        }
        Ok(WindReplay { readings, next: 0 })
    }
}

impl WindSource for WindReplay {
    fn sample_at(&mut self, at_s: f64) -> WindSample {
        while self.next + 1 < self.readings.len() && self.readings[self.next + 1].at_s <= at_s {
            self.next += 1;
        }
        let current = self.readings[self.next];
        let acceleration = match self.next.checked_sub(1).map(|i| self.readings[i]) {
            Some(previous) => (current.speed - previous.speed) / (current.at_s - previous.at_s),
            None => 0.0,
        };
        WindSample {
            speed: current.speed,
            direction: current.direction,
            acceleration,
        }
    }
}

/// A synthetic gusty wind, deterministic given its seed: a mean wind drifting slowly, gusts that
/// rise and decay, a vane that wanders. The seeded generator makes the *input*; the planner's
/// behaviour is still a pure function of the wind it is given.
#[derive(Debug, Clone)]
pub struct GustyWind {
    rng: ChaCha8Rng,
    /// Seconds between internal updates.
    step_s: f64,
    at_s: f64,
    mean_speed: f64,
    gust: f64,
    direction: f64,
    previous_speed: f64,
    speed: f64,
}

impl GustyWind {
    /// Mean wind around `mean_speed` m/s, updated once a second.
    pub fn new(seed: u64, mean_speed: f64) -> GustyWind {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let direction = rng.gen_range(0.0..360.0);
        let mean_speed = mean_speed.max(0.0);
        GustyWind {
            rng,
            step_s: 1.0,
            at_s: 0.0,
            mean_speed,
            gust: 0.0,
            direction,
            previous_speed: mean_speed,
            speed: mean_speed,
        }
    }

    fn advance(&mut self) {
        let target = self.mean_speed;
        // Slow drift of the mean (minutes), gusts of a few seconds, a vane that wanders.
        self.mean_speed = (self.mean_speed + self.rng.gen_range(-0.05..0.05)).clamp(0.5, 15.0);
        if self.rng.gen_bool(1.0 / 40.0) {
            self.gust += self.rng.gen_range(1.0..(2.0 + target));
        }
        self.gust *= 0.85;
        self.direction = (self.direction + self.rng.gen_range(-4.0..4.0)).rem_euclid(360.0);
        self.previous_speed = self.speed;
        self.speed = (self.mean_speed + self.gust + self.rng.gen_range(-0.3..0.3))
            .clamp(0.0, MAX_WIND_SPEED_M_S);
        self.at_s += self.step_s;
    }

    /// Readings once per internal step up to `until_s` (to write a replay file).
    pub fn record(mut self, until_s: f64) -> Vec<WindReading> {
        let mut readings = Vec::new();
        while self.at_s <= until_s {
            readings.push(WindReading {
                at_s: self.at_s,
                speed: self.speed,
                direction: self.direction,
            });
            self.advance();
        }
        readings
    }
}

impl WindSource for GustyWind {
    fn sample_at(&mut self, at_s: f64) -> WindSample {
        while self.at_s + self.step_s <= at_s {
            self.advance();
        }
        WindSample {
            speed: self.speed,
            direction: self.direction,
            acceleration: (self.speed - self.previous_speed) / self.step_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn replay_lines_parse_and_round_trip() {
        let text = "# a record\n0;2.5;270\n\n1.5;3;10.5\n";
        let readings = parse_replay(text).expect("valid");
        assert_eq!(readings.len(), 2);
        assert_eq!(readings[1].at_s, 1.5);
        assert_eq!(readings[1].direction, 10.5);
        assert_eq!(parse_replay(&format_replay(&readings)), Ok(readings));
    }

    #[test]
    fn malformed_replay_lines_are_refused_with_their_line_number() {
        assert!(matches!(
            parse_replay("0;1\n"),
            Err(WindLineError::FieldCount { line: 1, .. })
        ));
        assert!(matches!(
            parse_replay("0;1;2\nx;1;2\n"),
            Err(WindLineError::NotANumber {
                line: 2,
                field: "timestamp",
                ..
            })
        ));
        assert!(matches!(
            parse_replay("0;-1;2\n"),
            Err(WindLineError::OutOfRange { field: "speed", .. })
        ));
        assert!(matches!(
            parse_replay("0;1;400\n"),
            Err(WindLineError::OutOfRange {
                field: "direction",
                ..
            })
        ));
        assert!(matches!(
            parse_replay("0;1;NaN\n"),
            Err(WindLineError::NotANumber { .. })
        ));
        assert!(matches!(
            parse_replay("5;1;2\n5;1;2\n"),
            Err(WindLineError::NotIncreasing { line: 2, .. })
        ));
        assert_eq!(parse_replay("# nothing\n"), Err(WindLineError::Empty));
    }

    #[test]
    fn serial_lines_parse_in_pieces_and_bad_ones_are_reported() {
        let mut parser = SerialWindParser::new();
        assert!(parser.push(b"W 3.", 1.0).is_empty());
        let out = parser.push(b"4 271\r\nX 1 2\nW 1\n\nW 1 2 3\n", 2.0);
        assert_eq!(out.len(), 4);
        assert_eq!(
            out[0],
            Ok(WindReading {
                at_s: 2.0,
                speed: 3.4,
                direction: 271.0
            })
        );
        assert_eq!(out[1], Err(WindLineError::BadTag { line: 0 }));
        assert!(matches!(
            out[2],
            Err(WindLineError::FieldCount { got: 1, .. })
        ));
        assert!(matches!(
            out[3],
            Err(WindLineError::FieldCount { got: 3, .. })
        ));
        let long = vec![b'9'; 200];
        let out = parser.push(&long, 3.0);
        assert_eq!(out, vec![Err(WindLineError::TooLong)]);
        let out = parser.push(b"\nW 0 0\n", 4.0);
        assert_eq!(out.len(), 1);
        assert!(out[0].is_ok(), "the line after an overlong one is read");
    }

    #[test]
    fn replay_holds_readings_and_derives_acceleration() {
        let mut replay =
            WindReplay::new(parse_replay("0;2;90\n10;4;180\n").expect("valid")).expect("non-empty");
        assert_eq!(replay.sample_at(5.0).speed, 2.0);
        let later = replay.sample_at(12.0);
        assert_eq!((later.speed, later.direction), (4.0, 180.0));
        assert!((later.acceleration - 0.2).abs() < 1e-12);
        assert_eq!(replay.sample_at(1e6).speed, 4.0);
    }

    #[test]
    fn gusty_wind_is_deterministic_and_matches_its_record() {
        let record = GustyWind::new(7, 4.0).record(600.0);
        let mut again = GustyWind::new(7, 4.0);
        for reading in &record {
            let sample = again.sample_at(reading.at_s);
            assert_eq!(sample.speed, reading.speed);
            assert_eq!(sample.direction, reading.direction);
        }
        let max = record.iter().map(|r| r.speed).fold(0.0, f64::max);
        assert!(max > 5.0, "gusts happen: {max}");
    }

    proptest! {
        #[test]
        fn replay_parser_never_panics(text in "\\PC{0,200}") {
            let _ = parse_replay(&text);
        }

        #[test]
        fn replay_parser_never_panics_on_near_misses(
            fields in proptest::collection::vec("[-0-9.eEnaNiIf;]{0,8}", 0..5)
        ) {
            let _ = parse_replay(&fields.join(";"));
        }

        #[test]
        fn serial_parser_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
            let mut parser = SerialWindParser::new();
            for chunk in bytes.chunks(7) {
                for reading in parser.push(chunk, 0.0).into_iter().flatten() {
                    prop_assert!(reading.speed >= 0.0 && reading.direction < 360.0);
                }
            }
        }

        #[test]
        fn serial_lines_round_trip(speed in 0.0f64..75.0, direction in 0.0f64..360.0) {
            let line = format!("W {speed} {direction}");
            let reading = parse_serial_line(&line, 1.0).expect("valid");
            prop_assert_eq!(reading.speed, speed);
            prop_assert_eq!(reading.direction, direction);
        }
    }
}
