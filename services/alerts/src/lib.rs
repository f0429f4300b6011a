//! transhumus-alerts: the mesh's alert rules, one pure function shared by the dashboard and the black box.
//!
//! `ws-bridge` runs them over every state it serves and sends the resulting alerts to every page (so
//! an alert exists while no page is open, and every tablet sees the same list); `record --ring
//! --dump-on-alert` runs the same rules over the frames it receives and writes an incident file when
//! an alert appears; `ws-bridge --replay` runs them over a recording to mark the incidents on its
//! timeline. No socket, no clock, no file: states and `now` in, alerts out.
//!
//! It is not the Prometheus rule file of `deploy/` (that one alerts a phone from `/metrics`).
//!
//! # Layout
//! - [`Rules`]: thresholds and what each host is (tree of a zone, piano, or unknown).
//! - [`conditions`]: the stateless rules, one state in, the conditions that hold out.
//! - [`AlertWatch`]: the rules that need memory (a pose frozen while the wheels turn, a wind reading
//!   that stopped changing) and since when each alert holds.
//! - [`refused_operator`]: the audit rule (a refused frame that named an operator field).
//! - [`AlertBoard`]: the shared list the dashboard shows: active and cleared alerts, and who
//!   acknowledged which, when; [`SavedBoard`] is its file form.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::Value;
use transhumus_proto::audit::{AuditRecord, Verdict};
use transhumus_proto::auth::OPERATOR_FIELDS;
use transhumus_proto::wire::{HostId, Snapshot, Timestamp};

/// Default age after which the state is stale, seconds (a pose frozen for 3× this, at least 10 s,
/// while the wheels turn is "localisation lost").
pub const DEFAULT_STALE_AFTER: f64 = 3.0;
/// Default waiting time after which a tree raises a deadlock alert, seconds.
pub const DEFAULT_DEADLOCK_WAIT: f64 = 120.0;
/// A wind reading that has not changed for this long is stale, seconds.
pub const DEFAULT_WIND_STALE_AFTER: f64 = 5.0;
/// A motor set-point above this (|vm|, the controller's units) counts as "the wheels turn".
pub const DRIVING_VM: f64 = 1.0;
/// A pose that moved less than this is "the same pose", metres.
pub const FROZEN_EPSILON: f64 = 1e-4;

/// What kind of alert (the `kind` of the page's list, and of incident file names).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AlertKind {
    /// No state from the trajectory for longer than the stale age (host `bridge`).
    NoState,
    /// `is_up` false: the host is not seen.
    NotUp,
    /// A tree outside its zone.
    Outside,
    /// A tree reports an error.
    Error,
    /// A tree waiting longer than the deadlock threshold.
    Deadlock,
    /// Localisation lost: said by the status or errors, by `loc_lost`, or a pose frozen while the
    /// wheels turn.
    Localisation,
    /// `anomaly` set (a piano's restraint, a module's report).
    Anomaly,
    /// `stop` set: the host was stopped.
    Stop,
    /// The room's wind reading stopped changing (host `room`).
    WindStale,
    /// The trajectory refused a frame that named an operator field (from the audit).
    RefusedOperator,
}

impl AlertKind {
    /// The wire name (`not_up`, `wind_stale`, …).
    pub fn name(self) -> &'static str {
        match self {
            AlertKind::NoState => "no_state",
            AlertKind::NotUp => "not_up",
            AlertKind::Outside => "outside",
            AlertKind::Error => "error",
            AlertKind::Deadlock => "deadlock",
            AlertKind::Localisation => "localisation",
            AlertKind::Anomaly => "anomaly",
            AlertKind::Stop => "stop",
            AlertKind::WindStale => "wind_stale",
            AlertKind::RefusedOperator => "refused_operator",
        }
    }
}

/// What a host is, for the rules that apply to it and the words of its alerts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Role {
    /// A tree on an AGV, kept inside `zone`.
    Tree {
        /// Its zone's name.
        zone: String,
    },
    /// An offroad piano.
    Piano {
        /// Its name in the site file.
        name: String,
    },
}

