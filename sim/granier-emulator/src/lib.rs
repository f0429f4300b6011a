//! transhumus-granier-emulator: the Granier logger on a pseudo-terminal, so `granier-serial` reads a
//! real tty without the hardware.
//!
//! It plays a replay-format log (`dd-mm-yy;HH:MM:SS;v1;v2;v3`) as the logger's serial lines
//! (`dd-mm-yy HH:MM:SS v1 v2 v3`), with NUL/EOT bytes and garbage lines on request, and can unplug and
//! plug back its "device" (close the pty, open a new one and move the stable link to it). It is not a
//! probe model: the values are the log's.
//!
//! # Layout
//! - [`lines`]: the pure conversion and fault mixing.
//! - the pseudo-terminal is [`transhumus_pty`] (shared with the other device emulators).

pub mod lines;

pub use lines::{bytes_for, Faults};
pub use transhumus_pty::{Pty, PtyError, WhenFull};
