//! `granier`: pushes Granier probe readings (random walk or logger replay) to the trajectory.

use std::process::ExitCode;
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::Context;
use clap::Parser;
use tracing::{debug, error, info, warn};
use transhumus_bus::{exit, main_with, Shutdown};
use transhumus_granier::cli::{Cli, Source};
use transhumus_granier::run::{prepare_replay, run_random, run_replay, RANDOM_PERIOD};
use transhumus_granier::schedule::scaled;
use transhumus_granier::RandomWalk;
use transhumus_granier_protocol::ProbeRange;
use transhumus_proto::Patch;

fn main() -> ExitCode {
    let cli = Cli::parse();
    main_with(cli.common().bus.log_format, || run(&cli))
}

fn run(cli: &Cli) -> anyhow::Result<u8> {
    let shutdown = Shutdown::install().context("install signal handlers")?;
    let (common, (min, max)) = (cli.common(), cli.bounds());
    let range = match ProbeRange::new(min, max) {
        Ok(range) => range,
        Err(e) => return Ok(fail(exit::CONFIG, &format!("--min/--max: {e}"))),
    };
    // Read the log before touching the bus, so an unusable file fails at once.
    let plan = match &cli.source {
        Source::Replay(a) => match prepare_replay(&a.log, &range, a.start_offset, a.looping) {
            Ok(replay) => Plan::Replay(replay, a.first_now),
            Err(e) => return Ok(fail(exit::DATA, &e.to_string())),
        },
        Source::Random(a) => Plan::Random(a.seed.unwrap_or_else(clock_seed)),
    };
    let Some(bus) = common.bus.connect(&shutdown) else {
        return Ok(exit::OK);
    };
    let pusher = bus.pusher().context("open the push socket")?;
    let host = common.host;
    let push = |values: [f64; 3]| match pusher.send(host, &Patch::new().granier(values)) {
        Ok(()) => debug!(host, ?values, "pushed granier"),
        Err(e) => warn!(host, "granier not pushed: {e}"),
    };
    let outcome = match plan {
        Plan::Replay(replay, first_now) => {
            run_replay(replay, common.speed, first_now, &shutdown, push)
        }
        Plan::Random(seed) => {
            info!(host, seed, min, max, "random walk");
            let period = scaled(RANDOM_PERIOD, common.speed);
            run_random(RandomWalk::new(range, seed), period, &shutdown, push)
        }
    };
    info!(
        host,
        pushed = outcome.pushed,
        stopped = outcome.stopped,
        "granier done"
    );
    // Dropping the pusher and then the bus lets the linger deliver what is still queued.
    drop(pusher);
    drop(bus);
    Ok(exit::OK)
}

/// What the chosen source will play.
enum Plan {
    /// A seeded random walk.
    Random(u64),
    /// A prepared log replay, and whether its first sample goes at once.
    Replay(transhumus_granier::Replay, bool),
}

fn fail(code: u8, message: &str) -> u8 {
    error!("{message}");
    code
}

/// A seed for runs without `--seed` (logged, so the walk can be replayed).
fn clock_seed() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}
