//! transhumus-offroad: the planner of *offroad* (thesis chapter B) — three grand pianos, made
//! differential-drive robots of class (2, 0), rolling up the slopes of a potential field made by
//! the wind, the walls, the forbidden staircase, the other pianos and sometimes a visitor.
//!
//! This crate is a pure library plus a virtual-time simulator binary (`offroad`); the bus
//! service `offroad-service` (crate `transhumus-offroad-service`) drives the pianos with it. Nothing here reads the clock, owns a socket or lets a random generator
//! decide behaviour: the same wind record gives the same motion.
//!
//! # Layout
//! - [`field`]: potentials and eq. B-2, the slope command eq. B-3;
//! - the site's `[offroad]` table, the pose, eq. B-1 and the piano's outline are shared with the
//!   simulator and the dashboard: `transhumus_proto::site::offroad`, `::geometry::Pose`,
//!   `::diff_drive`, `::footprint`;
//! - [`planner`]: the behaviour rules and the safety layer, one order per piano per step;
//! - [`sim`]: virtual-time simulation (kinematics, contacts, shocks), summary and SVG.

pub mod field;
pub mod planner;
pub mod sim;
