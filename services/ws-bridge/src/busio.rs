//! The two blocking bus loops, each in its own thread (ZeroMQ sockets are blocking and not `Sync`).
//!
//! - [`run_subscriber`] reads the trajectory's published states into the [`Bridge`].
//! - [`run_pusher`] pushes the accepted commands, and every hold period pushes `stop=true` again for each
//!   held stop: a trajectory restarted without its state file gets the stop back within one period.

use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::Arc;
use std::time::{Duration, Instant};

use tracing::{debug, warn};
use transhumus_bus::{Pusher, Shutdown, Subscriber};
use transhumus_proto::wire::{HostId, Patch};

use crate::bridge::{wall_seconds, Bridge};

/// Longest wait on a socket before the shutdown flag is looked at again.
const POLL: Duration = Duration::from_millis(100);

/// Feeds every published state into `bridge` until shutdown.
pub fn run_subscriber(subscriber: Subscriber, bridge: Arc<Bridge>, shutdown: Shutdown) {
    while !shutdown.requested() {
        bridge.set_bus_connected(subscriber.connected());
        match subscriber.recv(POLL) {
            Ok(Some(snapshot)) => bridge.observe(snapshot, Instant::now(), wall_seconds()),
            Ok(None) => {}
            Err(e) => {
                if !shutdown.requested() {
                    warn!("unreadable state from the trajectory: {e}");
                }
            }
        }
    }
}

/// Pushes queued patches, and the held stops every `bridge.config().hold_period`, until shutdown.
pub fn run_pusher(
    pusher: Pusher,
    outbox: Receiver<(HostId, Patch)>,
    bridge: Arc<Bridge>,
    shutdown: Shutdown,
) {
    let period = bridge.config().hold_period;
    let mut next_hold = Instant::now() + period;
    while !shutdown.requested() {
        let wait = next_hold
            .saturating_duration_since(Instant::now())
            .min(POLL);
        match outbox.recv_timeout(wait) {
            Ok((host, patch)) => {
                if let Err(e) = pusher.send(host, &patch) {
                    warn!(host, "command not pushed: {e}");
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if Instant::now() >= next_hold {
            next_hold = Instant::now() + period;
            for host in bridge.held() {
                debug!(host, "holding stop");
                if let Err(e) = pusher.send(host, &Patch::new().stop(true)) {
                    warn!(host, "held stop not pushed: {e}");
                }
            }
        }
    }
}
