//! The `agv-driver` loop: the only part that owns sockets and reads the clock.
//!
//! Every period: read the newest published state meanwhile, (re)connect to the controller when due,
//! run one cycle (measure, order, read errors), push the patch.
//! Unreadable controller replies and published states are logged through a [`RefusalLog`] (one
//! line per kind per minute, with the count).

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use transhumus_bus::{Bus, BusError, RefusalLog, Shutdown};
use transhumus_proto::Timestamp;

use crate::control::{Config as ControlConfig, Controller};
use crate::link::{Backoff, Link, LinkError, Timing};
use transhumus_agv_protocol::{Command, Reply};

/// Longest wait on the subscriber before looking at the clock again.
const POLL: Duration = Duration::from_millis(20);

/// Minimum time between two warnings of the same kind.
const WARN_EVERY: Duration = Duration::from_secs(10);

/// How the service runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    /// The controller's address.
    pub agv: SocketAddr,
    /// The pure core's configuration (host, limits, period, bus-silence times).
    pub control: ControlConfig,
    /// Reply framing and timeout.
    pub timing: Timing,
    /// Longest wait for the TCP connection.
    pub connect_timeout: Duration,
    /// First reconnection delay.
    pub reconnect_min: Duration,
    /// Largest reconnection delay.
    pub reconnect_max: Duration,
}

/// Runs the driver until `shutdown`; sends `stop()` on the way out. Fails only when a bus socket
/// cannot be created.
pub fn run(config: &Config, bus: &Bus, shutdown: &Shutdown) -> Result<(), BusError> {
    let host = config.control.host;
    let span = tracing::info_span!("agv", host, address = %config.agv);
    let _entered = span.enter();
    let subscriber = bus.subscriber()?;
    let pusher = bus.pusher()?;
    let start = Instant::now();
    let mut controller = Controller::new(config.control, start);
    let mut link: Option<Link> = None;
    let mut backoff = Backoff::new(config.reconnect_min, config.reconnect_max);
    let mut retry_at = start;
    let mut next_tick = start;
    let mut warned_reach: Option<Instant> = None;
    let mut warned_push: Option<Instant> = None;
    let mut refusals = RefusalLog::default();
    let mut last_status = String::new();
    while !shutdown.requested() {
        let now = Instant::now();
        if now < next_tick {
            match subscriber.recv((next_tick - now).min(POLL)) {
                Ok(Some(snapshot)) => {
                    if let Some(state) = snapshot.agvs.get(&host) {
                        controller.receive(state, Instant::now());
                    }
                }
                Ok(None) => {}
                Err(_) if shutdown.requested() => {}
                Err(e) => refusals.refuse("published state", e),
            }
            refusals.flush();
            continue;
        }
        next_tick += config.control.period;
        if next_tick <= now {
            next_tick = now + config.control.period;
        }
        if link.is_none() && now >= retry_at {
            match Link::connect(config.agv, config.connect_timeout, config.timing) {
                Ok(l) => {
                    tracing::info!("connected to the AGV controller");
                    link = Some(l);
                    backoff.reset();
                    controller.link_up();
                }
                Err(e) => {
                    let delay = backoff.next_delay();
                    retry_at = Instant::now() + delay;
                    controller.link_lost(
                        format!("cannot reach the AGV controller at {}: {e}", config.agv),
                        retry_at,
                    );
                    warn_every(&mut warned_reach, || {
                        tracing::warn!("cannot reach the AGV controller: {e}; retrying")
                    });
                }
            }
        }
        if let Some(l) = link.as_mut() {
            if let Err(e) = cycle(l, &mut controller) {
                if e.needs_reconnect() {
                    tracing::warn!("lost the AGV controller: {e}");
                    link = None;
                    let delay = backoff.next_delay();
                    retry_at = Instant::now() + delay;
                    controller.link_lost(format!("{e}"), retry_at);
                } else {
                    refusals.refuse("AGV controller reply", &e);
                    controller.unreadable(e.to_string());
                }
            }
        }
        let now = Instant::now();
        let patch = controller.report(now, Timestamp::now_local());
        let status = controller.status(now).to_string();
        if status != last_status {
            tracing::info!(status, errors = controller.errors(), "status changed");
            last_status = status;
        }
        if let Err(e) = pusher.send(host, &patch) {
            warn_every(&mut warned_push, || tracing::warn!("patch not pushed: {e}"));
        }
    }
    if let Some(mut l) = link {
        match l.transact(&Command::Stop) {
            Ok(_) => tracing::info!("stopped the AGV on the way out"),
            Err(e) => tracing::warn!("could not stop the AGV on the way out: {e}"),
        }
    }
    Ok(())
}

/// One exchange of the original driver: measure, order, read the errors.
fn cycle(link: &mut Link, controller: &mut Controller) -> Result<(), LinkError> {
    controller.start_cycle();
    match link.transact(&Command::GetSpeedAndPosition)? {
        Reply::Measured(m) => controller.measured(m),
        Reply::Refused(e) => controller.refused(e),
        Reply::Ack(text) => controller.unreadable(format!(
            "getSpeedAndPosition() was acknowledged ({text:?}) instead of answered"
        )),
    }
    let command = controller.plan(Instant::now());
    if let Reply::Refused(e) = link.transact(&command)? {
        controller.refused(e);
    }
    if let Reply::Refused(e) = link.transact(&Command::GetErrors)? {
        controller.refused(e);
    }
    Ok(())
}

fn warn_every(last: &mut Option<Instant>, log: impl FnOnce()) {
    if last.is_none_or(|t| t.elapsed() >= WARN_EVERY) {
        log();
        *last = Some(Instant::now());
    }
}