/// The thresholds and the hosts' roles.
#[derive(Debug, Clone, PartialEq)]
pub struct Rules {
    /// No state for longer than this is `no_state`, seconds.
    pub stale_after: f64,
    /// Waiting longer than this is `deadlock`, seconds.
    pub deadlock_wait: f64,
    /// A pose frozen this long while the wheels turn is `localisation`, seconds.
    pub frozen_after: f64,
    /// A wind reading unchanged this long is `wind_stale`, seconds.
    pub wind_stale_after: f64,
    /// What each known host is; a host of the bus not listed gets the tree rules but `outside`.
    pub roles: BTreeMap<HostId, Role>,
}

impl Default for Rules {
    fn default() -> Self {
        Rules::new(DEFAULT_STALE_AFTER, DEFAULT_DEADLOCK_WAIT)
    }
}

impl Rules {
    /// Rules with these thresholds (the frozen-pose time follows the stale age) and no known host.
    pub fn new(stale_after: f64, deadlock_wait: f64) -> Rules {
        Rules {
            stale_after,
            deadlock_wait,
            frozen_after: (3.0 * stale_after).max(10.0),
            wind_stale_after: DEFAULT_WIND_STALE_AFTER,
            roles: BTreeMap::new(),
        }
    }

    fn label(&self, host: HostId) -> String {
        match self.roles.get(&host) {
            Some(Role::Piano { name }) => format!("Piano {host} ({name})"),
            _ => format!("AGV {host}"),
        }
    }
}

/// One condition that holds now.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Condition {
    /// The host id, or `bridge` / `room`.
    pub host: String,
    /// Which rule.
    pub kind: AlertKind,
    /// What the operator reads.
    pub text: String,
}

impl Condition {
    fn new(host: impl ToString, kind: AlertKind, text: String) -> Condition {
        Condition {
            host: host.to_string(),
            kind,
            text,
        }
    }

    /// `host:kind`, what identifies an alert over time.
    pub fn key(&self) -> String {
        format!("{}:{}", self.host, self.kind.name())
    }
}

/// An error text that says nothing is wrong.
fn no_error(text: &str) -> bool {
    let t = text.trim();
    t.is_empty() || t == "-" || t == "Not connected"
}

/// Whether a status or error text says the localisation is lost (the words the drivers use:
/// "localisation"/"localization", "ubisense", "lost").
pub fn says_localisation_lost(text: &str) -> bool {
    let t = text.to_lowercase();
    ["localis", "localiz", "ubisense", "lost"]
        .iter()
        .any(|w| t.contains(w))
}

/// The stateless rules over one published state: `age` is how long ago it was received (`None`
/// when no state came yet; the recorder, which evaluates as frames arrive, passes `Some(0.0)`).
pub fn conditions(rules: &Rules, snapshot: Option<&Snapshot>, age: Option<f64>) -> Vec<Condition> {
    let mut out = Vec::new();
    if let Some(age) = age.filter(|a| *a > rules.stale_after) {
        out.push(Condition::new(
            "bridge",
            AlertKind::NoState,
            format!("No state from the trajectory for {age:.0} s"),
        ));
    }
    let Some(snapshot) = snapshot else {
        return out;
    };
    for (&h, s) in &snapshot.agvs {
        let who = rules.label(h);
        let role = rules.roles.get(&h);
        let piano = matches!(role, Some(Role::Piano { .. }));
        if !s.is_up {
            out.push(Condition::new(
                h,
                AlertKind::NotUp,
                format!("{who} not seen (is_up false)"),
            ));
        }
        if s.stop {
            out.push(Condition::new(h, AlertKind::Stop, format!("{who} stopped")));
        }
        if s.anomaly {
            let why = if !no_error(&s.errors) {
                s.errors.trim().to_owned()
            } else {
                match s.restraint.as_deref() {
                    Some(r) if r != "none" => format!("restraint {r}"),
                    _ => String::new(),
                }
            };
            let why = if why.is_empty() {
                why
            } else {
                format!(": {why}")
            };
            out.push(Condition::new(
                h,
                AlertKind::Anomaly,
                format!("{who} anomaly{why}"),
            ));
        }
        if piano {
            continue;
        }
        if let (true, false, Some(Role::Tree { zone })) = (s.is_up, s.inside, role) {
            out.push(Condition::new(
                h,
                AlertKind::Outside,
                format!("{who} outside its zone {zone}"),
            ));
        }
        if s.is_up && !no_error(&s.errors) {
            out.push(Condition::new(
                h,
                AlertKind::Error,
                format!("{who} error: {}", s.errors.trim()),
            ));
        }
        if s.waiting > rules.deadlock_wait {
            out.push(Condition::new(
                h,
                AlertKind::Deadlock,
                format!(
                    "{who} waiting for {:.0} s (deadlock?) — tap the map to give it a destination",
                    s.waiting
                ),
            ));
        }
        let loc_flag = s.extra.get("loc_lost").and_then(Value::as_bool) == Some(true);
        if loc_flag || says_localisation_lost(&format!("{} {}", s.status, s.errors)) {
            out.push(Condition::new(
                h,
                AlertKind::Localisation,
                format!("{who} localisation lost: {}", s.status),
            ));
        }
    }
    out
}

