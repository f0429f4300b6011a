//! The bridge's shared state: the newest published state, the recent history, the held stops, and
//! what is said to browsers.
//!
//! No socket and no async here (the one file it touches is the alert board, through
//! [`crate::alertstore`], when the board changes): the subscriber thread (or the replay's player)
//! calls [`Bridge::observe`], the broadcaster [`Bridge::evaluate_alerts`] every period, each websocket session
//! calls the `*_message` methods and [`Bridge::handle`], and the pusher thread drains the outbox and asks
//! [`Bridge::held`] what to push again. Patches leave through a channel so tests can read them.

use std::collections::{BTreeMap, BTreeSet};
use std::net::IpAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::Sender;
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde_json::{json, Value};
use tracing::{info, warn};
use transhumus_bus::RefusalLog;
use transhumus_proto::geometry::{pt, Pose};
use transhumus_proto::site::Site;
use transhumus_proto::views::ViewCache;
use transhumus_proto::wire::{GoalState, HostId, Patch, Snapshot, Timestamp};

use transhumus_alerts::{Acknowledgement, AlertBoard, AlertWatch, Role, Rules};

use crate::alertstore::AlertStore;
use crate::command::{parse_command, request_id, Command, Refusal, Token};
use crate::guard::{ThrottleConfig, TokenThrottle};
use crate::history::{Decimation, History};
use crate::offroad;
use crate::replay::{Control, Playhead};

/// Default state rate to browsers, Hz.
pub const DEFAULT_RATE: f64 = 10.0;
/// Default history horizon, hours.
pub const DEFAULT_HISTORY_HOURS: f64 = 4.0;
/// Default period of the fail-safe stop re-push.
pub const DEFAULT_HOLD_PERIOD: Duration = Duration::from_secs(1);
/// Default waiting time after which the page raises a deadlock alert, seconds.
pub const DEFAULT_DEADLOCK_WAIT: f64 = 120.0;
/// Default age after which data is shown as stale and a frozen pose raises "localisation lost", seconds.
pub const DEFAULT_STALE_AFTER: f64 = 3.0;

/// Everything a bridge is configured with.
#[derive(Debug, Clone)]
pub struct BridgeConfig {
    /// The site served to pages and used to check commands.
    pub site: Site,
    /// Operator token; `None` makes the dashboard view-only.
    pub token: Option<Token>,
    /// States per second sent to each page.
    pub rate: f64,
    /// History thinning and horizon.
    pub decimation: Decimation,
    /// How often held stops are pushed again.
    pub hold_period: Duration,
    /// Alert threshold for `waiting`, seconds.
    pub deadlock_wait: f64,
    /// Age after which data is stale, seconds.
    pub stale_after: f64,
    /// Back-off and disconnect after wrong tokens.
    pub throttle: ThrottleConfig,
    /// Replay mode: the recording's timeline as the page draws it (file, start, end, incidents);
    /// `None` for a live bridge.
    pub replay: Option<Value>,
}

impl BridgeConfig {
    /// A configuration with the defaults for `site`.
    pub fn new(site: Site, token: Option<Token>) -> BridgeConfig {
        BridgeConfig {
            site,
            token,
            rate: DEFAULT_RATE,
            decimation: Decimation::for_hours(DEFAULT_HISTORY_HOURS),
            hold_period: DEFAULT_HOLD_PERIOD,
            deadlock_wait: DEFAULT_DEADLOCK_WAIT,
            stale_after: DEFAULT_STALE_AFTER,
            throttle: ThrottleConfig::default(),
            replay: None,
        }
    }

    /// The alert rules for this site and these thresholds (trees with their zones, pianos with
    /// their names).
    pub fn alert_rules(&self) -> Rules {
        let mut rules = Rules::new(self.stale_after, self.deadlock_wait);
        for agv in &self.site.agvs {
            rules.roles.insert(
                agv.host,
                Role::Tree {
                    zone: agv.zone.clone(),
                },
            );
        }
        for host in self.site.piano_hosts() {
            let name =
                offroad::piano_name(&self.site, host).unwrap_or_else(|| format!("piano {host}"));
            rules.roles.insert(host, Role::Piano { name });
        }
        rules
    }

    /// Time between two states sent to a page.
    pub fn period(&self) -> Duration {
        Duration::from_secs_f64(1.0 / self.rate.clamp(0.1, 100.0))
    }
}

/// The mutable part, behind one lock (held only for copies, never across I/O).
#[derive(Debug)]
struct Inner {
    latest: Option<Snapshot>,
    received: Option<Instant>,
    history: History,
    held: BTreeSet<HostId>,
    /// Whether the stop flags on the bus were adopted as held stops (done once, on the first state).
    adopted: bool,
    /// Per host: the last `last_seen_agv` seen and when (bridge clock) it changed.
    seen: BTreeMap<HostId, (Timestamp, Instant)>,
    /// The last `room.offroad.fields` seen and its version (bumped at each change), so a page gets
    /// the heat maps only when they changed rather than at every state.
    fields: (u64, Option<Value>),
    /// The last planner views and plan answers seen (the trajectory leaves unchanged ones out of
    /// most frames), and the bridge clock's origin for it.
    views: ViewCache,
    views_epoch: Instant,
    /// Replay mode: the receive time (ns) of the recorded frame shown.
    recorded_at: Option<u64>,
    /// Replay mode: the recorded commands up to the frame shown, newest first
    /// ([`crate::replay::Timeline::audit_before`]).
    recorded_audit: Value,
}

/// The alert rules' memory and the shared board.
#[derive(Debug)]
struct Alerts {
    rules: Rules,
    watch: AlertWatch,
    board: AlertBoard,
    store: Option<AlertStore>,
}

/// Which version of `room.offroad.fields` a page has already received (one per websocket session).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FieldsSent(Option<u64>);

impl FieldsSent {
    /// A page that holds version `version` of the heat maps.
    pub fn of(version: u64) -> FieldsSent {
        FieldsSent(Some(version))
    }
}

