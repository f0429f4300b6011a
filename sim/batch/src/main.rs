//! `sim-batch`: whole days and seasons of the trees in virtual time (see the crate docs and README).

use std::io::IsTerminal;

use anyhow::Context;
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use transhumus_batch::cli::{Cli, Command, RunArgs};
use transhumus_batch::summary::side_by_side;
use transhumus_batch::{output, Exhibition, Overrides, Summary};

/// Steps between two progress-bar updates (one simulated hour at dt = 1 s).
const PROGRESS_CHUNK: u64 = 3_600;

fn simulate(args: &RunArgs, overrides: &Overrides, label: &str) -> anyhow::Result<Exhibition> {
    let config = args.config(overrides).context("invalid run")?;
    let source = args
        .source(&config.site)
        .context("invalid sap-flow source")?;
    let mut run = Exhibition::new(config, source).context("cannot start the run")?;
    let bar = if args.quiet || !std::io::stderr().is_terminal() {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(run.total_ticks())
    };
    bar.set_style(
        ProgressStyle::with_template("{prefix} {bar:40} {percent:>3}% simulated {msg} eta {eta}")
            .context("progress template")?,
    );
    bar.set_prefix(label.to_owned());
    let started = std::time::Instant::now();
    while run.advance(PROGRESS_CHUNK) > 0 {
        bar.set_position(run.ticks());
        bar.set_message(format!("day {}", run.days_done() + 1));
    }
    bar.finish_and_clear();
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

fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    match Cli::parse().command {
        Command::Run {
            run,
            overrides,
            out,
        } => {
            let exhibition = simulate(&run, &overrides, "run")?;
            let summary = output::write(&out, &exhibition)
                .with_context(|| format!("writing {}", out.display()))?;
            print!("{}", summary.table());
        }
        Command::Compare { run, a, b, out } => {
            let mut summaries: Vec<Summary> = Vec::new();
            for (label, set) in [("a", &a), ("b", &b)] {
                let exhibition = simulate(&run, set, label)?;
                summaries.push(match &out {
                    Some(dir) => output::write(&dir.join(label), &exhibition)
                        .with_context(|| format!("writing {}", dir.join(label).display()))?,
                    None => Summary::of(&exhibition),
                });
            }
            print!("{}", side_by_side(&summaries[0], &summaries[1]));
        }
    }
    Ok(())
}
