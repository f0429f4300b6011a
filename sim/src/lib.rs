//! transhumus-sim: stands in for the AGVs and the localisation system (thesis figure D-6 minus those
//! two blocks, D.5.2), so the rest of the mesh runs unchanged against simulated platforms. On an
//! *offroad* site (thesis chapter B) it also stands in for the pianos' motors and accelerometers and
//! for the ceiling cameras that track the visitors.
//!
//! It is not a trajectory generator (it only executes the targets `trajectory` publishes) and it does not
//! model wheel slip, ground ruts or localisation latency.
//!
//! # Layout
//! - [`platform`]: the pure model of one platform: the AGV software's orders
//!   ([`transhumus_proto::turret::orders`]), turrets slewing at a bounded rate, wheels accelerating at a
//!   bounded rate, and the pose integrated from the least-squares rigid twist of the three wheels.
//! - [`simulator`]: every platform of a site keyed by host, the seeded pose noise, and the [`Reading`]s
//!   turned into bus patches.
//! - [`watchdog`]: the AGV-side order timeout, with the wall-clock time passed in.
//! - [`service`]: the only part that touches the bus and the clock: the loop the `sim` binary runs.
//! - [`pianos`]: the *offroad* pianos ([`PianoWorld`]): differential drive (eq. B-1, exact arcs),
//!   solid walls and neighbours, the staircase as a hole, contacts counted as `shocks`, and the
//!   planner-gone watchdog on `orders_at`.
//! - [`visitors`]: deterministic walkers standing in for the ceiling cameras ([`VisitorWalk`]).
//! - [`cli`]: the binary's flags and how they become a [`Simulator`] and a [`service::Config`].
//!
//! All but `service` and `cli` are free of I/O, so a batch simulator can drive them in virtual time.

pub mod cli;
pub mod pianos;
pub mod platform;
pub mod service;
pub mod simulator;
pub mod visitors;
pub mod watchdog;

pub use pianos::{PianoEvent, PianoOrders, PianoReading, PianoStatus, PianoWorld, ORDERS_TIMEOUT};
pub use platform::{AgvCommand, AgvStatus, Platform, MAX_SUBSTEP};
pub use simulator::{PoseNoise, Reading, SimError, Simulator, TimeScale};
pub use visitors::VisitorWalk;
pub use watchdog::{Watchdog, ORDER_TIMEOUT};
