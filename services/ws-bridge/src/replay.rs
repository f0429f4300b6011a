//! Replay mode (`ws-bridge --replay FILE.mcap`): the dashboard shows a recording instead of the bus.
//!
//! [`Timeline`] holds the recorded state frames and the incident marks (where an alert of the shared
//! rules appears in the recording); [`Playhead`] is where the replay is, at which speed, playing or
//! paused, on a clock passed in. [`AuditEntry`] is a recorded command of the audit channel (who
//! commanded what), listed beside the frame shown. [`run_player`] is the thread that feeds the frame under the playhead
//! into the [`Bridge`] as if it had come from the bus. Nothing here opens a socket: a replaying bridge
//! never connects to a trajectory, and it refuses every command.

use std::collections::BTreeSet;
use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::Serialize;
use serde_json::{json, Value};
use tracing::warn;
use transhumus_alerts::{refused_operator, AlertWatch, Rules};
use transhumus_bus::Shutdown;
use transhumus_proto::audit::{AuditRecord, Verdict};
use transhumus_proto::auth::OPERATOR_FIELDS;
use transhumus_proto::wire::Snapshot;
use transhumus_recorder::file::FileError;
use transhumus_recorder::replay::{read_recording, Frame};

use crate::bridge::Bridge;

/// Speeds the page offers, recorded seconds per second.
pub const SPEEDS: &[f64] = &[1.0, 10.0, 60.0, 600.0];
/// Most incident marks kept (the first ones).
pub const MAX_INCIDENTS: usize = 1000;
/// Most recorded commands kept (the first ones; the page says when some were left out).
pub const MAX_AUDIT: usize = 100_000;
/// Recorded commands sent with each state: the newest up to the frame shown.
pub const AUDIT_SHOWN: usize = 12;
/// Longest patch text of a listed command, characters (a plan request carries a map).
const PATCH_TEXT_MAX: usize = 160;

/// One recorded command of the audit channel (`patches`): a patch that named an operator field
/// (`stop`, `destination`, `boost`, …), merged or refused, or any refused patch. The modules'
/// routine merged patches (poses, sap flow) are left out: they would drown the commands.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AuditEntry {
    /// Receive time, ns since the Unix epoch (to find the entries up to a frame).
    #[serde(skip)]
    pub log_time: u64,
    /// Receive time, seconds since the Unix epoch.
    pub at: f64,
    /// What the frame addressed: a host id, `room`, or `?`.
    pub host: String,
    /// Who sent it: the key's name, else the peer address, else `unknown`.
    pub sender: String,
    /// Merged (`true`) or refused.
    pub accepted: bool,
    /// The fields the patch named.
    pub fields: Vec<String>,
    /// The patch as compact JSON, cut at 160 characters.
    pub patch: String,
    /// Refused only: why.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

impl AuditEntry {
    /// The entry of an audited frame received at `log_time` (ns), or `None` for a routine merged
    /// module patch.
    pub fn of(record: &AuditRecord, log_time: u64) -> Option<AuditEntry> {
        let accepted = record.verdict == Verdict::Accepted;
        let fields: Vec<String> = record.fields().into_iter().map(str::to_owned).collect();
        let operator = fields.iter().any(|f| OPERATOR_FIELDS.contains(&f.as_str()));
        if accepted && !operator {
            return None;
        }
        let patch = match (&record.frame, &record.raw) {
            (Some(frame), _) => frame
                .as_array()
                .and_then(|a| a.get(1))
                .unwrap_or(frame)
                .to_string(),
            (None, Some(raw)) => raw.clone(),
            (None, None) => String::new(),
        };
        let patch = if patch.chars().count() > PATCH_TEXT_MAX {
            let cut: String = patch.chars().take(PATCH_TEXT_MAX).collect();
            format!("{cut}…")
        } else {
            patch
        };
        Some(AuditEntry {
            log_time,
            at: log_time as f64 / 1e9,
            host: record.target().unwrap_or_else(|| "?".into()),
            sender: record.sender().to_owned(),
            accepted,
            fields,
            patch,
            reason: record.reason.clone(),
        })
    }
}

