//! The `uwb` service: a TCP server the Ubisense module connects to, the bus, and the clock.
//!
//! Everything it decides with is in [`Localisation`]; this loop only moves bytes and time: it accepts
//! the module (a new connection replaces the old one, so a module that reconnects after a drop is
//! taken at once), drops a connection silent for [`Config::feed_timeout`], reads odometry from the
//! published states, and pushes one patch per tree every period.

use std::io::{ErrorKind, Read};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::time::{Duration, Instant};

use transhumus_bus::{Bus, BusError, Shutdown};

use crate::localisation::{Localisation, LOST_TEXT};
use crate::record::RecordParser;
use crate::tracker::FixOutcome;

/// Default TCP port the Ubisense module connects to.
pub const DEFAULT_PORT: u16 = 1336;

/// Longest wait on the subscriber before looking at the feed again.
const POLL: Duration = Duration::from_millis(10);

/// Minimum time between two warnings of the same kind.
const WARN_EVERY: Duration = Duration::from_secs(10);

/// How the service runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    /// Wall-clock time between two pushes.
    pub period: Duration,
    /// Site seconds per wall second (1 on site; the simulator's `--speed` in tests).
    pub speed: f64,
    /// A connected module that sends nothing for this long is dropped (half-open connection).
    pub feed_timeout: Duration,
}

/// The module's connection.
struct Feed {
    stream: TcpStream,
    peer: SocketAddr,
    parser: RecordParser,
    last_data: Instant,
}

/// Runs until `shutdown` is requested. Fails only when a bus socket cannot be created.
pub fn run(
    config: &Config,
    mut localisation: Localisation,
    listener: TcpListener,
    bus: &Bus,
    shutdown: &Shutdown,
) -> Result<(), BusError> {
    if let Err(e) = listener.set_nonblocking(true) {
        tracing::warn!("cannot make the listener non-blocking ({e}); accepting may stall");
    }
    let subscriber = bus.subscriber()?;
    let pusher = bus.pusher()?;
    let start = Instant::now();
    let clock = |at: Instant| at.duration_since(start).as_secs_f64() * config.speed;
    let mut feed: Option<Feed> = None;
    let mut buf = vec![0u8; 8192];
    let mut next_tick = start;
    let mut warned: Option<Instant> = None;
    while !shutdown.requested() {
        accept(&listener, &mut feed);
        if let Some(f) = feed.as_mut() {
            match read_feed(f, &mut buf, &mut localisation, clock(Instant::now())) {
                Ok(()) if f.last_data.elapsed() > config.feed_timeout => {
                    tracing::warn!(peer = %f.peer, "Ubisense feed silent for {:?}; dropping the connection", config.feed_timeout);
                    feed = None;
                }
                Ok(()) => {}
                Err(reason) => {
                    tracing::warn!(peer = %f.peer, "Ubisense feed dropped ({reason}); waiting for the module to reconnect");
                    feed = None;
                }
            }
        }
        match subscriber.recv(POLL) {
            Ok(Some(snapshot)) => localisation.snapshot(&snapshot, clock(Instant::now())),
            Ok(None) => {}
            Err(_) if shutdown.requested() => {}
            Err(e) => warn_every(&mut warned, || {
                tracing::warn!("ignored a published state: {e}")
            }),
        }
        let now = Instant::now();
        if now < next_tick {
            continue;
        }
        next_tick += config.period;
        if next_tick <= now {
            next_tick = now + config.period;
        }
        for report in localisation.tick(clock(now)) {
            let host = report.host;
            for outcome in localisation.take_outcomes(host) {
                log_outcome(host, &outcome);
            }
            match report.lost_changed {
                Some(true) => tracing::warn!(
                    host,
                    sigma = report.estimate.sigma,
                    fix_age = report.estimate.fix_age,
                    "{LOST_TEXT}"
                ),
                Some(false) => tracing::info!(
                    host,
                    quality = report.estimate.quality,
                    "localisation recovered"
                ),
                None => {}
            }
            if let Err(e) = pusher.send(host, &report.patch) {
                warn_every(&mut warned, || {
                    tracing::warn!(host, "patch not pushed: {e}")
                });
            }
        }
    }
    tracing::info!(dropped = pusher.dropped(), "stopping");
    Ok(())
}

fn accept(listener: &TcpListener, feed: &mut Option<Feed>) {
    match listener.accept() {
        Ok((stream, peer)) => {
            if let Err(e) = stream.set_nonblocking(true) {
                tracing::warn!(%peer, "refused a connection that cannot be made non-blocking: {e}");
                return;
            }
            if let Some(old) = feed.as_ref() {
                tracing::info!(old = %old.peer, new = %peer, "a new Ubisense connection replaces the old one");
            }
            tracing::info!(%peer, "Ubisense module connected");
            *feed = Some(Feed {
                stream,
                peer,
                parser: RecordParser::new(),
                last_data: Instant::now(),
            });
        }
        Err(e) if e.kind() == ErrorKind::WouldBlock => {}
        Err(e) => tracing::debug!("accept failed: {e}"),
    }
}

/// Reads what the module sent; `Err` with the reason when the connection is over.
fn read_feed(
    feed: &mut Feed,
    buf: &mut [u8],
    localisation: &mut Localisation,
    now: f64,
) -> Result<(), String> {
    loop {
        match feed.stream.read(buf) {
            Ok(0) => return Err("closed by the module".into()),
            Ok(n) => {
                feed.last_data = Instant::now();
                let skipped = feed.parser.stats().skipped;
                for record in feed.parser.push(&buf[..n]) {
                    if !localisation.record(&record, now) {
                        tracing::debug!(
                            tag = record.tag,
                            host = record.host,
                            "record of a tag not configured"
                        );
                    }
                }
                if feed.parser.stats().skipped > skipped {
                    if let Some(e) = feed.parser.take_error() {
                        tracing::debug!(
                            skipped = feed.parser.stats().skipped,
                            "record skipped: {e}"
                        );
                    }
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(()),
            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
            Err(e) => return Err(e.to_string()),
        }
    }
}

fn log_outcome(host: u32, outcome: &FixOutcome) {
    match outcome {
        FixOutcome::Initialised(p) => tracing::info!(host, x = p.x, y = p.y, a = p.a, "localised"),
        FixOutcome::Reinitialised(p) => tracing::warn!(
            host,
            x = p.x,
            y = p.y,
            a = p.a,
            "refused fixes agreed for too long: filter restarted on them"
        ),
        FixOutcome::Gated(d2) => tracing::debug!(host, d2, "fix refused: impossible motion"),
        FixOutcome::Inconsistent(e) => tracing::debug!(host, "fix refused: {e}"),
        FixOutcome::Accepted => {}
    }
}

fn warn_every(last: &mut Option<Instant>, log: impl FnOnce()) {
    if last.is_none_or(|t| t.elapsed() >= WARN_EVERY) {
        log();
        *last = Some(Instant::now());
    }
}
