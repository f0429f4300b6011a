//! transhumus-weather-station-emulator: the offroad weather station on a pseudo-terminal, so
//! `wind serial` reads a real tty without the hardware.
//!
//! It writes the microcontroller's lines `W <speed_m_s> <direction_deg>\r\n` from the seeded gusty
//! wind of `transhumus-offroad` (`GustyWind`, sampled in real time at `--rate` Hz), and malformed
//! lines on request. It is not a model of the anemometer: the wind is the generator's.
//!
//! # Layout
//! - [`lines`]: the pure line and garbage making.
//! - [`pty`]: the pseudo-terminal (openpty, raw mode, non-blocking master, stable link).

pub mod lines;
pub mod pty;

pub use lines::{bytes_for, garbage_line, station_line, GARBAGE_KINDS};
pub use pty::{Pty, PtyError};