/// The shared state of one bridge.
#[derive(Debug)]
pub struct Bridge {
    config: BridgeConfig,
    site_message: Value,
    inner: Mutex<Inner>,
    outbox: Mutex<Sender<(HostId, Patch)>>,
    bus_connected: AtomicBool,
    throttle: Mutex<TokenThrottle>,
    refusals: Mutex<RefusalLog>,
    updated: tokio::sync::Notify,
    alerts: Mutex<Alerts>,
    /// Replay mode's playhead; `None` for a live bridge.
    playhead: Option<Mutex<Playhead>>,
}

/// What became of one browser message.
#[derive(Debug, Clone, PartialEq)]
pub struct Handled {
    /// The reply to send back to that browser.
    pub reply: Value,
    /// Close that page after the reply (too many wrong tokens from its address).
    pub disconnect: bool,
}

/// One state for every page, serialised once per period.
#[derive(Debug, Clone, PartialEq)]
pub struct StateFrame {
    /// The whole state (`room.offroad.fields` included).
    pub full: String,
    /// The same without `room.offroad.fields`, for pages that hold the current version; `None` when
    /// there are no fields.
    pub lean: Option<String>,
    /// The version of `room.offroad.fields` in `full`, when the room has an `offroad` view.
    pub fields_version: Option<u64>,
}

/// Seconds since the Unix epoch on the bridge's clock.
pub fn wall_seconds() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

impl Bridge {
    /// A bridge whose patches go to `outbox`.
    pub fn new(config: BridgeConfig, outbox: Sender<(HostId, Patch)>) -> Bridge {
        let site_message = site_message(&config);
        Bridge {
            inner: Mutex::new(Inner {
                latest: None,
                received: None,
                history: History::new(config.decimation),
                held: BTreeSet::new(),
                adopted: false,
                seen: BTreeMap::new(),
                fields: (0, None),
                views: ViewCache::default(),
                views_epoch: Instant::now(),
                recorded_at: None,
                recorded_audit: Value::Array(Vec::new()),
            }),
            alerts: Mutex::new(Alerts {
                rules: config.alert_rules(),
                watch: AlertWatch::default(),
                board: AlertBoard::default(),
                store: None,
            }),
            playhead: None,
            throttle: Mutex::new(TokenThrottle::new(config.throttle)),
            refusals: Mutex::new(RefusalLog::default()),
            updated: tokio::sync::Notify::new(),
            config,
            site_message,
            outbox: Mutex::new(outbox),
            bus_connected: AtomicBool::new(false),
        }
    }

    /// The same bridge keeping its alert board in `store`, starting from `board` (what the store
    /// held); alerts still active keep their start time, so their acknowledgements still match.
    pub fn with_alert_store(self, store: AlertStore, board: AlertBoard) -> Bridge {
        {
            let mut alerts = self.alerts();
            alerts.watch = AlertWatch::resume(board.active_since());
            alerts.board = board;
            alerts.store = Some(store);
        }
        self
    }

    /// The same bridge in replay mode, its playhead at `playhead`.
    pub fn with_playhead(mut self, playhead: Playhead) -> Bridge {
        self.playhead = Some(Mutex::new(playhead));
        self
    }

    /// Whether the bridge replays a recording.
    pub fn replaying(&self) -> bool {
        self.playhead.is_some()
    }

