//! transhumus-granier-protocol: what a Granier sap-flow logger writes, sans IO.
//!
//! Two forms of one line: the logger's files (`dd-mm-yy;HH:MM:SS;v1;v2;v3`, replayed by `granier`,
//! read by `sim-batch`) and its serial link (`dd-mm-yy HH:MM:SS v1 v2 v3` with NUL and EOT bytes,
//! read by `granier-serial`, written by `granier-emulator`). Both parsers are pure, total and bounded.
//!
//! # Layout
//! - [`logger`]: the logger line, its [`Sample`] and the accepted [`ProbeRange`].
//! - [`serial`]: the serial link's line splitter and line parser.

pub mod logger;
pub mod serial;

pub use logger::{parse_line, LineError, ProbeRange, RangeError, Sample, LOGGER_TIME_FORMAT};
pub use serial::{
    parse_serial_line, serial_line, LineSplitter, Piece, SerialError, SerialSample, MAX_LINE,
};
