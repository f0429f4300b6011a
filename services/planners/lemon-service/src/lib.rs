//! `lemon-service`: the LEMON coverage planner on the bus.
//!
//! A module (the dashboard, a script, `send`) pushes a plan request as a field of the cleaning robot's
//! state; the trajectory keeps unknown fields and publishes them, so this service sees the request on
//! the PUB socket, plans, and pushes the answer back into the same AGV's state as `plan`. The full plan
//! document goes to a file (it is too large to republish ten times a second); the bus carries its
//! status, metrics and a decimated path for display.
//!
//! # Layout
//! - [`request`]: the `plan_request` message, parsed and checked (pure).
//! - [`answer`]: turning a planner result into the `plan` message (pure).
//! - [`cli`]: the flags of the binary.
//! - [`service`]: the loop on the bus, one plan at a time in a worker thread.

pub mod answer;
pub mod cli;
pub mod maps;
pub mod request;
pub mod service;
