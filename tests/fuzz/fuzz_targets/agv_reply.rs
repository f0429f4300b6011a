//! A reply of the AGV controller (what `agv-driver` reads from its TCP link), for each kind of
//! reply the driver can be waiting for (the first byte picks it).
#![no_main]
use libfuzzer_sys::fuzz_target;
use transhumus_agv_protocol::{parse_reply, Expect};

fuzz_target!(|data: &[u8]| {
    let Some((&pick, bytes)) = data.split_first() else {
        return;
    };
    let expect = match pick % 3 {
        0 => Expect::Ack,
        1 => Expect::Measurement,
        _ => Expect::Errors,
    };
    let _ = parse_reply(expect, bytes);
});