    fn alerts(&self) -> MutexGuard<'_, Alerts> {
        self.alerts
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn head(&self) -> Option<MutexGuard<'_, Playhead>> {
        self.playhead
            .as_ref()
            .map(|m| m.lock().unwrap_or_else(std::sync::PoisonError::into_inner))
    }

    /// Replay mode: the recorded time (ns) under the playhead at `now`, and the seek counter.
    pub fn replay_position(&self, now: Instant) -> Option<(u64, u64)> {
        self.head().map(|h| (h.position(now), h.generation()))
    }

    /// Replay mode: takes a recorded frame received at `log_time` (ns), fed at `now`.
    pub fn observe_recorded(&self, snapshot: Snapshot, now: Instant, log_time: u64) {
        self.observe(snapshot, now, log_time as f64 / 1e9);
        self.lock().recorded_at = Some(log_time);
    }

    /// Replay mode: the recorded commands shown beside the frame (a JSON array, newest first).
    pub fn observe_recorded_audit(&self, audit: Value) {
        self.lock().recorded_audit = audit;
    }

    /// Replay mode, after a seek: forgets the traces, the state and the alerts, as the recording
    /// starts over from elsewhere.
    pub fn rewind(&self) {
        {
            let mut inner = self.lock();
            inner.history = History::new(self.config.decimation);
            inner.latest = None;
            inner.received = None;
            inner.recorded_at = None;
            inner.recorded_audit = Value::Array(Vec::new());
            inner.seen.clear();
        }
        let mut alerts = self.alerts();
        alerts.watch = AlertWatch::default();
        alerts.board = AlertBoard::default();
    }

    /// The clock the page and the alerts see at `now`: the wall clock live, the recorded time under
    /// the playhead in replay; and how old the newest state is on that clock.
    fn clock(&self, inner: &Inner, now: Instant, wall: f64) -> (f64, Option<f64>) {
        match self.replay_position(now) {
            Some((position, _)) => (
                position as f64 / 1e9,
                inner
                    .recorded_at
                    .map(|t| position.saturating_sub(t) as f64 / 1e9),
            ),
            None => (
                wall,
                inner.received.map(|t| now.duration_since(t).as_secs_f64()),
            ),
        }
    }

    /// Runs the alert rules over the newest state at `now` (called every period, pages or not);
    /// saves the board when it changed.
    pub fn evaluate_alerts(&self, now: Instant, wall: f64) {
        let (snapshot, clock, age) = {
            let inner = self.lock();
            let (clock, age) = self.clock(&inner, now, wall);
            (inner.latest.clone(), clock, age)
        };
        let mut alerts = self.alerts();
        let Alerts {
            rules,
            watch,
            board,
            store,
        } = &mut *alerts;
        let active = watch.update(rules, snapshot.as_ref(), age, clock);
        if board.update(&active) {
            if let Some(store) = store {
                if let Err(e) = store.save(&board.saved()) {
                    warn!("{e}");
                }
            }
        }
    }

    /// The `{"type":"alerts"}` message: the shared board, newest first.
    pub fn alerts_message(&self) -> Value {
        json!({"type": "alerts", "alerts": self.alerts().board.entries()})
    }

    /// The configuration.
    pub fn config(&self) -> &BridgeConfig {
        &self.config
    }

    fn lock(&self) -> MutexGuard<'_, Inner> {
        // A panic while holding the lock leaves plain data behind; keep serving it.
        self.inner
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Takes a published state seen at `now` (bridge clock).
    pub fn observe(&self, mut snapshot: Snapshot, now: Instant, wall: f64) {
        let mut inner = self.lock();
        let clock = now
            .saturating_duration_since(inner.views_epoch)
            .as_secs_f64();
        inner.views.fill(&mut snapshot, clock);
        for state in snapshot.agvs.values() {
            inner.history.record(state, wall);
            let changed = inner
                .seen
                .get(&state.host)
                .is_none_or(|(t, _)| *t != state.last_seen_agv);
            if changed {
                inner.seen.insert(state.host, (state.last_seen_agv, now));
            }
        }
        if !inner.adopted {
            // A restarted bridge keeps holding the stops it (or another bridge) had set: the trajectory
            // kept `stop=true` in its state, and the bus says so.
            inner.adopted = true;
            let stopped: Vec<HostId> = snapshot
                .agvs
                .values()
                .filter(|s| s.stop)
                .map(|s| s.host)
                .collect();
            if !stopped.is_empty() {
                info!(?stopped, "holding the stops found on the bus");
            }
            inner.held.extend(stopped);
        }
        let fields = snapshot
            .room
            .extra
            .get("offroad")
            .and_then(|o| o.get("fields"));
        if fields != inner.fields.1.as_ref() {
            let version = inner.fields.0 + 1;
            inner.fields = (version, fields.cloned());
        }
        inner.latest = Some(snapshot);
        inner.received = Some(now);
        drop(inner);
        self.updated.notify_one();
    }

    /// Wakes (once per call to [`Bridge::observe`] since the last wake) when a new state arrived.
    pub async fn updated(&self) {
        self.updated.notified().await;
    }

    /// Records whether the subscriber is connected to the trajectory.
    pub fn set_bus_connected(&self, connected: bool) {
        self.bus_connected.store(connected, Ordering::Relaxed);
    }

    /// The hosts whose stop is held (pushed again every hold period).
    pub fn held(&self) -> Vec<HostId> {
        self.lock().held.iter().copied().collect()
    }

    /// The `{"type":"site"}` message: geometry and constants, sent once on connect.
    pub fn site_message(&self) -> &Value {
        &self.site_message
    }

    /// The `{"type":"history"}` message, sent once on connect.
    pub fn history_message(&self) -> Value {
        self.lock().history.message()
    }

    /// The `{"type":"state"}` message at `now`, complete (`room.offroad.fields` included).
    pub fn state_message(&self, now: Instant, wall: f64) -> Value {
        self.state_message_for(now, wall, None)
    }

    /// The `{"type":"state"}` message at `now` for a page that already holds the heat maps `sent`:
    /// `room.offroad.fields` is left out unless they changed since (then `sent` is updated).
    /// `room.offroad.fields_version` always says which version is current.
    pub fn session_state_message(&self, now: Instant, wall: f64, sent: &mut FieldsSent) -> Value {
        self.state_message_for(now, wall, Some(sent))
    }

    /// The state of this period for every page, serialised once (with and without the heat maps).
    pub fn state_frame(&self, now: Instant, wall: f64) -> StateFrame {
        let mut message = self.state_message_for(now, wall, None);
        let full = message.to_string();
        let view = message
            .get_mut("room")
            .and_then(|r| r.get_mut("offroad"))
            .and_then(Value::as_object_mut);
        let fields_version = view
            .as_ref()
            .and_then(|v| v.get("fields_version"))
            .and_then(Value::as_u64);
        let removed = view.is_some_and(|v| v.remove("fields").is_some());
        StateFrame {
            lean: removed.then(|| message.to_string()),
            full,
            fields_version,
        }
    }

    fn state_message_for(&self, now: Instant, wall: f64, sent: Option<&mut FieldsSent>) -> Value {
        let inner = self.lock();
        let mut agvs = serde_json::Map::new();
        if let Some(snapshot) = &inner.latest {
            for (host, state) in &snapshot.agvs {
                let mut object = state.to_json();
                let seen_age = inner
                    .seen
                    .get(host)
                    .filter(|(t, _)| *t != Timestamp::EPOCH)
                    .map(|(_, at)| now.duration_since(*at).as_secs_f64());
                object.insert("seen_age".into(), json!(seen_age));
                agvs.insert(host.to_string(), Value::Object(object));
            }
        }
        let (time, age) = self.clock(&inner, now, wall);
        let mut message = json!({
            "type": "state",
            "time": time,
            "age": age,
            "bus": self.bus_connected.load(Ordering::Relaxed),
            "trajectory": inner.latest.as_ref().map(|s| s.trajectory.clone()),
            "held": inner.held.iter().collect::<Vec<_>>(),
            "agvs": agvs,
        });
        // The room (wind, visitors, the planner's view) only once something was pushed to it, so the
        // state of a tree site is unchanged.
        if let Some(snapshot) = inner.latest.as_ref().filter(|s| !s.room.is_empty()) {
            let mut room = snapshot.room.to_json();
            if let Some(Value::Object(view)) = room.get_mut("offroad") {
                let version = inner.fields.0;
                view.insert("fields_version".into(), json!(version));
                if let Some(sent) = sent {
                    if sent.0 == Some(version) {
                        view.remove("fields");
                    } else {
                        *sent = FieldsSent(Some(version));
                    }
                }
            }
            message["room"] = Value::Object(room);
        }
        if let Some(head) = self.head() {
            message["replay"] = json!({
                "position": head.position(now) as f64 / 1e9,
                "playing": head.playing(now),
                "speed": head.speed(),
                // Seconds: ns since the epoch do not fit a JavaScript number.
                "frame_time": inner.recorded_at.map(|t| t as f64 / 1e9),
                // Who commanded what, up to the frame shown (the audit channel `patches`).
                "audit": inner.recorded_audit,
            });
        }
        drop(inner);
        message["alerts"] = json!(self.alerts().board.entries());
        message
    }

    /// Counts one refusal of `kind` (one log line per kind per minute, with the count).
    pub fn refuse(&self, kind: &str, reason: impl std::fmt::Display) {
        self.refusals
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .refuse(kind, reason);
    }

    /// Sums up the refusals of a burst that stopped; called about once a second.
    pub fn flush_refusals(&self) {
        self.refusals
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .flush();
    }

    fn throttle(&self) -> MutexGuard<'_, TokenThrottle> {
        self.throttle
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Handles one browser message from `peer` at `now`: the reply for that browser, and whether to
    /// close its page.
    ///
    /// While `peer` is in its back-off after wrong tokens, the message is refused without being
    /// looked at (so guessing learns nothing); a wrong token extends the back-off. An accepted command
    /// updates the held stops and queues its patches; a refused one changes nothing.
    pub fn handle(&self, text: &str, peer: IpAddr, now: Instant) -> Handled {
        let id = request_id(text);
        let refused = |message: String, disconnect: bool| Handled {
            reply: json!({"type": "error", "id": id, "message": message}),
            disconnect,
        };
        let blocked = self.throttle().blocked(peer, now);
        if let Some((left, disconnect)) = blocked {
            let message = format!(
                "too many wrong tokens from {peer}: commands from this address are refused for {:.1} s",
                left.as_secs_f64()
            );
            self.refuse(
                &format!("command during the token back-off from {peer}"),
                &message,
            );
            return refused(message, disconnect);
        }
        let parsed = parse_command(text, &self.config.site, self.config.token.as_ref());
        let parsed = match (parsed, self.replaying()) {
            (Ok(Command::Replay(control)), true) => {
                if let Some(mut head) = self.head() {
                    control.apply(&mut head, now);
                }
                return Handled {
                    reply: json!({"type": "ack", "id": id, "command": "replay", "replay": control_name(control)}),
                    disconnect: false,
                };
            }
            (Ok(Command::Replay(_)), false) => Err(Refusal::NotReplaying),
            (Ok(_), true) => Err(Refusal::Replaying),
            (Err(e), true) if e.is_access() => Err(Refusal::Replaying),
            (other, _) => other,
        };
        let command = match parsed {
            Ok(command) => command,
            Err(Refusal::WrongToken) => {
                let failure = self.throttle().failed(peer, now);
                let message = if failure.backoff.is_zero() {
                    Refusal::WrongToken.to_string()
                } else {
                    format!(
                        "{}: {} wrong tokens from {peer}, commands refused for {:.0} s",
                        Refusal::WrongToken,
                        failure.count,
                        failure.backoff.as_secs_f64()
                    )
                };
                self.refuse(&format!("wrong operator token from {peer}"), &message);
                return refused(message, failure.disconnect);
            }
            Err(refusal) => {
                let kind = if refusal.is_access() {
                    format!("command without access from {peer}")
                } else {
                    format!("refused command from {peer}")
                };
                self.refuse(&kind, &refusal);
                return refused(refusal.to_string(), false);
            }
        };
        if let Command::Pick { at, selected } = command {
            // Before the token bookkeeping: a pick needs no token, so it must not clear a back-off.
            return Handled {
                reply: pick_reply(&self.config.site, id, at, selected),
                disconnect: false,
            };
        }
        if self.config.token.is_some() {
            self.throttle().succeeded(peer);
        }
        if let Some(reply) = self.acknowledge(&command, peer, id.clone()) {
            return Handled {
                reply,
                disconnect: false,
            };
        }
        let peer = peer.to_string();
        let peer = peer.as_str();
        let patches = command.patches(&self.config.site);
        {
            let mut inner = self.lock();
            for (host, patch) in &patches {
                match patch.0.get("stop").and_then(Value::as_bool) {
                    Some(true) => {
                        inner.held.insert(*host);
                    }
                    Some(false) => {
                        inner.held.remove(host);
                    }
                    None => {}
                }
            }
        }
        let outbox = self
            .outbox
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        for (host, patch) in &patches {
            let fields = Value::Object(patch.0.clone()).to_string();
            if patch.0.get("stop") == Some(&Value::Bool(false)) {
                info!(peer, host, "operator resume: {fields}");
            } else {
                info!(peer, host, "operator command: {fields}");
            }
            if outbox.send((*host, patch.clone())).is_err() {
                warn!(host, "pusher gone: command not forwarded");
                return refused("the bridge cannot reach the bus".into(), false);
            }
        }
        let (kind, host, set) = match &command {
            Command::Set { host, patch } => {
                ("command", json!(host), Value::Object(patch.0.clone()))
            }
            Command::StopAll => ("stop_all", Value::Null, json!({"stop": true})),
            Command::ResumeAll => ("resume_all", Value::Null, json!({"stop": false})),
            Command::Acknowledge { .. }
            | Command::AcknowledgeAll { .. }
            | Command::Replay(_)
            | Command::Pick { .. } => ("none", Value::Null, Value::Null),
        };
        Handled {
            reply: json!({"type": "ack", "id": id, "command": kind, "host": host, "set": set}),
            disconnect: false,
        }
    }

    /// Handles an acknowledgement (the reply), or `None` for another command.
    fn acknowledge(&self, command: &Command, peer: IpAddr, id: Value) -> Option<Value> {
        let (operator, key, since) = match command {
            Command::Acknowledge {
                key,
                since,
                operator,
            } => (operator, Some(key), *since),
            Command::AcknowledgeAll { operator } => (operator, None, None),
            _ => return None,
        };
        let ack = Acknowledgement {
            by: operator
                .clone()
                .unwrap_or_else(|| format!("page from {peer}")),
            at: wall_seconds(),
        };
        let mut alerts = self.alerts();
        let result = match key {
            Some(key) => alerts.board.acknowledge(key, since, &ack),
            None => Ok(alerts.board.acknowledge_all(&ack)),
        };
        let count = match result {
            Ok(count) => count,
            Err(miss) => {
                drop(alerts);
                self.refuse(&format!("acknowledgement from {peer}"), &miss);
                return Some(json!({"type": "error", "id": id, "message": miss.to_string()}));
            }
        };
        info!(by = ack.by, key = ?key, count, "alerts acknowledged");
        if let Some(store) = &alerts.store {
            if let Err(e) = store.save(&alerts.board.saved()) {
                warn!("{e}");
            }
        }
        let command = if key.is_some() {
            "ack_alert"
        } else {
            "ack_all"
        };
        Some(
            json!({"type": "ack", "id": id, "command": command, "key": key, "count": count, "by": ack.by}),
        )
    }

    /// A small JSON for `/healthz`.
    pub fn health(&self, now: Instant) -> Value {
        let inner = self.lock();
        json!({
            "ok": true,
            "site": self.config.site.name,
            "bus": self.bus_connected.load(Ordering::Relaxed),
            "state_age": inner.received.map(|t| now.duration_since(t).as_secs_f64()),
            "held": inner.held.iter().collect::<Vec<_>>(),
            "view_only": self.config.token.is_none(),
        })
    }
}

