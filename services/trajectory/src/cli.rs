//! Command-line flags of the `trajectory` binary (clap derive; the doc comments are the help text).

use std::path::PathBuf;

use clap::Parser;
use transhumus_bus::{parse_positive, LogFormat};

use crate::Strategy;

/// The central process of the mesh: binds PULL (patches in) and PUB (state out), merges every pushed
/// `[host, {patch}]` into the AGVs' state, runs the motion strategy each period and publishes
/// `{"<host>": state, ..., "trajectory": name}`. Maps and state survive restarts in the state file.
#[derive(Parser, Debug)]
#[command(name = "trajectory", version)]
pub struct Cli {
    /// Site: a built-in name (venice-2015, mona-2017, lemon-demo) or a path to a site TOML file.
    #[arg(long, env = "TRANSHUMUS_SITE", default_value = "venice-2015")]
    pub site: String,
    /// How goals are chosen: sapflow (algorithm D-3), destination (operator goals only), random.
    #[arg(
        long,
        env = "TRANSHUMUS_STRATEGY",
        value_enum,
        default_value = "sapflow"
    )]
    pub strategy: StrategyArg,
    /// Address to bind both sockets on (`*` for every interface, `127.0.0.1` for this machine only).
    /// Default: `*` when the bus is authenticated (--key and --clients), else 127.0.0.1. Binding
    /// another address without keys needs --insecure-bus.
    #[arg(long, env = "TRANSHUMUS_BIND")]
    pub bind: Option<String>,
    /// This trajectory's CURVE key pair (from `transhumus keygen`): the bus is then authenticated and
    /// encrypted, and only the keys listed in --clients may connect.
    #[arg(long, env = "TRANSHUMUS_KEY", requires = "clients")]
    pub key: Option<PathBuf>,
    /// Allowlist of client public keys with their roles (operator, module, viewer); see README,
    /// Security.
    #[arg(long, env = "TRANSHUMUS_CLIENTS", requires = "key")]
    pub clients: Option<PathBuf>,
    /// Allow binding a non-loopback address without keys: anybody on the network may then push
    /// anything, operator stops included (the original installation's plaintext bus). Logged every
    /// minute.
    #[arg(long, env = "TRANSHUMUS_INSECURE_BUS")]
    pub insecure_bus: bool,
    /// Port of the PULL socket (0: an ephemeral port; the bound ports are printed on stdout as
    /// `LISTENING pull=P pub=Q audit=R`).
    #[arg(long, env = "TRANSHUMUS_PULL_PORT", default_value_t = transhumus_bus::socket::DEFAULT_PULL_PORT)]
    pub pull_port: u16,
    /// Port of the PUB socket (0: an ephemeral port, see --pull-port).
    #[arg(long, env = "TRANSHUMUS_PUB_PORT", default_value_t = transhumus_bus::socket::DEFAULT_PUB_PORT)]
    pub pub_port: u16,
    /// Port of the audit PUB socket: every pushed frame, merged or refused (with the reason), with its
    /// sender's address and key name (see proto/schema/audit.schema.json). Bound like the state
    /// socket, with the same keys. `off`: no audit. 0: an ephemeral port, printed as `audit=R` in the
    /// LISTENING line (like --pull-port; before December 2026, 0 meant no audit: say `off` now). A
    /// port that cannot be bound is logged as an error and the trajectory runs without audit (the
    /// audit never keeps the trees from moving; the LISTENING line then says `audit=0`).
    #[arg(
        long,
        env = "TRANSHUMUS_AUDIT_PORT",
        default_value_t = AuditPort::Port(transhumus_bus::socket::DEFAULT_AUDIT_PORT),
        value_parser = parse_audit_port
    )]
    pub audit_port: AuditPort,
    /// Largest accepted patch in bytes; a peer sending more is disconnected before it is read.
    #[arg(long, env = "TRANSHUMUS_MAX_PATCH_SIZE", default_value_t = transhumus_bus::socket::DEFAULT_MAX_PATCH_SIZE)]
    pub max_patch_size: i64,
    /// Bytes of pushed input held per connection before libzmq stops reading it (the queue length
    /// is this divided by --max-patch-size).
    #[arg(long, env = "TRANSHUMUS_PULL_QUEUE_BYTES", default_value_t = transhumus_bus::socket::DEFAULT_PULL_QUEUE_BYTES)]
    pub pull_queue_bytes: i64,
    /// Publish period, seconds.
    #[arg(long, env = "TRANSHUMUS_PERIOD", default_value_t = 0.1, value_parser = parse_positive)]
    pub period: f64,
    /// Simulated seconds per wall second: 1 on site, the simulator's --speed in simulation.
    #[arg(long, env = "TRANSHUMUS_SPEED", default_value_t = 1.0, value_parser = parse_positive)]
    pub speed: f64,
    /// State file (maps and per-AGV state). Default: `transhumus-SITE.state.json` in the working directory.
    #[arg(long, env = "TRANSHUMUS_STATE_FILE")]
    pub state_file: Option<PathBuf>,
    /// Keep no state file at all.
    #[arg(long, conflicts_with = "state_file")]
    pub no_state: bool,
    /// How often the state file is rewritten, seconds.
    #[arg(long, env = "TRANSHUMUS_SAVE_EVERY", default_value_t = 10.0, value_parser = parse_positive)]
    pub save_every: f64,
    /// Seed of the `random` strategy.
    #[arg(long, env = "TRANSHUMUS_SEED", default_value_t = 0)]
    pub seed: u64,
    /// Log line format.
    #[arg(
        long,
        env = "TRANSHUMUS_LOG_FORMAT",
        value_enum,
        default_value = "text"
    )]
    pub log_format: LogFormat,
}

