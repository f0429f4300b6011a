//! The JSON that travels on the bus.
//!
//! Two frames exist, both a single ZeroMQ frame of UTF-8 JSON, exactly as the original Python modules of
//! annex 2 sent them (`send_json`):
//! - pushed to the trajectory's PULL socket: `[host_id, {patch}]`, `host_id` an integer (or a batch
//!   of such pairs, `[[host_id, {patch}], ...]`, an addition of this implementation: see [`decode_frames`]);
//! - published on the trajectory's PUB socket: `{"<host_id>": {full state}, ..., "trajectory": "<name>"}`.
//!
//! The per-AGV state is the dictionary of code source 2-1, typed here as [`AgvState`]. Fields this crate
//! does not know are kept verbatim in [`AgvState::extra`] so third-party modules can add their own.
//!
//! # Layout (each layer uses only the ones before it)
//! - [`values`]: host ids, [`Timestamp`], [`WireValue`] (JSON ↔ field types), [`PatchError`];
//! - [`state`]: [`AgvState`] and [`Patch`], generated from one field list;
//! - [`frames`]: pushed frames (single, room, batch) and the published [`Snapshot`];
//! - [`schema`]: the JSON Schema of all of it.
//!
//! - [`limits`]: size caps on unknown fields and strings, applied by [`state`] and [`room`];
//! - [`room`] sits beside [`state`]: the room shared by the site (wind, visitors, planner views);
//!   it uses [`values`], and [`frames`] uses it.

pub mod frames;
pub mod limits;
pub mod room;
pub mod schema;
pub mod state;
pub mod values;

pub use frames::*;
pub use schema::json_schema;
pub use state::*;
pub use values::*;

#[cfg(test)]
mod tests;
