//! `transhumus`: the embedded default. Starts a whole simulated mesh on this machine as separate
//! processes (trajectory, sim, one Granier replay per tree, normaliser, is-up, and the dashboard bridge
//! when it is built; on an *offroad* site the synthetic wind and the offroad planner instead of the
//! replays), restarts a child that crashes, and stops everything on Ctrl-C.
//!
//! It is a supervisor for a laptop or a demo, not a deployment tool: on site each service runs under
//! systemd or Docker on its own machine.
//!
//! # Layout
//! - [`plan`]: which processes a site needs, with their flags (pure, unit-tested).
//! - [`Backoff`]: how long to wait before restarting a child that exited (pure).
//! - [`start_trajectory`]: the trajectory first, and the ports it bound ([`parse_listening`]).
//! - [`supervise`]: spawning, log prefixing, restarts and shutdown.
//! - [`keyset`]: the CURVE keys of an authenticated mesh and the trajectory's allowlist.
//! - [`keygen`]: `transhumus keygen`, the keys of a deployment.
//! - [`launch`]: the binary's default command: build, start, print, supervise.
//! - [`cli`]: the binary's flags.

pub mod cli;
pub mod keygen;
pub mod keyset;
pub mod launch;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use transhumus_bus::Shutdown;
use transhumus_proto::site::Site;

/// The sap-flow log the simulated Biennale replays (shipped in `data/sapflow/`, see data/README.md).
pub const EMBEDDED_SAPFLOW_LOG: &str =
    include_str!("../../../data/sapflow/hyytiala-2016-07-25_31.log");

/// The packages whose binaries the simulated mesh runs (built by `cargo run -p transhumus`).
pub const MESH_PACKAGES: &[&str] = &[
    "transhumus-trajectory",
    "transhumus-sim",
    "transhumus-granier",
    "transhumus-normaliser",
    "transhumus-is-up",
    "transhumus-tools",
    "transhumus-ws-bridge",
    "transhumus-wind",
    "transhumus-offroad-service",
    "transhumus-recorder",
];

/// Seed of the synthetic gusty wind on an offroad site (the same seed gives the same wind, hence the
/// same motion: the artist's rule).
pub const OFFROAD_WIND_SEED: u64 = 2014;
/// Mean speed of that wind, m/s.
pub const OFFROAD_WIND_MEAN_M_S: f64 = 4.0;

/// One process to run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChildSpec {
    /// Short name used in log prefixes (`granier-2`).
    pub name: String,
    /// Binary name, looked up beside the launcher's own executable.
    pub program: String,
    /// Arguments.
    pub args: Vec<String>,
}

/// What the mesh is made of.
#[derive(Debug, Clone)]
pub struct MeshConfig {
    /// Site name or path.
    pub site: String,
    /// Simulated seconds per wall second, for every child that has a clock of motion.
    pub speed: f64,
    /// Address the trajectory binds.
    pub bind: String,
    /// Host the modules connect to.
    pub main: String,
    /// PULL port.
    pub pull_port: u16,
    /// PUB port.
    pub pub_port: u16,
    /// Trajectory strategy.
    pub strategy: String,
    /// State file of the trajectory.
    pub state_file: PathBuf,
    /// The sap-flow log replayed by every tree.
    pub sapflow_log: PathBuf,
    /// Dashboard address (`ws-bridge --listen`), when the bridge is part of the mesh.
    pub dashboard: Option<String>,
    /// Operator token the dashboard requires for commands.
    pub operator_token: String,
    /// Folder of the bus keys ([`keyset`]); `None` runs a plaintext bus.
    pub keys: Option<PathBuf>,
    /// The trajectory's audit port (every pulled patch with its verdict and sender).
    pub audit_port: u16,
    /// Folder of the black box's recordings (`record`: hourly MCAP files, `incidents/`); `None`
    /// records nothing.
    pub recordings: Option<PathBuf>,
    /// The dashboard's shared alert board (`ws-bridge --alerts-state`), kept across restarts.
    pub alerts_state: Option<PathBuf>,
}

/// Name of the operator key the launcher makes for `send` (and any staff tool).
pub const OPERATOR_KEY_NAME: &str = "operator";
/// Name of the viewer key the launcher makes for `tap`.
pub const VIEWER_KEY_NAME: &str = "viewer";

