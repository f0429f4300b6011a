//! The trajectory core (annex 2, code source 2-9; figure D-6): every AGV's state, the patches merged into
//! it, and each period `inside → process_speed ([`decide`](crate::decide::decide)) → smooth_speed →
//! process_turrets`.
//!
//! Pure: no socket, no clock. Frames come in as bytes, time comes in as `dt` (simulated seconds), the
//! published frame goes out as bytes.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use transhumus_proto::auth::{AuthError, ClientPolicy};
use transhumus_proto::geometry::{pt, Point, Polygon};
use transhumus_proto::kinematics::{turret_targets, TurretGeometry};
use transhumus_proto::limits::ExtraLimits;
use transhumus_proto::room::RoomState;
use transhumus_proto::site::{AgvConfig, Site};
use transhumus_proto::views::ViewThinner;
use transhumus_proto::wire::{decode_frame, decode_frames, FrameError, PatchError, Target};
use transhumus_proto::wire::{Field, Patch, KNOWN_FIELDS};
use transhumus_proto::{AgvState, HostId, Snapshot};

use crate::decide::{decide, obstacle_polygons, Decision, Goal, Pursuit, TreeView, World};
use crate::goal::{Memory, Surroundings, ZoneGrid};
use crate::guard::{measured_motion, Brake};
use crate::motion::{smooth, Velocity};
use transhumus_proto::GoalState;

/// How goals are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strategy {
    /// Algorithm D-3: sun, shade and unexplored places remembered from the sap flow (default).
    Sapflow,
    /// Only operator destinations; the tree waits when it has none.
    Destination,
    /// A random reachable cell of the zone each time (seeded).
    Random,
}

impl Strategy {
    /// The name published as `"trajectory"`.
    pub fn name(self) -> &'static str {
        match self {
            Strategy::Sapflow => "sapflow",
            Strategy::Destination => "destination",
            Strategy::Random => "random",
        }
    }
}

/// Why a pushed frame was refused. The state is untouched whenever one is returned.
#[derive(Debug, thiserror::Error)]
pub enum Rejection {
    /// Not a `[host, {patch}]` frame.
    #[error(transparent)]
    Frame(#[from] FrameError),
    /// The host id is not an AGV (nor a piano) of this site.
    #[error("unknown host {0}: not an AGV of this site")]
    UnknownHost(HostId),
    /// A room field had the wrong shape or range.
    #[error("room: {0}")]
    Room(PatchError),
    /// A known field had the wrong type or range.
    #[error("host {host}: {error}")]
    Patch {
        /// The AGV addressed.
        host: HostId,
        /// What was wrong.
        error: PatchError,
    },
    /// The sender's key may not change what the frame names (an operator field from a module, a
    /// host it does not own, any push from a viewer).
    #[error("refused: {0}")]
    Unauthorised(AuthError),
    /// An operator destination outside the AGV's zone.
    #[error("host {host}: destination [{x}, {y}] is outside its zone `{zone}`")]
    DestinationOutside {
        /// The AGV addressed.
        host: HostId,
        /// Requested abscissa.
        x: f64,
        /// Requested ordinate.
        y: f64,
        /// The AGV's zone.
        zone: String,
    },
}

impl Rejection {
    /// A short stable key for rate-limited logging ("unknown-host", "patch:vt").
    pub fn kind(&self) -> String {
        match self {
            Rejection::Frame(FrameError::NotJson(_)) => "frame:json".into(),
            Rejection::Frame(FrameError::WrongShape(_)) => "frame:shape".into(),
            Rejection::Frame(FrameError::BadHost(_)) => "frame:host".into(),
            Rejection::UnknownHost(h) => format!("unknown-host:{h}"),
            Rejection::Patch { host, error } => match error {
                PatchError::WrongType { field, .. } | PatchError::OutOfRange { field, .. } => {
                    format!("patch:{host}:{field}")
                }
                PatchError::HostMismatch { .. } => format!("patch:{host}:host"),
                PatchError::TooLarge { field, .. } => format!("patch:{host}:{field}:too-large"),
                PatchError::Room { field, .. } => format!("patch:{host}:{field}"),
            },
            Rejection::Room(error) => match error {
                PatchError::Room { field, .. } => format!("room:{field}"),
                _ => "room".into(),
            },
            Rejection::DestinationOutside { host, .. } => format!("destination:{host}"),
            Rejection::Unauthorised(error) => format!("unauthorised:{}", error.client()),
        }
    }
}

/// What an accepted patch asks of the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Accepted {
    /// The host (or the room) patched.
    pub target: Target,
    /// A safety command (`stop`) or a change of `is_up` was applied: publish now, not at the next period.
    pub urgent: bool,
}

struct Agv {
    config: AgvConfig,
    zone: Polygon,
    zone_name: String,
    grid: ZoneGrid,
    state: AgvState,
    memory: Memory,
    /// Whether `state.explored` must be recomputed from `memory` (a new or restored memory): else
    /// it changes only when a cell is visited for the first time.
    explored_stale: bool,
    pursuit: Pursuit,
    /// The turret layout's geometry, computed once (`config.turrets` does not change).
    geometry: TurretGeometry,
}

impl Agv {
    fn position(&self) -> Point {
        pt(self.state.x, self.state.y)
    }
}

/// The central state of the mesh and the motion generation for every AGV of a site.
pub struct Trajectory {
    site: Site,
    strategy: Strategy,
    agvs: Vec<Agv>,
    /// Hosts whose state is routed but not driven: the *offroad* pianos (driven by `offroad`).
    passive: Vec<AgvState>,
    /// The room shared by the site (wind, visitors, planner views).
    room: RoomState,
    mission_time: f64,
    rng: ChaCha8Rng,
    /// Caps on each host's unknown fields: [`ExtraLimits::HOST`], lowered for a site with so many
    /// hosts that the frame budget would not hold them all at that cap.
    host_limits: ExtraLimits,
    /// Which planner views and plan answers changed since the last published frame.
    views: ViewThinner,
}

