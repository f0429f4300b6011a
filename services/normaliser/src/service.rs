//! The `normaliser` service loop: subscribes to the trajectory's state, runs the pure core on each
//! frame and pushes what it decides, until `shutdown`. The binary only parses its flags and calls
//! [`run`] through the bus crate's `main_with` (exit codes, logs).

use crate::cli::Cli;
use crate::Tracker;
use std::time::{Duration, Instant};
use tracing::{debug, info, warn};
use transhumus_bus::{config_error, exit, RefusalLog, Shutdown};
use transhumus_proto::site::Site;

/// Longest wait for a state before the periodic push is reconsidered.
const POLL: Duration = Duration::from_millis(100);

/// Runs the service with `cli`'s configuration until `shutdown` is requested; the exit code.
pub fn run(cli: &Cli, shutdown: &Shutdown) -> anyhow::Result<u8> {
    let hosts = Site::hosts_or(&cli.hosts, &cli.site).map_err(config_error)?;
    let Some(bus) = cli.bus.connect(shutdown) else {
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