/// The recorded commands of `patches` (in receive order), at most [`MAX_AUDIT`], and how many there
/// were in all.
pub fn audit_entries(patches: &[Frame]) -> (Vec<AuditEntry>, usize) {
    let mut out = Vec::new();
    let mut total = 0;
    for patch in patches {
        let Some(entry) = AuditRecord::decode(&patch.bytes)
            .ok()
            .and_then(|r| AuditEntry::of(&r, patch.log_time))
        else {
            continue;
        };
        total += 1;
        if out.len() < MAX_AUDIT {
            out.push(entry);
        }
    }
    out.sort_by_key(|e| e.log_time);
    (out, total)
}

/// Where an alert appears in the recording.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Incident {
    /// When, seconds since the Unix epoch (receive time of the frame).
    pub at: f64,
    /// `host:kind`.
    pub key: String,
    /// The rule's wire name.
    pub kind: &'static str,
    /// What the operator reads.
    pub text: String,
}

/// A recording ready to be played.
#[derive(Debug)]
pub struct Timeline {
    /// The file's name, for the banner.
    pub name: String,
    /// The state frames in receive order.
    pub frames: Vec<Frame>,
    /// Whether the file was cut short (read up to the crash).
    pub cut_short: bool,
    /// The incident marks.
    pub incidents: Vec<Incident>,
    /// The recorded commands, in receive order ([`audit_entries`]).
    pub audit: Vec<AuditEntry>,
    /// How many recorded commands there were (more than `audit` holds past [`MAX_AUDIT`]).
    pub audit_total: usize,
}

/// Why a recording cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum TimelineError {
    /// Unreadable file.
    #[error(transparent)]
    File(#[from] FileError),
    /// No state in it.
    #[error("{0} holds no state frame to replay")]
    Empty(String),
}

impl Timeline {
    /// Reads `path` and marks its incidents with `rules`.
    pub fn load(path: &Path, rules: &Rules) -> Result<Timeline, TimelineError> {
        let recorded = read_recording(path)?;
        let (frames, cut_short) = (recorded.states, recorded.truncated);
        let name = path.file_name().map_or_else(
            || path.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        if frames.is_empty() {
            return Err(TimelineError::Empty(path.display().to_string()));
        }
        let incidents = incidents(&frames, &recorded.patches, rules);
        let (audit, audit_total) = audit_entries(&recorded.patches);
        Ok(Timeline {
            name,
            frames,
            cut_short,
            incidents,
            audit,
            audit_total,
        })
    }

    /// Receive time of the first frame, ns.
    pub fn start(&self) -> u64 {
        self.frames.first().map_or(0, |f| f.log_time)
    }

    /// Receive time of the last frame, ns.
    pub fn end(&self) -> u64 {
        self.frames.last().map_or(0, |f| f.log_time)
    }

    /// The index of the frame shown at `position` (the last one received at or before it).
    pub fn index_at(&self, position: u64) -> usize {
        self.frames
            .partition_point(|f| f.log_time <= position)
            .saturating_sub(1)
    }

    /// The newest `n` recorded commands received at or before `position` (ns), newest first.
    pub fn audit_before(&self, position: u64, n: usize) -> Vec<&AuditEntry> {
        let end = self.audit.partition_point(|e| e.log_time <= position);
        self.audit[end.saturating_sub(n)..end]
            .iter()
            .rev()
            .collect()
    }

    /// What the page needs to draw the timeline (sent once, in the site message).
    pub fn info(&self) -> Value {
        json!({
            "file": self.name,
            "start": self.start() as f64 / 1e9,
            "end": self.end() as f64 / 1e9,
            "frames": self.frames.len(),
            "cut_short": self.cut_short,
            "speeds": SPEEDS,
            "incidents": self.incidents,
            "audit_total": self.audit_total,
            "audit_kept": self.audit.len(),
        })
    }
}

/// The incident marks, in time order: where an alert key appears that the previous frame did not
/// have (the first frame is the baseline), and each refused operator command of the audit — what
/// `record --dump-on-alert` writes an incident file for.
pub fn incidents(frames: &[Frame], patches: &[Frame], rules: &Rules) -> Vec<Incident> {
    let mut watch = AlertWatch::default();
    let mut before: Option<BTreeSet<String>> = None;
    let mut out = Vec::new();
    for frame in frames {
        let Ok(snapshot) = Snapshot::decode(&frame.bytes) else {
            continue;
        };
        let at = frame.log_time as f64 / 1e9;
        let alerts = watch.update(rules, Some(&snapshot), Some(0.0), at);
        let keys: BTreeSet<String> = alerts.iter().map(|a| a.key.clone()).collect();
        if let Some(before) = &before {
            for a in alerts.iter().filter(|a| !before.contains(&a.key)) {
                if out.len() < MAX_INCIDENTS {
                    out.push(Incident {
                        at,
                        key: a.key.clone(),
                        kind: a.kind.name(),
                        text: a.text.clone(),
                    });
                }
            }
        }
        before = Some(keys);
    }
    for patch in patches {
        let Some(c) = AuditRecord::decode(&patch.bytes)
            .ok()
            .and_then(|r| refused_operator(&r))
        else {
            continue;
        };
        if out.len() < MAX_INCIDENTS {
            out.push(Incident {
                at: patch.log_time as f64 / 1e9,
                key: c.key(),
                kind: c.kind.name(),
                text: c.text,
            });
        }
    }
    out.sort_by(|a, b| a.at.total_cmp(&b.at));
    out
}

/// Where the replay is: a recorded time anchored to a moment of the bridge's clock, a speed, and
/// whether it plays. Pure: every method takes `now`.
#[derive(Debug, Clone, PartialEq)]
pub struct Playhead {
    start: u64,
    end: u64,
    /// Recorded time (ns) at `anchor`.
    at: u64,
    anchor: Instant,
    /// Recorded seconds per second.
    speed: f64,
    playing: bool,
    /// Bumped at each seek, so the player knows to start over from the new place.
    generation: u64,
}

impl Playhead {
    /// A playhead at the start of `[start, end]`, playing at `speed`.
    pub fn new(start: u64, end: u64, speed: f64, now: Instant) -> Playhead {
        Playhead {
            start,
            end,
            at: start,
            anchor: now,
            speed,
            playing: true,
            generation: 0,
        }
    }

