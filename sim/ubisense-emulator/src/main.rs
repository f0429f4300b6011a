//! `ubisense-emulator`: the Ubisense module's feed for `uwb` (see the crate docs and README.md).

use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use transhumus_bus::{config_error, exit, main_with, Shutdown};
use transhumus_proto::site::Site;
use transhumus_ubisense_emulator::cli::{Args, Source};
use transhumus_ubisense_emulator::service::{run, Poses};
use transhumus_ubisense_emulator::Scene;
use transhumus_ubisense_protocol::UwbConfig;

fn main() -> ExitCode {
    let args = Args::parse();
    main_with(args.bus.log_format, || start(&args))
}

fn start(args: &Args) -> anyhow::Result<u8> {
    let site = Site::load(&args.site).map_err(|e| config_error(format!("load the site: {e}")))?;
    let hosts = if args.hosts.is_empty() {
        site.hosts()
    } else {
        args.hosts.clone()
    };
    let config = match &args.config {
        Some(path) => UwbConfig::load(path).map_err(config_error)?,
        None => UwbConfig::default_for(&hosts).map_err(config_error)?,
    };
    let shutdown = Shutdown::install().context("install signal handlers")?;
    let poses = match args.source {
        Source::Script => {
            let starts = hosts
                .iter()
                .map(|h| {
                    site.agv(*h)
                        .map(|a| (*h, a.start_pose()))
                        .ok_or_else(|| config_error(format!("host {h} is not an AGV of the site")))
                })
                .collect::<anyhow::Result<_>>()?;
            Poses::Script(starts, args.script_radius, args.script_speed)
        }
        Source::Bus => {
            let Some(bus) = args.bus.connect(&shutdown) else {
                return Ok(exit::OK);
            };
            Poses::Bus(
                bus.subscriber().context("subscribe to the trajectory")?,
                hosts.clone(),
                args.truth_prefix.clone(),
            )
        }
    };
    tracing::info!(connect = %args.connect, source = ?args.source, ?hosts, faults = ?args.faults(), "ubisense-emulator starting");
    let scene = Scene::new(config, args.faults(), args.seed);
    run(args.connect, scene, poses, args.round_period(), &shutdown);
    Ok(exit::OK)
}
