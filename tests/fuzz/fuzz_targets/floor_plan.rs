//! A floor-plan image (PNG) as LEMON decodes it into free/occupied cells.
#![no_main]
use libfuzzer_sys::fuzz_target;
use transhumus_lemon::input::decode_floor_plan;

fuzz_target!(|data: &[u8]| {
    if let Ok(rows) = decode_floor_plan(data) {
        let width = rows.first().map_or(0, Vec::len);
        assert!(rows.iter().all(|r| r.len() == width), "ragged rows");
    }
});