/// The audit rule: a refused frame that named an operator field (somebody tried to steer and was
/// not allowed). `None` for every other record.
pub fn refused_operator(record: &AuditRecord) -> Option<Condition> {
    if record.verdict != Verdict::Refused {
        return None;
    }
    let fields = record.fields();
    let field = fields.iter().find(|f| OPERATOR_FIELDS.contains(f))?;
    Some(Condition {
        host: record.target().unwrap_or_else(|| "?".into()),
        kind: AlertKind::RefusedOperator,
        text: format!(
            "`{field}` from {} refused: {}",
            record.sender(),
            record.reason.as_deref().unwrap_or("?")
        ),
    })
}

/// One alert that holds now.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Alert {
    /// `host:kind`.
    pub key: String,
    /// The host id, or `bridge` / `room`.
    pub host: String,
    /// Which rule.
    pub kind: AlertKind,
    /// Since when it holds without a break, seconds on the caller's clock (the wall clock live,
    /// the recorded time in a replay).
    pub since: f64,
    /// What the operator reads.
    pub text: String,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Still {
    x: f64,
    y: f64,
    since: f64,
}

/// The rules with memory, and since when each alert holds. Feed it every state (or every period)
/// with the time on one clock.
#[derive(Debug, Clone, Default)]
pub struct AlertWatch {
    since: BTreeMap<String, f64>,
    still: BTreeMap<HostId, Still>,
    wind: Option<(Timestamp, f64)>,
}

impl AlertWatch {
    /// A watch that takes over these alerts' start times (a restarted bridge keeps them, so an
    /// acknowledgement still matches its alert).
    pub fn resume(since: impl IntoIterator<Item = (String, f64)>) -> AlertWatch {
        AlertWatch {
            since: since.into_iter().collect(),
            ..AlertWatch::default()
        }
    }

    /// The alerts that hold at `now` (seconds) for this state received `age` seconds ago.
    pub fn update(
        &mut self,
        rules: &Rules,
        snapshot: Option<&Snapshot>,
        age: Option<f64>,
        now: f64,
    ) -> Vec<Alert> {
        let mut held = conditions(rules, snapshot, age);
        if let Some(snapshot) = snapshot {
            held.extend(self.frozen_poses(rules, snapshot, now));
            held.extend(self.wind_stale(rules, snapshot, now));
        }
        let mut since = BTreeMap::new();
        let mut alerts = Vec::with_capacity(held.len());
        for c in held {
            let key = c.key();
            if since.contains_key(&key) {
                continue;
            }
            let start = self.since.get(&key).copied().unwrap_or(now);
            since.insert(key.clone(), start);
            alerts.push(Alert {
                key,
                host: c.host,
                kind: c.kind,
                since: start,
                text: c.text,
            });
        }
        self.since = since;
        alerts
    }