/// The per-host caps for a site of `hosts` hosts, so that every host at its cap plus the room at its
/// cap still fits [`transhumus_proto::limits::FRAME_BUDGET`].
pub fn host_limits_for(hosts: usize) -> ExtraLimits {
    use transhumus_proto::limits::{FRAME_BUDGET, HOST_KNOWN_BYTES, ROOM_EXTRA_BYTES};
    let share = (FRAME_BUDGET - ROOM_EXTRA_BYTES - (16 << 10)) / hosts.max(1);
    ExtraLimits {
        max_bytes: ExtraLimits::HOST
            .max_bytes
            .min(share.saturating_sub(HOST_KNOWN_BYTES)),
        ..ExtraLimits::HOST
    }
}

impl Trajectory {
    /// A trajectory for every AGV of `site`, each at its start pose, nothing remembered yet.
    pub fn new(site: Site, strategy: Strategy, seed: u64) -> Trajectory {
        let agvs: Vec<Agv> = site
            .agvs
            .iter()
            .map(|config| {
                let zone = site.zone_of(config);
                let obstacles: Vec<&Polygon> = site.obstacles.iter().map(|o| &o.polygon).collect();
                let grid = ZoneGrid::new(
                    &zone.polygon,
                    &obstacles,
                    site.grid,
                    config.margins(&site.motion),
                );
                let mut state = AgvState::new(config.host);
                let start = config.start_pose();
                (state.x, state.y, state.a) = (start.x, start.y, start.heading);
                state.destination = [start.x, start.y];
                Agv {
                    memory: Memory::new(&grid),
                    explored_stale: true,
                    geometry: TurretGeometry::new(&config.turrets),
                    config: config.clone(),
                    zone: zone.polygon.clone(),
                    zone_name: zone.name.clone(),
                    grid,
                    state,
                    pursuit: Pursuit::start(),
                }
            })
            .collect();
        let passive: Vec<AgvState> = site.piano_hosts().into_iter().map(AgvState::new).collect();
        let host_limits = host_limits_for(agvs.len() + passive.len());
        Trajectory {
            host_limits,
            site,
            strategy,
            agvs,
            passive,
            room: RoomState::default(),
            mission_time: 0.0,
            rng: ChaCha8Rng::seed_from_u64(seed),
            views: ViewThinner::default(),
        }
    }

    /// The site this trajectory drives.
    pub fn site(&self) -> &Site {
        &self.site
    }

    /// The strategy in use.
    pub fn strategy(&self) -> Strategy {
        self.strategy
    }

    /// Simulated seconds since the mission began (kept across restarts through the state file).
    pub fn mission_time(&self) -> f64 {
        self.mission_time
    }

    /// The state of one AGV (or piano).
    pub fn state(&self, host: HostId) -> Option<&AgvState> {
        self.agvs
            .iter()
            .find(|a| a.config.host == host)
            .map(|a| &a.state)
            .or_else(|| self.passive.iter().find(|s| s.host == host))
    }

    /// The room shared by the site.
    pub fn room(&self) -> &RoomState {
        &self.room
    }

    /// The remembered maps of one AGV.
    pub fn memory(&self, host: HostId) -> Option<&Memory> {
        self.agvs
            .iter()
            .find(|a| a.config.host == host)
            .map(|a| &a.memory)
    }

    /// The zone grid of one AGV.
    pub fn grid(&self, host: HostId) -> Option<&ZoneGrid> {
        self.agvs
            .iter()
            .find(|a| a.config.host == host)
            .map(|a| &a.grid)
    }

    /// Decodes and merges one pushed frame (to a host or to the room) from a sender with every right
    /// (a plaintext bus, where nobody is known).
    pub fn handle_frame(&mut self, frame: &[u8]) -> Result<Accepted, Rejection> {
        self.handle_frame_as(frame, None)
    }

    /// Decodes one pushed frame, checks that `sender` may change what it names (`None`: an
    /// unauthenticated sender on a plaintext bus, with every right), and merges it.
    pub fn handle_frame_as(
        &mut self,
        frame: &[u8],
        sender: Option<&ClientPolicy>,
    ) -> Result<Accepted, Rejection> {
        let (target, patch) = decode_frame(frame)?;
        self.handle_patch_as(target, patch, sender)
    }

    /// Decodes one pushed frame that may be a batch (`[[target, {patch}], ...]`, see
    /// [`transhumus_proto::wire::decode_frames`]) and merges its patches in order, each authorised,
    /// merged or refused on its own: one outcome per patch. `Err` when the frame cannot be read at
    /// all (then nothing of it is applied).
    pub fn handle_frames_as(
        &mut self,
        frame: &[u8],
        sender: Option<&ClientPolicy>,
    ) -> Result<Vec<Result<Accepted, Rejection>>, Rejection> {
        Ok(decode_frames(frame)?
            .into_iter()
            .map(|(target, patch)| self.handle_patch_as(target, patch, sender))
            .collect())
    }

    /// Checks that `sender` may change what `patch` names, and merges it into `target`.
    fn handle_patch_as(
        &mut self,
        target: Target,
        patch: Map<String, Value>,
        sender: Option<&ClientPolicy>,
    ) -> Result<Accepted, Rejection> {
        if let Some(policy) = sender {
            policy
                .authorise(target, &patch)
                .map_err(Rejection::Unauthorised)?;
        }
        let accepted = match target {
            Target::Host(host) => self.apply_patch(host, &patch)?,
            Target::Room => {
                self.room
                    .apply_limited(&patch, &ExtraLimits::ROOM)
                    .map_err(Rejection::Room)?;
                Accepted {
                    target: Target::Room,
                    urgent: false,
                }
            }
        };
        self.views.touched(target, &patch);
        Ok(accepted)
    }

    /// The frame to publish now (`now`: seconds on a monotonic clock): [`Trajectory::snapshot`]
    /// with the planner views and plan answers that did not change since the previous frame left
    /// out, except every [`transhumus_proto::views::REFRESH_SECONDS`] (see [`transhumus_proto::views`]).
    pub fn publication(&mut self, now: f64) -> Snapshot {
        let mut snapshot = self.snapshot();
        self.views.thin(&mut snapshot, now);
        snapshot
    }

    /// Merges a patch into a passive host (a piano): no goal, no motion; a stop zeroes its wheel
    /// orders at once so the published frame never carries motion for a stopped piano.
    fn apply_passive_patch(
        &mut self,
        host: HostId,
        patch: &Map<String, Value>,
    ) -> Result<Accepted, Rejection> {
        let state = self
            .passive
            .iter_mut()
            .find(|s| s.host == host)
            .ok_or(Rejection::UnknownHost(host))?;
        let was_up = state.is_up;
        let applied = apply_answering(state, patch, &self.host_limits)
            .map_err(|error| Rejection::Patch { host, error })?;
        if state.stop {
            halt_wheels(state);
        }
        retire_answered_request(state);
        Ok(Accepted {
            target: Target::Host(host),
            urgent: applied.contains(&"stop") || state.is_up != was_up,
        })
    }

