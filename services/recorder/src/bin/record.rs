//! `record`: the black box. Subscribes to the trajectory's state and audit sockets and writes MCAP
//! files; `record recover` completes a file cut short by a crash. See the crate README.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::mpsc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::Context;
use clap::{Parser, Subcommand};
use transhumus_bus::socket::DEFAULT_AUDIT_PORT;
use transhumus_bus::{exit, main_with, Bus, CommonArgs, Shutdown};
use transhumus_recorder::duration::{parse_bytes, parse_duration};
use transhumus_recorder::file::{recover, Channel};
use transhumus_recorder::recorder::{Recorder, Rotation};

/// Records the bus to MCAP: channel `state` (every published frame, bytes unchanged) and channel
/// `patches` (every pushed frame the trajectory merged or refused, with its sender), JSON with the
/// JSON Schema attached, log time = receive time. A chunk is closed every second, so after a
/// `kill -9` at most the last second is lost (`record recover` completes such a file).
#[derive(Parser, Debug)]
#[command(version, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    bus: CommonArgs,
    /// Port of the trajectory's audit PUB socket.
    #[arg(long, env = "TRANSHUMUS_AUDIT_PORT", default_value_t = DEFAULT_AUDIT_PORT)]
    audit_port: u16,
    /// The MCAP file to write (never overwritten). With rotation, numbered files
    /// `<stem>-<UTC time>-<seq>.mcap` are written beside it instead.
    #[arg(long, env = "TRANSHUMUS_RECORD_OUT")]
    out: Option<PathBuf>,
    /// Start a new file after this long (1h, 15m, 90s).
    #[arg(long, env = "TRANSHUMUS_RECORD_SPLIT_EVERY", value_parser = parse_duration)]
    split_every: Option<Duration>,
    /// Start a new file once the current one reaches this size (bytes, or 512M, 2G).
    #[arg(long, env = "TRANSHUMUS_RECORD_MAX_BYTES", value_parser = parse_bytes)]
    max_bytes: Option<u64>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Copies every readable message of a recording cut short (no footer, after a crash or
    /// `kill -9`) into a complete, indexed file that any MCAP reader opens.
    Recover {
        /// The cut-short recording.
        input: PathBuf,
        /// Where to write the complete file. Default: `<input stem>.recovered.mcap` beside it.
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    main_with(cli.bus.log_format, || match &cli.command {
        Some(Command::Recover { input, out }) => run_recover(input, out.as_ref()),
        None => run(&cli),
    })
}

fn run_recover(input: &std::path::Path, out: Option<&PathBuf>) -> anyhow::Result<u8> {
    let out = out.cloned().unwrap_or_else(|| {
        let stem = input
            .file_stem()
            .map_or_else(|| "recording".into(), |s| s.to_string_lossy().into_owned());
        input.with_file_name(format!("{stem}.recovered.mcap"))
    });
    let recovered = recover(input, &out).map_err(|e| transhumus_bus::ExitError {
        code: exit::DATA,
        message: format!("cannot recover: {e}"),
    })?;
    tracing::info!(
        input = %input.display(),
        out = %out.display(),
        messages = recovered.messages,
        truncated = recovered.truncated,
        "recovered"
    );
    Ok(exit::OK)
}

/// Receive time, ns since the Unix epoch.
fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// Receives on one socket in its own thread, stamping each message as it arrives.
fn receive(
    bus: Bus,
    port: u16,
    channel: Channel,
    tx: mpsc::SyncSender<(Channel, u64, Vec<u8>)>,
    shutdown: Shutdown,
) -> std::thread::JoinHandle<anyhow::Result<()>> {
    std::thread::spawn(move || {
        let subscriber = bus
            .recording_subscriber(port)
            .with_context(|| format!("subscribe to port {port}"))?;
        while !shutdown.requested() {
            match subscriber.recv_raw(Duration::from_millis(200)) {
                Ok(Some(bytes)) => {
                    if tx.send((channel, now_ns(), bytes)).is_err() {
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

fn run(cli: &Cli) -> anyhow::Result<u8> {
    let Some(out) = cli.out.clone() else {
        return Err(transhumus_bus::config_error(
            "give --out FILE.mcap (or TRANSHUMUS_RECORD_OUT), or `record recover FILE`",
        ));
    };
    if let Some(parent) = out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("create the folder of {}", out.display()))?;
    }
    let shutdown = Shutdown::install().context("install signal handlers")?;
    let Some(bus) = cli.bus.connect(&shutdown) else {
        return Ok(exit::OK);
    };
    let rotation = Rotation {
        every: cli.split_every.filter(|d| !d.is_zero()),
        max_bytes: cli.max_bytes,
    };
    let mut recorder = Recorder::new(out.clone(), rotation);
    // Bounded: if the disk stalls, the receivers block and libzmq's queues (then the trajectory's
    // PUB) drop, never the trajectory waiting for us.
    let (tx, rx) = mpsc::sync_channel(10_000);
    let threads = [
        receive(
            bus.clone(),
            cli.bus.pub_port,
            Channel::State,
            tx.clone(),
            shutdown.clone(),
        ),
        receive(
            bus.clone(),
            cli.audit_port,
            Channel::Patches,
            tx,
            shutdown.clone(),
        ),
    ];
    tracing::info!(
        main = %cli.bus.main,
        state = cli.bus.pub_port,
        audit = cli.audit_port,
        out = %out.display(),
        split_every = ?rotation.every,
        max_bytes = ?rotation.max_bytes,
        "recording"
    );
    let mut counts = [0u64; 2];
    while !shutdown.requested() {
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok((channel, at, bytes)) => {
                recorder.record(channel, at, &bytes)?;
                counts[usize::from(channel == Channel::Patches)] += 1;
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        recorder.tick(now_ns())?;
    }
    // Keep what is still queued, then complete the file.
    while let Ok((channel, at, bytes)) = rx.try_recv() {
        recorder.record(channel, at, &bytes)?;
    }
    recorder.close()?;
    for thread in threads {
        match thread.join() {
            Ok(result) => result?,
            Err(_) => anyhow::bail!("a receiving thread panicked"),
        }
    }
    tracing::info!(
        states = counts[0],
        patches = counts[1],
        files = recorder.closed().len(),
        "recording stopped, files complete"
    );
    Ok(exit::OK)
}
