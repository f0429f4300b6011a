//! The receiving side of `record` and `metrics`: one thread per socket (the state's or the audit's),
//! on a subscriber that keeps every message, handing each message's bytes to the caller.

use std::thread::JoinHandle;
use std::time::Duration;

use anyhow::Context;
use transhumus_bus::{Bus, Shutdown};

/// Subscribes to `port` of `bus` in a new thread and calls `on_message` with each message until
/// `shutdown` or until it returns `false`. A failed receive is logged and the thread goes on.
pub fn spawn_receiver(
    bus: Bus,
    port: u16,
    shutdown: Shutdown,
    mut on_message: impl FnMut(Vec<u8>) -> bool + Send + 'static,
) -> JoinHandle<anyhow::Result<()>> {
    std::thread::spawn(move || {
        let subscriber = bus
            .recording_subscriber(port)
            .with_context(|| format!("subscribe to port {port}"))?;
        while !shutdown.requested() {
            match subscriber.recv_raw(Duration::from_millis(200)) {
                Ok(Some(bytes)) => {
                    if !on_message(bytes) {
                        break;
                    }
                }
                Ok(None) => {}
                Err(e) => tracing::warn!(port, "receive failed: {e}"),
            }
        }
        Ok(())
    })
}
