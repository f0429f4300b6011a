//! `trajectory`: the central process of the mesh (annex 2, figure D-6).
//!
//! It binds a PULL socket (patches in) and a PUB socket (state out). Each period it drains the PULL
//! socket, runs `inside → process_speed → smooth_speed → process_turrets` for every AGV and publishes the
//! whole state. It is not a device driver and does not move anything itself: the simulator or the AGV
//! driver turns its turret targets into motion.
//!
//! # Layout
//! - [`decide`]: one tick's decision for one tree, pure: algorithm D-3's goals and waits and the
//!   safety rules around them, over the [`decide::Goal`] enum.
//! - [`goal`]: the zone grid, the sap-flow and visit maps, goal selection of algorithm D-3.
//! - [`guard`]: the motion guard, braking a tree whose motion would carry it into a clearance.
//! - [`motion`]: eqs. D-2 and D-3, speed smoothing of D.4.3.
//! - [`trajectory`]: the pure core [`Trajectory`]: patches in, `tick(dt)`, snapshot out, save/restore.
//! - [`persist`]: the atomic state file.
//! - [`audit`]: the audit socket (every pulled frame, merged or refused, with its sender).
//! - [`service`]: the loop on real sockets and the wall clock.
//! - [`start`]: from the flags to a running loop (keys, bind policy, state file, sockets).
//! - [`cli`]: the binary's flags.

pub mod audit;
pub mod cli;
pub mod decide;
pub mod goal;
pub mod guard;
pub mod motion;
pub mod persist;
pub mod service;
pub mod start;
pub mod trajectory;

pub use trajectory::{Accepted, Rejection, SavedState, Strategy, Trajectory};
