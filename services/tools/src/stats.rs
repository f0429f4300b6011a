//! `tap --stats`: bus statistics over one window, like `ros2 topic hz` / `bw`: the state frames' rate
//! and sizes, the audited patches per host, per field and sender, refusals by reason, and the
//! push→publish latency of a probe patch. Pure: bytes and durations in, a text report out.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::time::Duration;

use transhumus_proto::audit::{AuditRecord, Verdict};

/// Counters of one window.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Stats {
    /// State frames received.
    pub frames: u64,
    /// Their total size, bytes.
    pub frame_bytes: u64,
    /// The largest, bytes.
    pub frame_max: usize,
    /// The smallest, bytes (0 before the first).
    pub frame_min: usize,
    /// Accepted patches per target (host id, or `room`).
    pub per_host: BTreeMap<String, u64>,
    /// Accepted patches per (field, sender).
    pub per_field: BTreeMap<(String, String), u64>,
    /// Refused frames per (reason kind, sender).
    pub refused: BTreeMap<(String, String), u64>,
    /// Audit messages that could not be read.
    pub unreadable: u64,
    /// Push→publish latencies of the probe patches.
    pub latencies: Vec<Duration>,
}

impl Stats {
    /// Counts one published state frame.
    pub fn on_state(&mut self, bytes: &[u8]) {
        self.frames += 1;
        self.frame_bytes += bytes.len() as u64;
        self.frame_max = self.frame_max.max(bytes.len());
        self.frame_min = if self.frames == 1 {
            bytes.len()
        } else {
            self.frame_min.min(bytes.len())
        };
    }

    /// Counts one audit message.
    pub fn on_audit(&mut self, bytes: &[u8]) {
        let Ok(record) = AuditRecord::decode(bytes) else {
            self.unreadable += 1;
            return;
        };
        let sender = record.sender().to_owned();
        match record.verdict {
            Verdict::Accepted => {
                let target = record.target().unwrap_or_else(|| "?".into());
                *self.per_host.entry(target).or_default() += 1;
                for field in record.fields() {
                    *self
                        .per_field
                        .entry((field.to_owned(), sender.clone()))
                        .or_default() += 1;
                }
            }
            Verdict::Refused => {
                let kind = record.kind.clone().unwrap_or_else(|| "?".into());
                *self.refused.entry((kind, sender)).or_default() += 1;
            }
        }
    }

    /// Records the latency of one probe patch.
    pub fn on_latency(&mut self, latency: Duration) {
        self.latencies.push(latency);
    }

    /// The report of a window that lasted `window`.
    pub fn report(&self, window: Duration) -> String {
        let secs = window.as_secs_f64().max(1e-9);
        let rate = |n: u64| n as f64 / secs;
        let mut out = String::new();
        let avg = self.frame_bytes.checked_div(self.frames).unwrap_or(0);
        // Writing to a String cannot fail.
        let _ = writeln!(
            out,
            "state: {:.1} frames/s, {:.1} kB/s, size min {} avg {} max {} B (window {:.1} s)",
            rate(self.frames),
            rate(self.frame_bytes) / 1e3,
            self.frame_min,
            avg,
            self.frame_max,
            secs
        );
        if !self.latencies.is_empty() {
            let mut sorted = self.latencies.clone();
            sorted.sort_unstable();
            let ms = |d: Duration| d.as_secs_f64() * 1e3;
            let _ = writeln!(
                out,
                "probe push→publish: {} probes, min {:.1} ms, median {:.1} ms, max {:.1} ms",
                sorted.len(),
                ms(sorted[0]),
                ms(sorted[sorted.len() / 2]),
                ms(sorted[sorted.len() - 1])
            );
        }
        let _ = writeln!(out, "patches merged per host:");
        if self.per_host.is_empty() {
            let _ = writeln!(out, "  (none: is the trajectory's audit port reachable?)");
        }
        for (host, n) in &self.per_host {
            let _ = writeln!(out, "  {host:>6}  {:8.1}/s", rate(*n));
        }
        if !self.per_field.is_empty() {
            let _ = writeln!(out, "patches per field and sender:");
        }
        for ((field, sender), n) in &self.per_field {
            let _ = writeln!(out, "  {field:<16} {sender:<20} {:8.1}/s", rate(*n));
        }
        if !self.refused.is_empty() {
            let _ = writeln!(out, "refused by reason and sender:");
        }
        for ((kind, sender), n) in &self.refused {
            let _ = writeln!(out, "  {kind:<28} {sender:<20} {n:6}");
        }
        if self.unreadable > 0 {
            let _ = writeln!(out, "unreadable audit messages: {}", self.unreadable);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::audit::Sender;

    #[test]
    fn counts_rates_sizes_senders_and_refusals() {
        let mut s = Stats::default();
        s.on_state(&[b'x'; 100]);
        s.on_state(&[b'x'; 300]);
        let op = Sender {
            peer: Some("127.0.0.1".into()),
            client: Some("operator".into()),
        };
        let sim = Sender {
            peer: Some("127.0.0.2".into()),
            client: None,
        };
        s.on_audit(&AuditRecord::accepted(br#"[2,{"stop":true}]"#, 0.0, &op, true).encode());
        for _ in 0..4 {
            s.on_audit(&AuditRecord::accepted(br#"[3,{"x":1,"y":2}]"#, 0.0, &sim, false).encode());
        }
        s.on_audit(
            &AuditRecord::refused(b"[9,{}]", 0.0, &sim, "unknown-host:9".into(), "r".into())
                .encode(),
        );
        s.on_audit(b"not an audit");
        s.on_latency(Duration::from_millis(40));
        s.on_latency(Duration::from_millis(10));
        assert_eq!((s.frames, s.frame_min, s.frame_max), (2, 100, 300));
        assert_eq!(s.per_host["2"], 1);
        assert_eq!(s.per_host["3"], 4);
        assert_eq!(s.per_field[&("x".into(), "127.0.0.2".into())], 4);
        assert_eq!(s.per_field[&("stop".into(), "operator".into())], 1);
        assert_eq!(s.refused[&("unknown-host:9".into(), "127.0.0.2".into())], 1);
        assert_eq!(s.unreadable, 1);
        let text = s.report(Duration::from_secs(2));
        assert!(
            text.contains("state: 1.0 frames/s, 0.2 kB/s, size min 100 avg 200 max 300 B"),
            "{text}"
        );
        assert!(
            text.contains("min 10.0 ms, median 40.0 ms, max 40.0 ms"),
            "{text}"
        );
        assert!(
            text.lines()
                .any(|l| l.trim_start().starts_with('3') && l.contains("2.0/s")),
            "{text}"
        );
        assert!(text.contains("unknown-host:9"), "{text}");
    }

    #[test]
    fn an_empty_window_says_what_is_missing() {
        let text = Stats::default().report(Duration::ZERO);
        assert!(text.contains("0.0 frames/s"), "{text}");
        assert!(text.contains("audit port"), "{text}");
    }
}
