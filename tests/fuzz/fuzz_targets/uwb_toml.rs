//! The uwb tag layout and filter tuning (`uwb --config`).
#![no_main]
use libfuzzer_sys::fuzz_target;
use transhumus_ubisense_protocol::UwbConfig;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = UwbConfig::from_toml(text, "fuzz.toml");
    }
});
