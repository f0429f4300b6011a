//! The two frames on the bus: what modules push (`[host, {patch}]`, `["room", {patch}]`, batches)
//! and what the trajectory publishes ([`Snapshot`]).

use std::collections::BTreeMap;

use serde_json::{Map, Value};

use super::room::{RoomState, ROOM_KEY};
use super::state::{AgvState, Patch};
use super::values::{preview, HostId, PatchError};

/// Why a pushed frame could not be read at all.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The bytes are not UTF-8 JSON.
    #[error("frame is not JSON: {0}")]
    NotJson(#[from] serde_json::Error),
    /// The JSON is not the `[host_id, {patch}]` pair.
    #[error("frame must be a JSON array [host_id, {{patch}}], got {0}")]
    WrongShape(String),
    /// The first element is not a non-negative integer that fits a host id (nor `"room"`).
    #[error("host id must be a non-negative integer (or \"room\"), got {0}")]
    BadHost(String),
}

/// Whom a pushed frame is addressed to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// One host's state: `[host_id, {patch}]`.
    Host(HostId),
    /// The room shared by the site: `["room", {patch}]` (see [`super::room`]).
    Room,
}

/// Encodes a pushed room frame `["room", {patch}]`.
pub fn encode_room_push(patch: &Patch) -> Vec<u8> {
    serde_json::to_vec(&(ROOM_KEY, &patch.0)).unwrap_or_default()
}

/// Decodes any pushed frame: to a host or to the room.
pub fn decode_frame(bytes: &[u8]) -> Result<(Target, Map<String, Value>), FrameError> {
    let value: Value = serde_json::from_slice(bytes)?;
    let Value::Array(items) = value else {
        return Err(FrameError::WrongShape(preview(&value)));
    };
    decode_pair(items)
}

/// One `[target, {patch}]` pair, already parsed.
fn decode_pair(mut items: Vec<Value>) -> Result<Addressed, FrameError> {
    if items.len() != 2 || !items[1].is_object() {
        return Err(FrameError::WrongShape(preview(&Value::Array(items))));
    }
    let target = if items[0].as_str() == Some(ROOM_KEY) {
        Target::Room
    } else {
        Target::Host(
            items[0]
                .as_u64()
                .and_then(|h| HostId::try_from(h).ok())
                .ok_or_else(|| FrameError::BadHost(preview(&items[0])))?,
        )
    };
    let Some(Value::Object(patch)) = items.pop() else {
        unreachable!("checked above that the second element is an object")
    };
    Ok((target, patch))
}

/// One decoded patch and whom it is addressed to.
pub type Addressed = (Target, Map<String, Value>);

/// Most patches one batch frame may carry (see [`decode_frames`]).
pub const MAX_BATCH: usize = 4096;

/// Decodes a pushed frame that may be a batch: a single `[target, {patch}]` pair gives one patch, a
/// batch `[[target, {patch}], [target, {patch}], ...]` (1 to [`MAX_BATCH`] pairs) gives them in
/// order. A batch lets a busy module send several patches in one message, which matters on an
/// authenticated bus where each message costs one encryption and one decryption. Any malformed pair
/// refuses the whole frame (nothing of it is applied); each well-formed patch is then merged, or
/// refused, on its own, exactly as if it had been pushed alone.
pub fn decode_frames(bytes: &[u8]) -> Result<Vec<Addressed>, FrameError> {
    let value: Value = serde_json::from_slice(bytes)?;
    let Value::Array(items) = value else {
        return Err(FrameError::WrongShape(preview(&value)));
    };
    if !items.first().is_some_and(Value::is_array) {
        return decode_pair(items).map(|pair| vec![pair]);
    }
    if items.len() > MAX_BATCH {
        return Err(FrameError::WrongShape(format!(
            "a batch of {} patches (at most {MAX_BATCH})",
            items.len()
        )));
    }
    items
        .into_iter()
        .map(|item| match item {
            Value::Array(pair) => decode_pair(pair),
            other => Err(FrameError::WrongShape(format!(
                "batch item {} is not a [host_id, {{patch}}] pair",
                preview(&other)
            ))),
        })
        .collect()
}

