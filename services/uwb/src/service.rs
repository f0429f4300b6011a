//! The `uwb` service: a TCP server the Ubisense module connects to, the bus, and the clock.
//!
//! Everything it decides with is in [`Localisation`] and [`FeedRules`]; this loop only moves bytes
//! and time: it accepts the module from an allowed address (a new connection does not replace a live
//! feed, so a forged one cannot take over; a module whose old connection died is taken once that one
//! is silent for [`FeedRules::feed_timeout`]), reads at most [`Config::read_budget`] bytes per
//! iteration (a flood cannot stall the pushes), closes a connection that sends only garbage, reads
//! odometry from the published states, and pushes one patch per tree every period. Refused input is
//! logged through a [`RefusalLog`]: one line per kind per interval, with the count.

use std::io::{ErrorKind, Read};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::time::{Duration, Instant};

use transhumus_bus::{config_error, exit, exit_error, Bus, BusError, RefusalLog, Shutdown};

use crate::admission::{FeedClock, FeedRules};
use crate::localisation::{Localisation, LOST_TEXT};
use crate::tracker::FixOutcome;
use transhumus_ubisense_protocol::record::RecordParser;

/// Default TCP port the Ubisense module connects to.
pub const DEFAULT_PORT: u16 = 1336;

/// Longest wait on the subscriber before looking at the feed again.
const POLL: Duration = Duration::from_millis(10);

/// Default bytes read from the feed per loop iteration: a real module sends a few kB/s.
pub const DEFAULT_READ_BUDGET: usize = 64 * 1024;

/// Default seconds of bytes without a record that reads after which a connection is closed (the
/// `--garbage-timeout` default, "3", says the same).
pub const DEFAULT_GARBAGE_TIMEOUT: Duration = Duration::from_secs(3);

/// Connections accepted (or refused) per loop iteration, so a connection flood cannot stall it.
const ACCEPTS_PER_ITERATION: usize = 8;

/// How the service runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// Wall-clock time between two pushes.
    pub period: Duration,
    /// Site seconds per wall second (1 on site; the simulator's `--speed` in tests).
    pub speed: f64,
    /// Who may connect, and when a connection ends.
    pub rules: FeedRules,
    /// Most bytes read from the feed per loop iteration.
    pub read_budget: usize,
}

/// Tag names already warned about, so a feed full of foreign tags costs one line per name.
#[derive(Debug, Default)]
struct UnknownTags(std::collections::BTreeSet<String>);

impl UnknownTags {
    /// At most this many names are remembered (a forged feed could invent millions); past it, new
    /// names are only logged at debug level.
    const MAX_NAMES: usize = 256;

    /// True the first time `tag` is seen (while fewer than [`UnknownTags::MAX_NAMES`] were).
    fn first_time(&mut self, tag: &str) -> bool {
        if self.0.len() >= Self::MAX_NAMES || self.0.contains(tag) {
            return false;
        }
        self.0.insert(tag.to_owned());
        true
    }
}

/// The module's connection.
struct Feed {
    stream: TcpStream,
    peer: SocketAddr,
    parser: RecordParser,
    clock: FeedClock,
}

/// What the `uwb` binary runs: builds the localisation and the service configuration from the
/// flags (exit 78 when they do not fit), binds the TCP server (exit 69 when it cannot; prints
/// `LISTENING <addr>` so a test or an operator using port 0 knows where to connect), connects to the
/// bus and runs [`run`] until `shutdown`.
pub fn serve(args: &crate::cli::Args, shutdown: &Shutdown) -> anyhow::Result<u8> {
    let (localisation, uwb_config) = args
        .localisation()
        .map_err(|e| config_error(format!("cannot start uwb: {e}")))?;
    for agv in &uwb_config.agv {
        let tags: Vec<&str> = agv.tags.iter().map(|t| t.name.as_str()).collect();
        tracing::info!(
            host = agv.host,
            ?tags,
            angle_correction = agv.angle_correction,
            "localising"
        );
    }
    let service_config = args
        .service_config()
        .map_err(|e| config_error(format!("cannot start uwb: {e}")))?;
    let listener = TcpListener::bind(args.listen).map_err(|e| {
        exit_error(
            exit::UNAVAILABLE,
            format!(
                "cannot listen for the Ubisense module on {}: {e}",
                args.listen
            ),
        )
    })?;
    match listener.local_addr() {
        Ok(addr) => println!("LISTENING {addr}"),
        Err(e) => tracing::warn!("cannot read the bound address: {e}"),
    }
    tracing::info!(listen = %args.listen, allow_from = ?args.allow_from, output = ?args.output, speed = args.speed, main = args.bus.main, "uwb starting");
    let Some(bus) = args.bus.connect(shutdown) else {
        return Ok(exit::OK);
    };
    run(&service_config, localisation, listener, &bus, shutdown)
        .map_err(|e| exit_error(exit::UNAVAILABLE, format!("bus failure: {e}")))?;
    Ok(exit::OK)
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
    let mut refusals = RefusalLog::default();
    let mut unknown_tags = UnknownTags::default();
    while !shutdown.requested() {
        accept(&listener, &mut feed, &config.rules, &mut refusals);
        if let Some(f) = feed.as_mut() {
            let read = read_feed(
                f,
                &mut buf,
                config.read_budget,
                &mut localisation,
                clock(Instant::now()),
                &mut refusals,
                &mut unknown_tags,
            );
            match read.map(|()| config.rules.ending(&f.clock, Instant::now())) {
                Ok(None) => {}
                Ok(Some(ending)) => {
                    refusals.refuse(
                        "Ubisense connection closed",
                        format_args!("{} {ending}", f.peer),
                    );
                    feed = None;
                }
                Err(reason) => {
                    // Through the refusal log too: a peer that connects and hangs up in a loop
                    // costs one line a minute.
                    refusals.refuse(
                        "Ubisense connection closed",
                        format_args!("{} {reason}; waiting for the module to reconnect", f.peer),
                    );
                    feed = None;
                }
            }
        }
        match subscriber.recv(POLL) {
            Ok(Some(snapshot)) => {
                for (host, refused) in localisation.snapshot(&snapshot, clock(Instant::now())) {
                    refusals.refuse(&format!("odometry of host {host}"), refused);
                }
            }
            Ok(None) => {}
            Err(_) if shutdown.requested() => {}
            Err(e) => refusals.refuse("published state", e),
        }
        refusals.flush();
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
                log_outcome(host, &outcome, &mut refusals);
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
                refusals.refuse("patch not pushed", format_args!("host {host}: {e}"));
            }
        }
    }
    tracing::info!(dropped = pusher.dropped(), "stopping");
    Ok(())
}

