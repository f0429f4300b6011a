//! The Granier logger's serial stream (`dd-mm-yy HH:MM:SS v1 v2 v3` lines with NUL/EOT), cut into
//! lines as granier-serial does; a line that reads gives a replay line that reads the same.
#![no_main]
use libfuzzer_sys::fuzz_target;
use transhumus_granier_protocol::{parse_line, ProbeRange};
use transhumus_granier_protocol::serial::{parse_serial_line, LineSplitter, Piece, MAX_LINE};

fuzz_target!(|data: &[u8]| {
    let everything = ProbeRange::new(f64::MIN, f64::MAX).expect("a valid range");
    let mut splitter = LineSplitter::new();
    let half = data.len() / 2;
    let mut pieces = splitter.push(&data[..half]);
    pieces.extend(splitter.push(&data[half..]));
    for piece in pieces {
        let Piece::Line(line) = piece else { continue };
        assert!(
            line.len() <= MAX_LINE * 3,
            "a line longer than the limit was kept"
        );
        if let Ok(Some(sample)) = parse_serial_line(&line) {
            let again = parse_line(&sample.replay_line, &everything)
                .expect("the replay line reads")
                .expect("the replay line is not blank");
            assert_eq!(again, sample.sample);
        }
    }
});
