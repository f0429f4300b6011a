//! `sim-batch-bench`: wall time of the lockstep loop (no outputs written), for BENCHMARKS.md.
//!
//! `sim-batch-bench [--days N] [--log FILE] [--threads N] [--figures]`: one Venice day for three trees by default,
//! `--days 174` for the season. Prints the wall time per day and the speed-up over real time. Build with
//! `--release`.

use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use clap::Parser;
use transhumus_bus::{config_error, exit, exit_error, main_with, LogFormat};
use transhumus_sim_batch::cli::RunArgs;
use transhumus_sim_batch::{Exhibition, Overrides, Summary};

/// Times a batch run without writing its outputs.
#[derive(Debug, Parser)]
#[command(version)]
struct Bench {
    /// The run (as `sim-batch run`); --days defaults to 1.
    #[command(flatten)]
    run: RunArgs,
    /// Also time the summary and the four figures (SVG + PNG, in memory).
    #[arg(long)]
    figures: bool,
}

fn main() -> ExitCode {
    let bench = Bench::parse();
    main_with(LogFormat::Text, || time(bench))
}

/// Runs and times the benchmark, with `sim-batch`'s exit codes: `exit::CONFIG` for a run that cannot be
/// used, `exit::DATA` for a sap-flow source that cannot be read.
fn time(mut bench: Bench) -> anyhow::Result<u8> {
    bench.run.days.get_or_insert(1);
    let config = bench
        .run
        .config(&Overrides::default())
        .map_err(|e| config_error(format!("invalid run: {e:#}")))?;
    let source = bench
        .run
        .source(&config.site)
        .map_err(|e| exit_error(exit::DATA, format!("invalid sap-flow source: {e:#}")))?;
    let trees = config.site.agvs.len();
    let started = Instant::now();
    let threads = bench.run.threads();
    let mut run = Exhibition::with_threads(config, source, threads)
        .context("cannot start the run")
        .map_err(|e| config_error(format!("{e:#}")))?;
    run.run();
    let wall = started.elapsed().as_secs_f64();
    let days = run.days_done();
    println!(
        "{days} day(s), {trees} trees, {} steps, {} shard(s) on up to {threads} thread(s): {wall:.3} s wall, {:.3} s per day, {:.0}x real time",
        run.ticks(),
        run.shards(),
        wall / days as f64,
        run.elapsed() / wall
    );
    if bench.figures {
        let started = Instant::now();
        let summary = Summary::of(&run);
        let mut bytes = summary.to_json().len();
        for figure in [
            transhumus_sim_batch::figures::paths(&run),
            transhumus_sim_batch::figures::wheels(&run),
            transhumus_sim_batch::figures::coverage(&run),
            transhumus_sim_batch::figures::sapflow(&run),
        ] {
            bytes += figure.svg().len() + figure.png().len();
        }
        println!(
            "summary and figures: {:.3} s ({bytes} bytes)",
            started.elapsed().as_secs_f64()
        );
    }
    Ok(exit::OK)
}
