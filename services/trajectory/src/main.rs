//! `trajectory`: the central process of the transhumus mesh. See the crate docs and README.md.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use transhumus_bus::{
    exit, init_tracing, parse_positive, Bus, BusOptions, Endpoints, LogFormat, Shutdown,
};
use transhumus_proto::site::Site;
use transhumus_trajectory::service::{run, LoopConfig};
use transhumus_trajectory::{persist, Strategy, Trajectory};

/// The central process of the mesh: binds PULL (patches in) and PUB (state out), merges every pushed
/// `[host, {patch}]` into the AGVs' state, runs the motion strategy each period and publishes
/// `{"<host>": state, ..., "trajectory": name}`. Maps and state survive restarts in the state file.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    /// Site: a built-in name (venice-2015, mona-2017, lemon-demo) or a path to a site TOML file.
    #[arg(long, env = "TRANSHUMUS_SITE", default_value = "venice-2015")]
    site: String,
    /// How goals are chosen: sapflow (algorithm D-3), destination (operator goals only), random.
    #[arg(
        long,
        env = "TRANSHUMUS_STRATEGY",
        value_enum,
        default_value = "sapflow"
    )]
    strategy: StrategyArg,
    /// Address to bind both sockets on (`*` for every interface, `127.0.0.1` for this machine only).
    #[arg(long, env = "TRANSHUMUS_BIND", default_value = "*")]
    bind: String,
    /// Port of the PULL socket.
    #[arg(long, env = "TRANSHUMUS_PULL_PORT", default_value_t = transhumus_bus::socket::DEFAULT_PULL_PORT)]
    pull_port: u16,
    /// Port of the PUB socket.
    #[arg(long, env = "TRANSHUMUS_PUB_PORT", default_value_t = transhumus_bus::socket::DEFAULT_PUB_PORT)]
    pub_port: u16,
    /// Largest accepted message in bytes; a peer sending more is disconnected.
    #[arg(long, env = "TRANSHUMUS_MAX_MESSAGE_SIZE", default_value_t = transhumus_bus::socket::DEFAULT_MAX_MESSAGE_SIZE)]
    max_message_size: i64,
    /// Publish period, seconds.
    #[arg(long, env = "TRANSHUMUS_PERIOD", default_value_t = 0.1, value_parser = parse_positive)]
    period: f64,
    /// Simulated seconds per wall second: 1 on site, the simulator's --speed in simulation.
    #[arg(long, env = "TRANSHUMUS_SPEED", default_value_t = 1.0, value_parser = parse_positive)]
    speed: f64,
    /// State file (maps and per-AGV state). Default: transhumus-<site>.state.json in the working directory.
    #[arg(long, env = "TRANSHUMUS_STATE_FILE")]
    state_file: Option<PathBuf>,
    /// Keep no state file at all.
    #[arg(long, conflicts_with = "state_file")]
    no_state: bool,
    /// How often the state file is rewritten, seconds.
    #[arg(long, env = "TRANSHUMUS_SAVE_EVERY", default_value_t = 10.0, value_parser = parse_positive)]
    save_every: f64,
    /// Seed of the `random` strategy.
    #[arg(long, env = "TRANSHUMUS_SEED", default_value_t = 0)]
    seed: u64,
    /// Log line format.
    #[arg(
        long,
        env = "TRANSHUMUS_LOG_FORMAT",
        value_enum,
        default_value = "text"
    )]
    log_format: LogFormat,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum StrategyArg {
    Sapflow,
    Destination,
    Random,
}

fn main() -> ExitCode {
    let args = Args::parse();
    init_tracing(args.log_format);
    match serve(args) {
        Ok(()) => ExitCode::from(exit::OK),
        Err((code, e)) => {
            tracing::error!("{e:#}");
            ExitCode::from(code)
        }
    }
}

fn serve(args: Args) -> Result<(), (u8, anyhow::Error)> {
    let site = Site::load(&args.site).map_err(|e| (exit::CONFIG, e.into()))?;
    let strategy = match args.strategy {
        StrategyArg::Sapflow => Strategy::Sapflow,
        StrategyArg::Destination => Strategy::Destination,
        StrategyArg::Random => Strategy::Random,
    };
    let state_file = (!args.no_state).then(|| {
        args.state_file
            .clone()
            .unwrap_or_else(|| PathBuf::from(format!("transhumus-{}.state.json", site.name)))
    });
    let mut trajectory = Trajectory::new(site, strategy, args.seed);
    if let Some(path) = &state_file {
        match persist::load(path) {
            Ok(Some(saved)) => {
                for warning in trajectory.restore(saved) {
                    tracing::warn!("{warning}");
                }
                tracing::info!(path = %path.display(), mission_time = trajectory.mission_time(), "state restored");
            }
            Ok(None) => tracing::info!(path = %path.display(), "no state file yet: starting fresh"),
            Err(e @ persist::PersistError::Malformed { .. }) => {
                let aside = persist::quarantine(path).map_err(|io| {
                    (
                        exit::FAILURE,
                        anyhow::anyhow!("{e}; moving it aside failed: {io}"),
                    )
                })?;
                tracing::error!(aside = %aside.display(), "{e}; kept aside, starting fresh");
            }
            Err(e) => return Err((exit::UNAVAILABLE, e.into())),
        }
    }
    let shutdown = Shutdown::install().map_err(|e| {
        (
            exit::FAILURE,
            anyhow::Error::from(e).context("install signal handlers"),
        )
    })?;
    let bus = Bus::new(
        Endpoints {
            main: args.bind.clone(),
            pull_port: args.pull_port,
            pub_port: args.pub_port,
        },
        BusOptions {
            max_message_size: args.max_message_size,
            ..BusOptions::default()
        },
    );
    let hub = bus
        .hub(&args.bind)
        .context("open the trajectory's sockets (is another trajectory running on these ports?)")
        .map_err(|e| (exit::UNAVAILABLE, e))?;
    let config = LoopConfig {
        period: Duration::from_secs_f64(args.period),
        speed: args.speed,
        state_file,
        save_every: Duration::from_secs_f64(args.save_every),
    };
    tracing::info!(
        site = %trajectory.site().name,
        strategy = strategy.name(),
        pull = args.pull_port,
        publish = args.pub_port,
        period = args.period,
        speed = args.speed,
        hosts = ?trajectory.site().all_hosts(),
        "trajectory running"
    );
    let stats =
        run(&mut trajectory, &hub, &config, &shutdown).map_err(|e| (exit::FAILURE, e.into()))?;
    tracing::info!(
        accepted = stats.accepted,
        rejected = stats.rejected,
        ticks = stats.ticks,
        "trajectory stopped, state saved"
    );
    Ok(())
}
