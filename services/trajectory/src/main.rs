//! `trajectory`: the central process of the transhumus mesh. See the crate docs and README.md.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::Parser;
use transhumus_bus::{
    exit, init_tracing, parse_positive, Bus, BusOptions, Endpoints, KeyPair, LogFormat, Security,
    Shutdown,
};
use transhumus_proto::auth::Allowlist;
use transhumus_proto::site::Site;
use transhumus_trajectory::audit::Audit;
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
    /// Default: `*` when the bus is authenticated (--key and --clients), else 127.0.0.1. Binding
    /// another address without keys needs --insecure-bus.
    #[arg(long, env = "TRANSHUMUS_BIND")]
    bind: Option<String>,
    /// This trajectory's CURVE key pair (from `transhumus keygen`): the bus is then authenticated and
    /// encrypted, and only the keys listed in --clients may connect.
    #[arg(long, env = "TRANSHUMUS_KEY", requires = "clients")]
    key: Option<PathBuf>,
    /// Allowlist of client public keys with their roles (operator, module, viewer); see README,
    /// Security.
    #[arg(long, env = "TRANSHUMUS_CLIENTS", requires = "key")]
    clients: Option<PathBuf>,
    /// Allow binding a non-loopback address without keys: anybody on the network may then push
    /// anything, operator stops included (the original installation's plaintext bus). Logged every
    /// minute.
    #[arg(long, env = "TRANSHUMUS_INSECURE_BUS")]
    insecure_bus: bool,
    /// Port of the PULL socket.
    #[arg(long, env = "TRANSHUMUS_PULL_PORT", default_value_t = transhumus_bus::socket::DEFAULT_PULL_PORT)]
    pull_port: u16,
    /// Port of the PUB socket.
    #[arg(long, env = "TRANSHUMUS_PUB_PORT", default_value_t = transhumus_bus::socket::DEFAULT_PUB_PORT)]
    pub_port: u16,
    /// Port of the audit PUB socket: every pushed frame, merged or refused (with the reason), with its
    /// sender's address and key name (see proto/schema/audit.schema.json). Bound like the state
    /// socket, with the same keys. 0: no audit. A port that cannot be bound is logged as an error and
    /// the trajectory runs without audit (the audit never keeps the trees from moving).
    #[arg(long, env = "TRANSHUMUS_AUDIT_PORT", default_value_t = transhumus_bus::socket::DEFAULT_AUDIT_PORT)]
    audit_port: u16,
    /// Largest accepted patch in bytes; a peer sending more is disconnected before it is read.
    #[arg(long, env = "TRANSHUMUS_MAX_PATCH_SIZE", default_value_t = transhumus_bus::socket::DEFAULT_MAX_PATCH_SIZE)]
    max_patch_size: i64,
    /// Bytes of pushed input held per connection before libzmq stops reading it (the queue length
    /// is this divided by --max-patch-size).
    #[arg(long, env = "TRANSHUMUS_PULL_QUEUE_BYTES", default_value_t = transhumus_bus::socket::DEFAULT_PULL_QUEUE_BYTES)]
    pull_queue_bytes: i64,
    /// Publish period, seconds.
    #[arg(long, env = "TRANSHUMUS_PERIOD", default_value_t = 0.1, value_parser = parse_positive)]
    period: f64,
    /// Simulated seconds per wall second: 1 on site, the simulator's --speed in simulation.
    #[arg(long, env = "TRANSHUMUS_SPEED", default_value_t = 1.0, value_parser = parse_positive)]
    speed: f64,
    /// State file (maps and per-AGV state). Default: `transhumus-SITE.state.json` in the working directory.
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

