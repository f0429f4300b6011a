//! The audit of inputs: every frame pulled, merged or refused, republished with its sender on the
//! audit PUB socket (default port 1339; the message is `transhumus_proto::audit::AuditRecord`).

use std::time::{SystemTime, UNIX_EPOCH};

use transhumus_bus::{BusError, Inbound, Publisher};
use transhumus_proto::audit::{AuditRecord, Sender};

use crate::trajectory::{Accepted, Rejection};

/// The audit socket of the trajectory.
pub struct Audit {
    publisher: Publisher,
}

impl Audit {
    /// Audits on `publisher` (bound with the bus's security, see `Bus::publisher`).
    pub fn new(publisher: Publisher) -> Audit {
        Audit { publisher }
    }

    /// The port the audit is published on.
    pub fn port(&self) -> u16 {
        self.publisher.port()
    }

    /// Publishes the record of one handled frame. Never blocks: a subscriber that lags misses records.
    /// Costs nothing while nobody subscribes; a merged frame is spliced in, not parsed again.
    pub fn record(
        &self,
        inbound: &Inbound,
        result: &Result<Accepted, Rejection>,
    ) -> Result<(), BusError> {
        if !self.publisher.has_subscribers() {
            return Ok(());
        }
        let message = match result {
            Ok(accepted) => AuditRecord::encode_accepted(
                &inbound.bytes,
                unix_now(),
                &sender(inbound),
                accepted.urgent,
            ),
            Err(_) => record(inbound, result, unix_now()).encode(),
        };
        self.publisher.publish(&message)
    }
}

impl Audit {
    /// Publishes the records of one handled message: one record for a single `[target, {patch}]`
    /// frame (or an unreadable one), one record per patch for a batch `[[target, {patch}], ...]`,
    /// each with its own pair as the frame and its own verdict.
    pub fn record_all(
        &self,
        inbound: &Inbound,
        results: &[Result<Accepted, Rejection>],
    ) -> Result<(), BusError> {
        if !self.publisher.has_subscribers() {
            return Ok(());
        }
        match batch_items(&inbound.bytes) {
            Some(items) if items.len() == results.len() => {
                for (item, result) in items.iter().zip(results) {
                    let single = Inbound {
                        bytes: serde_json::to_vec(item).unwrap_or_default(),
                        client: inbound.client.clone(),
                        peer: inbound.peer.clone(),
                    };
                    self.record(&single, result)?;
                }
                Ok(())
            }
            _ => results
                .iter()
                .try_for_each(|result| self.record(inbound, result)),
        }
    }
}

/// The pairs of a batch frame, when `bytes` is one (a JSON array whose first element is an array).
fn batch_items(bytes: &[u8]) -> Option<Vec<serde_json::Value>> {
    let bytes = bytes.trim_ascii_start();
    if !bytes.starts_with(b"[") || !bytes[1..].trim_ascii_start().starts_with(b"[") {
        return None;
    }
    match serde_json::from_slice(bytes).ok()? {
        serde_json::Value::Array(items) if items.first().is_some_and(|i| i.is_array()) => {
            Some(items)
        }
        _ => None,
    }
}

/// The audit record of `inbound` handled with `result` at `at` (Unix seconds).
pub fn record(inbound: &Inbound, result: &Result<Accepted, Rejection>, at: f64) -> AuditRecord {
    let sender = sender(inbound);
    match result {
        Ok(accepted) => AuditRecord::accepted(&inbound.bytes, at, &sender, accepted.urgent),
        Err(rejection) => AuditRecord::refused(
            &inbound.bytes,
            at,
            &sender,
            rejection.kind(),
            rejection.to_string(),
        ),
    }
}

fn sender(inbound: &Inbound) -> Sender {
    Sender {
        peer: inbound.peer.clone(),
        client: inbound.client.clone(),
    }
}

fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::audit::Verdict;
    use transhumus_proto::site::Site;

    use crate::{Strategy, Trajectory};

    #[test]
    fn a_batch_is_audited_pair_by_pair_and_a_single_frame_whole() {
        let items = batch_items(br#" [[2, {"vm": [1, 1, 1]}], ["room", {"x": 1}]]"#);
        assert_eq!(items.map(|i| i.len()), Some(2), "with leading white space");
        let items = batch_items(br#"[ [2, {"a": 1}], ["room", {"x": 1}]]"#).expect("batch");
        assert_eq!(items.len(), 2);
        assert_eq!(items[1], serde_json::json!(["room", {"x": 1}]));
        assert!(batch_items(br#"[2, {"a": 1}]"#).is_none());
        assert!(batch_items(b"[[garbage").is_none());
        assert!(batch_items(b"").is_none());
    }

    #[test]
    fn records_say_what_was_done_and_by_whom() {
        let site = Site::load("venice-2015").expect("built-in site");
        let host = site.all_hosts()[0];
        let mut trajectory = Trajectory::new(site, Strategy::Destination, 0);
        let inbound = |bytes: Vec<u8>| Inbound {
            bytes,
            client: Some("operator".into()),
            peer: Some("127.0.0.1".into()),
        };
        let stop = inbound(format!("[{host},{{\"stop\":true}}]").into_bytes());
        let result = trajectory.handle_frame_as(&stop.bytes, None);
        let accepted = record(&stop, &result, 5.0);
        assert_eq!(accepted.verdict, Verdict::Accepted);
        assert!(accepted.urgent);
        assert_eq!(accepted.client.as_deref(), Some("operator"));
        assert_eq!(accepted.peer.as_deref(), Some("127.0.0.1"));
        assert_eq!(accepted.at, 5.0);

        let bad = inbound(format!("[{host},{{\"v\":\"fast\"}}]").into_bytes());
        let result = trajectory.handle_frame_as(&bad.bytes, None);
        let refused = record(&bad, &result, 6.0);
        assert_eq!(refused.verdict, Verdict::Refused);
        assert_eq!(
            refused.kind.as_deref(),
            Some(format!("patch:{host}:v").as_str())
        );
        assert!(refused.reason.as_deref().is_some_and(|r| r.contains('v')));
        assert_eq!(refused.fields(), ["v"]);
    }
}