    /// Merges a patch into one AGV's state (all or nothing), applying operator commands at once.
    pub fn apply_patch(
        &mut self,
        host: HostId,
        patch: &Map<String, Value>,
    ) -> Result<Accepted, Rejection> {
        let Some(agv) = self.agvs.iter_mut().find(|a| a.config.host == host) else {
            return self.apply_passive_patch(host, patch);
        };
        if let Some(Value::Array(d)) = patch.get("destination") {
            if let (Some(x), Some(y), 2) = (
                d.first().and_then(Value::as_f64),
                d.get(1).and_then(Value::as_f64),
                d.len(),
            ) {
                // The same rule the dashboard's bridge applies before it pushes.
                if self.site.check_destination(host, pt(x, y)).is_err() {
                    return Err(Rejection::DestinationOutside {
                        host,
                        x,
                        y,
                        zone: agv.zone_name.clone(),
                    });
                }
            }
        }
        let was_up = agv.state.is_up;
        let applied = apply_answering(&mut agv.state, patch, &self.host_limits)
            .map_err(|error| Rejection::Patch { host, error })?;
        Ok(after_merge(agv, &applied, was_up))
    }

    /// Merges typed fields into one AGV's state as [`Trajectory::apply_patch`] merges the same
    /// fields as JSON (`Patch::from(fields)`), with the same checks and effects: how the batch
    /// simulator merges its readings, many each second, without building JSON. A host the
    /// trajectory does not drive, or an operator `destination` (checked against the zone first),
    /// goes through the JSON path.
    pub fn apply_fields(&mut self, host: HostId, fields: &[Field]) -> Result<Accepted, Rejection> {
        let destination = fields.iter().any(|f| matches!(f, Field::destination(_)));
        let Some(agv) = self
            .agvs
            .iter_mut()
            .find(|a| a.config.host == host && !destination)
        else {
            return self.apply_patch(host, &Patch::from(fields).0);
        };
        let was_up = agv.state.is_up;
        let applied = agv
            .state
            .apply_fields(fields, &self.host_limits)
            .map_err(|error| Rejection::Patch { host, error })?;
        Ok(after_merge(agv, &applied, was_up))
    }

    /// One period of the central loop for every AGV, `dt` simulated seconds after the previous one.
    pub fn tick(&mut self, dt: f64) {
        self.mission_time += dt;
        for i in 0..self.agvs.len() {
            let others: Vec<(Point, Point)> = self
                .agvs
                .iter()
                .enumerate()
                .filter(|(j, other)| *j != i && other.config.zone == self.agvs[i].config.zone)
                .map(|(_, other)| {
                    let p = other.position();
                    (p, other.pursuit.goal.target().map_or(p, |(g, _)| g))
                })
                .collect();
            let strategy = self.strategy;
            let time = self.mission_time;
            let agv = &mut self.agvs[i];
            agv.state.inside = agv.zone.contains(agv.position());
            // What the wheels measure, once: neither step below changes vm, tm or a.
            let measured = measured_motion(&agv.state, &agv.geometry);
            process_speed(
                agv,
                &self.site,
                strategy,
                &others,
                time,
                dt,
                measured.0,
                &mut self.rng,
            );
            smooth_speed(agv, &self.site, dt, measured.1);
            process_turrets(agv);
        }
    }

    /// The published frame: every AGV's full state plus the strategy's name.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            trajectory: self.strategy.name().to_owned(),
            agvs: self
                .agvs
                .iter()
                .map(|a| (a.config.host, a.state.clone()))
                .chain(self.passive.iter().map(|s| (s.host, s.clone())))
                .collect(),
            room: self.room.clone(),
        }
    }

    /// Stops every host and flags it (`anomaly`, `errors` = `reason`): what the trajectory does when
    /// it cannot trust its memory at start. Only an operator's `stop=false` moves a host again.
    pub fn hold_all(&mut self, reason: &str) {
        let reason: String = reason
            .chars()
            .take(transhumus_proto::limits::STRING_BYTES / 4)
            .collect();
        for state in self
            .agvs
            .iter_mut()
            .map(|a| &mut a.state)
            .chain(self.passive.iter_mut())
        {
            state.stop = true;
            state.anomaly = true;
            state.errors.clone_from(&reason);
            halt(state);
            halt_wheels(state);
        }
    }

    /// Everything worth keeping across a restart.
    pub fn saved(&self) -> SavedState {
        SavedState {
            version: SAVED_VERSION,
            site: self.site.name.clone(),
            mission_time: self.mission_time,
            agvs: self
                .agvs
                .iter()
                .map(|a| SavedAgv {
                    host: a.config.host,
                    state: a.state.to_json(),
                    memory: a.memory.clone(),
                    goal: a.pursuit.goal.target().map(|(g, k)| ([g.x, g.y], k)),
                    machine_state: a.pursuit.machine_state,
                })
                .collect(),
            pianos: self
                .passive
                .iter()
                .map(|state| SavedPiano {
                    host: state.host,
                    state: state.to_json(),
                })
                .collect(),
        }
    }

    /// Restores a saved state; returns warnings for parts that could not be used (other site, changed
    /// grid, unknown host), which are skipped rather than fatal.
    pub fn restore(&mut self, saved: SavedState) -> Vec<String> {
        let mut warnings = Vec::new();
        if saved.site != self.site.name {
            warnings.push(format!(
                "state file is for site `{}`, not `{}`: ignored",
                saved.site, self.site.name
            ));
            return warnings;
        }
        if saved.mission_time.is_finite() && saved.mission_time >= 0.0 {
            self.mission_time = saved.mission_time;
        }
        for entry in saved.agvs {
            let Some(agv) = self.agvs.iter_mut().find(|a| a.config.host == entry.host) else {
                warnings.push(format!(
                    "state file has host {} which is not in the site: ignored",
                    entry.host
                ));
                continue;
            };
            match restore_host(entry.host, &entry.state, &self.host_limits, &mut warnings) {
                Ok(state) => agv.state = state,
                Err(e) => warnings.push(format!("state of host {} not restored: {e}", entry.host)),
            }
            agv.explored_stale = true;
            if entry.memory.fits(&agv.grid) {
                agv.memory = entry.memory;
            } else {
                warnings.push(format!(
                    "maps of host {} were recorded on another grid: not restored",
                    entry.host
                ));
            }
            agv.pursuit.goal = match entry.goal {
                Some(([x, y], kind)) => Goal::Driving {
                    goal: pt(x, y),
                    kind,
                },
                None => Goal::Choosing,
            };
            agv.pursuit.machine_state = entry.machine_state % 3;
        }
        for entry in saved.pianos {
            let Some(state) = self.passive.iter_mut().find(|s| s.host == entry.host) else {
                warnings.push(format!(
                    "state file has piano {} which is not in the site: ignored",
                    entry.host
                ));
                continue;
            };
            match restore_host(entry.host, &entry.state, &self.host_limits, &mut warnings) {
                Ok(mut restored) => {
                    // Orders from before the restart are not orders: the planner sends fresh ones.
                    restored.wheels = restored.wheels.map(|_| [0.0, 0.0]);
                    restored.drive = restored.drive.map(|_| [0.0, 0.0]);
                    *state = restored;
                }
                Err(e) => warnings.push(format!("state of piano {} not restored: {e}", entry.host)),
            }
        }
        warnings
    }
}

