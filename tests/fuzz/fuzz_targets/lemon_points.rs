//! A LEMON points file (the polygon of the room to clean).
#![no_main]
use libfuzzer_sys::fuzz_target;
use transhumus_lemon::input::parse_points;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = parse_points(text);
    }
});
