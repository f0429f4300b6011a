//! A room patch (`["room", {...}]`'s object) applied to the room, which must then read back.
#![no_main]
use libfuzzer_sys::fuzz_target;
use transhumus_proto::room::RoomState;

fuzz_target!(|data: &[u8]| {
    let Ok(serde_json::Value::Object(patch)) = serde_json::from_slice(data) else {
        return;
    };
    let mut room = RoomState::default();
    if room.apply(&patch).is_ok() {
        RoomState::from_json(&room.to_json()).expect("an applied room reads back");
    }
});
