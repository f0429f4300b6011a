//! An audit message (`tap --stats`, `metrics` and the recorder's ring read them): decoding never
//! panics, a decoded record re-encodes to itself, and a merged frame spliced into its message reads
//! back as the message the parsing path makes.
#![no_main]
use libfuzzer_sys::fuzz_target;
use transhumus_proto::audit::{AuditRecord, Sender};

fuzz_target!(|data: &[u8]| {
    if let Ok(record) = AuditRecord::decode(data) {
        let again = AuditRecord::decode(&record.encode()).expect("an encoded record decodes");
        assert_eq!(again, record);
    }
    if serde_json::from_slice::<serde_json::Value>(data).is_ok() {
        let sender = Sender {
            peer: Some("127.0.0.1".into()),
            client: None,
        };
        let spliced = AuditRecord::encode_accepted(data, 1.5, &sender, false);
        let decoded = AuditRecord::decode(&spliced).expect("a spliced record decodes");
        // Compared as received: a `null` frame is `frame: null` on the wire either way.
        let parsed = AuditRecord::accepted(data, 1.5, &sender, false).encode();
        assert_eq!(decoded, AuditRecord::decode(&parsed).expect("decodes"));
    }
});
