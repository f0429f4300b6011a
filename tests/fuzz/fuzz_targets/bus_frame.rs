//! A frame pushed to the trajectory (`[host, {patch}]`, `["room", {patch}]` or a batch of them),
//! applied to a state as the trajectory does, and a published snapshot as every subscriber reads it.
#![no_main]
use libfuzzer_sys::fuzz_target;
use transhumus_proto::room::RoomState;
use transhumus_proto::wire::{decode_frame, decode_frames, Target};
use transhumus_proto::{AgvState, Snapshot};

fuzz_target!(|data: &[u8]| {
    // A single pair reads the same through both decoders.
    if let Ok(pair) = decode_frame(data) {
        let batch = decode_frames(data).expect("a pair is a batch of one");
        assert_eq!(batch, vec![pair]);
    }
    for (target, patch) in decode_frames(data).unwrap_or_default() {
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