/// Version of the state file format.
pub const SAVED_VERSION: u32 = 1;

/// The state file's content.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SavedState {
    /// Format version.
    pub version: u32,
    /// Site name it belongs to.
    pub site: String,
    /// Mission time when saved.
    pub mission_time: f64,
    /// Per-AGV state.
    pub agvs: Vec<SavedAgv>,
    /// The pianos' state (an operator stop survives a restart as a tree's does).
    #[serde(default)]
    pub pianos: Vec<SavedPiano>,
}

/// One piano (a passive host) in the state file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SavedPiano {
    /// Its id.
    pub host: HostId,
    /// Its full bus state.
    pub state: Map<String, Value>,
}

/// One AGV in the state file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SavedAgv {
    /// Its id.
    pub host: HostId,
    /// Its full bus state.
    pub state: Map<String, Value>,
    /// Its maps.
    pub memory: Memory,
    /// The goal it was driving to.
    pub goal: Option<([f64; 2], GoalState)>,
    /// The state machine's next value.
    pub machine_state: u8,
}

/// Reads one host's saved state through the same validation and caps as a pushed patch: known
/// fields must be valid (else nothing is restored), unknown fields are restored one by one while
/// they fit the caps, and each one dropped is reported.
fn restore_host(
    host: HostId,
    saved: &Map<String, Value>,
    limits: &ExtraLimits,
    warnings: &mut Vec<String>,
) -> Result<AgvState, PatchError> {
    let (known, unknown): (Map<String, Value>, Map<String, Value>) = saved
        .iter()
        .map(|(k, v)| (k.clone(), v.clone()))
        .partition(|(k, _)| k == "host" || KNOWN_FIELDS.contains(&k.as_str()));
    let mut state = AgvState::new(host);
    state.apply_limited(&known, limits)?;
    for (key, value) in unknown {
        let mut one = Map::new();
        one.insert(key.clone(), value);
        if let Err(e) = state.apply_limited(&one, limits) {
            warnings.push(format!(
                "state file: host {host}: unknown field `{key}` dropped ({e})"
            ));
        }
    }
    Ok(state)
}

/// Whether `answer` is the final answer (`done` or `error`) to `request` (same `id`).
fn answers(answer: &Value, request: &Value) -> bool {
    let status = answer.get("status").and_then(Value::as_str);
    matches!(status, Some("done" | "error"))
        && answer.get("id").is_some()
        && answer.get("id") == request.get("id")
}

/// A request that has its final answer is not state: once a host carries `plan` with status `done`
/// or `error` for the id of its `plan_request` (LEMON), the request is removed, so it stops being
/// republished every period (the answer stays until the next request replaces it).
/// What a merge into a driven AGV's state does after the fields are in ([`Trajectory::apply_patch`],
/// [`Trajectory::apply_fields`]): retires an answered plan request, takes a peer's `explored` for
/// one tick and an operator's destination as the goal, halts a stopped tree, and says whether the
/// news is urgent.
fn after_merge(agv: &mut Agv, applied: &[&str], was_up: bool) -> Accepted {
    retire_answered_request(&mut agv.state);
    if applied.contains(&"explored") {
        // Written by the trajectory from its memory: a peer's value lasts until the next tick.
        agv.explored_stale = true;
    }
    if applied.contains(&"destination") {
        let [x, y] = agv.state.destination;
        agv.pursuit = agv.pursuit.operator_destination(pt(x, y));
    }
    // Safety news goes out at once: an operator stop, or an AGV going silent (or coming back).
    let urgent = applied.contains(&"stop") || agv.state.is_up != was_up;
    if agv.state.stop {
        halt(&mut agv.state);
    }
    Accepted {
        target: Target::Host(agv.config.host),
        urgent,
    }
}

fn retire_answered_request(state: &mut AgvState) {
    if let (Some(answer), Some(request)) =
        (state.extra.get("plan"), state.extra.get("plan_request"))
    {
        if answers(answer, request) {
            state.extra.remove("plan_request");
        }
    }
}

/// Merges `patch` within `limits`; a patch that carries the final answer to the host's pending
/// request is checked with the request already retired (else a large inline request could leave
/// no room for its own answer). On refusal the request is put back.
fn apply_answering(
    state: &mut AgvState,
    patch: &Map<String, Value>,
    limits: &ExtraLimits,
) -> Result<Vec<&'static str>, PatchError> {
    let retired = match (patch.get("plan"), state.extra.get("plan_request")) {
        (Some(answer), Some(request)) if answers(answer, request) => {
            state.extra.remove("plan_request")
        }
        _ => None,
    };
    let applied = state.apply_limited(patch, limits);
    if let (Err(_), Some(request)) = (&applied, retired) {
        state.extra.insert("plan_request".to_owned(), request);
    }
    applied
}

/// Zeroes a piano's wheel orders (when it has any).
fn halt_wheels(state: &mut AgvState) {
    for order in [&mut state.wheels, &mut state.drive] {
        if order.is_some() {
            *order = Some([0.0, 0.0]);
        }
    }
}

