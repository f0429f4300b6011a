//! The transhumus bus: ZeroMQ sockets with the mesh's reliability properties, and the plumbing every
//! service binary shares.
//!
//! It is the only crate that touches ZeroMQ. It is not the wire format (that is `transhumus-proto`) and
//! holds no strategy or device logic.
//!
//! # Layout
//! - [`socket`]: [`Bus`] (context, options, endpoints) and the roles [`Pusher`], [`Subscriber`], [`Hub`].
//! - `error`: [`BusError`], shared by the sockets and their monitors (re-exported by [`socket`]).
//! - [`keys`]: CURVE key pairs and the key files `transhumus keygen` writes.
//! - `zap`: the trajectory's ZAP handler (which keys may connect, under which name).
//! - `monitor`: socket-event threads that log dropped peers and count connections.
//! - [`refusals`]: [`RefusalLog`], rate-limited warnings for refused input.
//! - [`service`]: [`CommonArgs`] (the `--main`/port flags every binary flattens), tracing set-up,
//!   [`Shutdown`] on SIGINT/SIGTERM, and the exit codes.
//!
//! The backend is libzmq through the `zmq` crate; see README.md for why, and for the six properties the
//! tests in `tests/` prove on real processes.

mod error;
pub mod keys;
mod monitor;
pub mod refusals;
pub mod service;
pub mod socket;
mod zap;

pub use keys::{KeyError, KeyPair, PublicKey};
pub use refusals::RefusalLog;
pub use service::{
    config_error, exit, exit_error, init_tracing, main_with, parse_positive, parse_seconds,
    CommonArgs, ExitError, LogFormat, Shutdown,
};
pub use service::{parse_listening, BoundPorts};
pub use socket::{
    Bus, BusError, BusOptions, Endpoints, Hub, Inbound, Publisher, Pusher, Security, Subscriber,
};