/// Encodes a batch frame `[[target, {patch}], ...]` (see [`decode_frames`]).
pub fn encode_batch<'a>(patches: impl IntoIterator<Item = (Target, &'a Patch)>) -> Vec<u8> {
    let items: Vec<Value> = patches
        .into_iter()
        .map(|(target, patch)| {
            let target = match target {
                Target::Host(host) => Value::from(host),
                Target::Room => Value::from(ROOM_KEY),
            };
            Value::Array(vec![target, Value::Object(patch.0.clone())])
        })
        .collect();
    serde_json::to_vec(&items).unwrap_or_default()
}

/// Encodes a pushed frame `[host, {patch}]`.
pub fn encode_push(host: HostId, patch: &Patch) -> Vec<u8> {
    // Writing a Value into a Vec cannot fail: every map key is a string.
    serde_json::to_vec(&(host, &patch.0)).unwrap_or_default()
}

/// Decodes a pushed frame addressed to a host into its host id and patch object (a room frame is
/// refused here; see [`decode_frame`] for both).
pub fn decode_push(bytes: &[u8]) -> Result<(HostId, Map<String, Value>), FrameError> {
    match decode_frame(bytes)? {
        (Target::Host(host), patch) => Ok((host, patch)),
        (Target::Room, _) => Err(FrameError::BadHost(format!(
            "\"{}\" (a room frame where a host frame was expected)",
            ROOM_KEY
        ))),
    }
}

/// One published state of the whole mesh: every AGV's full state and the strategy's name.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Snapshot {
    /// Name of the trajectory strategy that produced it (`"sapflow"`, `"destination"`, `"random"`).
    pub trajectory: String,
    /// Every AGV's state, by host id.
    pub agvs: BTreeMap<HostId, AgvState>,
    /// The room shared by the site (wind, visitors, planner views); left out of the frame when empty.
    pub room: RoomState,
}

/// Why a published frame could not be read.
#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    /// The bytes are not UTF-8 JSON.
    #[error("published frame is not JSON: {0}")]
    NotJson(#[from] serde_json::Error),
    /// The JSON is not an object.
    #[error("published frame must be a JSON object, got {0}")]
    NotObject(String),
    /// The room entry is malformed.
    #[error("room: {0}")]
    BadRoom(PatchError),
    /// An AGV's state has a known field of the wrong type.
    #[error("state of host {host}: {source}")]
    BadState {
        /// The AGV whose state is malformed.
        host: HostId,
        /// What was wrong.
        source: PatchError,
    },
}

impl Snapshot {
    /// Encodes the published frame.
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Map::with_capacity(self.agvs.len() + 1);
        for (host, state) in &self.agvs {
            out.insert(host.to_string(), Value::Object(state.to_json()));
        }
        if !self.room.is_empty() {
            out.insert(ROOM_KEY.to_owned(), Value::Object(self.room.to_json()));
        }
        out.insert(
            "trajectory".to_owned(),
            Value::String(self.trajectory.clone()),
        );
        serde_json::to_vec(&Value::Object(out)).unwrap_or_default()
    }

    /// Decodes a published frame. Keys that are not decimal host ids (other than `trajectory` and
    /// `room`) are ignored.
    pub fn decode(bytes: &[u8]) -> Result<Snapshot, SnapshotError> {
        let value: Value = serde_json::from_slice(bytes)?;
        let Value::Object(object) = value else {
            return Err(SnapshotError::NotObject(preview(&value)));
        };
        let mut snapshot = Snapshot::default();
        for (key, value) in &object {
            if key == "trajectory" {
                snapshot.trajectory = value.as_str().unwrap_or_default().to_owned();
                continue;
            }
            if key == ROOM_KEY {
                if let Value::Object(room) = value {
                    snapshot.room = RoomState::from_json(room).map_err(SnapshotError::BadRoom)?;
                }
                continue;
            }
            let (Ok(host), Value::Object(state)) = (key.parse::<HostId>(), value) else {
                continue;
            };
            let state = AgvState::from_json(host, state)
                .map_err(|source| SnapshotError::BadState { host, source })?;
            snapshot.agvs.insert(host, state);
        }
        Ok(snapshot)
    }
}
