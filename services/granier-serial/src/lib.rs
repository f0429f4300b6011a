//! transhumus-granier-serial: the Granier sap-flow probes' logger, read on its serial line.
//!
//! The logger sends one line per sample, `dd-mm-yy HH:MM:SS v1 v2 v3`, at 38400 baud on
//! `/dev/ttyUSB<N>`, with stray NUL and EOT bytes. Every valid line is appended to the day's log in the
//! replay format of `transhumus-granier` (`dd-mm-yy;HH:MM:SS;v1;v2;v3`), so the day can be replayed;
//! values inside the probe range are pushed as `granier`. It is not the normaliser and not the replay.
//!
//! # Layout
//! The line splitter and the serial-line parser are `transhumus-granier-protocol`'s (module `serial`).
//!
//! - [`service`]: the adapter that owns the port (`serialport`), reopens it after an unplug, writes
//!   the log and hands samples to a push callback.
//! - [`cli`]: the binary's flags.

pub mod cli;
pub mod service;
