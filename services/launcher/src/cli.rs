//! Command-line flags of the `transhumus` launcher (clap derive; the doc comments are the help text).

use std::path::PathBuf;

use clap::Parser;
use transhumus_bus::LogFormat;

/// Runs a simulated installation on this machine: trajectory, sim, one Granier replay of the shipped
/// sap-flow week per tree, normaliser, is-up, and the dashboard bridge when it is built. Each is a
/// separate process; a child that crashes is restarted; Ctrl-C stops them all.
///
/// The bus is authenticated (CURVE): the launcher makes a key per process in `<run-dir>/keys` (kept
/// across runs) and the trajectory accepts only those. `transhumus keygen` makes keys for a
/// deployment.
#[derive(Parser, Debug)]
#[command(version, args_conflicts_with_subcommands = true)]
pub struct Args {
    /// A sub-command (`keygen`); without one the mesh runs.
    #[command(subcommand)]
    pub command: Option<Command_>,
    /// Site: a built-in name (venice-2015, mona-2017, lemon-demo, abattoirs-2014) or a site TOML file.
    /// On an offroad site (abattoirs-2014) the pianos run at the real pace whatever --speed says.
    #[arg(long, env = "TRANSHUMUS_SITE", default_value = "venice-2015")]
    pub site: String,
    /// Simulated seconds per wall second (1 = the real, barely perceptible pace of the trees).
    #[arg(long, env = "TRANSHUMUS_SPEED", default_value_t = 10.0)]
    pub speed: f64,
    /// Trajectory strategy: sapflow, destination or random.
    #[arg(long, default_value = "sapflow")]
    pub strategy: String,
    /// Address the trajectory binds (127.0.0.1 keeps the bus on this machine).
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: String,
    /// PULL port of the trajectory (0: a port the system picks). The ports the trajectory bound are
    /// printed on stdout as `LISTENING pull=P pub=Q audit=R` before the other children start, and
    /// every child (the trajectory's own restarts included) is given those.
    #[arg(long, default_value_t = 1337)]
    pub pull_port: u16,
    /// PUB port of the trajectory (0: a port the system picks, see --pull-port).
    #[arg(long, default_value_t = 1338)]
    pub pub_port: u16,
    /// Dashboard address (ws-bridge), used when the ws-bridge binary is present.
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub dashboard: String,
    /// Operator token the dashboard asks for before accepting commands (default: a fresh random one,
    /// printed at start).
    #[arg(long, env = "TRANSHUMUS_OPERATOR_TOKEN")]
    pub operator_token: Option<String>,
    /// Folder for the state file and the replayed log.
    #[arg(long, default_value = "transhumus-run")]
    pub run_dir: PathBuf,
    /// Sap-flow log to replay instead of the embedded week (logger format dd-mm-yy;HH:MM:SS;v1;v2;v3).
    #[arg(long)]
    pub sapflow_log: Option<PathBuf>,
    /// Do not rebuild the sibling binaries even when started through `cargo run`.
    #[arg(long)]
    pub no_build: bool,
    /// Run a plaintext bus (no keys), e.g. to plug in the original Python modules. The bus then
    /// stays on loopback unless --bind says otherwise, which the trajectory refuses without keys.
    #[arg(long)]
    pub no_keys: bool,
    /// The trajectory's audit port (every pulled patch with its verdict and sender, for the recorder;
    /// 0: a port the system picks, see --pull-port).
    #[arg(long, env = "TRANSHUMUS_AUDIT_PORT", default_value_t = 1339)]
    pub audit_port: u16,
    /// Do not run the black box (by default `record` writes hourly MCAP files and incident files into
    /// `<run-dir>/recordings` when its binary is built).
    #[arg(long)]
    pub no_record: bool,
    /// Log line format.
    #[arg(long, value_enum, default_value = "text")]
    pub log_format: LogFormat,
}

/// The launcher's sub-commands.
#[derive(clap::Subcommand, Debug)]
pub enum Command_ {
    /// Make CURVE keys for an authenticated bus: one key pair (`NAME.key`, `NAME.pub`) per name, and
    /// the trajectory's allowlist `clients.toml` of every key in the folder made this way. Existing
    /// keys are kept (rotate one by deleting its two files and running keygen again).
    Keygen(KeygenArgs),
}

/// The flags of `transhumus keygen`.
#[derive(clap::Args, Debug)]
pub struct KeygenArgs {
    /// Folder for the keys (created; keep it readable by the services only).
    #[arg(long)]
    pub out: PathBuf,
    /// Operator keys (every field, stops included): ws-bridge, send.
    #[arg(long, value_delimiter = ',')]
    pub operator: Vec<String>,
    /// Module keys (no operator field).
    #[arg(long, value_delimiter = ',')]
    pub module: Vec<String>,
    /// Viewer keys (read only).
    #[arg(long, value_delimiter = ',')]
    pub viewer: Vec<String>,
    /// Every key a built-in deployment of this site needs (the services of deploy/ and
    /// docker-compose.yml, plus `operator` and `viewer` for the staff's tools).
    #[arg(long)]
    pub site: Option<String>,
}
