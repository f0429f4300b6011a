//! `granier-serial`: the Granier probe logger on a serial line (see the crate docs and README.md).

use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use transhumus_bus::{config_error, exit, main_with, Shutdown};
use transhumus_granier_protocol::ProbeRange;
use transhumus_granier_serial::cli::Args;
use transhumus_granier_serial::service::{run, Config};
use transhumus_proto::site::Site;
use transhumus_proto::Patch;

fn main() -> ExitCode {
    let args = Args::parse();
    main_with(args.bus.log_format, || start(&args))
}

fn start(args: &Args) -> anyhow::Result<u8> {
    let site = Site::load(&args.site).map_err(config_error)?;
    let [lo, hi] = site.probe_range;
    let range = ProbeRange::new(args.min.unwrap_or(lo), args.max.unwrap_or(hi))
        .map_err(|e| config_error(format!("--min/--max: {e}")))?;
    let shutdown = Shutdown::install().context("install signal handlers")?;
    let Some(bus) = args.bus.connect(&shutdown) else {
        return Ok(exit::OK);
    };
    let pusher = bus.pusher().context("open the push socket")?;
    let config = Config {
        device: args.device.clone(),
        baud: args.baud,
        range,
        log: args.log_path(),
    };
    let host = args.host;
    tracing::info!(host, device = %config.device.display(), log = %config.log.display(), min = range.min(), max = range.max(), "granier-serial starting");
    let counters = run(&config, &shutdown, |values, counters| {
        let patch = Patch::new()
            .granier(values)
            .with_field("granier_skipped", counters.skipped() as i64);
        if let Err(e) = pusher.send(host, &patch) {
            tracing::warn!(host, "granier not pushed: {e}");
        }
    })
    .with_context(|| format!("open the day's log {}", config.log.display()))?;
    tracing::info!(
        host,
        valid = counters.valid,
        pushed = counters.pushed,
        bad_date = counters.bad_date,
        malformed = counters.malformed,
        out_of_range = counters.out_of_range,
        opened = counters.opened,
        "granier-serial done"
    );
    drop(pusher);
    drop(bus);
    Ok(exit::OK)
}
