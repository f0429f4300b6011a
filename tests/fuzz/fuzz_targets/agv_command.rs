//! A command to the AGV controller as the controller side parses it (the AGV emulator, and any
//! re-implementation): a parsed command re-encodes to bytes that parse to the same command.
#![no_main]
use libfuzzer_sys::fuzz_target;
use transhumus_agv_protocol::parse_command;

fuzz_target!(|data: &[u8]| {
    if let Ok((command, used)) = parse_command(data) {
        assert!(used <= data.len(), "consumed more than given");
        let encoded = command.encode();
        let (again, _) = parse_command(&encoded).expect("an encoded command parses");
        assert_eq!(again.encode(), encoded, "re-encoding is stable");
    }
});
