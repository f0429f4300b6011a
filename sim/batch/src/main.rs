//! `sim-batch`: whole days and seasons of the trees in virtual time (see the crate docs and README).

use std::cell::RefCell;
use std::fs::File;
use std::io::IsTerminal;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::rc::Rc;

use anyhow::Context;
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use transhumus_bus::{exit, exit_error, main_with, LogFormat};
use transhumus_recorder::file::Channel;
use transhumus_sim_batch::cli::{Cli, Command, RunArgs};
use transhumus_sim_batch::exhibition::Published;
use transhumus_sim_batch::state_trace::StateTrace;
use transhumus_sim_batch::summary::side_by_side;
use transhumus_sim_batch::{output, sweep, Exhibition, Overrides, Summary};

/// Steps between two progress-bar updates (one simulated hour at dt = 1 s).
const PROGRESS_CHUNK: u64 = 3_600;

/// Where a run's published messages go besides the summary: the MCAP recording (`--record`) and
/// the state trace (`--trace`), and the first write error.
#[derive(Default)]
struct Outputs {
    recording: Option<transhumus_recorder::file::Recording>,
    trace: Option<(StateTrace, BufWriter<File>, PathBuf)>,
    error: Option<String>,
}

impl Outputs {
    /// Takes one published message at simulated time `at`.
    fn take(&mut self, what: Published, at: chrono::NaiveDateTime, bytes: &[u8]) {
        if self.error.is_some() {
            return;
        }
        if let Some(file) = &mut self.recording {
            let channel = match what {
                Published::State => Channel::State,
                Published::Patch => Channel::Patches,
            };
            let ns = at
                .and_utc()
                .timestamp_nanos_opt()
                .and_then(|n| u64::try_from(n).ok())
                .unwrap_or(0);
            if let Err(e) = file.write(channel, ns, bytes) {
                self.error = Some(format!("recording the run failed: {e}"));
            }
        }
        if let (Some((trace, out, path)), Published::State) = (&mut self.trace, what) {
            if let Some(line) = trace.line(at, bytes) {
                if let Err(e) = writeln!(out, "{line}") {
                    self.error = Some(format!("writing the trace {}: {e}", path.display()));
                }
            }
        }
    }

    /// Completes the files; the first error, if any write failed.
    fn finish(self) -> anyhow::Result<()> {
        if let Some(error) = self.error {
            anyhow::bail!(error);
        }
        if let Some(file) = self.recording {
            let messages = file.messages();
            let path = file.finish().context("complete the recording")?;
            tracing::info!(file = %path.display(), messages, "run recorded");
        }
        if let Some((_, mut out, path)) = self.trace {
            out.flush()
                .with_context(|| format!("write the trace {}", path.display()))?;
            tracing::info!(file = %path.display(), "state trace written");
        }
        Ok(())
    }
}

/// Opens the outputs a run asks for (never overwriting a file) and hands them what `run` publishes.
fn attach_outputs(
    run: &mut Exhibition,
    record: Option<&Path>,
    trace: Option<&Path>,
) -> anyhow::Result<Option<Rc<RefCell<Outputs>>>> {
    if record.is_none() && trace.is_none() {
        return Ok(None);
    }
    let mut outputs = Outputs::default();
    if let Some(path) = record {
        outputs.recording = Some(
            transhumus_recorder::file::Recording::create(path).context("cannot record the run")?,
        );
    }
    if let Some(path) = trace {
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .with_context(|| {
                format!(
                    "cannot create the trace {} (never overwritten)",
                    path.display()
                )
            })?;
        outputs.trace = Some((StateTrace::new(1.0), BufWriter::new(file), path.to_owned()));
    }
    let shared = Rc::new(RefCell::new(outputs));
    let sink = shared.clone();
    run.publish_to(Box::new(move |what, at, bytes| {
        sink.borrow_mut().take(what, at, &bytes);
    }));
    Ok(Some(shared))
}