/// The `--strategy` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StrategyArg {
    /// Algorithm D-3 from the sap flow.
    Sapflow,
    /// Operator destinations only.
    Destination,
    /// Seeded random goals.
    Random,
}

impl StrategyArg {
    /// The strategy the core runs.
    pub fn strategy(self) -> Strategy {
        match self {
            StrategyArg::Sapflow => Strategy::Sapflow,
            StrategyArg::Destination => Strategy::Destination,
            StrategyArg::Random => Strategy::Random,
        }
    }
}

/// The `--audit-port` value: a port (0: one the system picks) or `off`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AuditPort {
    /// No audit socket.
    Off,
    /// Bind the audit socket on this port (0: an ephemeral port).
    Port(u16),
}

impl std::fmt::Display for AuditPort {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AuditPort::Off => f.write_str("off"),
            AuditPort::Port(port) => write!(f, "{port}"),
        }
    }
}

/// Reads `--audit-port`: `off`, or a port number (0: ephemeral).
pub fn parse_audit_port(value: &str) -> Result<AuditPort, String> {
    if value.eq_ignore_ascii_case("off") {
        return Ok(AuditPort::Off);
    }
    value.parse().map(AuditPort::Port).map_err(|_| {
        format!("`{value}` is neither a port (0 to 65535; 0: one the system picks) nor `off`")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_audit_port_is_a_port_zero_for_ephemeral_or_off() {
        assert_eq!(parse_audit_port("1339"), Ok(AuditPort::Port(1339)));
        assert_eq!(parse_audit_port("0"), Ok(AuditPort::Port(0)));
        assert_eq!(parse_audit_port("off"), Ok(AuditPort::Off));
        assert_eq!(parse_audit_port("OFF"), Ok(AuditPort::Off));
        let error = parse_audit_port("none").expect_err("not a port");
        assert!(error.contains("`none`") && error.contains("off"), "{error}");
        assert!(parse_audit_port("70000").is_err());
        assert_eq!(AuditPort::Off.to_string(), "off");
        assert_eq!(AuditPort::Port(4339).to_string(), "4339");
        let cli = Cli::try_parse_from(["trajectory"]).expect("defaults");
        assert_eq!(cli.audit_port, AuditPort::Port(1339));
        let cli = Cli::try_parse_from(["trajectory", "--audit-port", "off"]).expect("off");
        assert_eq!(cli.audit_port, AuditPort::Off);
    }
}