/// The keys a planned mesh needs: one per child (ws-bridge an operator, each Granier replay a module
/// limited to its tree, the others modules), plus an operator key for `send` and a viewer key for `tap`.
pub fn key_specs(children: &[ChildSpec]) -> Vec<keyset::KeySpec> {
    use transhumus_proto::auth::Role;
    let mut specs: Vec<keyset::KeySpec> = children
        .iter()
        .filter(|c| c.name != keyset::SERVER_KEY_NAME)
        .map(|c| {
            let host = c
                .name
                .strip_prefix("granier-")
                .and_then(|h| h.parse::<transhumus_proto::HostId>().ok());
            match (c.name.as_str(), host) {
                ("ws-bridge", _) => keyset::KeySpec::new(&c.name, Role::Operator),
                // The black box reads the state and the audit, and pushes nothing.
                ("recorder", _) => keyset::KeySpec::new(&c.name, Role::Viewer),
                (_, Some(host)) => keyset::KeySpec {
                    name: c.name.clone(),
                    role: Role::Module,
                    hosts: Some(vec![host]),
                },
                _ => keyset::KeySpec::new(&c.name, Role::Module),
            }
        })
        .collect();
    specs.push(keyset::KeySpec::new(OPERATOR_KEY_NAME, Role::Operator));
    specs.push(keyset::KeySpec::new(VIEWER_KEY_NAME, Role::Viewer));
    specs
}

/// Adds the key flags to every child of a mesh whose keys are in `dir`.
fn with_keys(children: &mut [ChildSpec], dir: &Path) {
    let folder = keyset::KeyFolder {
        dir: dir.to_owned(),
    };
    for child in children {
        let (key, other) = if child.name == keyset::SERVER_KEY_NAME {
            (
                folder.key(keyset::SERVER_KEY_NAME),
                [
                    "--clients".to_owned(),
                    folder.allowlist().display().to_string(),
                ],
            )
        } else {
            (
                folder.key(&child.name),
                [
                    "--server-key".to_owned(),
                    folder.public(keyset::SERVER_KEY_NAME).display().to_string(),
                ],
            )
        };
        child.args.push("--key".into());
        child.args.push(key.display().to_string());
        child.args.extend(other);
    }
}

/// Recorded hours between two replayed trees' start offsets, so each tree lives a different day.
pub const REPLAY_OFFSET_HOURS: usize = 48;
/// Every replay starts at 08:00 of its day, when sap flow starts to rise (the log begins at midnight).
pub const REPLAY_FIRST_HOUR: usize = 8;