    fn frozen_poses(&mut self, rules: &Rules, snapshot: &Snapshot, now: f64) -> Vec<Condition> {
        let mut out = Vec::new();
        for (&h, s) in &snapshot.agvs {
            if matches!(rules.roles.get(&h), Some(Role::Piano { .. })) {
                continue;
            }
            let driving = s.vm.iter().any(|v| v.abs() > DRIVING_VM);
            let still = self.still.entry(h).or_insert(Still {
                x: s.x,
                y: s.y,
                since: now,
            });
            if (s.x - still.x).hypot(s.y - still.y) > FROZEN_EPSILON || !driving {
                *still = Still {
                    x: s.x,
                    y: s.y,
                    since: now,
                };
            } else if s.is_up && now - still.since > rules.frozen_after {
                out.push(Condition::new(
                    h,
                    AlertKind::Localisation,
                    format!(
                        "{} pose frozen while its wheels turn (localisation lost, or stuck)",
                        rules.label(h)
                    ),
                ));
            }
        }
        out
    }

    fn wind_stale(&mut self, rules: &Rules, snapshot: &Snapshot, now: f64) -> Option<Condition> {
        let Some(wind) = snapshot.room.wind else {
            self.wind = None;
            return None;
        };
        let changed_at = match self.wind {
            Some((at, since)) if at == wind.at => since,
            _ => {
                self.wind = Some((wind.at, now));
                now
            }
        };
        let age = now - changed_at;
        (age > rules.wind_stale_after).then(|| {
            Condition::new(
                "room",
                AlertKind::WindStale,
                format!("Wind stale: no new reading for {age:.0} s"),
            )
        })
    }
}

/// Who acknowledged an alert, and when.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Acknowledgement {
    /// The operator's name the page gave, or the connection's address.
    pub by: String,
    /// When, seconds since the Unix epoch.
    pub at: f64,
}

/// One line of the shared list.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Entry {
    /// The alert (its text as last seen).
    #[serde(flatten)]
    pub alert: Alert,
    /// Whether it still holds.
    pub active: bool,
    /// Who acknowledged it; `None` while nobody did.
    pub acknowledged: Option<Acknowledgement>,
}

/// The list every page shows: an alert stays until it is acknowledged *and* no longer holds; an
/// acknowledged alert that still holds stays, marked with who acknowledged it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AlertBoard {
    entries: Vec<Entry>,
}

/// The board's file form (`ws-bridge --alerts-state`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SavedBoard {
    /// Format version, 1.
    pub version: u32,
    /// The entries, newest first.
    pub entries: Vec<Entry>,
}

/// Why an acknowledgement changed nothing.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum AckMiss {
    /// No alert with this key is on the board.
    Unknown(String),
}

impl std::fmt::Display for AckMiss {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AckMiss::Unknown(key) => write!(f, "no alert `{key}` on the board"),
        }
    }
}

impl AlertBoard {
    /// A board from its file form.
    pub fn restore(saved: SavedBoard) -> AlertBoard {
        AlertBoard {
            entries: saved.entries,
        }
    }

    /// The file form.
    pub fn saved(&self) -> SavedBoard {
        SavedBoard {
            version: 1,
            entries: self.entries.clone(),
        }
    }

    /// The lines, newest first.
    pub fn entries(&self) -> &[Entry] {
        &self.entries
    }

    /// The start times of the active alerts (for [`AlertWatch::resume`]).
    pub fn active_since(&self) -> Vec<(String, f64)> {
        self.entries
            .iter()
            .filter(|e| e.active)
            .map(|e| (e.alert.key.clone(), e.alert.since))
            .collect()
    }

    /// Takes the alerts that hold now. Returns whether the list changed in a way worth saving (a
    /// new alert, one cleared or gone), not merely a text (e.g. a growing age).
    pub fn update(&mut self, active: &[Alert]) -> bool {
        let mut changed = false;
        for e in &mut self.entries {
            let now = active
                .iter()
                .find(|a| a.key == e.alert.key && a.since == e.alert.since);
            match now {
                Some(a) => {
                    e.alert.text.clone_from(&a.text);
                    if !e.active {
                        e.active = true;
                        changed = true;
                    }
                }
                None if e.active => {
                    e.active = false;
                    changed = true;
                }
                None => {}
            }
        }
        let before = self.entries.len();
        self.entries
            .retain(|e| e.active || e.acknowledged.is_none());
        changed |= self.entries.len() != before;
        for a in active.iter().rev() {
            let known = self
                .entries
                .iter()
                .any(|e| e.alert.key == a.key && e.alert.since == a.since);
            if !known {
                self.entries.insert(
                    0,
                    Entry {
                        alert: a.clone(),
                        active: true,
                        acknowledged: None,
                    },
                );
                changed = true;
            }
        }
        changed
    }

