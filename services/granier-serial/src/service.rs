//! The serial adapter: open the device (again and again if it goes away), cut lines, log them, push.
//!
//! Refused lines are logged through a [`RefusalLog`]: one line per kind per minute with the count, so
//! a logger spewing garbage cannot flood the journal.

use std::fs::{File, OpenOptions};
use std::io::{ErrorKind, Write};
use std::path::{Path, PathBuf};
use std::time::Duration;

use transhumus_bus::{RefusalLog, Shutdown};
use transhumus_granier_protocol::ProbeRange;
use transhumus_proto::wire::N_PROBES;

use transhumus_granier_protocol::serial::{
    out_of_range, parse_serial_line, LineSplitter, Piece, SerialError,
};

/// Baud rate of the Granier logger.
pub const BAUD: u32 = 38_400;

/// Delay between two attempts to open the device.
const REOPEN: Duration = Duration::from_secs(1);

/// Read timeout on the port (how often the shutdown flag is looked at).
const READ_TIMEOUT: Duration = Duration::from_millis(200);

/// How the service runs.
#[derive(Debug, Clone)]
pub struct Config {
    /// The serial device (`/dev/ttyUSB0`, or a pty / symlink in tests).
    pub device: PathBuf,
    /// Baud rate.
    pub baud: u32,
    /// Values outside are not pushed.
    pub range: ProbeRange,
    /// The day's log in the replay format (appended).
    pub log: PathBuf,
}

/// Counters of what was read.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counters {
    /// Valid lines (logged).
    pub valid: u64,
    /// Samples pushed (valid and in range).
    pub pushed: u64,
    /// Lines skipped because their date did not parse.
    pub bad_date: u64,
    /// Lines skipped for another malformation (fields, numbers, length).
    pub malformed: u64,
    /// Valid lines not pushed because a value was out of range.
    pub out_of_range: u64,
    /// Times the device was (re)opened.
    pub opened: u64,
}

impl Counters {
    /// Lines skipped for any reason (not pushed).
    pub fn skipped(&self) -> u64 {
        self.bad_date + self.malformed + self.out_of_range
    }
}

/// Runs until `shutdown`; `push` gets every in-range sample and the counters.
pub fn run(
    config: &Config,
    shutdown: &Shutdown,
    mut push: impl FnMut([f64; N_PROBES], &Counters),
) -> std::io::Result<Counters> {
    let mut log = open_log(&config.log)?;
    let mut counters = Counters::default();
    let mut splitter = LineSplitter::new();
    let mut buf = [0u8; 1024];
    let mut warned_missing = false;
    let mut refusals = RefusalLog::default();
    while !shutdown.requested() {
        let device = config.device.display().to_string();
        let mut port = match serialport::new(&device, config.baud)
            .timeout(READ_TIMEOUT)
            .open()
        {
            Ok(port) => {
                counters.opened += 1;
                warned_missing = false;
                tracing::info!(device, baud = config.baud, "probe logger connected");
                port
            }
            Err(e) => {
                if !warned_missing {
                    tracing::warn!(
                        device,
                        "cannot open the probe logger ({e}); retrying every {REOPEN:?}"
                    );
                    warned_missing = true;
                }
                shutdown.sleep(REOPEN);
                continue;
            }
        };
        splitter.reset();
        while !shutdown.requested() {
            let n = match port.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => n,
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::TimedOut | ErrorKind::WouldBlock | ErrorKind::Interrupted
                    ) =>
                {
                    continue
                }
                Err(e) => {
                    tracing::warn!(
                        device,
                        "probe logger lost ({e}); waiting for it to come back"
                    );
                    break;
                }
            };
            for piece in splitter.push(&buf[..n]) {
                handle(
                    piece,
                    config,
                    &mut log,
                    &mut counters,
                    &mut push,
                    &mut refusals,
                );
            }
            refusals.flush();
        }
        // A read error or hang-up: the device was unplugged. Wait before reopening.
        shutdown.sleep(REOPEN);
    }
    Ok(counters)
}

fn handle(
    piece: Piece,
    config: &Config,
    log: &mut File,
    counters: &mut Counters,
    push: &mut impl FnMut([f64; N_PROBES], &Counters),
    refusals: &mut RefusalLog,
) {
    let line = match piece {
        Piece::Line(line) => line,
        Piece::TooLong => {
            counters.malformed += 1;
            refusals.refuse("serial line skipped", SerialError::TooLong);
            return;
        }
    };
    let sample = match parse_serial_line(&line) {
        Ok(Some(sample)) => sample,
        Ok(None) => return,
        Err(e) => {
            match e {
                SerialError::BadDate(_) => counters.bad_date += 1,
                _ => counters.malformed += 1,
            }
            refusals.refuse(
                "serial line skipped",
                format_args!("{e} in {}", shown_line(&line)),
            );
            return;
        }
    };
    counters.valid += 1;
    if let Err(e) = writeln!(log, "{}", sample.replay_line).and_then(|()| log.flush()) {
        refusals.refuse(
            "cannot append to the day's log",
            format_args!("{}: {e}", config.log.display()),
        );
    }
    if let Some((probe, value)) = out_of_range(&sample.sample, &config.range) {
        counters.out_of_range += 1;
        refusals.refuse(
            "probe value outside the range, not pushed",
            format_args!(
                "probe {probe}: {value} not in [{}, {}]",
                config.range.min(),
                config.range.max()
            ),
        );
        return;
    }
    counters.pushed += 1;
    push(sample.sample.values, counters);
}

/// The start of a refused line for the log: escaped, at most [`SHOWN_CHARS`] characters.
fn shown_line(line: &str) -> String {
    let shown: String = line.chars().take(SHOWN_CHARS).collect();
    let more = if line.chars().count() > SHOWN_CHARS {
        "…"
    } else {
        ""
    };
    format!("`{}`{more}", shown.escape_debug())
}

/// Characters of a refused line shown in the log.
const SHOWN_CHARS: usize = 60;

fn open_log(path: &Path) -> std::io::Result<File> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    OpenOptions::new().create(true).append(true).open(path)
}