/// Whether `bind` names only this machine.
fn is_loopback(bind: &str) -> bool {
    let host = bind.trim_start_matches('[').trim_end_matches(']');
    host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

fn security(args: &Args) -> Result<Security, (u8, anyhow::Error)> {
    let config = |e: anyhow::Error| (exit::CONFIG, e);
    let (Some(key), Some(clients)) = (&args.key, &args.clients) else {
        return Ok(Security::Plain);
    };
    let own = KeyPair::load(key).map_err(|e| config(e.into()))?;
    let text = std::fs::read_to_string(clients)
        .with_context(|| format!("read allowlist {}", clients.display()))
        .map_err(config)?;
    let clients_list = Allowlist::parse(&text)
        .with_context(|| clients.display().to_string())
        .map_err(config)?;
    if clients_list.is_empty() {
        return Err(config(anyhow::anyhow!(
            "allowlist {} lists no client: nobody could connect",
            clients.display()
        )));
    }
    Ok(Security::Server {
        own,
        clients: clients_list,
    })
}

fn serve(args: Args) -> Result<(), (u8, anyhow::Error)> {
    let site = Site::load(&args.site).map_err(|e| (exit::CONFIG, e.into()))?;
    let strategy = match args.strategy {
        StrategyArg::Sapflow => Strategy::Sapflow,
        StrategyArg::Destination => Strategy::Destination,
        StrategyArg::Random => Strategy::Random,
    };
    let security = security(&args)?;
    let bind = args.bind.clone().unwrap_or_else(|| {
        if security.is_authenticated() {
            "*"
        } else {
            "127.0.0.1"
        }
        .to_owned()
    });
    let insecure_warning = if !security.is_authenticated() && !is_loopback(&bind) {
        if !args.insecure_bus {
            return Err((
                exit::CONFIG,
                anyhow::anyhow!(
                    "refusing to bind `{bind}` without keys: anybody on that network could push \
                     anything, operator stops included. Give --key and --clients (see `transhumus \
                     keygen`), bind 127.0.0.1, or pass --insecure-bus to accept the risk"
                ),
            ));
        }
        Some(format!(
            "INSECURE BUS: bound on `{bind}` without authentication (--insecure-bus): anybody who \
             reaches ports {} and {} can push any patch, lift any stop and read the whole state",
            args.pull_port, args.pub_port
        ))
    } else {
        None
    };
    let state_file = (!args.no_state).then(|| {
        args.state_file
            .clone()
            .unwrap_or_else(|| PathBuf::from(format!("transhumus-{}.state.json", site.name)))
    });
    let mut trajectory = Trajectory::new(site, strategy, args.seed);
    if let Some(path) = &state_file {
        restore_state(&mut trajectory, path);
    }
    let shutdown = Shutdown::install().map_err(|e| {
        (
            exit::FAILURE,
            anyhow::Error::from(e).context("install signal handlers"),
        )
    })?;
    let clients = match &security {
        Security::Server { clients, .. } => Some(clients.clone()),
        _ => None,
    };
    let bus = Bus::new(
        Endpoints {
            main: bind.clone(),
            pull_port: args.pull_port,
            pub_port: args.pub_port,
        },
        BusOptions {
            max_message_size: args.max_patch_size,
            pull_queue: BusOptions::pull_queue_for(args.pull_queue_bytes, args.max_patch_size),
            security,
            ..BusOptions::default()
        },
    );
    let hub = bus
        .hub(&bind)
        .context("open the trajectory's sockets (is another trajectory running on these ports?)")
        .map_err(|e| (exit::UNAVAILABLE, e))?;
    let audit = open_audit(&bus, &bind, args.audit_port);
    let authenticated = clients.is_some();
    let config = LoopConfig {
        period: Duration::from_secs_f64(args.period),
        speed: args.speed,
        state_file,
        save_every: Duration::from_secs_f64(args.save_every),
        clients,
        insecure_warning,
    };
    tracing::info!(
        site = %trajectory.site().name,
        strategy = strategy.name(),
        bind = %bind,
        authenticated,
        pull = args.pull_port,
        publish = args.pub_port,
        audit = audit.is_some().then_some(args.audit_port),
        period = args.period,
        speed = args.speed,
        hosts = ?trajectory.site().all_hosts(),
        "trajectory running"
    );
    let stats = run(&mut trajectory, &hub, audit.as_ref(), &config, &shutdown)
        .map_err(|e| (exit::FAILURE, e.into()))?;
    tracing::info!(
        accepted = stats.accepted,
        rejected = stats.rejected,
        unauthorised = stats.unauthorised,
        ticks = stats.ticks,
        "trajectory stopped, state saved"
    );
    Ok(())
}

/// The audit socket, or `None` (port 0, or a port that cannot be bound: logged, not fatal).
fn open_audit(bus: &Bus, bind: &str, port: u16) -> Option<Audit> {
    if port == 0 {
        return None;
    }
    match bus.publisher(bind, port, transhumus_bus::socket::RECORDING_QUEUE) {
        Ok(publisher) => Some(Audit::new(publisher)),
        Err(e) => {
            tracing::error!(
                port,
                "cannot open the audit socket, running WITHOUT audit of inputs (recorders will see no \
                 patches): {e}"
            );
            None
        }
    }
}

/// Restores the state file, failing safe: a file that cannot be read or trusted is kept for
/// inspection and every host starts stopped (held until an operator resumes it), never a silent
/// fresh start that would set a stopped tree moving.
fn restore_state(trajectory: &mut Trajectory, path: &std::path::Path) {
    match persist::load(path) {
        Ok(Some(saved)) => {
            for warning in trajectory.restore(saved) {
                tracing::warn!("{warning}");
            }
            tracing::info!(path = %path.display(), mission_time = trajectory.mission_time(), "state restored");
        }
        Ok(None) => tracing::info!(path = %path.display(), "no state file yet: starting fresh"),
        Err(e) => {
            let kept = match persist::quarantine(path) {
                Ok(aside) => format!("kept as {}", aside.display()),
                Err(io) => format!("left in place (moving it aside failed: {io})"),
            };
            let reason = format!("{e}; {kept}");
            trajectory.hold_all(&format!(
                "state file unusable at start ({reason}): every host held stopped until an operator resumes it"
            ));
            tracing::error!(
                path = %path.display(),
                "{reason}: every host starts STOPPED (held); resume each one from the dashboard once checked"
            );
        }
    }
}
