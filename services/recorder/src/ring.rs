//! The black-box mode: the last minutes of the bus kept in memory, and the alerts that make `record`
//! write them to an incident file: the dashboard's rules (`transhumus-alerts`: a stop, an anomaly,
//! a host not up, an error, localisation lost, a deadlock, …) and the audit's refused operator
//! commands. Pure: messages and times in, alerts out.

use std::collections::{BTreeSet, VecDeque};
use std::path::{Path, PathBuf};

use transhumus_alerts::{refused_operator, Rules};
use transhumus_proto::audit::AuditRecord;
use transhumus_proto::wire::Snapshot;

use crate::file::Channel;

/// The last `window` of messages, bounded in bytes too.
#[derive(Debug)]
pub struct Ring {
    window: u64,
    max_bytes: usize,
    bytes: usize,
    items: VecDeque<(Channel, u64, Vec<u8>)>,
}

impl Ring {
    /// Keeps `window_ns` of messages, at most `max_bytes` of them (the oldest go first).
    pub fn new(window_ns: u64, max_bytes: usize) -> Ring {
        Ring {
            window: window_ns,
            max_bytes,
            bytes: 0,
            items: VecDeque::new(),
        }
    }

    /// Adds a message received at `now` (ns) and forgets what fell out of the window or the budget.
    pub fn push(&mut self, channel: Channel, now: u64, data: Vec<u8>) {
        self.bytes += data.len();
        self.items.push_back((channel, now, data));
        let oldest = now.saturating_sub(self.window);
        while let Some((_, t, data)) = self.items.front() {
            if *t >= oldest && self.bytes <= self.max_bytes {
                break;
            }
            self.bytes -= data.len();
            self.items.pop_front();
        }
    }

    /// The kept messages, oldest first.
    pub fn items(&self) -> impl Iterator<Item = &(Channel, u64, Vec<u8>)> {
        self.items.iter()
    }

    /// Bytes of message data held.
    pub fn bytes(&self) -> usize {
        self.bytes
    }

    /// Messages held.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether nothing is held.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }
}

/// Something an operator will want to look at afterwards: an alert of the shared rules
/// ([`transhumus_alerts`], the ones the dashboard shows) that was not there before.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Alert {
    /// The host (or `room`) concerned.
    pub host: String,
    /// The rule's wire name: `stop`, `anomaly`, `not_up`, `error`, `localisation`,
    /// `refused_operator`, … ([`transhumus_alerts::AlertKind::name`]).
    pub kind: &'static str,
    /// What was seen, for the log.
    pub detail: String,
}

/// New alerts from the published states and the audit, with the dashboard's rules. The first state
/// seen is the baseline: a tree already stopped when recording starts is not an incident; an alert
/// that holds on is one incident, not one per frame.
#[derive(Debug, Default)]
pub struct AlertWatch {
    rules: Rules,
    watch: transhumus_alerts::AlertWatch,
    active: Option<BTreeSet<String>>,
}

impl AlertWatch {
    /// The alerts that appear with a published state frame received at `now_ns` (none for a frame
    /// that does not decode).
    pub fn on_state(&mut self, bytes: &[u8], now_ns: u64) -> Vec<Alert> {
        let Ok(snapshot) = Snapshot::decode(bytes) else {
            return Vec::new();
        };
        let now = now_ns as f64 / 1e9;
        let alerts = self
            .watch
            .update(&self.rules, Some(&snapshot), Some(0.0), now);
        let keys: BTreeSet<String> = alerts.iter().map(|a| a.key.clone()).collect();
        let Some(before) = self.active.replace(keys) else {
            return Vec::new();
        };
        alerts
            .into_iter()
            .filter(|a| !before.contains(&a.key))
            .map(|a| Alert {
                host: a.host,
                kind: a.kind.name(),
                detail: a.text,
            })
            .collect()
    }

    /// The alert an audit message raises: a refused frame that named an operator field.
    pub fn on_audit(&mut self, bytes: &[u8]) -> Option<Alert> {
        let record = AuditRecord::decode(bytes).ok()?;
        let c = refused_operator(&record)?;
        Some(Alert {
            host: c.host,
            kind: c.kind.name(),
            detail: c.text,
        })
    }
}

