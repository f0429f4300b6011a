//! transhumus-ws-bridge: the operator dashboard's server (thesis D.5.1, code source 2-16 rewritten).
//!
//! It serves the page of `web/` (compiled in), subscribes to the trajectory's PUB socket and pushes
//! operator commands to its PULL socket. Each page gets the site geometry and constants once, then the
//! recent history, then the state of every AGV at the configured rate; what a page sends is a command,
//! checked by a pure function before anything is pushed. The alerts are computed here, by the shared
//! rules of `transhumus-alerts`, and sent to every page with the state; acknowledgements are shared by
//! every page and kept in a small file (`--alerts-state`). It is not a trajectory strategy: the stop
//! flags that must survive it live in the trajectory's state. With `--replay FILE.mcap` it serves a
//! recording instead of the bus, with a timeline, and refuses every command.
//!
//! # Layout
//! - [`command`]: the browser's commands, parsed and checked (operator fields, zones, token).
//! - [`history`]: the bounded, decimated recent traces and probe values per AGV.
//! - [`offroad`]: the `[offroad]` table of a piano site as the page draws it.
//! - [`bridge`]: the shared state (newest snapshot, history, held stops) and the messages to pages.
//! - [`server`]: the axum router (static files, `/ws`, `/api/*`, `/healthz`), the per-period state
//!   broadcaster and the page sessions (origin check, ping/pong, send timeout).
//! - [`listen`]: the accept loop (connection caps, header-read timeout, one request per connection).
//! - [`guard`]: the pure bookkeeping behind those defences (caps, token back-off, origin check).
//! - [`busio`]: the blocking subscriber and pusher threads (with the fail-safe stop re-push).
//! - [`alertstore`]: the shared alert board on disk (`--alerts-state`), written atomically.
//! - [`replay`]: replay mode (`--replay FILE.mcap`): the timeline, the playhead, the player thread.
//! - [`cli`]: the binary's flags.

pub mod alertstore;
pub mod bridge;
pub mod busio;
pub mod cli;
pub mod command;
pub mod guard;
pub mod history;
pub mod listen;
pub mod offroad;
pub mod replay;
pub mod server;

pub use bridge::{Bridge, BridgeConfig};
pub use command::{parse_command, Command, Refusal, Token};
pub use server::{router, Assets, Server, ServerOptions};
