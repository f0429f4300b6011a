//! transhumus-tools: two small operator binaries over the bus.
//!
//! - `tap` prints the state the trajectory publishes, filtered by host and field, as a compact table
//!   or as JSON lines; `tap --stats` prints bus statistics each second instead.
//! - `send` pushes one patch written on the command line (`stop=true destination=[12,9]`), after
//!   checking it against the types of the AGV state so a typo never reaches the mesh.
//!
//! They are not a dashboard and hold no state of their own.
//!
//! # Layout
//! - [`view`]: the pure selection and rendering of a published state (`tap`).
//! - [`stats`]: the pure bus statistics of `tap --stats` (rates, sizes, senders, refusals, latency).
//! - [`patch`]: the pure parsing and checking of command-line assignments (`send`).
//! - [`cli`]: the flags of both binaries.

pub mod cli;
pub mod patch;
pub mod stats;
pub mod view;
