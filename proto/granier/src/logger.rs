//! The Granier logger line `dd-mm-yy;HH:MM:SS;v1;v2;v3` and the accepted probe range.
//!
//! The parser is pure and total: any input gives a [`Sample`], `None` (a blank line) or a typed
//! [`LineError`]; it never panics. NUL and EOT bytes (`\0`, `\x04`), which the logger's serial link
//! sprinkles into lines, are removed first, as the original reader did; CRLF endings are accepted.

use chrono::NaiveDateTime;
use transhumus_proto::wire::N_PROBES;

/// Date and time format of the logger (`25-07-16;00:10:00` once the `;` is replaced by a space).
pub const LOGGER_TIME_FORMAT: &str = "%d-%m-%y %H:%M:%S";

/// One reading of the three probes of a tree.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// When the logger took it, on the logger's clock (local time of the site, no zone).
    pub time: NaiveDateTime,
    /// The probe values (ΔT in °C for the shipped logs), within the configured [`ProbeRange`].
    pub values: [f64; N_PROBES],
}

/// Why a probe range given on the command line cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RangeError {
    /// A bound is NaN or infinite.
    #[error("probe range bounds must be finite numbers, got [{min}, {max}]")]
    NotFinite {
        /// Lower bound given.
        min: f64,
        /// Upper bound given.
        max: f64,
    },
    /// The lower bound is not below the upper bound.
    #[error("probe range minimum {min} must be below its maximum {max}")]
    Empty {
        /// Lower bound given.
        min: f64,
        /// Upper bound given.
        max: f64,
    },
}

/// The closed interval of values a probe may report; anything outside is refused, never pushed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeRange {
    min: f64,
    max: f64,
}

impl ProbeRange {
    /// A range `[min, max]` with finite bounds and `min < max`.
    pub fn new(min: f64, max: f64) -> Result<ProbeRange, RangeError> {
        if !min.is_finite() || !max.is_finite() {
            return Err(RangeError::NotFinite { min, max });
        }
        if min >= max {
            return Err(RangeError::Empty { min, max });
        }
        Ok(ProbeRange { min, max })
    }

    /// Lowest accepted value.
    pub fn min(&self) -> f64 {
        self.min
    }

    /// Highest accepted value.
    pub fn max(&self) -> f64 {
        self.max
    }

    /// Whether `value` lies in the closed range.
    pub fn contains(&self, value: f64) -> bool {
        (self.min..=self.max).contains(&value)
    }

    /// The middle of the range (the random walk's starting point, as in the original probe base).
    pub fn centre(&self) -> f64 {
        (self.min + self.max) / 2.0
    }
}

/// Why a logger line was refused. Probe indices are 1-based, as operators count them.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LineError {
    /// Not `date;time;v1;v2;v3`.
    #[error("expected 5 `;`-separated fields (date;time;v1;v2;v3), found {found}")]
    FieldCount {
        /// How many fields the line had.
        found: usize,
    },
    /// The date or time does not read as `dd-mm-yy HH:MM:SS`.
    #[error("bad date/time `{text}`, expected dd-mm-yy;HH:MM:SS")]
    BadTime {
        /// The date and time fields as found.
        text: String,
    },
    /// A probe field is not a number.
    #[error("probe {probe}: `{text}` is not a number")]
    BadNumber {
        /// Which probe (1-based).
        probe: usize,
        /// The field as found.
        text: String,
    },
    /// A probe field is NaN or infinite.
    #[error("probe {probe}: {value} is not a finite number")]
    NotFinite {
        /// Which probe (1-based).
        probe: usize,
        /// The value read.
        value: f64,
    },
    /// A probe value lies outside the configured range.
    #[error("probe {probe}: value {value} outside the accepted range [{min}, {max}]")]
    OutOfRange {
        /// Which probe (1-based).
        probe: usize,
        /// The value read.
        value: f64,
        /// Lowest accepted value.
        min: f64,
        /// Highest accepted value.
        max: f64,
    },
}

