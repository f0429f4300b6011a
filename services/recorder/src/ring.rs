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

/// Messages are gathered this long before they are compressed into one block, ns.
pub const BLOCK_NS: u64 = 1_000_000_000;
/// zstd level of the ring's blocks (JSON frames shrink about tenfold).
const BLOCK_LEVEL: i32 = 3;

type Item = (Channel, u64, Vec<u8>);

/// Bytes of a message's header in a block: channel (1), receive time (8), length (4).
const HEADER: usize = 13;

/// About a second of messages, zstd-compressed. `data` holds exactly its compressed bytes (its
/// capacity is its length), so what the ring counts is what it holds.
#[derive(Debug)]
struct Block {
    /// Receive time of its last message, ns.
    last: u64,
    count: usize,
    data: Box<[u8]>,
}

/// Compresses blocks with one zstd context and two buffers kept from one second to the next.
///
/// Before, each second built a new context (a few hundred kB of workspace, allocated and freed) and
/// kept zstd's output vector, whose capacity is the *bound* of the compressed size (larger than the
/// raw input): the ring then held more than the raw messages, and the churn of large blocks beside
/// long-lived ones fragmented the heap (47 MB peak RSS for `--ring 15m`, BENCHMARKS.md).
struct Sealer {
    /// Made at the first block (creating one can fail only when memory is short: that second is
    /// then lost, as a failed compression is).
    compressor: Option<zstd::bulk::Compressor<'static>>,
    raw: Vec<u8>,
    out: Vec<u8>,
}

impl std::fmt::Debug for Sealer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sealer")
            .field("raw", &self.raw.capacity())
            .field("out", &self.out.capacity())
            .finish_non_exhaustive()
    }
}

impl Sealer {
    fn new() -> Sealer {
        Sealer {
            compressor: None,
            raw: Vec::new(),
            out: Vec::new(),
        }
    }

    fn seal<'a>(&mut self, items: impl Iterator<Item = &'a Item>) -> Option<Block> {
        self.raw.clear();
        let mut count = 0;
        let mut last = None;
        for (channel, t, data) in items {
            self.raw.push(match channel {
                Channel::State => 0,
                Channel::Patches => 1,
            });
            self.raw.extend_from_slice(&t.to_le_bytes());
            self.raw
                .extend_from_slice(&u32::try_from(data.len()).ok()?.to_le_bytes());
            self.raw.extend_from_slice(data);
            count += 1;
            last = Some(*t);
        }
        let bound = zstd::zstd_safe::compress_bound(self.raw.len());
        self.out.clear();
        self.out.reserve(bound);
        if self.compressor.is_none() {
            self.compressor = zstd::bulk::Compressor::new(BLOCK_LEVEL).ok();
        }
        self.compressor
            .as_mut()?
            .compress_to_buffer(self.raw.as_slice(), &mut self.out)
            .ok()?;
        Some(Block {
            last: last?,
            count,
            // An exact copy: the scratch buffers stay for the next second.
            data: self.out.as_slice().into(),
        })
    }
}

/// The messages of a block, decompressed (one block at a time, so an incident file is written
/// without holding the whole ring decompressed).
fn unseal(block: &Block) -> Vec<Item> {
    // The block was written by `Sealer::seal` in this process: a failure is a bug, and yields nothing.
    let Ok(raw) = zstd::stream::decode_all(&*block.data) else {
        return Vec::new();
    };
    let mut out = Vec::with_capacity(block.count);
    let mut rest = raw.as_slice();
    while rest.len() >= HEADER {
        let channel = if rest[0] == 0 {
            Channel::State
        } else {
            Channel::Patches
        };
        let t = u64::from_le_bytes(rest[1..9].try_into().unwrap_or_default());
        let n = u32::from_le_bytes(rest[9..HEADER].try_into().unwrap_or_default()) as usize;
        let Some(data) = rest.get(HEADER..HEADER + n) else {
            break;
        };
        out.push((channel, t, data.to_vec()));
        rest = &rest[HEADER + n..];
    }
    out
}

