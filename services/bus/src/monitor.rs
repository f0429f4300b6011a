//! Socket monitors: a small thread per socket that turns libzmq's socket events into `tracing` log
//! lines (a peer refused for garbage, a connection lost, a heartbeat time-out) and into the
//! `connected` / `disconnections` figures that modules and tests read.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::error::BusError;
use crate::refusals::RefusalLog;

/// Milliseconds since a process-wide origin (so an instant fits an atomic); never 0.
fn now_ms() -> u64 {
    static ORIGIN: OnceLock<Instant> = OnceLock::new();
    let origin = *ORIGIN.get_or_init(Instant::now);
    u64::try_from(origin.elapsed().as_millis())
        .unwrap_or(u64::MAX)
        .max(1)
}

static NEXT_MONITOR: AtomicU64 = AtomicU64::new(0);

/// Which role the monitored socket plays (names the log lines).
#[derive(Debug, Clone, Copy)]
pub(crate) enum Role {
    Pusher,
    Subscriber,
    Pull,
    Publish,
}

impl Role {
    pub(crate) fn name(self) -> &'static str {
        match self {
            Role::Pusher => "push",
            Role::Subscriber => "sub",
            Role::Pull => "pull",
            Role::Publish => "pub",
        }
    }
}

#[derive(Default)]
struct Figures {
    connected: AtomicU64,
    disconnections: AtomicU64,
    /// When the socket lost its last connection without libzmq scheduling a retry (ms from
    /// [`now_ms`]'s origin; 0 while connected or retrying). libzmq does not reconnect after a protocol
    /// error (an oversized message, a failed CURVE handshake): only a new socket hears again.
    abandoned_since: AtomicU64,
    stop: AtomicBool,
}

/// Owner's end of a monitor thread; dropping it stops the thread.
pub(crate) struct MonitorHandle {
    figures: Arc<Figures>,
    thread: Option<JoinHandle<()>>,
}

impl MonitorHandle {
    /// Whether at least one connection is established right now.
    pub(crate) fn connected(&self) -> bool {
        self.figures.connected.load(Ordering::Relaxed) > 0
    }

    /// How many established connections were lost so far.
    pub(crate) fn disconnections(&self) -> u64 {
        self.figures.disconnections.load(Ordering::Relaxed)
    }

    /// How long the socket has been without a connection and without a reconnection attempt
    /// scheduled by libzmq (`None` while connected or retrying).
    pub(crate) fn abandoned_for(&self) -> Option<Duration> {
        match self.figures.abandoned_since.load(Ordering::Relaxed) {
            0 => None,
            since => Some(Duration::from_millis(now_ms().saturating_sub(since))),
        }
    }
}

impl Drop for MonitorHandle {
    fn drop(&mut self) {
        self.figures.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// Starts monitoring `socket`; must be called before it binds or connects so no event is missed.
pub(crate) fn spawn_monitor(
    context: &zmq::Context,
    socket: &zmq::Socket,
    role: Role,
    url: &str,
) -> Result<MonitorHandle, BusError> {
    let address = format!(
        "inproc://transhumus-monitor-{}",
        NEXT_MONITOR.fetch_add(1, Ordering::Relaxed)
    );
    let events = zmq::SocketEvent::ALL.to_raw() as i32;
    socket
        .monitor(&address, events)
        .map_err(|source| BusError::Zmq {
            what: format!("monitor {} socket", role.name()),
            source,
        })?;
    let pair = context.socket(zmq::PAIR).map_err(|source| BusError::Zmq {
        what: "create monitor socket".into(),
        source,
    })?;
    pair.set_rcvtimeo(200).map_err(|source| BusError::Zmq {
        what: "set rcvtimeo on monitor".into(),
        source,
    })?;
    pair.set_linger(0).map_err(|source| BusError::Zmq {
        what: "set linger on monitor".into(),
        source,
    })?;
    pair.connect(&address).map_err(|source| BusError::Zmq {
        what: "connect monitor".into(),
        source,
    })?;
    let figures = Arc::new(Figures::default());
    let thread_figures = figures.clone();
    let url = url.to_owned();
    let thread = std::thread::Builder::new()
        .name(format!("zmq-monitor-{}", role.name()))
        .spawn(move || watch(pair, role, &url, &thread_figures))
        .map_err(|_| BusError::Zmq {
            what: "spawn monitor thread".into(),
            source: zmq::Error::ENOMEM,
        })?;
    Ok(MonitorHandle {
        figures,
        thread: Some(thread),
    })
}

fn watch(pair: zmq::Socket, role: Role, url: &str, figures: &Figures) {
    let socket = role.name();
    // Handshake failures come from whoever dials a bound socket: rate-limited, they cannot flood the log.
    let mut refusals = RefusalLog::default();
    while !figures.stop.load(Ordering::Relaxed) {
        let frame = match pair.recv_bytes(0) {
            Ok(frame) => frame,
            Err(zmq::Error::EAGAIN) => {
                refusals.flush();
                continue;
            }
            Err(_) => return,
        };
        // The second frame names the endpoint; we already know it.
        let _ = pair.recv_bytes(zmq::DONTWAIT);
        if frame.len() < 6 {
            continue;
        }
        let event = zmq::SocketEvent::from_raw(u16::from_ne_bytes([frame[0], frame[1]]));
        let value = u32::from_ne_bytes([frame[2], frame[3], frame[4], frame[5]]);
        use zmq::SocketEvent as E;
        match event {
            E::HANDSHAKE_SUCCEEDED => {
                figures.abandoned_since.store(0, Ordering::Relaxed);
                figures.connected.fetch_add(1, Ordering::Relaxed);
                tracing::debug!(socket, url, "peer connected");
            }
            E::DISCONNECTED => {
                // Only connections that completed the handshake were counted as connected.
                let was =
                    figures
                        .connected
                        .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |n| n.checked_sub(1));
                if was.is_ok() {
                    figures.disconnections.fetch_add(1, Ordering::Relaxed);
                }
                if figures.connected.load(Ordering::Relaxed) == 0 {
                    // Cleared again if libzmq schedules a reconnection (CONNECT_RETRIED).
                    figures.abandoned_since.store(now_ms(), Ordering::Relaxed);
                }
                tracing::info!(
                    socket,
                    url,
                    "peer disconnected (closed, timed out or sent an oversized message)"
                );
            }
            E::CONNECT_RETRIED | E::CONNECT_DELAYED | E::CONNECTED => {
                figures.abandoned_since.store(0, Ordering::Relaxed);
            }
            E::HANDSHAKE_FAILED_PROTOCOL | E::HANDSHAKE_FAILED_NO_DETAIL => {
                figures.abandoned_since.store(now_ms(), Ordering::Relaxed);
                refusals.refuse(
                    &format!("{socket} handshake on {url}"),
                    format_args!("dropped a connection that does not speak ZMTP or the bus's security (garbage, HTTP, plaintext against CURVE, a malformed greeting; code {value})"),
                );
            }
            E::HANDSHAKE_FAILED_AUTH => {
                figures.abandoned_since.store(now_ms(), Ordering::Relaxed);
                refusals.refuse(
                    &format!("{socket} authentication on {url}"),
                    format_args!("dropped a connection that failed authentication (unknown or wrong key; ZAP status {value})"),
                );
            }
            E::ACCEPTED => tracing::debug!(socket, url, "accepted a TCP connection"),
            E::BIND_FAILED => tracing::error!(socket, url, errno = value, "bind failed"),
            E::MONITOR_STOPPED => return,
            _ => {}
        }
    }
}
