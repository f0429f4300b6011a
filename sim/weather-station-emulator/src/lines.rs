//! What the emulated station writes: the protocol's lines (`transhumus-weather-protocol`) with the
//! faults of a real link. Pure.

use transhumus_weather_protocol::station_line;

/// How many kinds of malformed line [`garbage_line`] cycles through.
pub const GARBAGE_KINDS: u64 = 6;

/// The `k`-th malformed line (cycling): a wrong tag, a word for a number, out-of-range values, an
/// overlong line, binary noise, a missing field. None of them is a valid reading.
pub fn garbage_line(k: u64) -> Vec<u8> {
    match k % GARBAGE_KINDS {
        0 => b"X 3.10 270.0\r\n".to_vec(),
        1 => b"W fast 271.0\r\n".to_vec(),
        2 => b"W 99.00 400.0\r\n".to_vec(),
        3 => {
            let mut line = b"W 1.00 ".to_vec();
            line.extend(std::iter::repeat_n(b'7', 120));
            line.extend_from_slice(b"\r\n");
            line
        }
        4 => b"\xff\xfe\x00W\x04 \x1b[0m\r\n".to_vec(),
        _ => b"W 3.10\r\n".to_vec(),
    }
}

/// The bytes written for the `index`-th reading (0-based): its line, followed by a malformed line
/// after every `garbage_every`-th reading (0: never).
pub fn bytes_for(index: u64, speed: f64, direction: f64, garbage_every: u64) -> Vec<u8> {
    let mut out = station_line(speed, direction).into_bytes();
    if garbage_every > 0 && (index + 1).is_multiple_of(garbage_every) {
        out.extend(garbage_line((index + 1) / garbage_every - 1));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_weather_protocol::SerialWindParser;

    #[test]
    fn station_lines_parse_back() {
        let mut parser = SerialWindParser::new();
        let out = parser.push(station_line(3.456, 271.04).as_bytes(), 1.0);
        assert_eq!(out.len(), 1);
        let reading = out[0].clone().expect("valid");
        assert_eq!((reading.speed, reading.direction), (3.46, 271.0));
    }

    #[test]
    fn every_garbage_line_is_refused_and_the_next_line_still_reads() {
        let mut parser = SerialWindParser::new();
        for k in 0..GARBAGE_KINDS {
            let out = parser.push(&garbage_line(k), 0.0);
            assert_eq!(out.len(), 1, "kind {k} is one bad line");
            assert!(out[0].is_err(), "kind {k} refused: {:?}", out[0]);
            let next = parser.push(station_line(1.0, 2.0).as_bytes(), 0.0);
            assert!(
                matches!(next.as_slice(), [Ok(_)]),
                "after kind {k}: {next:?}"
            );
        }
    }

    #[test]
    fn garbage_comes_every_n_readings() {
        let with: Vec<bool> = (0..6)
            .map(|i| bytes_for(i, 1.0, 2.0, 3) != station_line(1.0, 2.0).into_bytes())
            .collect();
        assert_eq!(with, vec![false, false, true, false, false, true]);
        assert_eq!(&bytes_for(2, 1.0, 2.0, 3)[12..], garbage_line(0));
        assert_eq!(&bytes_for(5, 1.0, 2.0, 3)[12..], garbage_line(1));
        assert_eq!(bytes_for(0, 1.0, 2.0, 0), b"W 1.00 2.0\r\n");
    }
}