fn control_name(control: Control) -> Value {
    match control {
        Control::Play => json!("play"),
        Control::Pause => json!("pause"),
        Control::Seek(at) => json!({"seek": at}),
        Control::Speed(speed) => json!({"speed": speed}),
    }
}

/// Builds the site message: the site file as JSON plus what the page needs precomputed.
fn site_message(config: &BridgeConfig) -> Value {
    let site = &config.site;
    let mut message = serde_json::to_value(site).unwrap_or_else(|_| json!({}));
    if let Some(object) = message.as_object_mut() {
        object.insert("type".into(), json!("site"));
        let agvs: Vec<Value> = site
            .agvs
            .iter()
            .map(|agv| {
                let mut value = serde_json::to_value(agv).unwrap_or_else(|_| json!({}));
                let outline: Vec<[f64; 2]> = agv
                    .outline(&Pose::default())
                    .iter()
                    .map(|p| [p.x, p.y])
                    .collect();
                let turrets: Vec<[f64; 2]> = (0..3)
                    .map(|i| {
                        let (x, y) = agv.turrets.position(i);
                        [x, y]
                    })
                    .collect();
                if let Some(v) = value.as_object_mut() {
                    v.insert("outline".into(), json!(outline));
                    v.insert("turret_positions".into(), json!(turrets));
                }
                value
            })
            .collect();
        object.insert("agvs".into(), Value::Array(agvs));
        // The [offroad] table becomes what the page draws (room, forbidden areas, pianos, outline).
        if let Some(table) = &site.offroad {
            object.insert("offroad".into(), offroad::site_view(table));
        }
        object.insert(
            "dashboard".into(),
            json!({
                "rate": config.rate,
                "history_hours": config.decimation.horizon / 3600.0,
                "history_min_distance": config.decimation.min_distance,
                "history_max_interval": config.decimation.max_interval,
                "deadlock_wait": config.deadlock_wait,
                "stale_after": config.stale_after,
                "view_only": config.token.is_none() || config.replay.is_some(),
                // What the page shows, from the definitions the bridge and the trajectory use.
                "toggles": crate::command::OPERATOR_TOGGLES,
                "goal_states": GoalState::ALL
                    .iter()
                    .map(|s| (s.code().to_string(), Value::from(s.label())))
                    .collect::<serde_json::Map<String, Value>>(),
            }),
        );
        if let Some(replay) = &config.replay {
            object.insert("replay".into(), replay.clone());
        }
    }
    message
}

