//! What the emulated logger writes: replay-format lines turned into serial lines, with the faults of
//! a real link (the line itself is `transhumus-granier-protocol`'s). Pure.

/// Faults mixed into the stream.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Faults {
    /// Every n-th line is followed by a garbage line with a date that does not parse (0: never).
    pub garbage_every: u64,
    /// Sprinkle NUL and EOT bytes into every line.
    pub nul_eot: bool,
}

/// The bytes written for the `index`-th line (0-based) of the log.
pub fn bytes_for(index: u64, line: &str, faults: &Faults) -> Vec<u8> {
    let mut out = Vec::new();
    if faults.nul_eot {
        out.extend_from_slice(b"\0\x04");
        let mut first = true;
        for word in line.split(' ') {
            if !first {
                out.extend_from_slice(if index.is_multiple_of(2) {
                    b" \0"
                } else {
                    b"\x04 "
                });
            }
            out.extend_from_slice(word.as_bytes());
            first = false;
        }
        out.extend_from_slice(b"\x04\r\n");
    } else {
        out.extend_from_slice(line.as_bytes());
        out.extend_from_slice(b"\r\n");
    }
    if faults.garbage_every > 0 && (index + 1).is_multiple_of(faults.garbage_every) {
        // A date that does not parse, then a burst without a date at all.
        out.extend_from_slice(b"\0\x0499-99-99 25:61:00 1.0 2.0 3.0\r\n");
        out.extend_from_slice(b"\xff\xfe garbage \x04\0\r\n");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn faults_are_mixed_in() {
        let faults = Faults {
            garbage_every: 2,
            nul_eot: true,
        };
        let first = bytes_for(0, "25-07-16 00:10:00 1 2 3", &faults);
        assert!(first.contains(&0) && first.contains(&4));
        assert!(!first.windows(8).any(|w| w == b"99-99-99"));
        let second = bytes_for(1, "25-07-16 00:10:00 1 2 3", &faults);
        assert!(second.windows(8).any(|w| w == b"99-99-99"));
        let clean = bytes_for(0, "a b", &Faults::default());
        assert_eq!(clean, b"a b\r\n");
    }
}
