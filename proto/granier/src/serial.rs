//! The logger's serial line: `dd-mm-yy HH:MM:SS v1 v2 v3`, with NUL and EOT bytes to strip.
//!
//! [`LineSplitter`] cuts the byte stream into lines (any split across reads, bounded memory);
//! [`parse_serial_line`] reads one line by turning it into the replay format `dd-mm-yy;HH:MM:SS;v1;v2;v3`
//! and reusing the logger-line parser ([`crate::logger`]), so both formats agree on dates and numbers.
//! Both are pure and never panic.

use crate::logger::{parse_line, LineError, ProbeRange, Sample};

/// A line longer than this (bytes) is garbage: dropped and counted instead of buffered.
pub const MAX_LINE: usize = 512;

/// A line read from the serial port.
#[derive(Debug, Clone, PartialEq)]
pub struct SerialSample {
    /// The sample (values not yet checked against the probe range).
    pub sample: Sample,
    /// The line in the replay format, for the day's log.
    pub replay_line: String,
}

/// Why a serial line was skipped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SerialError {
    /// The date or time does not parse.
    #[error("bad date: {0}")]
    BadDate(LineError),
    /// Any other malformation (field count, numbers).
    #[error("malformed line: {0}")]
    Malformed(LineError),
    /// The line was longer than [`MAX_LINE`] bytes.
    #[error("line longer than {MAX_LINE} bytes")]
    TooLong,
}

/// Parses one serial line; `Ok(None)` when it is blank once NUL/EOT and spaces are gone.
pub fn parse_serial_line(line: &str) -> Result<Option<SerialSample>, SerialError> {
    let cleaned: String = line
        .chars()
        .filter(|c| !matches!(c, '\0' | '\x04'))
        .collect();
    let fields: Vec<&str> = cleaned.split_whitespace().collect();
    if fields.is_empty() {
        return Ok(None);
    }
    let replay_line = fields.join(";");
    // Any finite value reads here; the probe range is checked separately (the log keeps every
    // valid line, the bus only gets values in range).
    let everything = ProbeRange::new(f64::MIN, f64::MAX).map_err(|_| SerialError::TooLong)?;
    match parse_line(&replay_line, &everything) {
        Ok(Some(sample)) => Ok(Some(SerialSample {
            sample,
            replay_line,
        })),
        Ok(None) => Ok(None),
        Err(e @ LineError::BadTime { .. }) => Err(SerialError::BadDate(e)),
        Err(e) => Err(SerialError::Malformed(e)),
    }
}

/// The first probe (1-based) whose value lies outside `range`, with its value.
pub fn out_of_range(sample: &Sample, range: &ProbeRange) -> Option<(usize, f64)> {
    sample
        .values
        .iter()
        .enumerate()
        .find(|(_, v)| !range.contains(**v))
        .map(|(i, v)| (i + 1, *v))
}

/// Incremental line splitter: bytes in, complete lines (without `\r\n`) out.
#[derive(Debug, Default)]
pub struct LineSplitter {
    current: Vec<u8>,
    overflow: bool,
}

/// One item out of the splitter.
#[derive(Debug, Clone, PartialEq)]
pub enum Piece {
    /// A complete line (lossy UTF-8).
    Line(String),
    /// A line that was too long and was dropped.
    TooLong,
}

impl LineSplitter {
    /// An empty splitter.
    pub fn new() -> LineSplitter {
        LineSplitter::default()
    }

    /// Feeds bytes; returns the lines they completed.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<Piece> {
        let mut out = Vec::new();
        for &b in bytes {
            if b == b'\n' {
                if std::mem::take(&mut self.overflow) {
                    out.push(Piece::TooLong);
                } else {
                    let text = String::from_utf8_lossy(&self.current);
                    out.push(Piece::Line(text.trim_end_matches('\r').to_owned()));
                }
                self.current.clear();
            } else if !self.overflow {
                if self.current.len() >= MAX_LINE {
                    self.overflow = true;
                    self.current.clear();
                } else {
                    self.current.push(b);
                }
            }
        }
        out
    }

    /// Forgets a partial line (the device went away mid-line).
    pub fn reset(&mut self) {
        self.current.clear();
        self.overflow = false;
    }
}

