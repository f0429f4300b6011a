//! `sim-batch`: whole days and seasons of the trees in virtual time (see the crate docs and README).

use std::cell::RefCell;
use std::io::IsTerminal;
use std::path::Path;
use std::process::ExitCode;
use std::rc::Rc;

use anyhow::Context;
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use transhumus_bus::{exit, exit_error, main_with, LogFormat};
use transhumus_recorder::file::Channel;
use transhumus_sim_batch::cli::{Cli, Command, RunArgs};
use transhumus_sim_batch::exhibition::Published;
use transhumus_sim_batch::summary::side_by_side;
use transhumus_sim_batch::{output, Exhibition, Overrides, Summary};

/// Steps between two progress-bar updates (one simulated hour at dt = 1 s).
const PROGRESS_CHUNK: u64 = 3_600;

/// The recording of a run (`run --record`): the file, and the first write error.
type Recording = Rc<RefCell<(Option<transhumus_recorder::file::Recording>, Option<String>)>>;

/// Hands what `run` publishes to a new MCAP file at `path`.
fn record_to(run: &mut Exhibition, path: &Path) -> anyhow::Result<Recording> {
    let file = transhumus_recorder::file::Recording::create(path)?;
    let recording: Recording = Rc::new(RefCell::new((Some(file), None)));
    let sink = recording.clone();
    run.publish_to(Box::new(move |what, at, bytes| {
        let (Some(file), error @ None) = &mut *sink.borrow_mut() else {
            return;
        };
        let channel = match what {
            Published::State => Channel::State,
            Published::Patch => Channel::Patches,
        };
        let ns = at
            .and_utc()
            .timestamp_nanos_opt()
            .and_then(|n| u64::try_from(n).ok())
            .unwrap_or(0);
        if let Err(e) = file.write(channel, ns, &bytes) {
            *error = Some(e.to_string());
        }
    }));
    Ok(recording)
}

fn simulate(
    args: &RunArgs,
    overrides: &Overrides,
    label: &str,
    record: Option<&Path>,
) -> anyhow::Result<Exhibition> {
    let config = args
        .config(overrides)
        .context("invalid run")
        .map_err(|e| exit_error(exit::CONFIG, format!("{e:#}")))?;
    let source = args
        .source(&config.site)
        .context("invalid sap-flow source")
        .map_err(|e| exit_error(exit::DATA, format!("{e:#}")))?;
    let mut run = Exhibition::new(config, source)
        .context("cannot start the run")
        .map_err(|e| exit_error(exit::CONFIG, format!("{e:#}")))?;
    let recording = record
        .map(|path| record_to(&mut run, path))
        .transpose()
        .context("cannot record the run")
        .map_err(|e| exit_error(exit::FAILURE, format!("{e:#}")))?;
    let bar = if args.quiet || !std::io::stderr().is_terminal() {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(run.total_ticks())
    };
    if let Ok(style) =
        ProgressStyle::with_template("{prefix} {bar:40} {percent:>3}% simulated {msg} eta {eta}")
    {
        bar.set_style(style);
    }
    bar.set_prefix(label.to_owned());
    let started = std::time::Instant::now();
    while run.advance(PROGRESS_CHUNK) > 0 {
        bar.set_position(run.ticks());
        bar.set_message(format!("day {}", run.days_done() + 1));
    }
    bar.finish_and_clear();
    if let Some(recording) = recording {
        let (file, error) = &mut *recording.borrow_mut();
        if let Some(error) = error.take() {
            return Err(anyhow::anyhow!("recording the run failed: {error}"));
        }
        if let Some(file) = file.take() {
            let messages = file.messages();
            let path = file
                .finish()
                .context("complete the recording")
                .map_err(|e| exit_error(exit::FAILURE, format!("{e:#}")))?;
            tracing::info!(file = %path.display(), messages, "run recorded");
        }
    }
    let wall = started.elapsed().as_secs_f64();
    tracing::info!(
        label,
        days = run.days_done(),
        wall_s = wall,
        speedup = run.elapsed() / wall.max(1e-9),
        "simulated"
    );
    Ok(run)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    main_with(LogFormat::Text, || run(cli))
}

fn run(cli: Cli) -> anyhow::Result<u8> {
    let written =
        |dir: &std::path::Path, e: anyhow::Error| e.context(format!("writing {}", dir.display()));
    match cli.command {
        Command::Run {
            run,
            overrides,
            out,
            record,
        } => {
            let exhibition = simulate(&run, &overrides, "run", record.as_deref())?;
            let summary = output::write(&out, &exhibition).map_err(|e| written(&out, e.into()))?;
            print!("{}", summary.table());
        }
        Command::Compare { run, a, b, out } => {
            let mut summaries: Vec<Summary> = Vec::new();
            for (label, set) in [("a", &a), ("b", &b)] {
                let exhibition = simulate(&run, set, label, None)?;
                summaries.push(match &out {
                    Some(dir) => {
                        let dir = dir.join(label);
                        output::write(&dir, &exhibition).map_err(|e| written(&dir, e.into()))?
                    }
                    None => Summary::of(&exhibition),
                });
            }
            print!("{}", side_by_side(&summaries[0], &summaries[1]));
        }
    }
    Ok(exit::OK)
}
