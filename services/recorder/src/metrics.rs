//! The mesh's health in the Prometheus text format (`metrics` binary, `GET /metrics`): frames and
//! patches counted, refusals by reason, per host `is_up`, `stop`, speed, localisation quality and
//! seconds since its AGV was last seen, per module whether it pushed lately. Pure: messages and the
//! time (seconds on the metrics process's own clock) in, text out.

use std::collections::BTreeMap;
use std::fmt::Write;

use serde_json::Value;
use transhumus_proto::audit::{AuditRecord, Verdict};

/// A module that pushed nothing for this long counts as disconnected, seconds.
pub const MODULE_SILENT_AFTER: f64 = 10.0;

#[derive(Debug, Clone, Default)]
struct Host {
    is_up: bool,
    stop: bool,
    v: f64,
    loc_quality: Option<f64>,
    loc_lost: bool,
    last_seen_agv: Option<String>,
    /// When `last_seen_agv` last changed (own clock).
    seen_changed_at: Option<f64>,
}

/// Counters and gauges of the mesh.
#[derive(Debug, Default)]
pub struct Metrics {
    frames: u64,
    frame_bytes: u64,
    last_frame_at: Option<f64>,
    patches: BTreeMap<&'static str, u64>,
    refused: BTreeMap<String, u64>,
    hosts: BTreeMap<String, Host>,
    modules: BTreeMap<String, f64>,
}