/// Turns a replay-format line `dd-mm-yy;HH:MM:SS;v1;v2;v3` into the serial form
/// `dd-mm-yy HH:MM:SS v1 v2 v3`; `None` for a blank line.
pub fn serial_line(replay_line: &str) -> Option<String> {
    let fields: Vec<&str> = replay_line.trim().split(';').map(str::trim).collect();
    if fields.iter().all(|f| f.is_empty()) {
        return None;
    }
    Some(fields.join(" "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replay_lines_become_serial_lines() {
        assert_eq!(
            serial_line("25-07-16;00:10:00;6.992;5.630;5.294\n").as_deref(),
            Some("25-07-16 00:10:00 6.992 5.630 5.294")
        );
        assert_eq!(serial_line("  \r"), None);
    }

    #[test]
    fn serial_form_of_a_log_line_reads_back_as_the_same_sample() {
        let line = serial_line("25-07-16;00:10:00;6.992;5.630;5.294").expect("a line");
        let sample = parse_serial_line(&line).expect("valid").expect("not blank");
        assert_eq!(sample.sample.values, [6.992, 5.630, 5.294]);
    }

    #[test]
    fn reads_a_serial_line_with_nul_and_eot() {
        let s = parse_serial_line("\0\x0425-07-16 00:10:00  6.992 5.630\x04 5.294\r")
            .expect("valid")
            .expect("not blank");
        assert_eq!(s.sample.values, [6.992, 5.630, 5.294]);
        assert_eq!(s.replay_line, "25-07-16;00:10:00;6.992;5.630;5.294");
        assert_eq!(parse_serial_line("\0\x04  "), Ok(None));
    }

    #[test]
    fn bad_dates_and_malformed_lines_are_told_apart() {
        assert!(matches!(
            parse_serial_line("32-07-16 00:10:00 1 2 3"),
            Err(SerialError::BadDate(_))
        ));
        assert!(matches!(
            parse_serial_line("garbage 1 2 3 4"),
            Err(SerialError::BadDate(_))
        ));
        assert!(matches!(
            parse_serial_line("25-07-16 00:10:00 1 x 3"),
            Err(SerialError::Malformed(_))
        ));
        assert!(matches!(
            parse_serial_line("25-07-16 00:10:00 1 2"),
            Err(SerialError::Malformed(_))
        ));
        let s = parse_serial_line("25-07-16 00:10:00 1 99 3")
            .expect("valid")
            .expect("line");
        let range = ProbeRange::new(0.0, 50.0).expect("range");
        assert_eq!(out_of_range(&s.sample, &range), Some((2, 99.0)));
    }

    #[test]
    fn lines_split_anywhere_and_overlong_ones_are_dropped() {
        let text = b"25-07-16 00:10:00 1 2 3\r\n25-07-16 00:20:00 4 5 6\n";
        for cut in 0..text.len() {
            let mut s = LineSplitter::new();
            let mut out = s.push(&text[..cut]);
            out.extend(s.push(&text[cut..]));
            assert_eq!(out.len(), 2);
            assert_eq!(out[0], Piece::Line("25-07-16 00:10:00 1 2 3".into()));
        }
        let mut s = LineSplitter::new();
        assert!(s.push(&vec![b'x'; 10 * MAX_LINE]).is_empty());
        assert!(s.current.len() <= MAX_LINE);
        assert_eq!(
            s.push(b"\nok\n"),
            vec![Piece::TooLong, Piece::Line("ok".into())]
        );
    }

    proptest::proptest! {
        #[test]
        fn arbitrary_bytes_never_panic(chunks in proptest::collection::vec(
            proptest::collection::vec(proptest::num::u8::ANY, 0..64), 0..8)) {
            let mut s = LineSplitter::new();
            for chunk in &chunks {
                for piece in s.push(chunk) {
                    if let Piece::Line(line) = piece {
                        let _ = parse_serial_line(&line);
                    }
                }
            }
        }

        #[test]
        fn valid_lines_round_trip_to_the_replay_format(a in 0.0f64..50.0, b in 0.0f64..50.0, c in 0.0f64..50.0) {
            let line = format!("31-07-16 23:50:00 {a} {b} {c}");
            let s = parse_serial_line(&line).expect("valid").expect("line");
            proptest::prop_assert_eq!(s.sample.values, [a, b, c]);
            let range = ProbeRange::new(0.0, 50.0).expect("range");
            let back = parse_line(&s.replay_line, &range).expect("replay format").expect("line");
            proptest::prop_assert_eq!(back, s.sample);
        }
    }
}
