//! transhumus-sim-batch: exhibition-scale simulation (issue 6, thesis D.5.2).
//!
//! Runs the live mesh's pure cores — the trajectory ([`transhumus_trajectory::Trajectory`]), the
//! simulated platforms ([`transhumus_sim::Simulator`]), the normaliser
//! ([`transhumus_normaliser::Tracker`]) and the Granier sources ([`transhumus_granier`]) — together in one
//! process, in lockstep virtual time: no socket, no sleep, no wall clock. The same patches flow between
//! them as on the bus, so what is simulated is the code that drives the trees, not a copy of it. A whole
//! Venice season takes minutes and the same inputs give byte-identical outputs.
//!
//! It is not a replacement for the live `sim` (which stands in for the AGVs on a real bus) and it models
//! nothing the cores do not: no wheel slip, no localisation latency, no visitors.
//!
//! # Layout
//! - [`calendar`]: opening days and hours (Venice 2015 by default).
//! - [`sapflow`]: logged days (chained, looped) or seeded random walks, per tree.
//! - [`overrides`]: the site parameters an artist may change (`--speed-limit`, ...).
//! - [`exhibition`]: the lockstep loop ([`Exhibition`]) and its [`RunConfig`].
//! - [`metrics`]: per-step accumulators (distance, speed, slew, exits, cusps, waits, coverage).
//! - [`trace`]: bounded polylines of trunks and wheels.
//! - [`state_trace`]: `run --trace`, one published state per simulated second as JSON lines.
//! - [`summary`]: the [`Summary`] (JSON and table), the invariants, `compare`'s side-by-side table.
//! - [`sweep`]: `sweep`'s parameter sets, run over the cores, as a table and a chart.
//! - [`plot`]: shapes drawn to SVG (our own writer) and PNG (`image`).
//! - [`figures`]: the paths (D-10), wheel marks (D-12), coverage and sap-flow maps.
//! - [`output`]: writes the output folder (the only file-system code).
//! - [`cli`]: the flags of `sim-batch` and how they become a run.

pub mod calendar;
pub mod cli;
pub mod exhibition;
pub mod figures;
pub mod metrics;
pub mod output;
pub mod overrides;
pub mod plot;
pub mod sapflow;
pub mod state_trace;
pub mod summary;
pub mod sweep;
pub mod trace;

pub use calendar::Calendar;
pub use exhibition::{BatchError, Exhibition, RunConfig};
pub use overrides::Overrides;
pub use sapflow::SapflowSource;
pub use summary::Summary;