    /// The recorded time shown at `now`, ns (stops at the end).
    pub fn position(&self, now: Instant) -> u64 {
        if !self.playing {
            return self.at;
        }
        let elapsed = now.saturating_duration_since(self.anchor).as_secs_f64() * self.speed;
        let advanced = self.at.saturating_add((elapsed * 1e9) as u64);
        advanced.min(self.end)
    }

    /// Whether it plays (false once paused or at the end).
    pub fn playing(&self, now: Instant) -> bool {
        self.playing && self.position(now) < self.end
    }

    /// The speed.
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// The seek counter.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    fn rebase(&mut self, now: Instant) {
        self.at = self.position(now);
        self.anchor = now;
    }

    /// Plays from where it is (from the start again when at the end).
    pub fn play(&mut self, now: Instant) {
        self.rebase(now);
        if self.at >= self.end {
            self.seek(self.start, now);
        }
        self.playing = true;
    }

    /// Pauses where it is.
    pub fn pause(&mut self, now: Instant) {
        self.rebase(now);
        self.playing = false;
    }

    /// Jumps to the recorded time `to` (clamped to the recording).
    pub fn seek(&mut self, to: u64, now: Instant) {
        self.at = to.clamp(self.start, self.end);
        self.anchor = now;
        self.generation += 1;
    }

    /// Changes the speed, keeping the position.
    pub fn set_speed(&mut self, speed: f64, now: Instant) {
        self.rebase(now);
        self.speed = speed;
    }
}

/// A control message of the page's timeline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Control {
    /// Play.
    Play,
    /// Pause.
    Pause,
    /// Jump to this recorded time, seconds since the Unix epoch.
    Seek(f64),
    /// Play at this speed (one of [`SPEEDS`]).
    Speed(f64),
}

impl Control {
    /// Applies the control to `head` at `now`.
    pub fn apply(self, head: &mut Playhead, now: Instant) {
        match self {
            Control::Play => head.play(now),
            Control::Pause => head.pause(now),
            Control::Seek(at) => head.seek((at.max(0.0) * 1e9) as u64, now),
            Control::Speed(speed) => head.set_speed(speed, now),
        }
    }
}

