//! A `plan_request` as lemon-service reads it from the room. Requests naming a file are skipped:
//! `parse` reads the files it is given, and a fuzzer must not open /dev/zero or a FIFO.
#![no_main]
use libfuzzer_sys::fuzz_target;
use transhumus_lemon_service::request::{parse, request_id};

fuzz_target!(|data: &[u8]| {
    let Ok(value) = serde_json::from_slice::<serde_json::Value>(data) else {
        return;
    };
    let _ = request_id(&value);
    let names_a_file = value
        .as_object()
        .is_some_and(|o| o.keys().any(|k| k.contains("file") || k.contains("map")));
    if !names_a_file {
        let _ = parse(&value);
    }
});
