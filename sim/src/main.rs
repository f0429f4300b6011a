//! `sim`: simulated AGVs and localisation on the transhumus bus (see the crate docs and README.md).

use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use transhumus_bus::{exit, init_tracing, CommonArgs, Shutdown};
use transhumus_proto::site::Site;
use transhumus_proto::HostId;
use transhumus_sim::service::{run, Config};
use transhumus_sim::{PoseNoise, Simulator, TimeScale};

/// Simulated AGVs and localisation system: executes the trajectory's turret targets the way the AGV
/// software does (stop, back, boost, reversal, slew limits), integrates each platform's pose from its
/// three turrets, and pushes x, y, a, vm, tm, nt, reversed, vc, tc, last_seen_agv, status and errors.
#[derive(Debug, Parser)]
#[command(name = "sim", version)]
struct Args {
    /// Site to simulate: a built-in name (venice-2015, mona-2017) or the path of a site file.
    #[arg(long, env = "TRANSHUMUS_SITE", default_value = "venice-2015")]
    site: String,
    /// Hosts to simulate, comma-separated (default: every AGV of the site).
    #[arg(long, value_delimiter = ',')]
    hosts: Vec<HostId>,
    /// Simulated seconds per wall second (> 0) for every motion; the order watchdog stays on the wall clock.
    #[arg(long, env = "TRANSHUMUS_SPEED", default_value = "1")]
    speed: TimeScale,
    /// Wall-clock seconds between two steps and two pushes.
    #[arg(long, default_value = "0.1", value_parser = parse_period)]
    period: Duration,
    /// Seed of the pose noise generator (default: random, logged at start so the run can be replayed).
    #[arg(long)]
    seed: Option<u64>,
    /// Standard deviation of the noise added to the reported x and y, metres.
    #[arg(long, default_value_t = 0.0)]
    pose_noise: f64,
    #[command(flatten)]
    bus: CommonArgs,
}

fn parse_period(text: &str) -> Result<Duration, String> {
    let seconds: f64 = text
        .parse()
        .map_err(|e| format!("not a number of seconds: {e}"))?;
    Duration::try_from_secs_f64(seconds)
        .ok()
        .filter(|d| !d.is_zero())
        .ok_or_else(|| format!("period must be a positive number of seconds, got {text}"))
}

fn simulator(args: &Args, seed: u64) -> anyhow::Result<Simulator> {
    let site = Site::load(&args.site).context("cannot load the site")?;
    let noise = PoseNoise::new(args.pose_noise, seed).context("bad --pose-noise")?;
    let sim = Simulator::new(&site, &args.hosts, noise).context("bad --hosts")?;
    for (host, p) in sim.platforms() {
        tracing::info!(
            host,
            x = p.pose.x,
            y = p.pose.y,
            a = p.pose.a,
            "simulating AGV at its start pose"
        );
    }
    Ok(sim)
}

fn main() -> ExitCode {
    let args = Args::parse();
    init_tracing(args.bus.log_format);
    let seed = args.seed.unwrap_or_else(rand::random);
    let sim = match simulator(&args, seed) {
        Ok(sim) => sim,
        Err(e) => {
            tracing::error!("{e:#}");
            return ExitCode::from(exit::CONFIG);
        }
    };
    let config = Config {
        period: args.period,
        speed: args.speed,
    };
    tracing::info!(site = args.site, speed = config.speed.factor(), period = ?config.period, seed,
        pose_noise = args.pose_noise, main = args.bus.main, "sim starting");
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
    match run(&config, sim, &bus, &shutdown) {
        Ok(()) => ExitCode::from(exit::OK),
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::from(exit::UNAVAILABLE)
        }
    }
}