/// Longest sleep of the player between two looks at the playhead.
const TICK: Duration = Duration::from_millis(20);
/// When more frames than this are due at once (a seek, a high speed), only the last is fed.
const MAX_CATCH_UP: usize = 200;

/// Feeds the frame under the playhead into `bridge` until shutdown: each frame due since the last
/// look (the last one only when many are due at once); after a seek, the bridge's traces and
/// alerts start over.
pub fn run_player(timeline: Arc<Timeline>, bridge: Arc<Bridge>, shutdown: Shutdown) {
    let mut shown: Option<usize> = None;
    let mut generation = u64::MAX;
    while !shutdown.requested() {
        let now = Instant::now();
        let Some((position, g)) = bridge.replay_position(now) else {
            warn!("the bridge is not in replay mode: player stops");
            return;
        };
        if g != generation {
            generation = g;
            if shown.is_some() {
                bridge.rewind();
            }
            shown = None;
        }
        let target = timeline.index_at(position);
        let from = match shown {
            Some(i) if i <= target => i + 1,
            _ => target,
        };
        let from = from.max(target.saturating_sub(MAX_CATCH_UP - 1));
        for index in from..=target {
            let frame = &timeline.frames[index];
            match Snapshot::decode(&frame.bytes) {
                Ok(snapshot) => bridge.observe_recorded(snapshot, now, frame.log_time),
                Err(e) => warn!(index, "unreadable recorded state: {e}"),
            }
        }
        if from <= target {
            shown = Some(target);
            let audit = timeline.audit_before(timeline.frames[target].log_time, AUDIT_SHOWN);
            bridge.observe_recorded_audit(json!(audit));
        }
        std::thread::sleep(TICK);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: u64 = 1_000_000_000;

    #[test]
    fn the_playhead_plays_pauses_seeks_and_stops_at_the_end() {
        let t0 = Instant::now();
        let mut head = Playhead::new(100 * S, 200 * S, 10.0, t0);
        assert_eq!(head.position(t0 + Duration::from_secs(2)), 120 * S);
        head.pause(t0 + Duration::from_secs(2));
        assert_eq!(head.position(t0 + Duration::from_secs(9)), 120 * S);
        head.set_speed(60.0, t0 + Duration::from_secs(9));
        head.play(t0 + Duration::from_secs(10));
        assert_eq!(head.position(t0 + Duration::from_secs(11)), 180 * S);
        assert_eq!(
            head.position(t0 + Duration::from_secs(60)),
            200 * S,
            "stops at the end"
        );
        assert!(!head.playing(t0 + Duration::from_secs(60)));
        Control::Seek(50.0).apply(&mut head, t0 + Duration::from_secs(60));
        assert_eq!(
            head.position(t0 + Duration::from_secs(60)),
            100 * S,
            "clamped"
        );
        assert_eq!(head.generation(), 1);
        // Play at the end starts over.
        let mut done = Playhead::new(0, S, 1.0, t0);
        done.play(t0 + Duration::from_secs(5));
        assert_eq!(done.position(t0 + Duration::from_secs(5)), 0);
    }

    fn frame(t: u64, stop: bool) -> Frame {
        let mut s = Snapshot::default();
        let mut a = transhumus_proto::wire::AgvState::new(2);
        a.is_up = true;
        a.inside = true;
        a.errors = "-".into();
        a.stop = stop;
        s.agvs.insert(2, a);
        Frame {
            log_time: t,
            bytes: s.encode(),
        }
    }

    #[test]
    fn incidents_mark_where_an_alert_appears_and_frames_are_found_by_time() {
        let frames = vec![
            frame(S, true),
            frame(2 * S, false),
            frame(3 * S, true),
            frame(4 * S, true),
        ];
        let sender = transhumus_proto::audit::Sender {
            peer: Some("127.0.0.1".into()),
            client: None,
        };
        let refused = Frame {
            log_time: 2 * S + S / 2,
            bytes: AuditRecord::refused(
                br#"[2,{"stop":false}]"#,
                2.5,
                &sender,
                "unauthorised".into(),
                "may not".into(),
            )
            .encode(),
        };
        let marks = incidents(&frames, &[refused], &Rules::default());
        assert_eq!(marks.len(), 2, "{marks:?}");
        assert_eq!((marks[0].at, marks[0].kind), (2.5, "refused_operator"));
        assert_eq!((marks[1].at, marks[1].kind), (3.0, "stop"));
        let timeline = Timeline {
            name: "t".into(),
            frames,
            cut_short: false,
            incidents: marks,
            audit: Vec::new(),
            audit_total: 0,
        };
        assert_eq!(timeline.index_at(0), 0);
        assert_eq!(timeline.index_at(2 * S), 1);
        assert_eq!(timeline.index_at(3 * S - 1), 1);
        assert_eq!(timeline.index_at(9 * S), 3);
        assert_eq!(timeline.info()["start"], 1.0);
    }

    fn audited(t: u64, record: &AuditRecord) -> Frame {
        Frame {
            log_time: t,
            bytes: record.encode(),
        }
    }

    #[test]
    fn the_recorded_commands_are_listed_up_to_the_frame_shown_newest_first() {
        let operator = transhumus_proto::audit::Sender {
            peer: Some("127.0.0.7".into()),
            client: Some("operator".into()),
        };
        let module = transhumus_proto::audit::Sender {
            peer: Some("127.0.0.1".into()),
            client: Some("sim".into()),
        };
        let long = format!(
            r#"[10,{{"destination":[1,2],"note":"{}"}}]"#,
            "x".repeat(400)
        );
        let patches = vec![
            // A module's routine pose: left out.
            audited(
                S,
                &AuditRecord::accepted(br#"[2,{"x":1.5}]"#, 1.0, &module, false),
            ),
            audited(
                2 * S,
                &AuditRecord::accepted(br#"[3,{"stop":true}]"#, 2.0, &operator, true),
            ),
            audited(
                3 * S,
                &AuditRecord::refused(
                    br#"[2,{"boost":true}]"#,
                    3.0,
                    &module,
                    "unauthorised:sim".into(),
                    "client `sim` may not set operator field `boost`".into(),
                ),
            ),
            audited(
                4 * S,
                &AuditRecord::accepted(long.as_bytes(), 4.0, &operator, false),
            ),
            // Not an audit record at all: skipped.
            Frame {
                log_time: 5 * S,
                bytes: b"not json".to_vec(),
            },
        ];
        let (audit, total) = audit_entries(&patches);
        assert_eq!(total, 3);
        let stop = &audit[0];
        assert_eq!(
            (stop.host.as_str(), stop.sender.as_str(), stop.accepted),
            ("3", "operator", true)
        );
        assert_eq!(stop.fields, ["stop"]);
        assert_eq!(stop.patch, r#"{"stop":true}"#);
        let refused = &audit[1];
        assert!(!refused.accepted);
        assert_eq!(refused.sender, "sim");
        assert!(refused
            .reason
            .as_deref()
            .is_some_and(|r| r.contains("may not")));
        assert_eq!(audit[2].patch.chars().count(), PATCH_TEXT_MAX + 1);
        assert!(audit[2].patch.ends_with('…'));
        let timeline = Timeline {
            name: "t".into(),
            frames: vec![frame(S, false)],
            cut_short: false,
            incidents: Vec::new(),
            audit,
            audit_total: total,
        };
        assert!(timeline.audit_before(2 * S - 1, 5).is_empty());
        let at = |v: Vec<&AuditEntry>| v.iter().map(|e| e.log_time / S).collect::<Vec<_>>();
        assert_eq!(at(timeline.audit_before(2 * S, 5)), [2]);
        assert_eq!(at(timeline.audit_before(9 * S, 5)), [4, 3, 2]);
        assert_eq!(at(timeline.audit_before(9 * S, 2)), [4, 3]);
        let shown = json!(timeline.audit_before(3 * S, 5));
        assert_eq!(shown[0]["at"], 3.0);
        assert!(shown[0].get("log_time").is_none());
        assert_eq!(shown[1]["reason"], Value::Null);
        assert_eq!(timeline.info()["audit_total"], 3);
    }
}
