//! The black box of the mesh: `record` writes what the bus said to MCAP files, `replay` plays them back.
//!
//! `record` subscribes to the trajectory's state socket (1338) and its audit socket (1339) and writes two
//! MCAP channels: `state`, every published frame with its bytes unchanged, and `patches`, every pushed
//! frame the trajectory merged or refused, with its sender (`transhumus_proto::audit`). Messages are JSON
//! with the JSON Schema of `proto/schema` attached, so Foxglove, Lichtblick or the `mcap` CLI and
//! Python package read them without anything of ours. `replay` republishes the `state` channel on a PUB
//! socket of its own, with the recorded pacing: it never pushes, so a replay cannot move a tree. In
//! black-box mode (`--ring`) `record` keeps the last minutes in memory and writes an incident file
//! when an alert fires.
//!
//! It is not a state store (the trajectory's state file is) and it does not decide anything.
//!
//! # Layout
//! - [`file`](mod@file): one MCAP file ([`file::Recording`]): channels, schemas, compressed chunks closed on
//!   demand, and [`file::recover`] for a file cut short by a crash.
//! - [`recorder`]: the recording policy: which file is open, when chunks are closed (at least every
//!   second) and when files rotate (`--split-every`, `--max-bytes`). Time is passed in.
//! - [`replay`]: reading the `state` channel back and when each frame is due at a given rate.
//! - [`ring`]: the black-box mode: the last minutes in memory and the alerts that dump them.
//! - [`listen`]: the receiving thread of `record` and `metrics` (one per socket).
//! - [`metrics`]: the mesh's health in the Prometheus text format (the `metrics` binary).
//! - [`duration`]: `15m`, `1h`, `90s` on the command line.

pub mod duration;
pub mod file;
pub mod listen;
pub mod metrics;
pub mod recorder;
pub mod replay;
pub mod ring;