    /// Acknowledges every line with `key` (and `since`, when given) not acknowledged yet; cleared
    /// ones leave the board. Returns how many were acknowledged.
    pub fn acknowledge(
        &mut self,
        key: &str,
        since: Option<f64>,
        ack: &Acknowledgement,
    ) -> Result<usize, AckMiss> {
        let mut count = 0;
        let mut found = false;
        for e in &mut self.entries {
            if e.alert.key == key && since.is_none_or(|s| (s - e.alert.since).abs() < 1e-6) {
                found = true;
                if e.acknowledged.is_none() {
                    e.acknowledged = Some(ack.clone());
                    count += 1;
                }
            }
        }
        if !found {
            return Err(AckMiss::Unknown(key.to_owned()));
        }
        self.entries
            .retain(|e| e.active || e.acknowledged.is_none());
        Ok(count)
    }

    /// Acknowledges every line; returns how many.
    pub fn acknowledge_all(&mut self, ack: &Acknowledgement) -> usize {
        let mut count = 0;
        for e in &mut self.entries {
            if e.acknowledged.is_none() {
                e.acknowledged = Some(ack.clone());
                count += 1;
            }
        }
        self.entries.retain(|e| e.active);
        count
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;
    use transhumus_proto::audit::Sender;
    use transhumus_proto::room::Wind;
    use transhumus_proto::wire::AgvState;

    fn rules() -> Rules {
        let mut r = Rules::new(3.0, 120.0);
        r.roles.insert(2, Role::Tree { zone: "A".into() });
        r.roles.insert(
            21,
            Role::Piano {
                name: "gaveau".into(),
            },
        );
        r
    }

    /// A healthy tree 2 (up, inside, no error), changed by `edit`.
    fn tree(edit: impl FnOnce(&mut AgvState)) -> Snapshot {
        let mut s = AgvState::new(2);
        s.is_up = true;
        s.inside = true;
        s.errors = "-".into();
        s.status = "moving".into();
        edit(&mut s);
        let mut snapshot = Snapshot::default();
        snapshot.agvs.insert(2, s);
        snapshot
    }

    fn kinds(snapshot: &Snapshot) -> Vec<&'static str> {
        conditions(&rules(), Some(snapshot), Some(0.0))
            .iter()
            .map(|c| c.kind.name())
            .collect()
    }

    #[test]
    fn a_healthy_tree_raises_nothing() {
        assert!(kinds(&tree(|_| {})).is_empty());
    }

    #[test]
    fn no_state_after_the_stale_age() {
        let c = conditions(&rules(), None, Some(4.2));
        assert_eq!(c.len(), 1);
        assert_eq!(
            (c[0].host.as_str(), c[0].kind),
            ("bridge", AlertKind::NoState)
        );
        assert_eq!(c[0].text, "No state from the trajectory for 4 s");
        assert!(conditions(&rules(), None, Some(2.9)).is_empty());
        assert!(conditions(&rules(), None, None).is_empty());
    }

    #[test]
    fn not_up_says_not_seen_and_hides_errors_and_outside() {
        let s = tree(|s| {
            s.is_up = false;
            s.inside = false;
            s.errors = "motor fault".into();
        });
        let c = conditions(&rules(), Some(&s), Some(0.0));
        assert_eq!(c.len(), 1, "{c:?}");
        assert_eq!(c[0].text, "AGV 2 not seen (is_up false)");
        assert_eq!(c[0].key(), "2:not_up");
    }

    #[test]
    fn outside_only_for_a_tree_of_a_known_zone() {
        assert_eq!(kinds(&tree(|s| s.inside = false)), ["outside"]);
        let mut unknown = tree(|s| s.inside = false);
        let state = unknown.agvs.remove(&2).map(|mut s| {
            s.host = 9;
            s
        });
        unknown.agvs.insert(9, state.expect("state"));
        assert!(kinds(&unknown).is_empty());
    }

