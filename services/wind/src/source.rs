//! Where readings come from: the weather station's serial line, a replayed record, the seeded gusty
//! wind. Each source waits (at most until a deadline the caller gives, so the latest reading can be
//! repeated meanwhile) and hands back what it read.

use std::io::ErrorKind;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use transhumus_bus::Shutdown;
use transhumus_weather_protocol::{
    GustyWind, SerialWindParser, WindLineError, WindReading, WindSource,
};

use crate::pacing::{Due, Schedule};

/// What a source produced before its deadline.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// Lines or readings (serial: one result per line; a malformed line is an `Err`).
    Readings(Vec<Result<WindReading, WindLineError>>),
    /// Nothing yet: the deadline came first.
    Idle,
    /// The source is exhausted (end of a replay without `--loop`).
    End,
}

/// A source of wind readings.
pub trait Source {
    /// Waits until something is read, the source ends, `deadline` passes or a stop is requested.
    fn next(&mut self, deadline: Instant, shutdown: &Shutdown) -> Event;
}

/// Sleeps until `until` (early on a stop request).
fn sleep_until(until: Instant, shutdown: &Shutdown) {
    shutdown.sleep(until.saturating_duration_since(Instant::now()));
}

/// The seeded synthetic gusty wind, one reading per second from the start.
#[derive(Debug, Clone)]
pub struct Gusty {
    wind: GustyWind,
    start: Instant,
    index: u64,
}

impl Gusty {
    /// `GustyWind::new(seed, mean)`, its first reading now.
    pub fn new(seed: u64, mean: f64) -> Gusty {
        Gusty {
            wind: GustyWind::new(seed, mean),
            start: Instant::now(),
            index: 0,
        }
    }
}

impl Source for Gusty {
    fn next(&mut self, deadline: Instant, shutdown: &Shutdown) -> Event {
        let due = self.start + Duration::from_secs(self.index);
        if Instant::now() < due {
            sleep_until(due.min(deadline), shutdown);
            return Event::Idle;
        }
        let at_s = self.index as f64;
        self.index += 1;
        let sample = self.wind.sample_at(at_s);
        Event::Readings(vec![Ok(WindReading {
            at_s,
            speed: sample.speed,
            direction: sample.direction,
        })])
    }
}

/// A replayed record, paced by its timestamps divided by the speed factor.
#[derive(Debug, Clone)]
pub struct Replay {
    schedule: Schedule,
    start: Instant,
    pending: Option<Due>,
}

impl Replay {
    /// Replays `schedule`, its first reading now.
    pub fn new(mut schedule: Schedule) -> Replay {
        Replay {
            pending: schedule.next(),
            schedule,
            start: Instant::now(),
        }
    }
}

impl Source for Replay {
    fn next(&mut self, deadline: Instant, shutdown: &Shutdown) -> Event {
        let Some(due) = self.pending else {
            return Event::End;
        };
        let at = self.start.checked_add(due.after);
        if at.is_none_or(|at| Instant::now() < at) {
            sleep_until(at.map_or(deadline, |at| at.min(deadline)), shutdown);
            return Event::Idle;
        }
        self.pending = self.schedule.next();
        Event::Readings(vec![Ok(due.reading)])
    }
}

/// First delay before reopening a device that went away or is not there yet.
pub const REOPEN_FIRST: Duration = Duration::from_millis(200);
/// Longest delay between two attempts (the backoff doubles up to it).
pub const REOPEN_MAX: Duration = Duration::from_secs(2);
/// How often "still waiting for the device" is logged while it stays away.
const WAITING_LOG: Duration = Duration::from_secs(30);
/// Longest single read (how often the deadline and the stop flag are looked at).
const READ_SLICE: Duration = Duration::from_millis(200);

