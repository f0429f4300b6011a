//! The `is-up` service loop: subscribes to the trajectory's state, runs the pure core on each
//! frame and pushes what it decides, until `shutdown`. The binary only parses its flags and calls
//! [`run`] through the bus crate's `main_with` (exit codes, logs).

use crate::cli::Cli;
use crate::Watch;
use std::time::{Duration, Instant};
use tracing::{info, warn};
use transhumus_bus::{config_error, exit, RefusalLog, Shutdown};
use transhumus_proto::site::Site;
use transhumus_proto::Patch;

/// Longest wait for a state before the watch is re-evaluated (bounds the latency of a false).
const POLL: Duration = Duration::from_millis(50);

/// Runs the service with `cli`'s configuration until `shutdown` is requested; the exit code.
pub fn run(cli: &Cli, shutdown: &Shutdown) -> anyhow::Result<u8> {
    let hosts = Site::hosts_or(&cli.hosts, &cli.site).map_err(config_error)?;
    let Some(bus) = cli.bus.connect(shutdown) else {
        return Ok(exit::OK);
    };
    let (pusher, subscriber) = (bus.pusher()?, bus.subscriber()?);
    info!(?hosts, timeout = ?cli.timeout, period = ?cli.period, "watching");
    let mut watch = Watch::new(&hosts, cli.timeout, cli.period);
    let mut previous = std::collections::BTreeMap::new();
    // Unreadable states: one line per minute with the count, not one per frame.
    let mut refusals = RefusalLog::default();
    while !shutdown.requested() {
        match subscriber.recv(POLL.min(cli.period)) {
            Ok(Some(snapshot)) => watch.observe(&snapshot, Instant::now()),
            Ok(None) => {}
            // A stop signal interrupts the poll (EINTR): not worth a warning.
            Err(_) if shutdown.requested() => {}
            Err(e) => refusals.refuse("unreadable state from the trajectory", e),
        }
        refusals.flush();
        for (host, up) in watch.due(Instant::now()) {
            if previous.insert(host, up) != Some(up) {
                info!(host, is_up = up, "is_up changed");
            }
            if let Err(e) = pusher.send(host, &Patch::new().is_up(up)) {
                warn!(host, "is_up not pushed: {e}");
            }
        }
    }
    info!("stopping");
    drop((pusher, subscriber));
    drop(bus);
    Ok(exit::OK)
}
