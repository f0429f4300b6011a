//! LEMON's robot description, TOML or JSON (the first byte picks).
#![no_main]
use libfuzzer_sys::fuzz_target;
use transhumus_lemon::robot::RobotConfig;

fuzz_target!(|data: &[u8]| {
    let Some((&pick, bytes)) = data.split_first() else {
        return;
    };
    if let Ok(text) = std::str::from_utf8(bytes) {
        let _ = RobotConfig::from_str_any(text, pick & 1 == 1);
    }
});
