//! `record`: the black box. Subscribes to the trajectory's state and audit sockets and writes MCAP
//! files; `record recover` completes a file cut short by a crash. See the crate README.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::mpsc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::Context;
use clap::{Parser, Subcommand};
use transhumus_bus::socket::DEFAULT_AUDIT_PORT;
use transhumus_bus::{exit, main_with, CommonArgs, Shutdown};
use transhumus_recorder::duration::{parse_bytes, parse_duration};
use transhumus_recorder::file::{recover, Channel, Recording};
use transhumus_recorder::listen::spawn_receiver;
use transhumus_recorder::recorder::{Recorder, Rotation};
use transhumus_recorder::ring::{incident_path, Alert, AlertWatch, Ring};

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
    /// Black-box mode: keep the last D of the bus in memory (15m) and write it to an incident file
    /// in --dump-on-alert whenever an alert appears: the dashboard's alert rules (a stop, an anomaly,
    /// is_up false, an error, localisation lost, a deadlock…) and a refused operator command. With or
    /// without --out.
    #[arg(long, env = "TRANSHUMUS_RECORD_RING", value_parser = parse_duration, requires = "dump_on_alert")]
    ring: Option<Duration>,
    /// Folder of the incident files `incident-<UTC time>-<host>-<kind>.mcap`.
    #[arg(long, env = "TRANSHUMUS_RECORD_INCIDENTS", requires = "ring")]
    dump_on_alert: Option<PathBuf>,
    /// How long after an alert the incident file is written, so it shows what followed too.
    #[arg(long, default_value = "10s", value_parser = parse_duration)]
    after: Duration,
    /// Most bytes the ring holds, compressed (the oldest go first).
    #[arg(long, default_value = "256M", value_parser = parse_bytes)]
    ring_max_bytes: u64,
}

/// The black-box mode's state: the ring, the alert watch, the incident waiting to be written.
struct BlackBox {
    ring: Ring,
    watch: AlertWatch,
    dir: PathBuf,
    after: Duration,
    /// The first alert of the pending incident, when it fired, and when the file is due.
    pending: Option<(Alert, u64, u64)>,
    written: u64,
}

impl BlackBox {
    fn on_message(&mut self, channel: Channel, at: u64, bytes: Vec<u8>) {
        let alerts = match channel {
            Channel::State => self.watch.on_state(&bytes, at),
            Channel::Patches => self.watch.on_audit(&bytes).into_iter().collect(),
        };
        self.ring.push(channel, at, bytes);
        for alert in alerts {
            tracing::warn!(host = %alert.host, kind = alert.kind, "alert: {}", alert.detail);
            if self.pending.is_none() {
                let due =
                    at.saturating_add(u64::try_from(self.after.as_nanos()).unwrap_or(u64::MAX));
                self.pending = Some((alert, at, due));
            }
        }
    }