/// Keeps label values small and printable (the text format's escaping is then trivial).
fn label(text: &str) -> String {
    text.chars()
        .take(64)
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.:".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

impl Metrics {
    /// Takes in one published state received at `now`.
    pub fn on_state(&mut self, bytes: &[u8], now: f64) {
        self.frames += 1;
        self.frame_bytes += bytes.len() as u64;
        self.last_frame_at = Some(now);
        let Ok(Value::Object(frame)) = serde_json::from_slice::<Value>(bytes) else {
            return;
        };
        for (host, state) in &frame {
            if !host.bytes().all(|b| b.is_ascii_digit()) {
                continue;
            }
            let entry = self.hosts.entry(host.clone()).or_default();
            let flag = |name: &str| state.get(name).and_then(Value::as_bool).unwrap_or(false);
            entry.is_up = flag("is_up");
            entry.stop = flag("stop");
            entry.v = state.get("v").and_then(Value::as_f64).unwrap_or(0.0);
            entry.loc_quality = state.get("loc_quality").and_then(Value::as_f64);
            entry.loc_lost = flag("loc_lost");
            let seen = state
                .get("last_seen_agv")
                .and_then(Value::as_str)
                .map(str::to_owned);
            if seen != entry.last_seen_agv {
                entry.last_seen_agv = seen;
                entry.seen_changed_at = Some(now);
            }
        }
    }

    /// Takes in one audit message received at `now`.
    pub fn on_audit(&mut self, bytes: &[u8], now: f64) {
        let Ok(record) = AuditRecord::decode(bytes) else {
            return;
        };
        let verdict = match record.verdict {
            Verdict::Accepted => "accepted",
            Verdict::Refused => "refused",
        };
        *self.patches.entry(verdict).or_default() += 1;
        if let Some(kind) = &record.kind {
            // The reason without its host or field, so the label set stays small.
            let reason = kind.split(':').next().unwrap_or("?");
            *self.refused.entry(label(reason)).or_default() += 1;
        }
        self.modules.insert(label(record.sender()), now);
    }

    /// The Prometheus text exposition (format 0.0.4) at `now`.
    pub fn render(&self, now: f64) -> String {
        let mut out = String::new();
        // Writing to a String cannot fail.
        let mut metric = |name: &str, kind: &str, help: &str, samples: Vec<(String, f64)>| {
            let _ = writeln!(out, "# HELP {name} {help}");
            let _ = writeln!(out, "# TYPE {name} {kind}");
            for (labels, value) in samples {
                let _ = writeln!(out, "{name}{labels} {value}");
            }
        };
        let bool01 = |b: bool| if b { 1.0 } else { 0.0 };
        metric(
            "transhumus_frames_total",
            "counter",
            "State frames published by the trajectory and received here.",
            vec![(String::new(), self.frames as f64)],
        );
        metric(
            "transhumus_frame_bytes_total",
            "counter",
            "Bytes of the state frames received.",
            vec![(String::new(), self.frame_bytes as f64)],
        );
        metric(
            "transhumus_seconds_since_last_frame",
            "gauge",
            "Seconds since the last state frame (-1 before the first).",
            vec![(
                String::new(),
                self.last_frame_at.map_or(-1.0, |t| (now - t).max(0.0)),
            )],
        );
        metric(
            "transhumus_patches_total",
            "counter",
            "Pushed frames handled by the trajectory, by verdict (from its audit socket).",
            ["accepted", "refused"]
                .iter()
                .map(|v| {
                    (
                        format!("{{verdict=\"{v}\"}}"),
                        self.patches.get(v).copied().unwrap_or(0) as f64,
                    )
                })
                .collect(),
        );
        metric(
            "transhumus_refused_total",
            "counter",
            "Refused frames by reason (frame, unknown-host, patch, room, destination, unauthorised).",
            self.refused
                .iter()
                .map(|(r, n)| (format!("{{reason=\"{r}\"}}"), *n as f64))
                .collect(),
        );
        let per_host = |f: &dyn Fn(&Host) -> Option<f64>| {
            self.hosts
                .iter()
                .filter_map(|(h, s)| f(s).map(|v| (format!("{{host=\"{h}\"}}"), v)))
                .collect::<Vec<_>>()
        };
        metric(
            "transhumus_host_up",
            "gauge",
            "is_up of each host in the last state (1 up, 0 down).",
            per_host(&|s| Some(bool01(s.is_up))),
        );
        metric(
            "transhumus_host_stop",
            "gauge",
            "stop of each host in the last state (1 stopped).",
            per_host(&|s| Some(bool01(s.stop))),
        );
        metric(
            "transhumus_host_speed",
            "gauge",
            "v of each host in the last state, fraction of the trunk limit.",
            per_host(&|s| Some(s.v)),
        );
        metric(
            "transhumus_host_loc_quality",
            "gauge",
            "loc_quality of each host (from uwb), when published.",
            per_host(&|s| s.loc_quality),
        );
        metric(
            "transhumus_host_loc_lost",
            "gauge",
            "loc_lost of each host (from uwb: 1 when its localisation is lost).",
            per_host(&|s| Some(bool01(s.loc_lost))),
        );
        metric(
            "transhumus_host_seconds_since_seen",
            "gauge",
            "Seconds since the host's last_seen_agv last changed (this process's clock).",
            per_host(&|s| s.seen_changed_at.map(|t| (now - t).max(0.0))),
        );
        metric(
            "transhumus_module_connected",
            "gauge",
            "1 when the module (key name, or address) pushed within the last 10 s.",
            self.modules
                .iter()
                .map(|(m, t)| {
                    (
                        format!("{{module=\"{m}\"}}"),
                        bool01(now - t <= MODULE_SILENT_AFTER),
                    )
                })
                .collect(),
        );
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::audit::Sender;

    #[test]
    fn renders_counters_and_gauges_in_the_text_format() {
        let mut m = Metrics::default();
        let state = |seen: &str, up: bool| {
            serde_json::json!({"2": {"host": 2, "is_up": up, "stop": true, "v": 0.25, "loc_quality": 0.9,
                                      "last_seen_agv": seen}, "trajectory": "sapflow"})
            .to_string()
        };
        m.on_state(state("a", true).as_bytes(), 100.0);
        m.on_state(state("a", false).as_bytes(), 105.0);
        let sim = Sender {
            peer: Some("127.0.0.1".into()),
            client: Some("sim".into()),
        };
        m.on_audit(
            &AuditRecord::accepted(b"[2,{\"x\":1}]", 0.0, &sim, false).encode(),
            101.0,
        );
        m.on_audit(
            &AuditRecord::refused(b"[2,{}]", 0.0, &sim, "patch:2:v".into(), "r".into()).encode(),
            102.0,
        );
        let text = m.render(110.0);
        for line in [
            "transhumus_frames_total 2",
            "transhumus_seconds_since_last_frame 5",
            "transhumus_patches_total{verdict=\"accepted\"} 1",
            "transhumus_patches_total{verdict=\"refused\"} 1",
            "transhumus_refused_total{reason=\"patch\"} 1",
            "transhumus_host_up{host=\"2\"} 0",
            "transhumus_host_stop{host=\"2\"} 1",
            "transhumus_host_speed{host=\"2\"} 0.25",
            "transhumus_host_loc_quality{host=\"2\"} 0.9",
            "transhumus_host_loc_lost{host=\"2\"} 0",
            "transhumus_host_seconds_since_seen{host=\"2\"} 10",
            "transhumus_module_connected{module=\"sim\"} 1",
            "# TYPE transhumus_frames_total counter",
        ] {
            assert!(
                text.lines().any(|l| l == line),
                "missing `{line}` in\n{text}"
            );
        }
        assert!(m
            .render(200.0)
            .contains("transhumus_module_connected{module=\"sim\"} 0"));
    }

    #[test]
    fn labels_cannot_break_the_format() {
        assert_eq!(label("a\"b\nc}d"), "a_b_c_d");
        assert_eq!(label(&"x".repeat(100)).len(), 64);
    }
}