fn simulate(
    args: &RunArgs,
    overrides: &Overrides,
    label: &str,
    record: Option<&Path>,
    trace: Option<&Path>,
) -> anyhow::Result<Exhibition> {
    let config = args
        .config(overrides)
        .context("invalid run")
        .map_err(|e| exit_error(exit::CONFIG, format!("{e:#}")))?;
    let source = args
        .source(&config.site)
        .context("invalid sap-flow source")
        .map_err(|e| exit_error(exit::DATA, format!("{e:#}")))?;
    let mut run = Exhibition::with_threads(config, source, args.threads())
        .context("cannot start the run")
        .map_err(|e| exit_error(exit::CONFIG, format!("{e:#}")))?;
    let outputs = attach_outputs(&mut run, record, trace)?;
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
    if let Some(outputs) = outputs {
        // The run keeps its sink (a handle on the same outputs): take the files out of it.
        let done = std::mem::take(&mut *outputs.borrow_mut());
        done.finish()?;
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

/// `sweep`: every set on its own thread (up to `--threads`), then the table, the JSON and the chart.
fn sweep(
    args: &RunArgs,
    mut sets: Vec<Overrides>,
    file: Option<&Path>,
    out: &Path,
) -> anyhow::Result<()> {
    if let Some(path) = file {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read the parameter sets {}", path.display()))
            .map_err(|e| exit_error(exit::DATA, format!("{e:#}")))?;
        let more = sweep::parse_sets(&text)
            .with_context(|| format!("invalid parameter sets in {}", path.display()))
            .map_err(|e| exit_error(exit::CONFIG, format!("{e:#}")))?;
        sets.extend(more);
    }
    if sets.is_empty() {
        return Err(exit_error(
            exit::CONFIG,
            sweep::SweepError::Empty.to_string(),
        ));
    }
    let mut runs = Vec::new();
    for (k, set) in sets.iter().enumerate() {
        let config = args
            .config(set)
            .with_context(|| format!("invalid run for set {}", k + 1))
            .map_err(|e| exit_error(exit::CONFIG, format!("{e:#}")))?;
        let source = args
            .source(&config.site)
            .context("invalid sap-flow source")
            .map_err(|e| exit_error(exit::DATA, format!("{e:#}")))?;
        runs.push((config, source));
    }
    let started = std::time::Instant::now();
    let threads = args.threads();
    let summaries = sweep::run_all(runs, threads)
        .context("cannot start a run")
        .map_err(|e| exit_error(exit::CONFIG, format!("{e:#}")))?;
    tracing::info!(
        sets = summaries.len(),
        threads,
        wall_s = started.elapsed().as_secs_f64(),
        "swept"
    );
    let table = sweep::table(&summaries);
    let rows: Vec<sweep::SweepRow> = summaries
        .iter()
        .enumerate()
        .map(|(k, s)| sweep::SweepRow::of(k + 1, s))
        .collect();
    let json = serde_json::json!({ "rows": rows, "summaries": summaries });
    let chart = sweep::chart(&summaries);
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    for (name, bytes) in [
        ("sweep.txt", table.clone().into_bytes()),
        ("sweep.json", format!("{json:#}\n").into_bytes()),
        ("coverage.svg", chart.svg().into_bytes()),
        ("coverage.png", chart.png()),
    ] {
        let path = out.join(name);
        std::fs::write(&path, bytes).with_context(|| format!("cannot write {}", path.display()))?;
    }
    print!("{table}");
    Ok(())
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
            trace,
        } => {
            let exhibition =
                simulate(&run, &overrides, "run", record.as_deref(), trace.as_deref())?;
            let summary = output::write(&out, &exhibition).map_err(|e| written(&out, e.into()))?;
            print!("{}", summary.table());
        }
        Command::Compare { run, a, b, out } => {
            let mut summaries: Vec<Summary> = Vec::new();
            for (label, set) in [("a", &a), ("b", &b)] {
                let exhibition = simulate(&run, set, label, None, None)?;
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
        Command::Sweep {
            run,
            sets,
            sets_file,
            out,
        } => sweep(&run, sets, sets_file.as_deref(), &out)?,
    }
    Ok(exit::OK)
}
