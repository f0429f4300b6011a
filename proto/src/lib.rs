//! The transhumus wire contract, site configuration and shared math.
//!
//! This crate is what every module of the mesh agrees on. It owns no socket, no thread and no clock:
//! it only says what the JSON on the bus means, what a site looks like, and how the platforms move.
//!
//! # Layout
//! - [`wire`]: host ids, timestamps, the per-AGV state dictionary of annex 2 (code source 2-1), patch
//!   validation, the pushed `[host, {patch}]` and published `{"<host>": state, "trajectory": name}` frames.
//! - [`room`] (part of [`wire`], re-exported): the state shared by a whole site (wind, visitors, planner views), pushed as
//!   `["room", {patch}]` and published under `"room"`.
//! - [`limits`] (part of [`wire`], re-exported): caps on unknown fields (per host, the room, strings) that keep the published frame
//!   well under every subscriber's maximum message size.
//! - [`refusals`]: counting refused input so a flood costs one log line per reason per interval.
//! - [`site`]: the typed site file (zones, AGVs, obstacles, translation-only regions, and in
//!   [`site::offroad`] the *offroad* room, pianos, outline and tuning) and the shipped sites.
//! - [`audit`]: the trajectory's audit of inputs (each pushed frame merged or refused, with its sender).
//! - [`auth`]: roles of the bus's clients (operator, module, viewer), the operator fields, the client
//!   allowlist and the field-level authorisation the trajectory applies.
//! - [`geometry`]: the one [`geometry::Pose`] of every platform, polygons (winding-number inside
//!   test), segment distances.
//! - [`footprint`]: a platform's outline placed at a pose, and clearances between outlines, rooms
//!   and areas (the grand piano's outline is the default).
//! - [`diff_drive`]: eq. B-1 of the differential-drive pianos and exact arc integration.
//! - [`kinematics`]: eq. D-1 (turret targets from (v, θ, ω)), speed scaling, the rigid-body twist that the
//!   three turrets actually produce.
//! - [`views`]: planner views and plan answers, published when they change and every 5 s rather than
//!   in every frame; the subscriber's cache that keeps the last one.
//! - [`turret`]: what the AGV software does with the targets (slew limit, wheel reversal, stop, back, boost).

pub mod audit;
pub mod auth;
pub mod diff_drive;
pub mod footprint;
pub mod geometry;
pub mod kinematics;
pub use wire::limits;
pub mod refusals;
pub use wire::room;
pub mod site;
pub mod turret;
pub mod views;
pub mod wire;

pub use wire::{AgvState, GoalState, HostId, Patch, PatchError, Snapshot, Timestamp};

/// Test support: checks that `proto/schema/<file>` holds `schema` as generated (rewriting it first
/// when `TRANSHUMUS_WRITE_SCHEMA` is set), so the shipped schema files cannot drift from the types.
#[cfg(test)]
pub(crate) fn assert_schema_file_current(file: &str, schema: &serde_json::Value) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("schema")
        .join(file);
    let generated = serde_json::to_string_pretty(schema).expect("schema") + "\n";
    if std::env::var_os("TRANSHUMUS_WRITE_SCHEMA").is_some() {
        std::fs::write(&path, &generated).expect("write schema");
    }
    let on_disk = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        on_disk == generated,
        "proto/schema/{file} is stale: run TRANSHUMUS_WRITE_SCHEMA=1 cargo test -p transhumus-proto"
    );
}
