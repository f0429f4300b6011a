//! `normaliser`: pushes gmi, gma and gm for every AGV from the granier values it reads on the bus.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use tracing::{debug, info, warn};
use transhumus_bus::{config_error, exit, main_with, RefusalLog, Shutdown};
use transhumus_normaliser::cli::Cli;
use transhumus_normaliser::Tracker;
use transhumus_proto::site::Site;

/// Longest wait for a state before the periodic push is reconsidered.
const POLL: Duration = Duration::from_millis(100);

fn main() -> ExitCode {
    let cli = Cli::parse();
    main_with(cli.bus.log_format, || run(&cli))
}

fn run(cli: &Cli) -> anyhow::Result<u8> {
    let shutdown = Shutdown::install().context("install signal handlers")?;
    let hosts = Site::hosts_or(&cli.hosts, &cli.site).map_err(config_error)?;
    let Some(bus) = cli.bus.connect(&shutdown) else {
        return Ok(exit::OK);
    };
    let (pusher, subscriber) = (bus.pusher()?, bus.subscriber()?);
    info!(?hosts, min_range = cli.min_range, period = ?cli.period, "normalising");
    let mut tracker = Tracker::new(&hosts, cli.min_range, cli.period);
    // Unreadable states: one line per minute with the count, not one per frame.
    let mut refusals = RefusalLog::default();
    while !shutdown.requested() {
        let mut out = match subscriber.recv(POLL.min(cli.period)) {
            Ok(Some(snapshot)) => tracker.observe(&snapshot),
            Ok(None) => Vec::new(),
            Err(e) => {
                // A stop signal interrupts the poll (EINTR): not worth a warning.
                if !shutdown.requested() {
                    refusals.refuse("unreadable state from the trajectory", e);
                }
                Vec::new()
            }
        };
        refusals.flush();
        for (host, values) in &out {
            debug!(host, gm = ?values.gm, "new reading");
        }
        out.extend(tracker.periodic(Instant::now()));
        for (host, values) in out {
            if let Err(e) = pusher.send(host, &values.patch()) {
                warn!(host, "gm not pushed: {e}");
            }
        }
    }
    info!("stopping");
    drop((pusher, subscriber));
    drop(bus);
    Ok(exit::OK)
}