/// The processes of a simulated mesh for `site`, in start order (trajectory first).
pub fn plan(config: &MeshConfig, site: &Site) -> Vec<ChildSpec> {
    let bus = [
        "--main".to_owned(),
        config.main.clone(),
        "--pull-port".to_owned(),
        config.pull_port.to_string(),
        "--pub-port".to_owned(),
        config.pub_port.to_string(),
    ];
    let offroad = site.offroad.is_some();
    // Pianos move at the real pace: the planner's safety layer looks one real period ahead.
    let speed = if offroad {
        "1".to_owned()
    } else {
        config.speed.to_string()
    };
    let with_bus = |mut args: Vec<String>| {
        args.extend(bus.iter().cloned());
        args
    };
    let mut children = vec![ChildSpec {
        name: "trajectory".into(),
        program: "trajectory".into(),
        args: vec![
            "--site".into(),
            config.site.clone(),
            "--strategy".into(),
            config.strategy.clone(),
            "--bind".into(),
            config.bind.clone(),
            "--pull-port".into(),
            config.pull_port.to_string(),
            "--pub-port".into(),
            config.pub_port.to_string(),
            "--speed".into(),
            speed.clone(),
            "--state-file".into(),
            config.state_file.display().to_string(),
            "--audit-port".into(),
            config.audit_port.to_string(),
        ],
    }];
    children.push(ChildSpec {
        name: "sim".into(),
        program: "sim".into(),
        args: with_bus(vec![
            "--site".into(),
            config.site.clone(),
            "--speed".into(),
            speed.clone(),
        ]),
    });
    for (k, host) in site.hosts().into_iter().enumerate() {
        children.push(ChildSpec {
            name: format!("granier-{host}"),
            program: "granier".into(),
            args: with_bus(vec![
                "replay".into(),
                "--host".into(),
                host.to_string(),
                "--log".into(),
                config.sapflow_log.display().to_string(),
                "--speed".into(),
                speed.clone(),
                "--loop".into(),
                "--first-now".into(),
                "--start-offset".into(),
                format!("{}h", REPLAY_FIRST_HOUR + REPLAY_OFFSET_HOURS * k),
            ]),
        });
    }
    if !site.hosts().is_empty() {
        children.push(ChildSpec {
            name: "normaliser".into(),
            program: "normaliser".into(),
            args: with_bus(vec!["--site".into(), config.site.clone()]),
        });
    }
    if offroad {
        children.push(ChildSpec {
            name: "wind".into(),
            program: "wind".into(),
            args: with_bus(vec![
                "gusty".into(),
                "--seed".into(),
                OFFROAD_WIND_SEED.to_string(),
                "--mean".into(),
                OFFROAD_WIND_MEAN_M_S.to_string(),
            ]),
        });
        children.push(ChildSpec {
            name: "offroad".into(),
            program: "offroad-service".into(),
            args: with_bus(vec!["--site".into(), config.site.clone()]),
        });
    }
    children.push(ChildSpec {
        name: "is-up".into(),
        program: "is-up".into(),
        args: with_bus(vec!["--site".into(), config.site.clone()]),
    });
    if let Some(listen) = &config.dashboard {
        children.push(ChildSpec {
            name: "ws-bridge".into(),
            program: "ws-bridge".into(),
            args: with_bus(vec![
                "--site".into(),
                config.site.clone(),
                "--listen".into(),
                listen.clone(),
                "--token".into(),
                config.operator_token.clone(),
            ]),
        });
        let bridge = children.last_mut().expect("just pushed");
        if let Some(file) = &config.alerts_state {
            bridge
                .args
                .extend(["--alerts-state".into(), file.display().to_string()]);
        }
        if let Some(dir) = &config.recordings {
            let incidents = dir.join("incidents").display().to_string();
            bridge.args.extend(["--incidents".into(), incidents]);
        }
    }
    if let Some(dir) = &config.recordings {
        let site_name = Path::new(&config.site)
            .file_stem()
            .map_or_else(|| "mesh".into(), |s| s.to_string_lossy().into_owned());
        children.push(ChildSpec {
            name: "recorder".into(),
            program: "record".into(),
            args: with_bus(vec![
                "--audit-port".into(),
                config.audit_port.to_string(),
                "--out".into(),
                dir.join(format!("{site_name}.mcap")).display().to_string(),
                "--split-every".into(),
                "1h".into(),
                "--ring".into(),
                "15m".into(),
                "--dump-on-alert".into(),
                dir.join("incidents").display().to_string(),
            ]),
        });
    }
    if let Some(dir) = &config.keys {
        with_keys(&mut children, dir);
    }
    children
}

/// Characters of a generated operator token: 26 from a 32-letter alphabet are 130 bits, beyond the
/// reach of guessing even without the bridge's back-off.
pub const TOKEN_CHARS: usize = 26;

/// A fresh operator token for a demo run: [`TOKEN_CHARS`] lower-case letters and digits from the
/// system's random source (no `l`, `o`, `0`, `1`, so it can be read off a screen and typed on a tablet).
/// 256 is a multiple of the alphabet's 32 letters, so every letter is equally likely.
pub fn random_token() -> std::io::Result<String> {
    use std::io::Read;
    const ALPHABET: &[u8] = b"abcdefghijkmnpqrstuvwxyz23456789";
    let mut bytes = [0u8; TOKEN_CHARS];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut bytes)?;
    Ok(bytes
        .iter()
        .map(|b| ALPHABET[*b as usize % ALPHABET.len()] as char)
        .collect())
}

/// Restart delays: 0.5 s after the first exit, doubling up to 30 s; reset once a child ran for a minute.
#[derive(Debug, Clone, PartialEq)]
pub struct Backoff {
    failures: u32,
}

impl Backoff {
    /// Longest wait between restarts.
    pub const MAX: Duration = Duration::from_secs(30);
    /// A child that ran at least this long is considered healthy again.
    pub const HEALTHY: Duration = Duration::from_secs(60);

    /// No failure yet.
    pub fn new() -> Backoff {
        Backoff { failures: 0 }
    }

    /// Records an exit after running `ran`, and returns how long to wait before restarting.
    pub fn exited(&mut self, ran: Duration) -> Duration {
        if ran >= Self::HEALTHY {
            self.failures = 0;
        }
        let delay = Duration::from_millis(500) * 2u32.saturating_pow(self.failures.min(10));
        self.failures += 1;
        delay.min(Self::MAX)
    }
}