fn halt(state: &mut AgvState) {
    state.v = 0.0;
    state.w = 0.0;
    state.vg = 0.0;
    state.wg = 0.0;
    state.vt = [0.0; 3];
}

/// Records the probe where the AGV stands, then applies this period's [`decide`] to its state: the
/// goal, the goal speeds (vg, wg, tg) and what is published about them.
#[allow(clippy::too_many_arguments)]
fn process_speed(
    agv: &mut Agv,
    site: &Site,
    strategy: Strategy,
    others: &[(Point, Point)],
    time: f64,
    period: f64,
    measured: Point,
    rng: &mut ChaCha8Rng,
) {
    let position = agv.position();
    if agv.state.inside
        && agv
            .memory
            .record(&agv.grid, position, agv.state.gm[2], time)
    {
        agv.explored_stale = true;
    }
    let obstacles = obstacle_polygons(site);
    let world = World {
        site,
        strategy,
        grid: &agv.grid,
        memory: &agv.memory,
        around: Surroundings {
            zone: &agv.zone,
            obstacles: &obstacles,
            others,
            margins: agv.config.margins(&site.motion),
            separation: site.motion.separation,
        },
        trunk: agv.config.limits.trunk / 1000.0,
        footprint: agv.config.footprint_radius(),
        period,
    };
    let view = TreeView::of(&agv.state, measured);
    let drive = match decide(&view, &world, agv.pursuit, time, rng) {
        Decision::Halt => {
            halt(&mut agv.state);
            agv.state.restraint = None;
            return;
        }
        Decision::Drive(drive) => drive,
    };
    agv.pursuit = drive.pursuit;
    if drive.stop_rotation {
        agv.state.w = 0.0;
    }
    if let Some(Brake::Hard(_)) = drive.brake {
        // Rotation too: a twist scaled down along the wheels' own directions needs no turret to
        // turn, so the wheels stop at their traction acceleration instead of the turrets' slew.
        agv.state.v = 0.0;
        agv.state.w = 0.0;
    }
    agv.state.restraint = drive.brake.map(|b| b.restraint().as_str().to_owned());
    agv.state.vg = drive.speeds.v;
    agv.state.wg = drive.speeds.w;
    agv.state.tg = drive.speeds.t;
    if let Some((goal, kind)) = agv.pursuit.goal.target() {
        agv.state.goal = [goal.x, goal.y];
        agv.state.state = kind;
    }
    agv.state.waiting = drive.waiting;
    if drive.wait_started {
        agv.state.waits = agv.state.waits.saturating_add(1);
    }
    if agv.explored_stale {
        agv.state.explored = agv.memory.explored(&agv.grid);
        agv.explored_stale = false;
    }
}

/// Moves (v, w, t) towards the goal speeds within the smoothing ramps; `measured_w` is the
/// platform's rotation rate its wheels measure (rad/s).
fn smooth_speed(agv: &mut Agv, site: &Site, dt: f64, measured_w: f64) {
    let s = &mut agv.state;
    if s.stop {
        return;
    }
    let goal = Velocity {
        v: s.vg,
        w: s.wg,
        t: s.tg,
    };
    // The platform's own rotation over the period, from the wheels, bounded by what they can do.
    let layout = &agv.config.turrets;
    let widest = layout.radius.iter().fold(0.0_f64, |m, r| m.max(r.abs()));
    let fastest = if widest > 0.0 {
        agv.config.limits.wheel / 1000.0 / widest
    } else {
        0.0
    };
    let rotated = measured_w.clamp(-fastest, fastest) * dt;
    let next = if s.smoothe_speed {
        smooth(
            Velocity {
                v: s.v,
                w: s.w,
                t: s.t,
            },
            goal,
            &site.motion,
            dt,
            rotated,
        )
    } else {
        goal
    };
    (s.v, s.w, s.t) = (next.v, next.w, next.t);
}

fn process_turrets(agv: &mut Agv) {
    let s = &mut agv.state;
    let targets = turret_targets(s.v, s.t, s.w, &agv.config.turrets, &agv.config.limits, s.tt);
    s.vt = targets.speed;
    s.tt = targets.orientation;
    if s.stop {
        s.vt = [0.0; 3];
    }
}

#[cfg(test)]
mod request_tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn an_answered_request_leaves_the_state_and_a_pending_one_stays() {
        let mut t = Trajectory::new(
            Site::load("lemon-demo").expect("site"),
            Strategy::Destination,
            0,
        );
        let host = t.site().all_hosts()[0];
        let frame = |v: Value| serde_json::to_vec(&json!([host, v])).expect("encode");
        t.handle_frame(&frame(
            json!({"plan_request": {"id": 7, "points": [[1, 2]]}}),
        ))
        .expect("request");
        t.handle_frame(&frame(json!({"plan": {"id": 7, "status": "planning"}})))
            .expect("progress");
        assert!(t
            .state(host)
            .expect("host")
            .extra
            .contains_key("plan_request"));
        t.handle_frame(&frame(json!({"plan": {"id": 6, "status": "done"}})))
            .expect("old answer");
        assert!(t
            .state(host)
            .expect("host")
            .extra
            .contains_key("plan_request"));
        t.handle_frame(&frame(
            json!({"plan": {"id": 7, "status": "done", "file": "p.json"}}),
        ))
        .expect("answer");
        let state = t.state(host).expect("host");
        assert!(
            !state.extra.contains_key("plan_request"),
            "answered request retired"
        );
        assert_eq!(state.extra["plan"]["status"], json!("done"));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::geometry::Pose;
    use transhumus_proto::kinematics::body_twist;

    fn venice() -> Trajectory {
        Trajectory::new(
            Site::load("venice-2015").expect("site"),
            Strategy::Sapflow,
            1,
        )
    }

    /// Moves every AGV as an ideal platform would under its targets (turrets reach them at once).
    fn ideal_move(t: &mut Trajectory, dt: f64) {
        for agv in &mut t.agvs {
            let twist = body_twist(agv.state.vt, agv.state.tt, &agv.config.turrets);
            let pose = Pose {
                x: agv.state.x,
                y: agv.state.y,
                heading: agv.state.a,
            }
            .advance(&twist, dt);
            (agv.state.x, agv.state.y, agv.state.a) = (pose.x, pose.y, pose.heading);
        }
    }

