//! transhumus-weather-station-emulator: the offroad weather station on a pseudo-terminal, so
//! `wind serial` reads a real tty without the hardware.
//!
//! It writes the microcontroller's lines `W <speed_m_s> <direction_deg>\r\n` from the seeded gusty
//! wind of `transhumus-offroad` (`GustyWind`, sampled in real time at `--rate` Hz), and malformed
//! lines on request. It is not a model of the anemometer: the wind is the generator's.
//!
//! # Layout
//! - [`lines`]: the pure line and garbage making.
//! - the pseudo-terminal is [`transhumus_pty`] (shared with the other device emulators).

pub mod lines;

pub use lines::{bytes_for, garbage_line, GARBAGE_KINDS};
pub use transhumus_pty::{Pty, PtyError, WhenFull};
