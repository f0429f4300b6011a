//! The offroad room's site file (the `[offroad]` table of a site, typed by transhumus-proto).
#![no_main]
use libfuzzer_sys::fuzz_target;
use transhumus_proto::site::OffroadSite;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = OffroadSite::from_toml(text, "fuzz.toml");
    }
});