impl Default for Backoff {
    fn default() -> Self {
        Backoff::new()
    }
}

/// Where the sibling binaries are: the launcher's own directory.
pub fn bin_dir() -> std::io::Result<PathBuf> {
    let exe = std::env::current_exe()?;
    Ok(exe.parent().map(Path::to_path_buf).unwrap_or_default())
}

struct Running {
    spec: ChildSpec,
    child: Option<Child>,
    started: Instant,
    backoff: Backoff,
    restart_at: Option<Instant>,
}

pub use transhumus_bus::{parse_listening, BoundPorts};

/// Starts the trajectory (`spec`) and waits up to `timeout` for the ports it bound (its LISTENING
/// line; its output is prefixed like every child's). A trajectory that exits or stays silent is an
/// error naming it: the rest of the mesh would have nothing to dial.
pub fn start_trajectory(
    dir: &Path,
    spec: &ChildSpec,
    timeout: Duration,
) -> std::io::Result<(Child, BoundPorts)> {
    let (tx, rx) = std::sync::mpsc::channel();
    let mut child = spawn_reporting(dir, spec, Some(tx))?;
    let end = Instant::now() + timeout;
    loop {
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(line) => {
                if let Some(ports) = parse_listening(&line) {
                    return Ok((child, ports));
                }
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
            // Its stdout closed: it is exiting.
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                std::thread::sleep(Duration::from_millis(20));
            }
        }
        if let Ok(Some(status)) = child.try_wait() {
            return Err(std::io::Error::other(format!(
                "{} exited ({status}) before binding its sockets (are the ports taken? see its log above)",
                spec.name
            )));
        }
        if Instant::now() >= end {
            let _ = child.kill();
            let _ = child.wait();
            return Err(std::io::Error::new(
                std::io::ErrorKind::TimedOut,
                format!("{} printed no LISTENING line within {timeout:?}", spec.name),
            ));
        }
    }
}

fn spawn(dir: &Path, spec: &ChildSpec) -> std::io::Result<Child> {
    spawn_reporting(dir, spec, None)
}

/// Spawns a child whose stdout and stderr lines are written, prefixed with its name, to stderr; its
/// stdout lines starting with `LISTENING ` also go to `listening`. An error names the child and the
/// program's path.
fn spawn_reporting(
    dir: &Path,
    spec: &ChildSpec,
    listening: Option<std::sync::mpsc::Sender<String>>,
) -> std::io::Result<Child> {
    let program = dir.join(&spec.program);
    let mut child = Command::new(&program)
        .args(&spec.args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| {
            std::io::Error::new(
                e.kind(),
                format!("cannot start {} ({}): {e}", spec.name, program.display()),
            )
        })?;
    for (stream, listening) in [
        (
            child
                .stdout
                .take()
                .map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
            listening,
        ),
        (
            child
                .stderr
                .take()
                .map(|s| Box::new(s) as Box<dyn std::io::Read + Send>),
            None,
        ),
    ] {
        let Some(stream) = stream else { continue };
        let name = spec.name.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stream).lines().map_while(Result::ok) {
                if line.starts_with("LISTENING ") {
                    if let Some(tx) = &listening {
                        let _ = tx.send(line.clone());
                    }
                }
                eprintln!("[{name:>11}] {line}");
            }
        });
    }
    Ok(child)
}

fn terminate(child: &mut Child) {
    // SIGTERM lets each service save and flush; the caller escalates to SIGKILL after a grace period.
    let _ = Command::new("kill")
        .arg("-TERM")
        .arg(child.id().to_string())
        .status();
}