    #[test]
    fn a_planner_view_is_published_when_it_changes_and_at_each_refresh() {
        let mut t = venice();
        let view = br#"["room", {"offroad": {"fields": [1, 2, 3]}, "wind": {"speed_m_s": 2.0, "direction_deg": 90.0, "acceleration_m_s2": 0.0, "at": "2014-06-01 10:00:00.000000"}}]"#;
        t.handle_frame(view).expect("room view");
        let first = t.publication(0.0);
        assert!(first.room.extra.contains_key("offroad"));
        let quiet = t.publication(0.1);
        assert!(
            !quiet.room.extra.contains_key("offroad"),
            "unchanged view repeated"
        );
        assert!(
            quiet.room.wind.is_some(),
            "the wind is state: in every frame"
        );
        assert!(t.room().extra.contains_key("offroad"), "still in the state");
        t.handle_frame(view).expect("pushed again");
        assert!(t.publication(0.2).room.extra.contains_key("offroad"));
        assert!(!t.publication(0.3).room.extra.contains_key("offroad"));
        t.handle_frame(br#"[2, {"plan": {"id": 1, "status": "done"}}]"#)
            .expect("plan");
        let answered = t.publication(0.4);
        assert!(answered.agvs[&2].extra.contains_key("plan"));
        assert!(!t.publication(0.5).agvs[&2].extra.contains_key("plan"));
        let refresh = t.publication(5.0);
        assert!(refresh.room.extra.contains_key("offroad"));
        assert!(refresh.agvs[&2].extra.contains_key("plan"));
    }

    #[test]
    fn a_batch_merges_each_patch_on_its_own_and_authorises_each() {
        let mut t = venice();
        let module = ClientPolicy {
            name: "granier-2".into(),
            role: transhumus_proto::auth::Role::Module,
            hosts: Some([2].into_iter().collect()),
            room: false,
            fields: None,
        };
        let frame = br#"[[2, {"granier": [0.4, 0.5, 0.6]}], [2, {"stop": false}], [3, {"granier": [0.1, 0.1, 0.1]}], [2, {"vm": "fast"}], [2, {"phase": 7}]]"#;
        let outcomes = t
            .handle_frames_as(frame, Some(&module))
            .expect("a readable batch");
        assert_eq!(outcomes.len(), 5, "one outcome per patch");
        assert!(outcomes[0].is_ok(), "{:?}", outcomes[0]);
        assert!(
            matches!(outcomes[1], Err(Rejection::Unauthorised(_))),
            "an operator field from a module: {:?}",
            outcomes[1]
        );
        assert!(
            matches!(outcomes[2], Err(Rejection::Unauthorised(_))),
            "another host: {:?}",
            outcomes[2]
        );
        assert!(
            matches!(outcomes[3], Err(Rejection::Patch { host: 2, .. })),
            "a wrong type: {:?}",
            outcomes[3]
        );
        assert!(outcomes[4].is_ok(), "{:?}", outcomes[4]);
        let two = t.state(2).expect("host 2");
        assert_eq!(two.granier, [0.4, 0.5, 0.6]);
        assert_eq!(two.extra.get("phase"), Some(&serde_json::json!(7)));
        assert_eq!(t.state(3).expect("host 3").granier, [0.0; 3]);
        // A malformed pair refuses the whole frame: nothing of it is applied.
        let before = t.snapshot();
        assert!(t
            .handle_frames_as(br#"[[2, {"vm": 0.5}], [2]]"#, None)
            .is_err());
        assert_eq!(t.snapshot(), before);
    }

    #[test]
    fn malformed_frames_are_rejected_without_touching_state() {
        let mut t = venice();
        let before = t.snapshot();
        for frame in [
            &b"garbage"[..],
            b"[2]",
            b"[2, {\"x\": \"far\"}]",
            b"[2, {\"vt\": [1, 2]}]",
            b"[99, {\"x\": 1}]",
            b"[2, {\"destination\": [500, 500]}]",
            b"[2, {\"x\": NaN}]",
        ] {
            assert!(
                t.handle_frame(frame).is_err(),
                "{}",
                String::from_utf8_lossy(frame)
            );
        }
        assert_eq!(t.snapshot(), before);
        assert!(matches!(
            t.handle_frame(b"[99, {}]"),
            Err(Rejection::UnknownHost(99))
        ));
    }

    #[test]
    fn pianos_are_routed_not_driven_and_the_room_is_published() {
        let mut t = Trajectory::new(
            Site::load("abattoirs-2014").expect("site"),
            Strategy::Sapflow,
            1,
        );
        let accepted = t
            .handle_frame(
                br#"[21, {"x": 5.0, "y": 4.0, "wheels": [1.5, 2.0], "drive": [0.175, 0.033]}]"#,
            )
            .expect("a piano host is accepted");
        assert_eq!(accepted.target, Target::Host(21));
        assert!(!accepted.urgent);
        t.tick(0.1);
        let piano = t.state(21).expect("piano");
        assert_eq!((piano.x, piano.wheels), (5.0, Some([1.5, 2.0])));
        assert!(matches!(
            t.handle_frame(br#"[21, {"wheels": [1.0]}]"#),
            Err(Rejection::Patch { host: 21, .. })
        ));
        assert!(matches!(
            t.handle_frame(br#"[2, {"x": 1.0}]"#),
            Err(Rejection::UnknownHost(2))
        ));
        let stop = t
            .handle_frame(br#"[21, {"stop": true}]"#)
            .expect("stop accepted");
        assert!(stop.urgent);
        let piano = t.state(21).expect("piano");
        assert_eq!(
            (piano.wheels, piano.drive),
            (Some([0.0, 0.0]), Some([0.0, 0.0]))
        );
        // A planner that has not caught up with the stop cannot put motion back on the frame.
        t.handle_frame(br#"[21, {"wheels": [1.5, 2.0]}]"#)
            .expect("accepted");
        assert_eq!(t.state(21).expect("piano").wheels, Some([0.0, 0.0]));

        t.handle_frame(br#"["room", {"wind": {"speed_m_s": 4.0, "direction_deg": 90.0, "acceleration_m_s2": 0.1, "at": "2014-06-01 10:00:00.000000"}}]"#)
            .expect("room patch");
        let error = t
            .handle_frame(br#"["room", {"wind": {"speed_m_s": 99.0}}]"#)
            .expect_err("malformed wind");
        assert!(error.to_string().contains("wind"), "{error}");
        assert_eq!(error.kind(), "room:wind");
        let frame = t.snapshot().encode();
        let decoded = Snapshot::decode(&frame).expect("decode");
        assert_eq!(decoded.room.wind.expect("wind").speed_m_s, 4.0);
        assert_eq!(
            decoded.agvs.keys().copied().collect::<Vec<_>>(),
            vec![21, 22, 23]
        );
        // A stop survives a restart through the state file; old orders do not.
        let mut again = Trajectory::new(
            Site::load("abattoirs-2014").expect("site"),
            Strategy::Sapflow,
            1,
        );
        t.handle_frame(br#"[22, {"wheels": [1.0, 1.0]}]"#)
            .expect("accepted");
        assert!(again.restore(t.saved()).is_empty());
        assert!(again.state(21).expect("piano").stop);
        assert_eq!(again.state(22).expect("piano").wheels, Some([0.0, 0.0]));
        // Trees have no wheel fields on the wire; Venice frames carry no room until one is pushed.
        let venice = venice().snapshot().encode();
        let text = String::from_utf8(venice).expect("utf-8");
        assert!(
            !text.contains("wheels") && !text.contains("\"room\""),
            "{text}"
        );
    }

    #[test]
    fn unknown_fields_are_kept_and_published() {
        let mut t = venice();
        t.handle_frame(br#"[3, {"plugin_temperature": 21.5}]"#)
            .expect("accepted");
        t.tick(0.1);
        let text = String::from_utf8(t.snapshot().encode()).expect("utf-8");
        assert!(text.contains("\"plugin_temperature\":21.5"));
        assert!(text.contains("\"trajectory\":\"sapflow\""));
    }

    #[test]
    fn stop_is_urgent_and_halts_at_once() {
        let mut t = venice();
        t.handle_frame(br#"[2, {"gm": [1.0, 0.7, 0.5]}]"#)
            .expect("probes");
        for _ in 0..200 {
            t.tick(1.0);
        }
        assert!(t.state(2).expect("host").v > 0.1);
        let accepted = t.handle_frame(br#"[2, {"stop": true}]"#).expect("stop");
        assert!(accepted.urgent);
        let s = t.state(2).expect("host");
        assert_eq!((s.v, s.w, s.vt), (0.0, 0.0, [0.0; 3]));
        t.tick(1.0);
        assert_eq!(t.state(2).expect("host").vt, [0.0; 3]);
        let other = t.handle_frame(br#"[2, {"x": 5.0}]"#).expect("pose");
        assert!(!other.urgent);
        assert!(
            t.handle_frame(br#"[2, {"is_up": true}]"#)
                .expect("up")
                .urgent
        );
        assert!(
            !t.handle_frame(br#"[2, {"is_up": true}]"#)
                .expect("still up")
                .urgent
        );
    }

    #[test]
    fn published_targets_satisfy_eq_d1() {
        let mut t = venice();
        t.handle_frame(br#"[4, {"gm": [0.8, 0.9, 0.5]}]"#)
            .expect("probes");
        for _ in 0..300 {
            t.tick(1.0);
        }
        let s = t.state(4).expect("host");
        let layout = &t.site.agv(4).expect("agv").turrets;
        let limits = &t.site.agv(4).expect("agv").limits;
        let expected = turret_targets(s.v, s.t, s.w, layout, limits, s.tt);
        for i in 0..3 {
            assert!((expected.speed[i] - s.vt[i]).abs() < 1e-9);
            assert!((expected.orientation[i] - s.tt[i]).abs() < 1e-9);
            assert!(s.vt[i] <= limits.wheel + 1e-9);
        }
    }

    #[test]
    fn operator_destination_becomes_the_goal_and_outside_is_refused() {
        let mut t = venice();
        t.handle_frame(br#"[4, {"destination": [-14.0, 6.0]}]"#)
            .expect("inside the pavilion");
        t.tick(0.1);
        let s = t.state(4).expect("host");
        assert_eq!(s.goal, [-14.0, 6.0]);
        assert_eq!(s.state, GoalState::Operator);
        let err = t
            .handle_frame(br#"[4, {"destination": [10.0, 6.0]}]"#)
            .expect_err("esplanade");
        assert!(
            err.to_string().contains("outside its zone `pavilion`"),
            "{err}"
        );
    }

    #[test]
    fn every_d3_wait_is_counted_once_in_waits() {
        // The destination strategy chooses nothing by itself: every tree waits (D-3, lines 19–22).
        let mut t = Trajectory::new(
            Site::load("venice-2015").expect("site"),
            Strategy::Destination,
            1,
        );
        for _ in 0..25 {
            t.tick(1.0);
        }
        let s = t.state(4).expect("host 4");
        assert_eq!(s.waits, 1, "one wait, looked at again every 10 s");
        assert!(s.waiting >= 24.0, "{}", s.waiting);
        // An operator's destination ends it; once reached, the next wait is a second one.
        let (x, y) = (s.x + 1.5, s.y);
        t.handle_frame(format!("[4, {{\"destination\": [{x}, {y}]}}]").as_bytes())
            .expect("destination");
        for _ in 0..600 {
            t.tick(1.0);
            ideal_move(&mut t, 1.0);
        }
        let s = t.state(4).expect("host 4");
        assert_eq!(s.waits, 2, "state {:?} at ({}, {})", s.state, s.x, s.y);
        assert_eq!(t.state(2).expect("host 2").waits, 1);
    }

    #[test]
    fn at_mona_the_whole_platform_keeps_clear_of_obstacles_and_turns_only_off_the_court() {
        let mut t = Trajectory::new(Site::load("mona-2017").expect("site"), Strategy::Sapflow, 3);
        let site = t.site.clone();
        let agv = &site.agvs[0];
        let footprint = agv.footprint_radius();
        let court = &site.translation_only[0].polygon;
        let dt = 1.0;
        let (mut closest, mut goals, mut last_goal) = (f64::INFINITY, 0, [0.0; 2]);
        for step in 0..(3 * 3600) {
            let phase = step as f64 / 500.0;
            let gm = [
                0.5 + 0.5 * phase.sin(),
                0.5 + 0.4 * (phase * 0.7).cos(),
                0.5 + 0.5 * (phase * 0.3).sin(),
            ];
            t.apply_patch(3, &transhumus_proto::Patch::new().gm(gm).0)
                .expect("probes");
            t.tick(dt);
            ideal_move(&mut t, dt);
            let s = t.state(3).expect("tree");
            let here = pt(s.x, s.y);
            for obstacle in &site.obstacles {
                let gap = obstacle.polygon.boundary_distance(here) - footprint;
                assert!(
                    !obstacle.polygon.contains(here) && gap > 0.0,
                    "the footprint overlaps {} at ({}, {})",
                    obstacle.name,
                    s.x,
                    s.y
                );
                closest = closest.min(gap);
            }
            // A wheel over the court (the footprint reaching it): translation only.
            if court.contains(here) || court.boundary_distance(here) < footprint {
                assert_eq!(
                    s.w, 0.0,
                    "turning with a wheel on the court at ({}, {})",
                    s.x, s.y
                );
            }
            if s.goal != last_goal {
                goals += 1;
                last_goal = s.goal;
            }
        }
        assert!(goals > 10, "the tree kept choosing goals ({goals})");
        assert!(
            closest >= site.motion.border_margin * 0.5,
            "closest footprint-to-obstacle gap {closest:.2} m"
        );
    }

    #[test]
    fn explored_follows_the_memory_and_a_peers_value_lasts_one_tick() {
        let mut t = venice();
        t.handle_frame(br#"[4, {"gm": [0.8, 0.9, 0.5]}]"#)
            .expect("probes");
        let mut last = 0.0;
        for _ in 0..1800 {
            t.tick(1.0);
            ideal_move(&mut t, 1.0);
            let agv = t.agvs.iter().find(|a| a.config.host == 4).expect("host 4");
            // Recomputed only on a first visit, and always what a full scan of the memory gives.
            assert_eq!(agv.state.explored, agv.memory.explored(&agv.grid));
            assert!(agv.state.explored >= last);
            last = agv.state.explored;
        }
        assert!(last > 0.0, "host 4 explored nothing in 30 minutes");
        t.handle_frame(br#"[4, {"explored": 0.99}]"#)
            .expect("a peer's explored");
        assert_eq!(t.state(4).expect("host 4").explored, 0.99);
        t.tick(1.0);
        assert_eq!(t.state(4).expect("host 4").explored, last);
    }

    #[test]
    fn a_simulated_day_keeps_trees_inside_apart_and_slow() {
        let mut t = venice();
        let site = t.site.clone();
        let dt = 1.0;
        let mut min_distance = f64::INFINITY;
        let mut goals = 0;
        let mut last_goal = [[0.0; 2]; 3];
        for step in 0..(4 * 3600) {
            // Probes drift slowly, as sap flow does over a day.
            let phase = step as f64 / 600.0;
            for (k, host) in [2u32, 3, 4].iter().enumerate() {
                let gm = [
                    0.5 + 0.5 * (phase + k as f64).sin(),
                    0.5 + 0.4 * (phase * 0.7 + k as f64).cos(),
                    0.5 + 0.5 * (phase * 0.3).sin(),
                ];
                let patch = transhumus_proto::Patch::new().gm(gm);
                t.apply_patch(*host, &patch.0).expect("probes");
            }
            t.tick(dt);
            ideal_move(&mut t, dt);
            for (k, agv) in t.agvs.iter().enumerate() {
                let s = &agv.state;
                assert!(
                    agv.zone.contains(pt(s.x, s.y)),
                    "host {} left its zone at ({}, {})",
                    s.host,
                    s.x,
                    s.y
                );
                assert!(s.v <= 1.0 && s.vt.iter().all(|v| *v <= agv.config.limits.wheel + 1e-9));
                if s.goal != last_goal[k] {
                    goals += 1;
                    last_goal[k] = s.goal;
                    assert!(
                        agv.zone.contains(pt(s.goal[0], s.goal[1])),
                        "goal outside the zone"
                    );
                }
            }
            let (a, b) = (t.state(2).expect("2"), t.state(3).expect("3"));
            min_distance = min_distance.min((a.x - b.x).hypot(a.y - b.y));
        }
        assert!(goals > 6, "trees chose {goals} goals in 4 hours");
        assert!(
            min_distance >= site.motion.separation - 0.5,
            "esplanade trees came within {min_distance} m"
        );
    }

    #[test]
    fn mona_never_rotates_on_the_tennis_court() {
        let mut t = Trajectory::new(Site::load("mona-2017").expect("mona"), Strategy::Random, 7);
        let court = t.site.translation_only[0].polygon.clone();
        let mut on_court = 0;
        for _ in 0..(6 * 3600) {
            t.apply_patch(3, &transhumus_proto::Patch::new().gm([0.9, 1.0, 0.5]).0)
                .expect("probes");
            t.tick(1.0);
            ideal_move(&mut t, 1.0);
            let s = t.state(3).expect("3");
            if court.contains(pt(s.x, s.y)) {
                on_court += 1;
                assert_eq!(s.w, 0.0, "rotating on the court at ({}, {})", s.x, s.y);
            }
            for o in &t.site.obstacles {
                assert!(!o.polygon.contains(pt(s.x, s.y)), "drove into {}", o.name);
            }
        }
        assert!(
            on_court > 0,
            "the random walk never crossed the court; the test proves nothing"
        );
    }

    #[test]
    fn saved_state_round_trips_maps_and_state() {
        let mut t = venice();
        t.handle_frame(br#"[2, {"gm": [0.6, 0.5, 0.25], "stop": false, "plugin": 1}]"#)
            .expect("ok");
        for _ in 0..100 {
            t.tick(1.0);
            ideal_move(&mut t, 1.0);
        }
        let saved = t.saved();
        let text = serde_json::to_string(&saved).expect("serialise");
        let mut fresh = venice();
        let warnings = fresh.restore(serde_json::from_str(&text).expect("parse"));
        assert!(warnings.is_empty(), "{warnings:?}");
        assert_eq!(fresh.memory(2), t.memory(2));
        assert_eq!(fresh.state(2), t.state(2));
        assert_eq!(fresh.mission_time(), t.mission_time());
        let other_site =
            Trajectory::new(Site::load("mona-2017").expect("mona"), Strategy::Sapflow, 1);
        let mut mona = other_site;
        assert_eq!(mona.restore(saved).len(), 1);
    }
}
