//! transhumus-agv-driver: drives one real AGV from the bus, over the AGV controller's TCP ASCII
//! protocol (thesis D.3: "the AGV software expects ASCII commands on a TCP socket").
//!
//! It replaces, for one AGV, the AGV half of `sim`: it reads the trajectory's turret targets (`vt`, `tt`)
//! and the operator flags, forms the orders with the same AGV-side logic as the simulator
//! ([`transhumus_proto::turret::orders`]), and pushes what the controller measured. It does not localise
//! the AGV (that is `uwb`) and holds no trajectory logic.
//!
//! # Layout
//! - [`control`]: the pure driver core: which command each cycle, bus-silence handling, status and
//!   patch. `now` is passed in.
//! - [`link`]: the thin TCP adapter (reply framing by quiet gap, timeouts) and the reconnection backoff.
//! - [`service`]: the loop the binary runs: the only part that touches the bus and the clock.
//! - [`cli`]: the binary's flags.
//!
//! The protocol itself (commands to bytes, bytes to replies, error codes and their operator messages)
//! is the sans-IO codec `transhumus-agv-protocol`, shared with the controller emulator.

pub mod cli;
pub mod control;
pub mod link;
pub mod service;
