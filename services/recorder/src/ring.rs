//! The black-box mode: the last minutes of the bus kept in memory, and the alerts that make `record`
//! write them to an incident file (a stop, an anomaly, a host going down, a new error, localisation
//! lost, a refused operator command). Pure: messages and times in, alerts out.

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};

use serde_json::Value;
use transhumus_proto::audit::{AuditRecord, Verdict};
use transhumus_proto::auth::OPERATOR_FIELDS;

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

/// Something an operator will want to look at afterwards.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Alert {
    /// The host (or `room`) concerned.
    pub host: String,
    /// `stop`, `anomaly`, `down`, `errors`, `loc-lost`, `refused-operator`.
    pub kind: &'static str,
    /// What was seen, for the log.
    pub detail: String,
}

#[derive(Debug, Clone, Default, PartialEq)]
struct Flags {
    stop: bool,
    anomaly: bool,
    is_up: bool,
    errors: Option<String>,
    loc_lost: bool,
}

fn no_error(text: &str) -> bool {
    let t = text.trim();
    t.is_empty() || t == "-"
}

/// Edge-triggered alerts from the published states and the audit. The first state seen is the
/// baseline: a tree already stopped when recording starts is not an alert.
#[derive(Debug, Default)]
pub struct AlertWatch {
    hosts: Option<BTreeMap<String, Flags>>,
}

impl AlertWatch {
    /// The alerts a published state frame raises (none for a frame that is not a JSON object).
    pub fn on_state(&mut self, bytes: &[u8]) -> Vec<Alert> {
        let Ok(Value::Object(frame)) = serde_json::from_slice::<Value>(bytes) else {
            return Vec::new();
        };
        let mut now = BTreeMap::new();
        for (host, state) in &frame {
            if !host.bytes().all(|b| b.is_ascii_digit()) {
                continue;
            }
            let flag = |name: &str| state.get(name).and_then(Value::as_bool).unwrap_or(false);
            let errors = state
                .get("errors")
                .and_then(Value::as_str)
                .filter(|e| !no_error(e))
                .map(str::to_owned);
            now.insert(
                host.clone(),
                Flags {
                    stop: flag("stop"),
                    anomaly: flag("anomaly"),
                    is_up: flag("is_up"),
                    errors,
                    loc_lost: flag("loc_lost"),
                },
            );
        }
        let Some(before) = self.hosts.replace(now.clone()) else {
            return Vec::new();
        };
        let mut alerts = Vec::new();
        for (host, f) in &now {
            let Some(b) = before.get(host) else { continue };
            let mut raise = |kind, detail: String| {
                alerts.push(Alert {
                    host: host.clone(),
                    kind,
                    detail,
                })
            };
            if f.stop && !b.stop {
                raise("stop", "stop set".into());
            }
            if f.anomaly && !b.anomaly {
                raise("anomaly", "anomaly reported".into());
            }
            if !f.is_up && b.is_up {
                raise("down", "is_up went false".into());
            }
            if f.errors.is_some() && f.errors != b.errors {
                raise("errors", f.errors.clone().unwrap_or_default());
            }
            if f.loc_lost && !b.loc_lost {
                raise("loc-lost", "localisation lost".into());
            }
        }
        alerts
    }

    /// The alert an audit message raises: a refused frame that named an operator field.
    pub fn on_audit(&mut self, bytes: &[u8]) -> Option<Alert> {
        let record = AuditRecord::decode(bytes).ok()?;
        if record.verdict != Verdict::Refused {
            return None;
        }
        let fields = record.fields();
        let field = fields.iter().find(|f| OPERATOR_FIELDS.contains(f))?;
        Some(Alert {
            host: record.target().unwrap_or_else(|| "?".into()),
            kind: "refused-operator",
            detail: format!(
                "`{field}` from {} refused: {}",
                record.sender(),
                record.reason.as_deref().unwrap_or("?")
            ),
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
            "2": {"host": 2, "stop": stop, "is_up": is_up, "errors": errors, "anomaly": false, "loc_lost": loc_lost},
            "3": {"host": 3, "stop": false, "is_up": true, "errors": "-"},
            "trajectory": "sapflow"
        })
        .to_string()
        .into_bytes()
    }

    #[test]
    fn alerts_are_raised_on_edges_only() {
        let mut watch = AlertWatch::default();
        // Baseline: already stopped, no alert.
        assert!(watch.on_state(&frame(true, true, "-", false)).is_empty());
        assert!(watch.on_state(&frame(false, true, "-", false)).is_empty());
        let a = watch.on_state(&frame(true, true, "-", false));
        assert_eq!(a.len(), 1);
        assert_eq!((a[0].host.as_str(), a[0].kind), ("2", "stop"));
        assert!(watch.on_state(&frame(true, true, "-", false)).is_empty());
        let kinds: Vec<_> = watch
            .on_state(&frame(true, false, "motor fault", true))
            .iter()
            .map(|a| a.kind)
            .collect();
        assert_eq!(kinds, ["down", "errors", "loc-lost"]);
        assert!(watch
            .on_state(&frame(true, false, "motor fault", true))
            .is_empty());
        assert!(watch.on_state(b"not json").is_empty());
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
        assert_eq!((alert.host.as_str(), alert.kind), ("2", "refused-operator"));
        assert!(alert.detail.contains("granier-2"), "{}", alert.detail);
        let bad_type = AuditRecord::refused(
            br#"[2,{"v":"x"}]"#,
            1.0,
            &sender,
            "patch:2:v".into(),
            "r".into(),
        );
        assert!(watch.on_audit(&bad_type.encode()).is_none());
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
