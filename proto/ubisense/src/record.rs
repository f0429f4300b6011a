//! The Ubisense feed: UTF-16LE text, records separated by the letter `C`.
//!
//! A complete record is six whitespace-separated fields `<tag> <x> <y> <a> <day> <hour>`, numbers with
//! decimal commas (`12,5`). The tag name ends with a digit `d`; the record belongs to AGV `d + 1`.
//! Records that are incomplete, end in `e`, or do not read are skipped and counted.
//!
//! [`RecordParser`] is incremental and pure: bytes in (any split, odd lengths included), records out.
//! It never panics and its memory is bounded by [`MAX_RECORD_CHARS`].

use transhumus_proto::HostId;

/// Separator between two records of the feed.
pub const SEPARATOR: char = 'C';

/// A record longer than this (characters) is garbage: it is dropped and counted instead of buffered.
pub const MAX_RECORD_CHARS: usize = 256;

/// One tag position report, as the Ubisense module sent it (angle not yet corrected).
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// The tag's name (its last character is a digit).
    pub tag: String,
    /// The AGV the tag belongs to: the tag name's last digit plus one.
    pub host: HostId,
    /// Tag abscissa, metres, Ubisense (site) frame.
    pub x: f64,
    /// Tag ordinate, metres, Ubisense (site) frame.
    pub y: f64,
    /// Orientation reported by the module, radians, before the per-AGV correction.
    pub a: f64,
    /// Day field as sent (kept for logs; the driver stamps records with its own clock).
    pub day: String,
    /// Hour field as sent.
    pub hour: String,
}

/// Why a record of the feed was skipped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RecordError {
    /// Not six whitespace-separated fields.
    #[error("expected 6 fields (tag x y a day hour), found {found}")]
    FieldCount {
        /// How many fields the record had.
        found: usize,
    },
    /// The record ends in `e` (the module marks records it could not finish that way).
    #[error("record ends in `e`")]
    EndsInE,
    /// The tag name does not end with a digit.
    #[error("tag `{tag}` does not end with a digit")]
    BadTag {
        /// The tag field as found.
        tag: String,
    },
    /// A coordinate is not a finite decimal number.
    #[error("field {field}: `{text}` is not a finite decimal number")]
    BadNumber {
        /// Which field (`x`, `y` or `a`).
        field: &'static str,
        /// The text as found.
        text: String,
    },
    /// The record holds bytes that are not UTF-16 text (a lone surrogate).
    #[error("record holds invalid UTF-16")]
    BadText,
    /// The record is longer than [`MAX_RECORD_CHARS`].
    #[error("record longer than {MAX_RECORD_CHARS} characters")]
    TooLong,
}

/// Reads a decimal number written with a decimal comma (`12,5`) or point.
pub fn parse_decimal(text: &str) -> Option<f64> {
    let value: f64 = text.replace(',', ".").parse().ok()?;
    value.is_finite().then_some(value)
}

/// Parses the text of one record (what lies between two separators).
///
/// `Ok(None)` for an empty or all-blank record (the feed often starts or ends with a separator).
pub fn parse_record(text: &str) -> Result<Option<Record>, RecordError> {
    let trimmed = text.trim();
    if trimmed.is_empty() {
        return Ok(None);
    }
    if trimmed.contains(char::REPLACEMENT_CHARACTER) {
        return Err(RecordError::BadText);
    }
    if trimmed.ends_with('e') {
        return Err(RecordError::EndsInE);
    }
    let fields: Vec<&str> = trimmed.split_whitespace().collect();
    let [tag, x, y, a, day, hour] = fields.as_slice() else {
        return Err(RecordError::FieldCount {
            found: fields.len(),
        });
    };
    let digit = tag
        .chars()
        .last()
        .and_then(|c| c.to_digit(10))
        .ok_or_else(|| RecordError::BadTag {
            tag: (*tag).to_owned(),
        })?;
    let number = |field: &'static str, text: &str| {
        parse_decimal(text).ok_or_else(|| RecordError::BadNumber {
            field,
            text: text.to_owned(),
        })
    };
    Ok(Some(Record {
        tag: (*tag).to_owned(),
        host: digit + 1,
        x: number("x", x)?,
        y: number("y", y)?,
        a: number("a", a)?,
        day: (*day).to_owned(),
        hour: (*hour).to_owned(),
    }))
}

/// Encodes one record as the module sends it: UTF-16LE, decimal commas, followed by the separator.
///
/// The emulator's side of the protocol, kept beside the parser so both agree.
pub fn encode_record(tag: &str, x: f64, y: f64, a: f64, day: &str, hour: &str) -> Vec<u8> {
    let comma = |v: f64| format!("{v:.3}").replace('.', ",");
    let text = format!(
        "{tag} {} {} {} {day} {hour}{SEPARATOR}",
        comma(x),
        comma(y),
        comma(a)
    );
    encode_utf16le(&text)
}

