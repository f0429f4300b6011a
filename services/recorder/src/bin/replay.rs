//! `replay`: republishes the state frames of a recording on a PUB socket of its own. See the crate
//! README.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use transhumus_bus::socket::RECORDING_QUEUE;
use transhumus_bus::{
    exit, main_with, parse_positive, Bus, BusOptions, Endpoints, LogFormat, Shutdown,
};
use transhumus_recorder::duration::parse_duration;
use transhumus_recorder::replay::{read_states, schedule, Pacing};

/// Default port of replay's PUB socket: not the trajectory's 1338, so a replay can never take the
/// place of a live trajectory that restarts.
const DEFAULT_REPLAY_PORT: u16 = 1348;

/// Republishes the recorded `state` frames of an MCAP recording, bytes unchanged, with their
/// recorded pacing divided by --rate, on its own PUB socket. It never pushes anything: a replay
/// cannot move a tree. Point `tap --pub-port P` or `ws-bridge --pub-port P` at it.
#[derive(Parser, Debug)]
#[command(version)]
struct Cli {
    /// The recording (a complete file, or one cut short by a crash: read up to the crash).
    file: PathBuf,
    /// Recorded seconds per replayed second (10: ten times faster).
    #[arg(long, default_value_t = 1.0, value_parser = parse_positive)]
    rate: f64,
    /// Start this far into the recording (2h, 15m, 90s).
    #[arg(long, default_value = "0s", value_parser = parse_duration)]
    start_offset: Duration,
    /// Start again from --start-offset after the last frame, until stopped.
    #[arg(long = "loop")]
    repeat: bool,
    /// Address to bind the PUB socket on.
    #[arg(long, env = "TRANSHUMUS_REPLAY_BIND", default_value = "127.0.0.1")]
    bind: String,
    /// Port of the PUB socket (0: a port the system picks). The bound address is printed on stdout
    /// as `LISTENING HOST:PORT` once the socket is bound.
    #[arg(long, env = "TRANSHUMUS_REPLAY_PORT", default_value_t = DEFAULT_REPLAY_PORT)]
    pub_port: u16,
    /// Playback starts when a subscriber connects, or after this long without one.
    #[arg(long, default_value = "2s", value_parser = parse_duration)]
    hold: Duration,
    /// Log line format.
    #[arg(
        long,
        env = "TRANSHUMUS_LOG_FORMAT",
        value_enum,
        default_value = "text"
    )]
    log_format: LogFormat,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    main_with(cli.log_format, || run(&cli))
}

fn run(cli: &Cli) -> anyhow::Result<u8> {
    let shutdown = Shutdown::install().context("install signal handlers")?;
    let (frames, truncated) = read_states(&cli.file).map_err(|e| transhumus_bus::ExitError {
        code: exit::DATA,
        message: format!("cannot replay: {e}"),
    })?;
    if truncated {
        tracing::warn!(file = %cli.file.display(), "the recording was cut short (a crash?): replaying up to the cut");
    }
    let pacing = Pacing {
        rate: cli.rate,
        start_offset: cli.start_offset,
    };
    let plan = schedule(&frames, pacing);
    if plan.is_empty() {
        return Err(transhumus_bus::ExitError {
            code: exit::DATA,
            message: format!(
                "{}: no state frame to replay ({} in the file, start offset {:?})",
                cli.file.display(),
                frames.len(),
                cli.start_offset
            ),
        }
        .into());
    }
    let bus = Bus::new(Endpoints::default(), BusOptions::default());
    let publisher = bus
        .publisher(&cli.bind, cli.pub_port, RECORDING_QUEUE)
        .with_context(|| format!("bind the replay socket on {}:{}", cli.bind, cli.pub_port))
        .map_err(|e| transhumus_bus::ExitError {
            code: exit::UNAVAILABLE,
            message: format!("{e:#}"),
        })?;
    let port = publisher.port();
    // The bound address on stdout, so a test (or a script) that asked for port 0 knows it.
    if cli.bind.contains(':') {
        println!("LISTENING [{}]:{port}", cli.bind);
    } else {
        println!("LISTENING {}:{port}", cli.bind);
    }
    let span = plan.last().map_or(Duration::ZERO, |(due, _)| *due);
    tracing::info!(
        file = %cli.file.display(),
        frames = plan.len(),
        rate = cli.rate,
        lasts = ?span,
        bind = %cli.bind,
        port,
        "replay ready: waiting for a subscriber"
    );
    let held = Instant::now();
    while !publisher.has_subscribers() && held.elapsed() < cli.hold {
        if shutdown.sleep(Duration::from_millis(20)) {
            return Ok(exit::OK);
        }
    }
    // The subscription reaches the PUB socket just after the connection.
    if shutdown.sleep(Duration::from_millis(200)) {
        return Ok(exit::OK);
    }
    let mut rounds = 0u64;
    loop {
        let start = Instant::now();
        for (due, index) in &plan {
            let wait = (start + *due).saturating_duration_since(Instant::now());
            if shutdown.sleep(wait) {
                return Ok(exit::OK);
            }
            publisher.publish(&frames[*index].bytes)?;
        }
        rounds += 1;
        tracing::info!(rounds, frames = plan.len(), "replayed to the end");
        if !cli.repeat {
            // Let the last frames leave before the socket closes.
            shutdown.sleep(Duration::from_millis(300));
            return Ok(exit::OK);
        }
    }
}
