//! The weather station's serial stream, cut at an arbitrary point, and a wind record file.
#![no_main]
use libfuzzer_sys::fuzz_target;
use transhumus_weather_protocol::{parse_replay, SerialWindParser};

fuzz_target!(|data: &[u8]| {
    let Some((&cut, bytes)) = data.split_first() else {
        return;
    };
    let cut = (cut as usize).min(bytes.len());
    let mut parser = SerialWindParser::new();
    for reading in parser
        .push(&bytes[..cut], 1.0)
        .into_iter()
        .chain(parser.push(&bytes[cut..], 2.0))
        .flatten()
    {
        assert!(reading.speed.is_finite() && reading.direction.is_finite());
    }
    if let Ok(text) = std::str::from_utf8(bytes) {
        let _ = parse_replay(text);
    }
});