/// The answer to a `pick`: the tree a tap at `at` would send there (by the site's one rule for
/// destinations), or an error the page shows as is.
fn pick_reply(site: &Site, id: Value, at: [f64; 2], selected: Option<HostId>) -> Value {
    match site.tree_for_destination(pt(at[0], at[1]), selected) {
        Ok(agv) => json!({"type": "pick", "id": id, "at": at, "host": agv.host,
                          "name": agv.name, "zone": agv.zone}),
        Err(refusal) => json!({"type": "error", "id": id, "message": refusal.to_string()}),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::guard::ThrottleConfig;
    use std::sync::mpsc;
    use transhumus_proto::wire::AgvState;

    const PEER: IpAddr = IpAddr::V4(std::net::Ipv4Addr::new(10, 0, 0, 5));

    fn handle(b: &Bridge, text: &str) -> Value {
        b.handle(text, PEER, Instant::now()).reply
    }

    fn bridge() -> (Bridge, mpsc::Receiver<(HostId, Patch)>) {
        let (tx, rx) = mpsc::channel();
        let site = Site::load("venice-2015").expect("site");
        (
            Bridge::new(BridgeConfig::new(site, Token::new("t")), tx),
            rx,
        )
    }

    fn snapshot(stops: &[(HostId, bool)]) -> Snapshot {
        let mut s = Snapshot {
            trajectory: "sapflow".into(),
            ..Snapshot::default()
        };
        for (host, stop) in stops {
            let mut a = AgvState::new(*host);
            a.stop = *stop;
            a.x = 1.0;
            s.agvs.insert(*host, a);
        }
        s
    }

    #[test]
    fn site_message_has_geometry_and_constants() {
        let (b, _rx) = bridge();
        let m = b.site_message();
        assert_eq!(m["type"], "site");
        assert_eq!(m["name"], "venice-2015");
        assert!(m["zones"][0]["polygon"].as_array().expect("polygon").len() >= 3);
        assert_eq!(
            m["agvs"][0]["outline"].as_array().expect("outline").len(),
            8
        );
        assert_eq!(
            m["agvs"][0]["turret_positions"]
                .as_array()
                .expect("turrets")
                .len(),
            3
        );
        assert!(m["agvs"][0]["limits"]["trunk"].is_number());
        assert_eq!(m["dashboard"]["rate"], 10.0);
        assert_eq!(m["dashboard"]["view_only"], false);
        // The page's labels and buttons come from the bridge's and the trajectory's definitions.
        assert_eq!(m["dashboard"]["goal_states"]["-1"], "no goal yet");
        assert_eq!(m["dashboard"]["goal_states"]["3"], "operator destination");
        assert_eq!(
            m["dashboard"]["goal_states"].as_object().map(|o| o.len()),
            Some(GoalState::ALL.len())
        );
        let toggles: Vec<&str> = m["dashboard"]["toggles"]
            .as_array()
            .expect("toggles")
            .iter()
            .filter_map(|t| t["field"].as_str())
            .collect();
        assert_eq!(
            toggles,
            [
                "stop",
                "boost",
                "smoothe",
                "smoothe_speed",
                "reverse",
                "back"
            ]
        );
        assert_eq!(m["dashboard"]["toggles"][0]["on"], "Stopped — Resume");
    }

    #[test]
    fn stops_are_held_until_an_explicit_resume() {
        let (b, rx) = bridge();
        let reply = handle(
            &b,
            r#"{"type":"command","id":1,"host":3,"token":"t","set":{"stop":true}}"#,
        );
        assert_eq!(reply["type"], "ack", "{reply}");
        assert_eq!(reply["id"], 1);
        assert_eq!(b.held(), vec![3]);
        let (host, patch) = rx.try_recv().expect("forwarded");
        assert_eq!((host, patch.0["stop"].clone()), (3, json!(true)));
        handle(&b, r#"{"type":"stop_all","token":"t"}"#);
        assert_eq!(b.held(), vec![2, 3, 4]);
        handle(
            &b,
            r#"{"type":"command","host":2,"token":"t","set":{"stop":false}}"#,
        );
        assert_eq!(b.held(), vec![3, 4]);
        handle(&b, r#"{"type":"resume_all","token":"t"}"#);
        assert!(b.held().is_empty());
        assert_eq!(rx.try_iter().count(), 3 + 1 + 3);
    }

    #[test]
    fn refused_commands_forward_nothing_and_hold_nothing() {
        let (b, rx) = bridge();
        for text in [
            r#"{"type":"stop_all"}"#,
            r#"{"type":"stop_all","token":"wrong"}"#,
            r#"{"type":"command","host":3,"token":"t","set":{"x":1}}"#,
            "{",
        ] {
            let reply = handle(&b, text);
            assert_eq!(reply["type"], "error", "{text}");
            assert!(reply["message"].as_str().is_some_and(|m| !m.is_empty()));
        }
        assert!(rx.try_recv().is_err());
        assert!(b.held().is_empty());
    }

    #[test]
    fn a_restarted_bridge_adopts_the_stops_on_the_bus_once() {
        let (b, _rx) = bridge();
        let now = Instant::now();
        b.observe(snapshot(&[(2, false), (3, true), (4, true)]), now, 10.0);
        assert_eq!(b.held(), vec![3, 4]);
        // Later states do not add stops set by others, nor drop held ones.
        b.observe(snapshot(&[(2, true), (3, false), (4, true)]), now, 11.0);
        assert_eq!(b.held(), vec![3, 4]);
    }

    #[test]
    fn state_message_carries_every_agv_and_the_age() {
        let (b, _rx) = bridge();
        let t0 = Instant::now();
        let empty = b.state_message(t0, 0.0);
        assert_eq!(empty["age"], Value::Null);
        b.observe(snapshot(&[(2, false), (3, false)]), t0, 5.0);
        let m = b.state_message(t0 + Duration::from_millis(1500), 6.5);
        assert_eq!(m["type"], "state");
        assert_eq!(m["trajectory"], "sapflow");
        assert_eq!(m["agvs"]["2"]["x"], 1.0);
        assert!((m["age"].as_f64().expect("age") - 1.5).abs() < 1e-9);
        // Never seen (epoch): no seen age.
        assert_eq!(m["agvs"]["3"]["seen_age"], Value::Null);
        assert_eq!(
            b.history_message()["agvs"]["2"].as_array().map(Vec::len),
            Some(1)
        );
    }

    #[test]
    fn an_offroad_site_sends_its_room_and_pianos_and_the_room_state() {
        let (tx, rx) = mpsc::channel();
        let site = Site::load("abattoirs-2014").expect("site");
        let b = Bridge::new(BridgeConfig::new(site, Token::new("t")), tx);
        let m = b.site_message();
        assert_eq!(m["agvs"], json!([]));
        assert_eq!(m["offroad"]["room"].as_array().map(Vec::len), Some(6));
        assert_eq!(m["offroad"]["forbidden"][0]["name"], "staircase");
        assert_eq!(m["offroad"]["pianos"][2]["name"], "gaveau");
        // A tree site has no offroad key and its state no room.
        let (venice, _rx) = bridge();
        assert!(venice.site_message().get("offroad").is_none());
        venice.observe(snapshot(&[(2, false)]), Instant::now(), 1.0);
        assert!(venice
            .state_message(Instant::now(), 1.0)
            .get("room")
            .is_none());

        let t0 = Instant::now();
        let mut s = snapshot(&[(21, false), (22, true)]);
        let fields = json!({"21": {"x0": 0.0, "y0": 0.0, "step": 1.0, "nx": 2, "ny": 1, "values": [1.0, null], "min": 1.0, "max": 1.0}});
        s.room
            .apply(
                json!({"offroad": {"at": "2014-06-01 10:00:00.000000", "fields": fields.clone()},
                       "visitors": {"at": "2014-06-01 10:00:00.000000", "points": [{"id": 1, "x": 2.0, "y": 3.0}]}})
                .as_object()
                .expect("object"),
            )
            .expect("room patch");
        b.observe(s.clone(), t0, 5.0);
        assert_eq!(b.held(), vec![22], "piano stops on the bus are held too");
        let full = b.state_message(t0, 5.0);
        assert_eq!(full["room"]["offroad"]["fields"], fields);
        assert_eq!(full["room"]["visitors"]["points"][0]["id"], 1);
        let mut sent = FieldsSent::default();
        let first = b.session_state_message(t0, 5.0, &mut sent);
        assert_eq!(first["room"]["offroad"]["fields"], fields);
        let version = first["room"]["offroad"]["fields_version"].clone();
        // The same fields again: left out, the rest of the room still there.
        b.observe(s.clone(), t0, 5.1);
        let second = b.session_state_message(t0, 5.1, &mut sent);
        assert!(
            second["room"]["offroad"].get("fields").is_none(),
            "{second}"
        );
        assert_eq!(second["room"]["offroad"]["fields_version"], version);
        assert_eq!(
            second["room"]["offroad"]["at"],
            "2014-06-01 10:00:00.000000"
        );
        // New fields: sent once more, with a new version.
        let mut changed = s.clone();
        changed
            .room
            .apply(
                json!({"offroad": {"fields": {"21": {"values": [2.0]}}}})
                    .as_object()
                    .expect("o"),
            )
            .expect("patch");
        b.observe(changed, t0, 5.2);
        let third = b.session_state_message(t0, 5.2, &mut sent);
        assert_eq!(
            third["room"]["offroad"]["fields"]["21"]["values"],
            json!([2.0])
        );
        assert_ne!(third["room"]["offroad"]["fields_version"], version);
        // Pianos are commanded like trees (stop), and stop_all reaches them.
        let reply = handle(&b, r#"{"type":"stop_all","token":"t"}"#);
        assert_eq!(reply["type"], "ack");
        assert_eq!(b.held(), vec![21, 22, 23]);
        assert_eq!(rx.try_iter().count(), 3);
        let reply = handle(
            &b,
            r#"{"type":"command","host":21,"token":"t","set":{"destination":[5,4]}}"#,
        );
        assert_eq!(reply["type"], "error");
        assert!(
            reply["message"]
                .as_str()
                .is_some_and(|m| m.contains("piano 21")),
            "{reply}"
        );
        assert!(rx.try_recv().is_err());
    }

    #[test]
    fn a_pick_names_the_tree_by_the_sites_rule_and_never_clears_a_back_off() {
        let (tx, rx) = mpsc::channel();
        let site = Site::load("venice-2015").expect("site");
        let b = Bridge::new(BridgeConfig::new(site, Token::new("t")), tx);
        let t0 = Instant::now();
        // The pavilion has one tree: a tap there is for it, whoever is selected.
        let h = b.handle(
            r#"{"type":"pick","id":4,"at":[-16,5],"selected":2}"#,
            PEER,
            t0,
        );
        assert_eq!(
            (
                &h.reply["type"],
                &h.reply["id"],
                &h.reply["host"],
                &h.reply["zone"]
            ),
            (&json!("pick"), &json!(4), &json!(4), &json!("pavilion")),
            "{}",
            h.reply
        );
        // The esplanade has two: the selected one, else a question.
        let h = b.handle(r#"{"type":"pick","at":[10,5],"selected":3}"#, PEER, t0);
        assert_eq!(h.reply["host"], 3, "{}", h.reply);
        let h = b.handle(r#"{"type":"pick","at":[10,5],"selected":null}"#, PEER, t0);
        assert_eq!(h.reply["type"], "error");
        assert!(h.reply["message"]
            .as_str()
            .is_some_and(|m| m.contains("select the tree")));
        let h = b.handle(r#"{"type":"pick","at":[500,500]}"#, PEER, t0);
        assert_eq!(h.reply["message"], "(500, 500) is outside every zone");
        // Three wrong tokens, then picks (no token): the next wrong token still backs off.
        let wrong = r#"{"type":"stop_all","token":"guess"}"#;
        for _ in 0..3 {
            b.handle(wrong, PEER, t0);
        }
        b.handle(r#"{"type":"pick","at":[-16,5]}"#, PEER, t0);
        let h = b.handle(wrong, PEER, t0);
        assert!(
            h.reply["message"]
                .as_str()
                .is_some_and(|m| m.contains("refused for")),
            "{}",
            h.reply
        );
        assert!(rx.try_recv().is_err(), "a pick pushes nothing");
    }

    #[test]
    fn wrong_tokens_back_off_per_address_and_end_in_a_disconnect() {
        let (tx, rx) = mpsc::channel();
        let site = Site::load("venice-2015").expect("site");
        let config = BridgeConfig {
            throttle: ThrottleConfig {
                disconnect_after: 5,
                ..ThrottleConfig::default()
            },
            ..BridgeConfig::new(site, Token::new("t"))
        };
        let b = Bridge::new(config, tx);
        let t0 = Instant::now();
        let wrong = r#"{"type":"stop_all","id":9,"token":"guess"}"#;
        let right = r#"{"type":"stop_all","id":10,"token":"t"}"#;
        for _ in 0..3 {
            let h = b.handle(wrong, PEER, t0);
            assert_eq!(h.reply["message"], "wrong operator token");
            assert!(!h.disconnect);
        }
        let h = b.handle(wrong, PEER, t0);
        assert!(
            h.reply["message"]
                .as_str()
                .is_some_and(|m| m.contains("refused for 1 s")),
            "{}",
            h.reply
        );
        // During the back-off even the right token is refused, unchecked; another address is not.
        let h = b.handle(right, PEER, t0 + Duration::from_millis(500));
        assert_eq!(h.reply["type"], "error");
        assert!(h.reply["message"]
            .as_str()
            .is_some_and(|m| m.contains("too many wrong tokens")));
        assert!(rx.try_recv().is_err(), "nothing pushed");
        let other = IpAddr::from([10, 0, 0, 6]);
        assert_eq!(b.handle(right, other, t0).reply["type"], "ack");
        assert_eq!(rx.try_iter().count(), 3);
        // The fifth wrong token, after the back-off: the page is to be closed, and stays refused.
        let t1 = t0 + Duration::from_secs(1);
        let h = b.handle(wrong, PEER, t1);
        assert!(h.disconnect, "{}", h.reply);
        let h = b.handle(right, PEER, t1 + Duration::from_millis(100));
        assert!(h.disconnect && h.reply["type"] == "error");
        // Once the back-off is over the right token works and clears the record.
        let t2 = t1 + Duration::from_secs(3);
        assert_eq!(b.handle(right, PEER, t2).reply["type"], "ack");
        assert_eq!(
            b.handle(wrong, PEER, t2).reply["message"],
            "wrong operator token"
        );
    }

    #[test]
    fn one_state_frame_serves_every_page_with_or_without_the_heat_maps() {
        let (tx, _rx) = mpsc::channel();
        let site = Site::load("abattoirs-2014").expect("site");
        let b = Bridge::new(BridgeConfig::new(site, Token::new("t")), tx);
        let t0 = Instant::now();
        let venice = bridge().0;
        venice.observe(snapshot(&[(2, false)]), t0, 1.0);
        let plain = venice.state_frame(t0, 1.0);
        assert_eq!((plain.lean.as_ref(), plain.fields_version), (None, None));
        let value: Value = serde_json::from_str(&plain.full).expect("json");
        assert_eq!(value["agvs"]["2"]["x"], 1.0);
        let mut s = snapshot(&[(21, false)]);
        s.room
            .apply(
                json!({"offroad": {"fields": {"21": {"values": [1.0]}}}})
                    .as_object()
                    .expect("object"),
            )
            .expect("room patch");
        b.observe(s, t0, 5.0);
        let frame = b.state_frame(t0, 5.0);
        let full: Value = serde_json::from_str(&frame.full).expect("json");
        let lean: Value = serde_json::from_str(frame.lean.as_deref().expect("lean")).expect("json");
        assert_eq!(
            full["room"]["offroad"]["fields"]["21"]["values"],
            json!([1.0])
        );
        assert!(lean["room"]["offroad"].get("fields").is_none());
        assert_eq!(
            lean["room"]["offroad"]["fields_version"],
            json!(frame.fields_version.expect("version"))
        );
    }

    #[test]
    fn alerts_are_on_the_bridge_and_acknowledgements_are_shared() {
        let (b, rx) = bridge();
        let t0 = Instant::now();
        let mut s = snapshot(&[(3, false)]);
        if let Some(a) = s.agvs.get_mut(&3) {
            a.is_up = false;
        }
        b.observe(s, t0, 100.0);
        b.evaluate_alerts(t0, 100.0);
        let m = b.state_message(t0, 100.5);
        assert_eq!(m["alerts"][0]["key"], "3:not_up", "{m}");
        assert_eq!(m["alerts"][0]["since"], 100.0);
        let reply = handle(
            &b,
            r#"{"type":"ack_alert","key":"3:not_up","since":100.0,"operator":"Anna","token":"t"}"#,
        );
        assert_eq!(
            (reply["type"].as_str(), reply["count"].as_u64()),
            (Some("ack"), Some(1)),
            "{reply}"
        );
        // Every page sees who acknowledged it.
        let board = b.alerts_message();
        assert_eq!(board["alerts"][0]["acknowledged"]["by"], "Anna");
        // Without a name, the connection's address; without the token, refused.
        let reply = handle(&b, r#"{"type":"ack_all","token":"wrong"}"#);
        assert_eq!(reply["type"], "error");
        let reply = handle(&b, r#"{"type":"ack_alert","key":"9:stop","token":"t"}"#);
        assert!(
            reply["message"]
                .as_str()
                .is_some_and(|m| m.contains("9:stop")),
            "{reply}"
        );
        assert!(rx.try_recv().is_err(), "an acknowledgement pushes nothing");
        // A replay control to a live bridge is refused.
        let reply = handle(&b, r#"{"type":"replay","action":"pause"}"#);
        assert!(
            reply["message"]
                .as_str()
                .is_some_and(|m| m.contains("live")),
            "{reply}"
        );
    }

    #[test]
    fn a_replaying_bridge_refuses_every_command_and_moves_its_playhead() {
        let (tx, rx) = mpsc::channel();
        let site = Site::load("venice-2015").expect("site");
        let t0 = Instant::now();
        let s = 1_000_000_000;
        let config = BridgeConfig {
            replay: Some(json!({"file": "x.mcap"})),
            ..BridgeConfig::new(site, Token::new("t"))
        };
        let b = Bridge::new(config, tx).with_playhead(Playhead::new(100 * s, 200 * s, 10.0, t0));
        for text in [
            r#"{"type":"stop_all","token":"t"}"#,
            r#"{"type":"stop_all"}"#,
            r#"{"type":"command","host":3,"token":"t","set":{"stop":true}}"#,
            r#"{"type":"ack_all","token":"t"}"#,
        ] {
            let reply = handle(&b, text);
            assert!(
                reply["message"]
                    .as_str()
                    .is_some_and(|m| m.contains("replays a recording")),
                "{text}: {reply}"
            );
        }
        assert!(rx.try_recv().is_err());
        let reply = b
            .handle(r#"{"type":"replay","action":"seek","at":150}"#, PEER, t0)
            .reply;
        assert_eq!(reply["type"], "ack", "{reply}");
        assert_eq!(b.replay_position(t0), Some((150 * s, 1)));
        let reply = handle(&b, r#"{"type":"replay","action":"speed","speed":7}"#);
        assert_eq!(reply["type"], "error");
        b.observe_recorded(snapshot(&[(3, false)]), t0, 149 * s);
        let m = b.state_message(t0, 0.0);
        assert_eq!(m["time"], 150.0, "the recorded clock");
        assert_eq!(m["age"], 1.0);
        assert_eq!(m["replay"]["frame_time"], 149.0);
        assert_eq!(b.site_message()["dashboard"]["view_only"], true);
        assert_eq!(b.site_message()["replay"]["file"], "x.mcap");
    }
}
