//! transhumus-granier: the Granier sap-flow probe input of the mesh.
//!
//! It pushes `granier: [v1, v2, v3]` for one AGV, from one of two sources: a bounded random walk (the
//! simulated probe of code source 2-13) or the replay of a logger file `dd-mm-yy;HH:MM:SS;v1;v2;v3`
//! paced by its recorded timestamps. It is not the normaliser (`gm` is computed elsewhere) and not the
//! serial reader of code source 2-12 (`granier-serial`). The line format itself is
//! `transhumus-granier-protocol`'s.
//!
//! # Layout
//! - [`schedule`]: the pure pacing ([`Pacer`]) and the duration / speed parsers of the flags.
//! - [`replay`]: a parsed log, the start offset and looping.
//! - [`random`]: the seeded random walk.
//! - [`run`]: the two loops that sleep and hand readings to a push callback.
//! - [`cli`]: the command-line flags of the `granier` binary.

pub mod cli;
pub mod random;
pub mod replay;
pub mod run;
pub mod schedule;

pub use random::RandomWalk;
pub use replay::{read_log, LogContents, Replay, ReplayError};
pub use schedule::{parse_duration, Pacer};
