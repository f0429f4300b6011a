//! transhumus-uwb: the Ubisense UWB localisation driver, with the fusion the thesis asked for.
//!
//! The Ubisense module connects to our TCP server and streams UTF-16LE tag records. Each tree carries
//! several tags on its rigid platform: their positions give the platform pose by least squares, an EKF
//! fuses that pose with the wheel odometry (`vm`, `tm` on the bus), refuses fixes that imply impossible
//! motion, and rides out short outages on odometry alone (thesis D.5.3, figure D-13, F.1.2: the
//! geolocation got lost on site and fusion with other sensors was the fix). It pushes the pose, a
//! quality in [0, 1] and a "localisation lost" flag.
//!
//! It is not a trajectory generator and does not talk to the AGVs.
//!
//! The feed's records and the tag layout file are `transhumus-ubisense-protocol`'s.
//!
//! # Layout
//! - [`fit`]: the rigid-body least-squares pose from a tree's tags.
//! - [`ekf`]: the filter over (x, y, a) with its Mahalanobis gate.
//! - [`tracker`]: one tree: records and odometry in, estimate and quality out, `now` passed in.
//! - [`localisation`]: every tree, the odometry taken from published states, the pushed patches.
//! - [`admission`]: who may feed uwb (`--allow-from`, no takeover of a live feed) and when a
//!   connection ends (silent, or only garbage); instants passed in.
//! - [`service`]: the only part with sockets and a clock: the TCP server and the bus loop.
//! - [`cli`]: the binary's flags.

pub mod admission;
pub mod cli;
pub mod ekf;
pub mod fit;
pub mod localisation;
pub mod service;
pub mod tracker;

pub use localisation::{Localisation, Output};
pub use tracker::{Estimate, Tracker};
