//! What every transhumus binary shares that has nothing to do with sockets: exit codes, the body of
//! `main` ([`main_with`]: tracing, error log, exit code), SIGINT/SIGTERM ([`Shutdown`]) and the
//! parsers of common flag values.
//!
//! The bus crate re-exports all of it for the services; tools that never open a socket (the `lemon`
//! planner's CLI) use this crate alone, so a planner library does not link libzmq.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Exit codes of every transhumus binary (sysexits-style, so scripts and systemd can tell them apart).
pub mod exit {
    /// Clean stop (end of input, or SIGINT/SIGTERM).
    pub const OK: u8 = 0;
    /// A runtime failure not covered below.
    pub const FAILURE: u8 = 1;
    /// Bad command line (clap's own code).
    pub const USAGE: u8 = 2;
    /// Bad input data (a log or map file that cannot be used).
    pub const DATA: u8 = 65;
    /// An input file that cannot be read (missing, unreadable).
    pub const NO_INPUT: u8 = 66;
    /// A resource is unavailable (port already bound, device missing).
    pub const UNAVAILABLE: u8 = 69;
    /// Bad configuration (site file, flag values that contradict each other).
    pub const CONFIG: u8 = 78;
}

/// Parses a positive duration flag written as seconds (`0.2`, `3s`) or milliseconds (`30ms`), for
/// clap's `value_parser`.
pub fn parse_seconds(text: &str) -> Result<Duration, String> {
    let t = text.trim();
    let (number, scale) = match t.strip_suffix("ms") {
        Some(n) => (n, 1e-3),
        None => (t.strip_suffix('s').unwrap_or(t), 1.0),
    };
    number
        .trim()
        .parse::<f64>()
        .ok()
        .filter(|x| x.is_finite() && *x > 0.0)
        .and_then(|x| Duration::try_from_secs_f64(x * scale).ok())
        .ok_or_else(|| {
            format!("`{text}` is not a positive duration (seconds or milliseconds: 0.2, 3s, 30ms)")
        })
}

/// Parses a flag that must be a finite number above zero (a speed factor, a period, a distance), for
/// clap's `value_parser`; clap names the flag in its error.
pub fn parse_positive(text: &str) -> Result<f64, String> {
    text.trim()
        .parse::<f64>()
        .ok()
        .filter(|x| x.is_finite() && *x > 0.0)
        .ok_or_else(|| format!("`{text}` is not a number above 0"))
}

/// How log lines are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object per line (for log collectors).
    Json,
}

/// An error that ends the process with its own exit code rather than `exit::FAILURE`.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct ExitError {
    /// The exit code (`exit::CONFIG`, ...).
    pub code: u8,
    /// What was wrong, for the log.
    pub message: String,
}

/// A configuration error (bad site, flags that do not fit together): [`main_with`] logs it and exits
/// with `exit::CONFIG`. For `?`: `Site::load(&cli.site).map_err(config_error)?`.
pub fn config_error(error: impl std::fmt::Display) -> anyhow::Error {
    exit_error(exit::CONFIG, error)
}

/// An error that [`main_with`] logs and turns into exit `code` (e.g. `exit::UNAVAILABLE` for a port
/// in use or a device missing).
pub fn exit_error(code: u8, error: impl std::fmt::Display) -> anyhow::Error {
    anyhow::Error::new(ExitError {
        code,
        message: error.to_string(),
    })
}

/// The body of every binary's `main`: installs tracing, runs `body`, logs its error (with its context
/// chain) and turns the outcome into the process exit code. `body` returns the code of a handled
/// outcome (`exit::OK`, ...); an `Err` exits with the code of an [`ExitError`] (e.g. from
/// [`config_error`]), else with `exit::FAILURE`.
pub fn main_with(
    format: LogFormat,
    body: impl FnOnce() -> anyhow::Result<u8>,
) -> std::process::ExitCode {
    init_tracing(format);
    match body() {
        Ok(code) => std::process::ExitCode::from(code),
        Err(e) => {
            tracing::error!("{e:#}");
            let code = e
                .downcast_ref::<ExitError>()
                .map_or(exit::FAILURE, |exit| exit.code);
            std::process::ExitCode::from(code)
        }
    }
}

/// Installs the `tracing` subscriber once, in `main`. `RUST_LOG` filters (default `info`).
pub fn init_tracing(format: LogFormat) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    // Colours only on a terminal: log files and journald get plain `key=value` text.
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_writer(std::io::stderr);
    match format {
        LogFormat::Text => builder.init(),
        LogFormat::Json => builder.json().init(),
    }
}

/// A stop request: set by SIGINT/SIGTERM (or by hand in tests), polled by every loop.
#[derive(Clone, Default)]
pub struct Shutdown {
    flag: Arc<AtomicBool>,
}

impl Shutdown {
    /// A flag set by SIGINT and SIGTERM. A second signal while stopping exits at once.
    pub fn install() -> std::io::Result<Shutdown> {
        let shutdown = Shutdown::default();
        for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            // The second signal terminates immediately (status 130/143), the first only sets the flag.
            signal_hook::flag::register_conditional_shutdown(signal, 1, shutdown.flag.clone())?;
            signal_hook::flag::register(signal, shutdown.flag.clone())?;
        }
        Ok(shutdown)
    }

    /// A flag nobody but [`Shutdown::trigger`] sets (tests, in-process runs).
    pub fn manual() -> Shutdown {
        Shutdown::default()
    }

    /// Requests the stop.
    pub fn trigger(&self) {
        self.flag.store(true, Ordering::SeqCst);
    }

    /// Whether the stop was requested.
    pub fn requested(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }

    /// Sleeps up to `duration`, waking early on a stop request; returns whether one was made.
    pub fn sleep(&self, duration: Duration) -> bool {
        let end = Instant::now() + duration;
        loop {
            if self.requested() {
                return true;
            }
            let now = Instant::now();
            if now >= end {
                return false;
            }
            std::thread::sleep((end - now).min(Duration::from_millis(50)));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_parse_and_refuse_nonsense() {
        assert_eq!(parse_seconds("250ms"), Ok(Duration::from_millis(250)));
        assert_eq!(parse_seconds("2"), Ok(Duration::from_secs(2)));
        assert_eq!(parse_seconds(" 0.5s "), Ok(Duration::from_millis(500)));
        for bad in ["0", "-1", "abc", "NaN", "inf", "", "1e400", "5 min"] {
            let err = parse_seconds(bad).expect_err(bad);
            assert!(err.contains("positive duration"), "{err}");
        }
    }

    #[test]
    fn a_config_error_carries_its_exit_code() {
        let error = config_error("site venice-2016: unknown");
        assert_eq!(error.to_string(), "site venice-2016: unknown");
        assert_eq!(
            error.downcast_ref::<ExitError>().map(|e| e.code),
            Some(exit::CONFIG)
        );
    }

    #[test]
    fn positive_numbers_parse_and_refuse_nonsense() {
        assert_eq!(parse_positive("600"), Ok(600.0));
        assert_eq!(parse_positive(" 0.25 "), Ok(0.25));
        for bad in ["0", "-2", "inf", "NaN", "fast", ""] {
            let err = parse_positive(bad).expect_err(bad);
            assert!(err.contains("above 0"), "{err}");
        }
    }
}
