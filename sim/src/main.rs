//! `sim`: simulated AGVs and localisation on the transhumus bus (see the crate docs and README.md).

use std::process::ExitCode;

use clap::Parser;
use transhumus_bus::{exit, init_tracing, Shutdown};
use transhumus_sim::cli::Args;
use transhumus_sim::service::run;

fn main() -> ExitCode {
    let args = Args::parse();
    init_tracing(args.bus.log_format);
    let seed = args.seed.unwrap_or_else(rand::random);
    let sims = match args.setup(seed) {
        Ok(sims) => sims,
        Err(e) => {
            tracing::error!("cannot start the simulation: {e}");
            return ExitCode::from(exit::CONFIG);
        }
    };
    for (host, p) in sims.trees.iter().flat_map(|sim| sim.platforms()) {
        let (x, y, a) = (p.pose.x, p.pose.y, p.pose.a);
        tracing::info!(host, x, y, a, "simulating AGV from its start pose");
    }
    for reading in sims.pianos.iter().flat_map(|world| world.readings()) {
        let (host, x, y, a) = (
            reading.host,
            reading.pose.x,
            reading.pose.y,
            reading.pose.heading,
        );
        tracing::info!(
            host,
            piano = reading.name,
            x,
            y,
            a,
            "simulating piano from its start pose"
        );
    }
    if let Some(walk) = &sims.visitors {
        tracing::info!(visitors = walk.count(), "simulating visitors");
    }
    let config = args.config();
    tracing::info!(
        site = args.site,
        speed = config.speed.factor(),
        period = ?config.period,
        seed,
        pose_noise = args.pose_noise,
        main = args.bus.main,
        "sim starting"
    );
    let shutdown = match Shutdown::install() {
        Ok(shutdown) => shutdown,
        Err(e) => {
            tracing::error!("cannot install signal handlers: {e}");
            return ExitCode::from(exit::FAILURE);
        }
    };
    let Some(bus) = args.bus.connect(&shutdown) else {
        return ExitCode::from(exit::OK);
    };
    match run(&config, sims, &bus, &shutdown) {
        Ok(()) => ExitCode::from(exit::OK),
        Err(e) => {
            tracing::error!("bus failure: {e}");
            ExitCode::from(exit::UNAVAILABLE)
        }
    }
}
