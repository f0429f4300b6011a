//! A `plan_request` as lemon-service reads it from the bus. The service under fuzz has no maps
//! folder, so a request naming a map is refused by name without opening anything: every request
//! can be parsed.
#![no_main]
use libfuzzer_sys::fuzz_target;
use transhumus_lemon_service::request::{parse, request_id, Limits};

fuzz_target!(|data: &[u8]| {
    let Ok(value) = serde_json::from_slice::<serde_json::Value>(data) else {
        return;
    };
    let _ = request_id(&value);
    let limits = Limits {
        maps: None,
        max_pixels: 4_000_000,
    };
    let _ = parse(&value, &limits);
});