    #[test]
    fn errors_other_than_the_placeholders() {
        assert_eq!(kinds(&tree(|s| s.errors = "motor fault".into())), ["error"]);
        for quiet in ["", " - ", "Not connected"] {
            assert!(
                kinds(&tree(|s| s.errors = quiet.into())).is_empty(),
                "{quiet:?}"
            );
        }
    }

    #[test]
    fn deadlock_past_the_waiting_threshold() {
        assert!(kinds(&tree(|s| s.waiting = 120.0)).is_empty());
        let c = conditions(&rules(), Some(&tree(|s| s.waiting = 121.0)), Some(0.0));
        assert_eq!(c[0].kind, AlertKind::Deadlock);
        assert!(c[0].text.contains("waiting for 121 s"), "{}", c[0].text);
    }

    #[test]
    fn localisation_from_the_words_or_the_flag() {
        for status in [
            "Localisation lost",
            "no LOCALIZATION",
            "ubisense silent",
            "tag lost",
        ] {
            assert_eq!(
                kinds(&tree(|s| s.status = status.into())),
                ["localisation"],
                "{status}"
            );
        }
        assert_eq!(
            kinds(&tree(|s| {
                s.extra.insert("loc_lost".into(), json!(true));
            })),
            ["localisation"]
        );
        assert!(kinds(&tree(|s| s.status = "local shade".into())).is_empty());
    }

    #[test]
    fn stop_and_anomaly_with_their_reason() {
        assert_eq!(kinds(&tree(|s| s.stop = true)), ["stop"]);
        let mut piano = AgvState::new(21);
        piano.is_up = true;
        piano.anomaly = true;
        piano.restraint = Some("blocked".into());
        // Pianos have no zone, no error or deadlock rule: `inside` false is not an alert.
        let mut s = Snapshot::default();
        s.agvs.insert(21, piano);
        let c = conditions(&rules(), Some(&s), Some(0.0));
        assert_eq!(c.len(), 1, "{c:?}");
        assert_eq!(c[0].text, "Piano 21 (gaveau) anomaly: restraint blocked");
    }

    #[test]
    fn a_pose_frozen_while_driving_is_localisation_lost() {
        let r = rules();
        let mut w = AlertWatch::default();
        let driving = tree(|s| s.vm = [5.0, 5.0, 5.0]);
        assert!(w.update(&r, Some(&driving), Some(0.0), 0.0).is_empty());
        assert!(w.update(&r, Some(&driving), Some(0.0), 10.0).is_empty());
        let a = w.update(&r, Some(&driving), Some(0.0), 10.5);
        assert_eq!(a.len(), 1);
        assert_eq!((a[0].kind, a[0].since), (AlertKind::Localisation, 10.5));
        assert!(a[0].text.contains("pose frozen"));
        // Moving clears it; standing still with the wheels at rest never raises it.
        let moved = tree(|s| {
            s.vm = [5.0; 3];
            s.x = 1.0;
        });
        assert!(w.update(&r, Some(&moved), Some(0.0), 11.0).is_empty());
        let parked = tree(|s| s.x = 1.0);
        assert!(w.update(&r, Some(&parked), Some(0.0), 11.0).is_empty());
        assert!(w.update(&r, Some(&parked), Some(0.0), 100.0).is_empty());
    }

    #[test]
    fn a_wind_reading_that_stops_changing_goes_stale() {
        let r = rules();
        let mut w = AlertWatch::default();
        let at = |s: &str| Timestamp::parse(s).expect("timestamp");
        let windy = |t: &str| {
            let mut s = Snapshot::default();
            s.room.wind = Some(Wind {
                speed_m_s: 3.0,
                direction_deg: 90.0,
                acceleration_m_s2: 0.0,
                at: at(t),
            });
            s
        };
        let first = windy("2014-06-01 10:00:00.000000");
        assert!(w.update(&r, Some(&first), Some(0.0), 0.0).is_empty());
        assert!(w.update(&r, Some(&first), Some(0.0), 5.0).is_empty());
        let a = w.update(&r, Some(&first), Some(0.0), 6.0);
        assert_eq!(
            (a[0].host.as_str(), a[0].kind),
            ("room", AlertKind::WindStale)
        );
        let next = windy("2014-06-01 10:00:06.000000");
        assert!(w.update(&r, Some(&next), Some(0.0), 6.5).is_empty());
    }