/// The incident file of `alert` raised at `at` (ns since the Unix epoch), in `dir`:
/// `incident-<UTC time>-<host>-<kind>.mcap`.
pub fn incident_path(dir: &Path, at: u64, alert: &Alert) -> PathBuf {
    let secs = i64::try_from(at / 1_000_000_000).unwrap_or(i64::MAX);
    let stamp = chrono::DateTime::from_timestamp(secs, 0).map_or_else(
        || "unknown-time".to_owned(),
        |t| t.format("%Y%m%dT%H%M%SZ").to_string(),
    );
    let host: String = alert
        .host
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    dir.join(format!("incident-{stamp}-{host}-{}.mcap", alert.kind))
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::audit::Sender;

    #[test]
    fn the_ring_keeps_the_window_and_the_budget() {
        let mut ring = Ring::new(10, 1000);
        for t in 0..30 {
            ring.push(Channel::State, t, vec![0; 10]);
        }
        assert_eq!(ring.items().next().map(|i| i.1), Some(19));
        assert_eq!(ring.len(), 11);
        let mut small = Ring::new(u64::MAX, 25);
        for t in 0..10 {
            small.push(Channel::Patches, t, vec![0; 10]);
        }
        assert_eq!(small.len(), 2);
        assert!(small.bytes() <= 25);
    }

    fn frame(stop: bool, is_up: bool, errors: &str, loc_lost: bool) -> Vec<u8> {
        serde_json::json!({
            "2": {"host": 2, "stop": stop, "is_up": is_up, "inside": true, "errors": errors, "anomaly": false, "loc_lost": loc_lost},
            "3": {"host": 3, "stop": false, "is_up": true, "inside": true, "errors": "-"},
            "trajectory": "sapflow"
        })
        .to_string()
        .into_bytes()
    }

    #[test]
    fn alerts_are_raised_when_they_appear_only() {
        let mut watch = AlertWatch::default();
        let mut t = 0;
        let mut on = |w: &mut AlertWatch, f: Vec<u8>| {
            t += 100_000_000;
            w.on_state(&f, t)
        };
        // Baseline: already stopped, no alert.
        assert!(on(&mut watch, frame(true, true, "-", false)).is_empty());
        assert!(on(&mut watch, frame(false, true, "-", false)).is_empty());
        let a = on(&mut watch, frame(true, true, "-", false));
        assert_eq!(a.len(), 1);
        assert_eq!((a[0].host.as_str(), a[0].kind), ("2", "stop"));
        assert!(on(&mut watch, frame(true, true, "-", false)).is_empty());
        let kinds: Vec<_> = on(&mut watch, frame(true, true, "motor fault", true))
            .iter()
            .map(|a| a.kind)
            .collect();
        assert_eq!(kinds, ["error", "localisation"]);
        let kinds: Vec<_> = on(&mut watch, frame(true, false, "motor fault", true))
            .iter()
            .map(|a| a.kind)
            .collect();
        assert_eq!(kinds, ["not_up"]);
        assert!(on(&mut watch, frame(true, false, "motor fault", true)).is_empty());
        assert!(watch.on_state(b"not json", 1).is_empty());
    }

    #[test]
    fn a_refused_operator_command_is_an_alert_and_other_refusals_are_not() {
        let mut watch = AlertWatch::default();
        let sender = Sender {
            peer: Some("127.0.0.1".into()),
            client: Some("granier-2".into()),
        };
        let refused = AuditRecord::refused(
            br#"[2,{"stop":false}]"#,
            1.0,
            &sender,
            "unauthorised:granier-2".into(),
            "may not".into(),
        );
        let alert = watch.on_audit(&refused.encode()).expect("alert");
        assert_eq!((alert.host.as_str(), alert.kind), ("2", "refused_operator"));
        assert!(alert.detail.contains("granier-2"), "{}", alert.detail);
        let accepted = AuditRecord::accepted(br#"[2,{"stop":true}]"#, 1.0, &sender, true);
        assert!(watch.on_audit(&accepted.encode()).is_none());
    }

    #[test]
    fn incident_names_are_safe_and_dated() {
        let alert = Alert {
            host: "../2".into(),
            kind: "stop",
            detail: String::new(),
        };
        let p = incident_path(Path::new("/inc"), 1_766_051_669_000_000_000, &alert);
        assert_eq!(
            p,
            Path::new("/inc/incident-20251218T095429Z-___2-stop.mcap")
        );
    }
}