/// UTF-16LE bytes of `text`.
pub fn encode_utf16le(text: &str) -> Vec<u8> {
    text.encode_utf16().flat_map(u16::to_le_bytes).collect()
}

/// Counters of what the parser saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ParserStats {
    /// Records returned.
    pub records: u64,
    /// Records skipped (incomplete, ending in `e`, unreadable, too long).
    pub skipped: u64,
    /// UTF-16 code units that were not valid text (lone surrogates), replaced by U+FFFD.
    pub bad_units: u64,
}

/// Incremental parser of the feed: feed it bytes as they arrive, take complete records out.
#[derive(Debug, Default)]
pub struct RecordParser {
    /// The odd byte of a code unit split across two reads.
    odd: Option<u8>,
    /// A high surrogate waiting for its low half.
    high: Option<u16>,
    /// Text of the record being received.
    current: String,
    /// The current record overflowed and is being discarded up to the next separator.
    overflow: bool,
    /// Counters.
    stats: ParserStats,
    /// The last skip reason, for logging.
    last_error: Option<RecordError>,
}

impl RecordParser {
    /// A parser at the start of a connection.
    pub fn new() -> RecordParser {
        RecordParser::default()
    }

    /// What the parser saw so far.
    pub fn stats(&self) -> ParserStats {
        self.stats
    }

    /// Takes the reason of the latest skipped record, if any since the last call.
    pub fn take_error(&mut self) -> Option<RecordError> {
        self.last_error.take()
    }