/// The last `window` of messages, bounded in bytes too. Messages are kept as they come for about a
/// second, then compressed by the second (zstd), so 15 minutes of the Biennale fit in a few MB.
#[derive(Debug)]
pub struct Ring {
    window: u64,
    max_bytes: usize,
    sealed: VecDeque<Block>,
    sealed_bytes: usize,
    open: VecDeque<Item>,
    open_bytes: usize,
    latest: u64,
    sealer: Sealer,
}

impl Ring {
    /// Keeps `window_ns` of messages, at most `max_bytes` of them (compressed; the oldest go first).
    pub fn new(window_ns: u64, max_bytes: usize) -> Ring {
        Ring {
            window: window_ns,
            max_bytes,
            sealed: VecDeque::new(),
            sealed_bytes: 0,
            open: VecDeque::new(),
            open_bytes: 0,
            latest: 0,
            sealer: Sealer::new(),
        }
    }

    /// Adds a message received at `now` (ns) and forgets what fell out of the window or the budget.
    pub fn push(&mut self, channel: Channel, now: u64, data: Vec<u8>) {
        if self
            .open
            .front()
            .is_some_and(|(_, t, _)| now.saturating_sub(*t) >= BLOCK_NS)
        {
            if let Some(block) = self.sealer.seal(self.open.iter()) {
                self.sealed_bytes += block.data.len();
                self.sealed.push_back(block);
            }
            self.open.clear();
            self.open_bytes = 0;
        }
        self.latest = self.latest.max(now);
        self.open_bytes += data.len();
        self.open.push_back((channel, now, data));
        let oldest = self.oldest();
        while let Some(block) = self.sealed.front() {
            if block.last >= oldest && self.bytes() <= self.max_bytes {
                break;
            }
            self.sealed_bytes -= block.data.len();
            self.sealed.pop_front();
        }
        while let Some((_, t, data)) = self.open.front() {
            if *t >= oldest && self.bytes() <= self.max_bytes {
                break;
            }
            self.open_bytes -= data.len();
            self.open.pop_front();
        }
    }

    fn oldest(&self) -> u64 {
        self.latest.saturating_sub(self.window)
    }

    /// The kept messages within the window, oldest first, decompressed one block at a time as the
    /// iterator goes.
    pub fn items(&self) -> impl Iterator<Item = Item> + '_ {
        let oldest = self.oldest();
        self.sealed
            .iter()
            .flat_map(unseal)
            .chain(self.open.iter().cloned())
            .filter(move |(_, t, _)| *t >= oldest)
    }

    /// Bytes held (compressed blocks plus the messages of the current second).
    pub fn bytes(&self) -> usize {
        self.sealed_bytes + self.open_bytes
    }

    /// Messages held (some may be just out of the window until their block goes).
    pub fn len(&self) -> usize {
        self.sealed.iter().map(|b| b.count).sum::<usize>() + self.open.len()
    }

    /// Whether nothing is held.
    pub fn is_empty(&self) -> bool {
        self.sealed.is_empty() && self.open.is_empty()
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

    #[test]
    fn whole_seconds_are_compressed_and_read_back_in_order() {
        let mut ring = Ring::new(60 * BLOCK_NS, usize::MAX);
        let mut sent = Vec::new();
        for i in 0..50u64 {
            let t = i * BLOCK_NS / 10;
            let data = format!(r#"{{"2":{{"host":2,"x":{i},"status":"Running (simulated)"}}}}"#)
                .into_bytes();
            let channel = if i % 3 == 0 {
                Channel::Patches
            } else {
                Channel::State
            };
            sent.push((channel, t, data.clone()));
            ring.push(channel, t, data);
        }
        assert_eq!(ring.items().collect::<Vec<_>>(), sent);
        let raw: usize = sent.iter().map(|i| i.2.len()).sum();
        assert!(ring.bytes() * 2 < raw, "{} of {raw} bytes", ring.bytes());
        // The window drops whole old blocks and trims the rest.
        let mut short = Ring::new(2 * BLOCK_NS, usize::MAX);
        for (channel, t, data) in &sent {
            short.push(*channel, *t, data.clone());
        }
        let items: Vec<Item> = short.items().collect();
        assert_eq!(items.first().map(|i| i.1), Some(29 * BLOCK_NS / 10));
        assert_eq!(items.last().map(|i| i.1), Some(49 * BLOCK_NS / 10));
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
