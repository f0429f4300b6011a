//! A frame pushed to the trajectory (`[host, {patch}]` or `["room", {patch}]`), applied to a state
//! as the trajectory does, and a published snapshot as every subscriber reads it.
#![no_main]
use libfuzzer_sys::fuzz_target;
use transhumus_proto::room::RoomState;
use transhumus_proto::wire::{decode_frame, Target};
use transhumus_proto::{AgvState, Snapshot};

fuzz_target!(|data: &[u8]| {
    if let Ok((target, patch)) = decode_frame(data) {
        match target {
            Target::Host(host) => {
                let mut state = AgvState::new(host);
                if state.apply(&patch).is_ok() {
                    // A state the patch built is published, and must read back.
                    let snapshot = Snapshot {
                        agvs: [(host, state)].into_iter().collect(),
                        ..Snapshot::default()
                    };
                    Snapshot::decode(&snapshot.encode()).expect("a published state reads back");
                }
            }
            Target::Room => {
                let _ = RoomState::default().apply(&patch);
            }
        }
    }
    let _ = Snapshot::decode(data);
});