/// The weather station on its serial line: `W <speed_m_s> <direction_deg>\n` lines, timed on
/// reception (seconds since the source was made, monotonic clock).
pub struct Serial {
    device: PathBuf,
    baud: u32,
    port: Option<Box<dyn serialport::SerialPort>>,
    parser: SerialWindParser,
    start: Instant,
    next_attempt: Instant,
    backoff: Duration,
    missing_since: Option<Instant>,
    last_waiting_log: Instant,
    opened: u64,
}

impl Serial {
    /// Reads `device` at `baud` (8N1); the device may not exist yet.
    pub fn new(device: PathBuf, baud: u32) -> Serial {
        let now = Instant::now();
        Serial {
            device,
            baud,
            port: None,
            parser: SerialWindParser::new(),
            start: now,
            next_attempt: now,
            backoff: REOPEN_FIRST,
            missing_since: None,
            last_waiting_log: now,
            opened: 0,
        }
    }

    /// How many times the device was opened.
    pub fn opened(&self) -> u64 {
        self.opened
    }

    fn try_open(&mut self, now: Instant) {
        let device = self.device.display().to_string();
        match serialport::new(&device, self.baud)
            .timeout(READ_SLICE)
            .open()
        {
            Ok(port) => {
                // Lines queued before we opened are of an unknown age: not readings of now.
                if let Err(e) = port.clear(serialport::ClearBuffer::Input) {
                    tracing::debug!(device, "cannot discard stale input: {e}");
                }
                self.opened += 1;
                let waited = self.missing_since.take().map(|t| now - t);
                tracing::info!(
                    device,
                    baud = self.baud,
                    opened = self.opened,
                    ?waited,
                    "weather station connected"
                );
                self.port = Some(port);
                // A partial line from before the unplug must not glue onto the first new one.
                self.parser = SerialWindParser::new();
                self.backoff = REOPEN_FIRST;
            }
            Err(e) => {
                match self.missing_since {
                    None => {
                        tracing::warn!(
                            device,
                            "cannot open the weather station ({e}); retrying (every {REOPEN_FIRST:?} doubling up to {REOPEN_MAX:?})"
                        );
                        self.missing_since = Some(now);
                        self.last_waiting_log = now;
                    }
                    Some(since) if now - self.last_waiting_log >= WAITING_LOG => {
                        tracing::warn!(device, waited = ?(now - since), "still waiting for the weather station ({e})");
                        self.last_waiting_log = now;
                    }
                    Some(_) => {}
                }
                self.next_attempt = now + self.backoff;
                self.backoff = (self.backoff * 2).min(REOPEN_MAX);
            }
        }
    }

    fn lost(&mut self, reason: &str) {
        let now = Instant::now();
        tracing::warn!(device = %self.device.display(), "weather station lost ({reason}); waiting for it to come back");
        self.port = None;
        self.missing_since = Some(now);
        self.last_waiting_log = now;
        self.backoff = REOPEN_FIRST;
        self.next_attempt = now + REOPEN_FIRST;
    }
}

impl Source for Serial {
    fn next(&mut self, deadline: Instant, shutdown: &Shutdown) -> Event {
        let now = Instant::now();
        if self.port.is_none() && now >= self.next_attempt {
            self.try_open(now);
        }
        let Some(port) = self.port.as_mut() else {
            sleep_until(self.next_attempt.min(deadline), shutdown);
            return Event::Idle;
        };
        let slice = deadline
            .saturating_duration_since(now)
            .clamp(Duration::from_millis(10), READ_SLICE);
        if let Err(e) = port.set_timeout(slice) {
            tracing::debug!("cannot set the read timeout: {e}");
        }
        let mut buf = [0u8; 256];
        match port.read(&mut buf) {
            Ok(0) => {
                self.lost("end of file");
                Event::Idle
            }
            Ok(n) => {
                let at_s = self.start.elapsed().as_secs_f64();
                Event::Readings(self.parser.push(&buf[..n], at_s))
            }
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted
                ) =>
            {
                Event::Idle
            }
            Err(e) => {
                self.lost(&e.to_string());
                Event::Idle
            }
        }
    }
}
