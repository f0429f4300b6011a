//! transhumus-ubisense-emulator: speaks the Ubisense module's protocol to `uwb`, so the real driver is
//! exercised without the hardware.
//!
//! Like the module, it connects to `uwb`'s TCP server and streams UTF-16LE records
//! (`<tag> <x> <y> <a> <day> <hour>` with decimal commas, separated by `C`) for several tags per tree,
//! with noise, outliers, dropouts, outages, glitches and garbage on request. It is not a localisation
//! system: the true poses come from the bus (what `sim` publishes) or from a scripted circle.
//!
//! # Layout
//! - [`scene`]: the pure, seeded generator of the bytes for a set of true poses, and the scripted path.
//! - [`cli`]: the binary's flags.
//! - [`service`]: the connection to `uwb` (reconnecting), the bus subscriber and the clock.

pub mod cli;
pub mod scene;
pub mod service;

pub use scene::{scripted_pose, Faults, Scene, SceneStats, Window};