fn accept(
    listener: &TcpListener,
    feed: &mut Option<Feed>,
    rules: &FeedRules,
    refusals: &mut RefusalLog,
) {
    for _ in 0..ACCEPTS_PER_ITERATION {
        let (stream, peer) = match listener.accept() {
            Ok(accepted) => accepted,
            Err(e) if e.kind() == ErrorKind::WouldBlock => return,
            Err(e) => {
                refusals.refuse("accept failed", e);
                return;
            }
        };
        let now = Instant::now();
        if let Err(refusal) = rules.admit(peer.ip(), feed.as_ref().map(|f| &f.clock), now) {
            // Dropping the stream closes it.
            refusals.refuse(
                "Ubisense connection refused",
                format_args!("{peer}: {refusal}"),
            );
            continue;
        }
        if let Err(e) = stream.set_nonblocking(true) {
            refusals.refuse(
                "Ubisense connection refused",
                format_args!("{peer}: cannot be made non-blocking: {e}"),
            );
            continue;
        }
        if let Some(old) = feed.as_ref() {
            tracing::info!(old = %old.peer, new = %peer, "a new Ubisense connection replaces the silent one");
        }
        tracing::info!(%peer, "Ubisense module connected");
        *feed = Some(Feed {
            stream,
            peer,
            parser: RecordParser::new(),
            clock: FeedClock::new(now),
        });
    }
}

/// Reads at most `budget` bytes of what the module sent; `Err` with the reason when the connection
/// is over.
fn read_feed(
    feed: &mut Feed,
    buf: &mut [u8],
    budget: usize,
    localisation: &mut Localisation,
    now: f64,
    refusals: &mut RefusalLog,
    unknown_tags: &mut UnknownTags,
) -> Result<(), String> {
    let mut left = budget.max(1);
    while left > 0 {
        let want = left.min(buf.len());
        match feed.stream.read(&mut buf[..want]) {
            Ok(0) => return Err("closed by the module".into()),
            Ok(n) => {
                left -= n;
                let at = Instant::now();
                feed.clock.last_data = at;
                let skipped = feed.parser.stats().skipped;
                let mut read_any = false;
                for record in feed.parser.push(&buf[..n]) {
                    read_any = true;
                    if !localisation.record(&record, now) {
                        if unknown_tags.first_time(&record.tag) {
                            tracing::warn!(
                                tag = record.tag,
                                host = record.host,
                                "records of this tag are ignored: not in the tag layout (or outside \
                                 the site); see --config (said once per tag name)"
                            );
                        } else {
                            tracing::debug!(tag = record.tag, host = record.host, "record ignored");
                        }
                    }
                }
                if read_any {
                    feed.clock.last_record = at;
                }
                if feed.parser.stats().skipped > skipped {
                    if let Some(e) = feed.parser.take_error() {
                        refusals.refuse(
                            "Ubisense record skipped",
                            format_args!("{}: {e}", feed.peer),
                        );
                    }
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(()),
            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
            Err(e) => return Err(e.to_string()),
        }
    }
    Ok(())
}

fn log_outcome(host: u32, outcome: &FixOutcome, refusals: &mut RefusalLog) {
    match outcome {
        FixOutcome::Initialised(p) => {
            tracing::info!(host, x = p.x, y = p.y, a = p.heading, "localised")
        }
        FixOutcome::Reinitialised(p) => tracing::warn!(
            host,
            x = p.x,
            y = p.y,
            a = p.heading,
            "refused fixes agreed for too long: filter restarted on them"
        ),
        FixOutcome::Gated(d2) => tracing::debug!(host, d2, "fix refused: impossible motion"),
        FixOutcome::Inconsistent(e) => tracing::debug!(host, "fix refused: {e}"),
        FixOutcome::OutOfBounds(p) => refusals.refuse(
            &format!("fix of host {host} outside the site"),
            format_args!("({:e}, {:e})", p.x, p.y),
        ),
        FixOutcome::Accepted => {}
    }
}

#[cfg(test)]
mod tests {
    use super::UnknownTags;

    #[test]
    fn an_unknown_tag_is_reported_once_and_the_memory_is_bounded() {
        let mut seen = UnknownTags::default();
        assert!(seen.first_time("tag7"));
        assert!(!seen.first_time("tag7"));
        for k in 0..UnknownTags::MAX_NAMES * 2 {
            seen.first_time(&format!("forged{k}"));
        }
        assert_eq!(seen.0.len(), UnknownTags::MAX_NAMES);
        assert!(!seen.first_time("yet-another"));
    }
}