/// Parses one logger line. `Ok(None)` for a blank line (after stripping NUL/EOT and the line ending).
pub fn parse_line(line: &str, range: &ProbeRange) -> Result<Option<Sample>, LineError> {
    let cleaned: String = line
        .chars()
        .filter(|c| !matches!(c, '\0' | '\x04'))
        .collect();
    let cleaned = cleaned.trim();
    if cleaned.is_empty() {
        return Ok(None);
    }
    let fields: Vec<&str> = cleaned.split(';').map(str::trim).collect();
    let [date, time, probes @ ..] = fields.as_slice() else {
        return Err(LineError::FieldCount {
            found: fields.len(),
        });
    };
    if probes.len() != N_PROBES {
        return Err(LineError::FieldCount {
            found: fields.len(),
        });
    }
    let stamp = format!("{date} {time}");
    let time = NaiveDateTime::parse_from_str(&stamp, LOGGER_TIME_FORMAT).map_err(|_| {
        LineError::BadTime {
            text: stamp.clone(),
        }
    })?;
    let mut values = [0.0; N_PROBES];
    for (index, (slot, text)) in values.iter_mut().zip(probes).enumerate() {
        let probe = index + 1;
        let value: f64 = text.parse().map_err(|_| LineError::BadNumber {
            probe,
            text: (*text).to_owned(),
        })?;
        if !value.is_finite() {
            return Err(LineError::NotFinite { probe, value });
        }
        if !range.contains(value) {
            return Err(LineError::OutOfRange {
                probe,
                value,
                min: range.min(),
                max: range.max(),
            });
        }
        *slot = value;
    }
    Ok(Some(Sample { time, values }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn range() -> ProbeRange {
        ProbeRange::new(0.0, 50.0).expect("valid range")
    }

    #[test]
    fn reads_a_logger_line() {
        let sample = parse_line("25-07-16;00:10:00;6.992;5.630;5.294", &range())
            .expect("valid")
            .expect("not blank");
        assert_eq!(sample.time.to_string(), "2016-07-25 00:10:00");
        assert_eq!(sample.values, [6.992, 5.630, 5.294]);
    }

    #[test]
    fn strips_nul_eot_crlf_and_spaces() {
        let sample = parse_line("\0\x0425-07-16; 00:10:00 ;6.992;5.630;5.294\r\n", &range())
            .expect("valid")
            .expect("not blank");
        assert_eq!(sample.values, [6.992, 5.630, 5.294]);
        assert_eq!(parse_line("", &range()), Ok(None));
        assert_eq!(parse_line("  \r\n", &range()), Ok(None));
        assert_eq!(parse_line("\0\x04\r", &range()), Ok(None));
    }

    #[test]
    fn malformed_lines_are_typed_errors() {
        let r = range();
        assert_eq!(
            parse_line("25-07-16;00:10:00;6.9;5.6", &r),
            Err(LineError::FieldCount { found: 4 })
        );
        assert_eq!(
            parse_line("25-07-16;00:10:00;6.9;5.6;5.2;1.0", &r),
            Err(LineError::FieldCount { found: 6 })
        );
        assert_eq!(
            parse_line("hello", &r),
            Err(LineError::FieldCount { found: 1 })
        );
        assert!(matches!(
            parse_line("32-07-16;00:10:00;6.9;5.6;5.2", &r),
            Err(LineError::BadTime { .. })
        ));
        assert!(matches!(
            parse_line("25-07-16;25:10:00;6.9;5.6;5.2", &r),
            Err(LineError::BadTime { .. })
        ));
        assert_eq!(
            parse_line("25-07-16;00:10:00;6.9;x;5.2", &r),
            Err(LineError::BadNumber {
                probe: 2,
                text: "x".into()
            })
        );
        assert!(matches!(
            parse_line("25-07-16;00:10:00;6.9;5.6;NaN", &r),
            Err(LineError::NotFinite { probe: 3, .. })
        ));
        assert!(matches!(
            parse_line("25-07-16;00:10:00;inf;5.6;5.2", &r),
            Err(LineError::NotFinite { probe: 1, .. })
        ));
        assert_eq!(
            parse_line("25-07-16;00:10:00;6.9;99.5;5.2", &r),
            Err(LineError::OutOfRange {
                probe: 2,
                value: 99.5,
                min: 0.0,
                max: 50.0
            })
        );
        assert!(matches!(
            parse_line("25-07-16;00:10:00;-0.1;5.6;5.2", &r),
            Err(LineError::OutOfRange { probe: 1, .. })
        ));
    }

    #[test]
    fn error_messages_name_what_was_wrong() {
        let err = parse_line("25-07-16;00:10:00;6.9;99.5;5.2", &range()).expect_err("out of range");
        assert_eq!(
            err.to_string(),
            "probe 2: value 99.5 outside the accepted range [0, 50]"
        );
    }

    #[test]
    fn range_bounds_are_checked() {
        assert!(ProbeRange::new(5.0, 5.0).is_err());
        assert!(ProbeRange::new(6.0, 5.0).is_err());
        assert!(ProbeRange::new(f64::NAN, 5.0).is_err());
        let r = ProbeRange::new(0.0, 5.0).expect("valid");
        assert!(r.contains(0.0) && r.contains(5.0) && !r.contains(5.000_1));
        assert_eq!(r.centre(), 2.5);
    }

    #[test]
    fn the_shipped_log_parses_entirely() {
        // The real week shipped in the repository's data/ (a copy of ../shared/data, see data/README.md).
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../data/sapflow/hyytiala-2016-07-25_31.log"
        );
        let text = std::fs::read_to_string(path)
            .unwrap_or_else(|e| panic!("the shipped sap-flow log {path} is missing: {e}"));
        let samples: Vec<Sample> = text
            .lines()
            .filter_map(|l| parse_line(l, &range()).expect("every shipped line is valid"))
            .collect();
        assert_eq!(samples.len(), 1008);
        assert!(samples.windows(2).all(|w| w[0].time < w[1].time));
    }

    proptest::proptest! {
        #[test]
        fn arbitrary_lines_never_panic(line in "\\PC{0,80}") {
            let _ = parse_line(&line, &range());
        }

        #[test]
        fn arbitrary_structured_lines_never_panic(
            fields in proptest::collection::vec("[0-9a-zA-Z.:;+-]{0,12}", 0..8)
        ) {
            let _ = parse_line(&fields.join(";"), &range());
        }

        #[test]
        fn valid_values_round_trip(a in 0.0f64..50.0, b in 0.0f64..50.0, c in 0.0f64..50.0) {
            let line = format!("31-07-16;23:50:00;{a};{b};{c}");
            let sample = parse_line(&line, &range()).expect("valid").expect("not blank");
            proptest::prop_assert_eq!(sample.values, [a, b, c]);
        }
    }
}
