//! A site file (`--site path.toml`).
#![no_main]
use libfuzzer_sys::fuzz_target;
use transhumus_proto::site::Site;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = Site::from_toml(text, "fuzz.toml");
    }
});
