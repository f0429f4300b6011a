//! transhumus-agv-emulator: an AGV controller emulator speaking the controller's own TCP ASCII protocol,
//! so the real `agv-driver` can be tested without the hardware.
//!
//! It moves one platform with the simulator's kinematics ([`transhumus_sim::Platform`]), stops the
//! wheels when no order arrived for 1 s (its own watchdog), and injects faults on request: joystick,
//! kill switch, initialising, too many turns, refused arguments or speeds, dropped connection, slow or
//! garbled replies. It is not the simulator: it does not talk to the bus, except for the optional
//! `--pose-to-bus` test and bring-up aid that pushes its true pose as the localisation would.
//!
//! # Layout
//! - [`controller`]: the pure emulated controller: command in, reply bytes out, platform stepped in
//!   simulated time, faults and watchdog (`now` passed in).
//! - [`server`]: the sockets and threads (controller port, control channel, physics clock, pose pusher)
//!   and the control-channel commands.
//! - [`cli`]: the binary's flags.
//!
//! The protocol encoding is shared with the driver ([`transhumus_agv_protocol`]).

pub mod cli;
pub mod controller;
pub mod server;