    /// Feeds bytes; returns the records they completed, in order.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<Record> {
        let mut out = Vec::new();
        let mut iter = bytes.iter().copied();
        loop {
            let (lo, hi) = match self.odd.take() {
                Some(lo) => match iter.next() {
                    Some(hi) => (lo, hi),
                    None => {
                        self.odd = Some(lo);
                        break;
                    }
                },
                None => match (iter.next(), iter.next()) {
                    (Some(lo), Some(hi)) => (lo, hi),
                    (Some(lo), None) => {
                        self.odd = Some(lo);
                        break;
                    }
                    _ => break,
                },
            };
            self.unit(u16::from_le_bytes([lo, hi]), &mut out);
        }
        out
    }

    fn unit(&mut self, unit: u16, out: &mut Vec<Record>) {
        let c = match (self.high.take(), unit) {
            (None, 0xD800..=0xDBFF) => {
                self.high = Some(unit);
                return;
            }
            (Some(high), 0xDC00..=0xDFFF) => {
                let code =
                    0x10000 + ((u32::from(high) - 0xD800) << 10) + (u32::from(unit) - 0xDC00);
                char::from_u32(code).unwrap_or(char::REPLACEMENT_CHARACTER)
            }
            (Some(_), _) => {
                // A high surrogate without its low half: the unit that follows is read on its own.
                self.stats.bad_units += 1;
                self.char(char::REPLACEMENT_CHARACTER, out);
                return self.unit(unit, out);
            }
            (None, 0xDC00..=0xDFFF) => {
                self.stats.bad_units += 1;
                char::REPLACEMENT_CHARACTER
            }
            // Every other unit is a scalar value of its own.
            (None, _) => char::from_u32(u32::from(unit)).unwrap_or(char::REPLACEMENT_CHARACTER),
        };
        self.char(c, out);
    }

    fn char(&mut self, c: char, out: &mut Vec<Record>) {
        if c != SEPARATOR {
            if self.overflow {
                return;
            }
            if self.current.chars().count() >= MAX_RECORD_CHARS {
                self.overflow = true;
                self.current.clear();
                return;
            }
            self.current.push(c);
            return;
        }
        let text = std::mem::take(&mut self.current);
        if std::mem::take(&mut self.overflow) {
            self.skip(RecordError::TooLong);
            return;
        }
        match parse_record(&text) {
            Ok(Some(record)) => {
                self.stats.records += 1;
                out.push(record);
            }
            Ok(None) => {}
            Err(e) => self.skip(e),
        }
    }

    fn skip(&mut self, error: RecordError) {
        self.stats.skipped += 1;
        self.last_error = Some(error);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn feed(parser: &mut RecordParser, text: &str) -> Vec<Record> {
        parser.push(&encode_utf16le(text))
    }

    #[test]
    fn reads_a_record_with_decimal_commas() {
        let mut p = RecordParser::new();
        let out = feed(&mut p, "tag1-1 12,5 -3,25 0,1 05/05/2015 10:30:00C");
        assert_eq!(out.len(), 1);
        let r = &out[0];
        assert_eq!((r.tag.as_str(), r.host), ("tag1-1", 2));
        assert_eq!((r.x, r.y, r.a), (12.5, -3.25, 0.1));
        assert_eq!(
            (r.day.as_str(), r.hour.as_str()),
            ("05/05/2015", "10:30:00")
        );
        assert_eq!(p.stats().records, 1);
    }

    #[test]
    fn records_split_at_every_byte_still_parse() {
        let bytes = [
            encode_record("tag1-2", 1.0, 2.0, 0.5, "d", "h"),
            encode_record("tag2-3", -1.5, 4.0, 3.0, "d", "h"),
        ]
        .concat();
        for cut in 0..bytes.len() {
            let mut p = RecordParser::new();
            let mut out = p.push(&bytes[..cut]);
            out.extend(p.push(&bytes[cut..]));
            assert_eq!(out.len(), 2, "cut at {cut}");
            assert_eq!((out[0].host, out[1].host), (3, 4));
            assert_eq!(out[1].x, -1.5);
        }
        // One byte at a time.
        let mut p = RecordParser::new();
        let out: Vec<Record> = bytes.iter().flat_map(|b| p.push(&[*b])).collect();
        assert_eq!(out.len(), 2);
    }

    #[test]
    fn malformed_records_are_skipped_and_counted() {
        let mut p = RecordParser::new();
        let out = feed(
            &mut p,
            "C tag1 1,0 2,0C tag1 1,0 2,0 0,0 d he Ctag 1 2 3 d hCtag1 x 2 3 d hCtag1 1 2 3 d h extraC\
             tag1 1 nan 3 d hCtag1 1 2 3 d hC",
        );
        assert_eq!(out.len(), 1, "{out:?}");
        assert_eq!(p.stats().skipped, 6);
        assert_eq!(
            p.take_error(),
            Some(RecordError::BadNumber {
                field: "y",
                text: "nan".into()
            })
        );
    }

    #[test]
    fn an_unfinished_record_waits_for_its_separator() {
        let mut p = RecordParser::new();
        assert!(feed(&mut p, "tag1 1 2 3 d h").is_empty());
        assert_eq!(feed(&mut p, "C").len(), 1);
    }

    #[test]
    fn overlong_garbage_is_dropped_with_bounded_memory() {
        let mut p = RecordParser::new();
        let garbage = "x".repeat(10 * MAX_RECORD_CHARS);
        assert!(feed(&mut p, &garbage).is_empty());
        assert!(p.current.len() <= MAX_RECORD_CHARS);
        let out = feed(&mut p, "Ctag1 1 2 3 d hC");
        assert_eq!(out.len(), 1);
        assert_eq!(p.stats().skipped, 1);
    }

    #[test]
    fn lone_surrogates_spoil_only_their_record() {
        let mut p = RecordParser::new();
        let mut bytes = encode_utf16le("tag1 1 2 3 d h");
        bytes.extend([0x00, 0xD8]); // a high surrogate...
        bytes.extend(encode_utf16le("C")); // ...followed by no low half
        bytes.extend(encode_utf16le("tag1 1 2 3 d hC"));
        let out = p.push(&bytes);
        assert_eq!(out.len(), 1);
        assert_eq!(p.stats().bad_units, 1);
        assert_eq!(p.stats().skipped, 1);
    }

    proptest::proptest! {
        #[test]
        fn arbitrary_bytes_never_panic(chunks in proptest::collection::vec(
            proptest::collection::vec(proptest::num::u8::ANY, 0..40), 0..8)) {
            let mut p = RecordParser::new();
            for chunk in &chunks {
                for r in p.push(chunk) {
                    proptest::prop_assert!(r.x.is_finite() && r.y.is_finite() && r.a.is_finite());
                }
            }
        }

        #[test]
        fn arbitrary_text_never_panics(text in "[ 0-9a-zA-Z,.:/\\-]{0,200}") {
            let mut p = RecordParser::new();
            let _ = feed(&mut p, &text);
        }

        #[test]
        fn encoded_records_round_trip(d in 0u32..10, x in -500.0f64..500.0, y in -500.0f64..500.0,
                                      a in -7.0f64..7.0, cut in 0usize..200) {
            let bytes = encode_record(&format!("tag{d}"), x, y, a, "12/05/2015", "10:00:00");
            let cut = cut.min(bytes.len());
            let mut p = RecordParser::new();
            let mut out = p.push(&bytes[..cut]);
            out.extend(p.push(&bytes[cut..]));
            proptest::prop_assert_eq!(out.len(), 1);
            proptest::prop_assert_eq!(out[0].host, d + 1);
            proptest::prop_assert!((out[0].x - x).abs() < 1e-3 && (out[0].y - y).abs() < 1e-3);
        }
    }
}