    /// Writes the pending incident if it is due at `now` (or at once with `force`).
    fn tick(&mut self, now: u64, force: bool) -> anyhow::Result<()> {
        let Some((alert, at, due)) = &self.pending else {
            return Ok(());
        };
        if now < *due && !force {
            return Ok(());
        }
        let path = incident_path(&self.dir, *at, alert);
        let mut file = Recording::create(&path)?;
        for (channel, t, data) in self.ring.items() {
            file.write(channel, t, &data)?;
        }
        let messages = file.messages();
        file.finish()?;
        self.written += 1;
        tracing::warn!(file = %path.display(), messages, host = %alert.host, kind = alert.kind, "incident file written");
        self.pending = None;
        Ok(())
    }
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

fn run(cli: &Cli) -> anyhow::Result<u8> {
    if cli.out.is_none() && cli.ring.is_none() {
        return Err(transhumus_bus::config_error(
            "give --out FILE.mcap (or TRANSHUMUS_RECORD_OUT), --ring with --dump-on-alert, or \
             `record recover FILE`",
        ));
    }
    if let Some(parent) = cli
        .out
        .as_deref()
        .and_then(|o| o.parent())
        .filter(|p| !p.as_os_str().is_empty())
    {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("create the folder of {}", parent.display()))?;
    }
    let mut black_box = match (&cli.ring, &cli.dump_on_alert) {
        (Some(window), Some(dir)) => {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("create the incident folder {}", dir.display()))?;
            Some(BlackBox {
                ring: Ring::new(
                    u64::try_from(window.as_nanos()).unwrap_or(u64::MAX),
                    usize::try_from(cli.ring_max_bytes).unwrap_or(usize::MAX),
                ),
                watch: AlertWatch::default(),
                dir: dir.clone(),
                after: cli.after,
                pending: None,
                written: 0,
            })
        }
        _ => None,
    };
    let shutdown = Shutdown::install().context("install signal handlers")?;
    let Some(bus) = cli.bus.connect(&shutdown) else {
        return Ok(exit::OK);
    };
    let rotation = Rotation {
        every: cli.split_every.filter(|d| !d.is_zero()),
        max_bytes: cli.max_bytes,
    };
    let mut recorder = cli.out.clone().map(|out| Recorder::new(out, rotation));
    // Bounded: if the disk stalls, the receivers block and libzmq's queues (then the trajectory's
    // PUB) drop, never the trajectory waiting for us.
    let (tx, rx) = mpsc::sync_channel(10_000);
    let receiver = |channel: Channel, tx: mpsc::SyncSender<(Channel, u64, Vec<u8>)>| {
        move |bytes: Vec<u8>| tx.send((channel, now_ns(), bytes)).is_ok()
    };
    let threads = [
        spawn_receiver(
            bus.clone(),
            cli.bus.pub_port,
            shutdown.clone(),
            receiver(Channel::State, tx.clone()),
        ),
        spawn_receiver(
            bus.clone(),
            cli.audit_port,
            shutdown.clone(),
            receiver(Channel::Patches, tx),
        ),
    ];
    tracing::info!(
        main = %cli.bus.main,
        state = cli.bus.pub_port,
        audit = cli.audit_port,
        out = ?cli.out,
        ring = ?cli.ring,
        incidents = ?cli.dump_on_alert,
        split_every = ?rotation.every,
        max_bytes = ?rotation.max_bytes,
        "recording"
    );
    let mut counts = [0u64; 2];
    while !shutdown.requested() {
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok((channel, at, bytes)) => {
                if let Some(recorder) = recorder.as_mut() {
                    recorder.record(channel, at, &bytes)?;
                }
                if let Some(black_box) = black_box.as_mut() {
                    black_box.on_message(channel, at, bytes);
                }
                counts[usize::from(channel == Channel::Patches)] += 1;
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        let now = now_ns();
        if let Some(recorder) = recorder.as_mut() {
            recorder.tick(now)?;
        }
        if let Some(black_box) = black_box.as_mut() {
            black_box.tick(now, false)?;
        }
    }
    // Keep what is still queued, then complete the files.
    while let Ok((channel, at, bytes)) = rx.try_recv() {
        if let Some(recorder) = recorder.as_mut() {
            recorder.record(channel, at, &bytes)?;
        }
        if let Some(black_box) = black_box.as_mut() {
            black_box.on_message(channel, at, bytes);
        }
    }
    if let Some(recorder) = recorder.as_mut() {
        recorder.close()?;
    }
    if let Some(black_box) = black_box.as_mut() {
        black_box.tick(now_ns(), true)?;
    }
    for thread in threads {
        match thread.join() {
            Ok(result) => result?,
            Err(_) => anyhow::bail!("a receiving thread panicked"),
        }
    }
    tracing::info!(
        states = counts[0],
        patches = counts[1],
        files = recorder.as_ref().map_or(0, |r| r.closed().len()),
        incidents = black_box.as_ref().map_or(0, |b| b.written),
        "recording stopped, files complete"
    );
    Ok(exit::OK)
}