    #[test]
    fn since_holds_while_the_condition_holds_and_restarts_after() {
        let r = rules();
        let mut w = AlertWatch::default();
        let stopped = tree(|s| s.stop = true);
        assert_eq!(w.update(&r, Some(&stopped), Some(0.0), 1.0)[0].since, 1.0);
        assert_eq!(w.update(&r, Some(&stopped), Some(0.0), 2.0)[0].since, 1.0);
        assert!(w.update(&r, Some(&tree(|_| {})), Some(0.0), 3.0).is_empty());
        assert_eq!(w.update(&r, Some(&stopped), Some(0.0), 4.0)[0].since, 4.0);
        let mut resumed = AlertWatch::resume([("2:stop".to_owned(), 0.5)]);
        assert_eq!(
            resumed.update(&r, Some(&stopped), Some(0.0), 9.0)[0].since,
            0.5
        );
    }

    #[test]
    fn a_refused_operator_command_is_an_alert_and_other_refusals_are_not() {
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
        let c = refused_operator(&refused).expect("alert");
        assert_eq!((c.host.as_str(), c.kind), ("2", AlertKind::RefusedOperator));
        assert!(c.text.contains("granier-2"), "{}", c.text);
        let bad_type = AuditRecord::refused(
            br#"[2,{"v":"x"}]"#,
            1.0,
            &sender,
            "patch:2:v".into(),
            "r".into(),
        );
        assert!(refused_operator(&bad_type).is_none());
        let accepted = AuditRecord::accepted(br#"[2,{"stop":true}]"#, 1.0, &sender, true);
        assert!(refused_operator(&accepted).is_none());
    }

    fn alert(key: &str, since: f64) -> Alert {
        let (host, _) = key.split_once(':').expect("key");
        Alert {
            key: key.into(),
            host: host.into(),
            kind: AlertKind::Stop,
            since,
            text: format!("{key} text"),
        }
    }

    #[test]
    fn the_board_keeps_cleared_alerts_until_acknowledged() {
        let mut b = AlertBoard::default();
        let by = |who: &str| Acknowledgement {
            by: who.into(),
            at: 50.0,
        };
        assert!(b.update(&[alert("2:stop", 1.0)]));
        assert!(!b.update(&[alert("2:stop", 1.0)]), "nothing new");
        assert!(b.update(&[alert("2:stop", 1.0), alert("3:stop", 2.0)]));
        assert_eq!(b.entries()[0].alert.key, "3:stop", "newest first");
        // 3 clears: it stays, cleared, until acknowledged.
        assert!(b.update(&[alert("2:stop", 1.0)]));
        assert!(!b.entries()[0].active);
        assert_eq!(b.acknowledge("3:stop", None, &by("Anna")), Ok(1));
        assert_eq!(b.entries().len(), 1);
        // 2 is acknowledged while it holds: it stays, marked.
        assert_eq!(b.acknowledge("2:stop", Some(1.0), &by("Ben")), Ok(1));
        assert_eq!(
            b.entries()[0].acknowledged.as_ref().map(|a| a.by.as_str()),
            Some("Ben")
        );
        assert_eq!(b.acknowledge("2:stop", None, &by("Cleo")), Ok(0), "once");
        assert_eq!(
            b.acknowledge("9:stop", None, &by("Anna")),
            Err(AckMiss::Unknown("9:stop".into()))
        );
        // When it clears it leaves; when it comes back it is a new, unacknowledged alert.
        assert!(b.update(&[]));
        assert!(b.entries().is_empty());
        b.update(&[alert("2:stop", 7.0)]);
        assert_eq!(b.entries()[0].acknowledged, None);
        assert_eq!(b.acknowledge_all(&by("Dan")), 1);
        let saved = b.saved();
        let text = serde_json::to_string(&saved).expect("json");
        let back: SavedBoard = serde_json::from_str(&text).expect("parse");
        assert_eq!(AlertBoard::restore(back), b);
        assert_eq!(b.active_since(), [("2:stop".to_owned(), 7.0)]);
    }
}