/// Starts every child, restarts the ones that exit (with [`Backoff`]), and on `shutdown` stops them all
/// (SIGTERM, then SIGKILL after `grace`). Returns the number of restarts. `first`, when given, is
/// the already running process of the first spec (the trajectory from [`start_trajectory`]).
pub fn supervise(
    dir: &Path,
    specs: Vec<ChildSpec>,
    first: Option<Child>,
    shutdown: &Shutdown,
    grace: Duration,
) -> std::io::Result<u64> {
    let mut running = Vec::with_capacity(specs.len());
    let mut first = first;
    for spec in specs {
        if let Some(child) = first.take() {
            running.push(Running {
                spec,
                child: Some(child),
                started: Instant::now(),
                backoff: Backoff::new(),
                restart_at: None,
            });
            continue;
        }
        let child = spawn(dir, &spec)?;
        tracing::info!(name = %spec.name, pid = child.id(), "started {} {}", spec.program, spec.args.join(" "));
        running.push(Running {
            spec,
            child: Some(child),
            started: Instant::now(),
            backoff: Backoff::new(),
            restart_at: None,
        });
        // Spread the starts a little (the others would reconnect anyway).
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut restarts = 0;
    while !shutdown.sleep(Duration::from_millis(200)) {
        for r in &mut running {
            if let Some(child) = &mut r.child {
                if let Ok(Some(status)) = child.try_wait() {
                    let delay = r.backoff.exited(r.started.elapsed());
                    tracing::warn!(name = %r.spec.name, %status, "child exited; restarting in {:.1} s", delay.as_secs_f64());
                    r.child = None;
                    r.restart_at = Some(Instant::now() + delay);
                }
            } else if r.restart_at.is_some_and(|t| Instant::now() >= t) {
                match spawn(dir, &r.spec) {
                    Ok(child) => {
                        tracing::info!(name = %r.spec.name, pid = child.id(), "restarted");
                        r.child = Some(child);
                        r.started = Instant::now();
                        r.restart_at = None;
                        restarts += 1;
                    }
                    Err(e) => {
                        let delay = r.backoff.exited(Duration::ZERO);
                        tracing::error!(name = %r.spec.name, "restart failed: {e}; next try in {:.1} s", delay.as_secs_f64());
                        r.restart_at = Some(Instant::now() + delay);
                    }
                }
            }
        }
    }
    tracing::info!("stopping every child");
    // Stop the inputs first and the trajectory last, so it saves the freshest state.
    for r in running.iter_mut().rev() {
        if let Some(child) = &mut r.child {
            terminate(child);
        }
    }
    let deadline = Instant::now() + grace;
    for r in running.iter_mut().rev() {
        if let Some(child) = &mut r.child {
            while Instant::now() < deadline {
                if let Ok(Some(_)) = child.try_wait() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            if let Ok(None) = child.try_wait() {
                tracing::warn!(name = %r.spec.name, "did not stop in time; killing");
                let _ = child.kill();
            }
            let _ = child.wait();
        }
    }
    Ok(restarts)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> MeshConfig {
        MeshConfig {
            site: "venice-2015".into(),
            speed: 10.0,
            bind: "127.0.0.1".into(),
            keys: None,
            main: "127.0.0.1".into(),
            pull_port: 1337,
            pub_port: 1338,
            strategy: "sapflow".into(),
            state_file: "run/state.json".into(),
            sapflow_log: "run/sapflow.log".into(),
            dashboard: None,
            operator_token: "secret".into(),
            audit_port: 1339,
            recordings: None,
            alerts_state: None,
        }
    }

    #[test]
    fn the_dashboard_keeps_its_alert_board_and_lists_the_recorder_s_incidents() {
        let site = Site::load("venice-2015").expect("site");
        let mesh = MeshConfig {
            dashboard: Some("127.0.0.1:8080".into()),
            recordings: Some("run/recordings".into()),
            alerts_state: Some("run/alerts.json".into()),
            ..config()
        };
        let children = super::plan(&mesh, &site);
        let bridge = children
            .iter()
            .find(|c| c.name == "ws-bridge")
            .expect("a bridge child");
        for pair in [
            ["--alerts-state", "run/alerts.json"],
            ["--incidents", "run/recordings/incidents"],
        ] {
            assert!(
                bridge.args.windows(2).any(|w| w == pair),
                "{pair:?} in {:?}",
                bridge.args
            );
        }
        let recorder = children
            .iter()
            .find(|c| c.name == "recorder")
            .expect("recorder");
        assert!(recorder
            .args
            .windows(2)
            .any(|w| w == ["--dump-on-alert", "run/recordings/incidents"]));
        // Without recordings the bridge lists no folder.
        let bare = super::plan(
            &MeshConfig {
                dashboard: Some("127.0.0.1:8080".into()),
                ..config()
            },
            &site,
        );
        let bridge = bare.iter().find(|c| c.name == "ws-bridge").expect("bridge");
        assert!(!bridge
            .args
            .iter()
            .any(|a| a == "--incidents" || a == "--alerts-state"));
    }

    #[test]
    fn the_recorder_records_the_audit_of_this_trajectory_with_a_viewer_key() {
        let site = Site::load("venice-2015").expect("site");
        let recording = MeshConfig {
            recordings: Some("run/recordings".into()),
            audit_port: 4339,
            keys: Some("run/keys".into()),
            ..config()
        };
        let children = super::plan(&recording, &site);
        let trajectory = &children[0];
        assert!(trajectory
            .args
            .windows(2)
            .any(|w| w == ["--audit-port", "4339"]));
        let recorder = children
            .iter()
            .find(|c| c.name == "recorder")
            .expect("a recorder child");
        assert_eq!(recorder.program, "record");
        for pair in [
            ["--audit-port", "4339"],
            ["--out", "run/recordings/venice-2015.mcap"],
            ["--dump-on-alert", "run/recordings/incidents"],
            ["--key", "run/keys/recorder.key"],
        ] {
            assert!(
                recorder.args.windows(2).any(|w| w == pair),
                "{pair:?} in {:?}",
                recorder.args
            );
        }
        let specs = key_specs(&children);
        let spec = specs.iter().find(|s| s.name == "recorder").expect("key");
        assert_eq!(spec.role, transhumus_proto::auth::Role::Viewer);
        assert!(super::plan(&config(), &site)
            .iter()
            .all(|c| c.name != "recorder"));
    }

    #[test]
    fn offroad_plan_has_wind_and_planner_and_no_replays() {
        let site = Site::load("abattoirs-2014").expect("site");
        let config = MeshConfig {
            site: "abattoirs-2014".into(),
            ..config()
        };
        let plan = plan(&config, &site);
        let names: Vec<&str> = plan.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["trajectory", "sim", "wind", "offroad", "is-up"]);
        let sim = &plan[1];
        assert!(
            sim.args.windows(2).any(|w| w == ["--speed", "1"]),
            "{sim:?}"
        );
        assert!(plan[2].args.starts_with(&["gusty".to_owned()]));
    }

    #[test]
    fn venice_plan_has_every_module_and_one_replay_per_tree() {
        let site = Site::load("venice-2015").expect("site");
        let plan = plan(&config(), &site);
        let names: Vec<&str> = plan.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "trajectory",
                "sim",
                "granier-2",
                "granier-3",
                "granier-4",
                "normaliser",
                "is-up"
            ]
        );
        let offsets: Vec<&String> = plan
            .iter()
            .filter(|c| c.program == "granier")
            .map(|c| {
                &c.args[c
                    .args
                    .iter()
                    .position(|a| a == "--start-offset")
                    .expect("offset")
                    + 1]
            })
            .collect();
        assert_eq!(offsets, ["8h", "56h", "104h"]);
        for child in &plan[1..] {
            assert!(
                child.args.windows(2).any(|w| w == ["--pull-port", "1337"]),
                "{}",
                child.name
            );
        }
        let with_dashboard = MeshConfig {
            dashboard: Some("127.0.0.1:8080".into()),
            ..config()
        };
        assert_eq!(
            super::plan(&with_dashboard, &site)
                .last()
                .expect("child")
                .name,
            "ws-bridge"
        );
    }

    #[test]
    fn tokens_are_typeable_and_differ() {
        let a = random_token().expect("token");
        let b = random_token().expect("token");
        assert_eq!(a.len(), TOKEN_CHARS);
        // At least 128 bits: log2(32) = 5 bits per character of the drawn token.
        assert!(a.chars().count() * 5 >= 128, "{a}");
        assert!(a
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit()));
        assert_ne!(a, b);
    }

    #[test]
    fn backoff_doubles_caps_and_resets() {
        let mut b = Backoff::new();
        assert_eq!(b.exited(Duration::from_secs(1)), Duration::from_millis(500));
        assert_eq!(b.exited(Duration::from_secs(1)), Duration::from_secs(1));
        assert_eq!(b.exited(Duration::from_secs(1)), Duration::from_secs(2));
        for _ in 0..10 {
            b.exited(Duration::ZERO);
        }
        assert_eq!(b.exited(Duration::ZERO), Backoff::MAX);
        assert_eq!(
            b.exited(Duration::from_secs(120)),
            Duration::from_millis(500)
        );
    }

    #[test]
    fn embedded_log_is_the_shipped_week() {
        assert_eq!(EMBEDDED_SAPFLOW_LOG.lines().count(), 1008);
        assert!(EMBEDDED_SAPFLOW_LOG.starts_with("25-07-16;00:00:00;"));
    }
}
