//! A Granier log file (`dd-mm-yy;HH:MM:SS;v1;v2;v3` lines) as `granier replay` reads it.
#![no_main]
use libfuzzer_sys::fuzz_target;
use transhumus_granier::read_log;
use transhumus_granier_protocol::{parse_line, ProbeRange};

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let range = ProbeRange::new(0.0, 20.0).expect("a valid range");
    let log = read_log(&text, &range);
    for sample in &log.samples {
        assert!(
            sample.values.iter().all(|v| range.contains(*v)),
            "{sample:?}"
        );
    }
    for line in text.lines().take(64) {
        let _ = parse_line(line, &range);
    }
});
