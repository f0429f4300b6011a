//! Harness for the workspace integration tests: find the built binaries, start them on loopback
//! ports the system picks (each service prints what it bound: `LISTENING ...`), and make sure they
//! die with the test.
//!
//! No port is probed free and bound later (two tests running in parallel could both get it): a
//! server is given port 0 and its printed port is read back ([`start_trajectory`],
//! [`start_launcher`], [`Proc::listening_port`], [`Proc::printed`]); a restart reuses the port its
//! first run got ([`restart_trajectory`]); a port nothing may answer on is held by the test
//! ([`refused_port`]).
//!
//! The binaries are the ones `cargo test --workspace` builds into the target directory next to the test
//! executable; nothing here mocks a service.

pub mod browser;
pub mod web;
pub mod webdriver;

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use transhumus_bus::{Bus, BusOptions, Endpoints, KeyPair, PublicKey, Security};

/// The directory holding the workspace's binaries (`target/debug` for `cargo test`, `target/release`
/// for the release bench binaries).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe.parent().expect("executable has a folder");
    // Tests live in target/<profile>/deps/, bench binaries in target/<profile>/.
    if dir.ends_with("deps") {
        dir.parent().map(PathBuf::from).expect("deps has a parent")
    } else {
        dir.to_path_buf()
    }
}

/// Path of a workspace binary, panicking with a useful message when it was not built.
pub fn bin(name: &str) -> PathBuf {
    let path = bin_dir().join(name);
    assert!(
        path.exists(),
        "binary {} not found; run the tests with `cargo test --workspace` so every binary is built",
        path.display()
    );
    path
}

/// A loopback TCP port held by the test but not listening: a client dialling it is refused, as by a
/// port nothing listens on, and no other test can bind the port while the returned socket lives
/// (unlike a port probed free and bound later, which another test may take in between).
pub fn refused_port() -> (socket2::Socket, u16) {
    use socket2::{Domain, Socket, Type};
    let socket = Socket::new(Domain::IPV4, Type::STREAM, None).expect("a TCP socket");
    let any: std::net::SocketAddr = "127.0.0.1:0".parse().expect("loopback address");
    socket
        .bind(&any.into())
        .expect("bind an ephemeral loopback port");
    let port = socket
        .local_addr()
        .ok()
        .and_then(|a| a.as_socket())
        .map(|a| a.port())
        .expect("the bound port");
    (socket, port)
}

use transhumus_bus::parse_listening;
pub use transhumus_bus::BoundPorts;

/// Starts a `trajectory` on ephemeral ports (`--pull-port 0 --pub-port 0`, no race with another
/// test between choosing a port and binding it) and returns it with the ports it bound, read from
/// its stdout. `args` are the other flags (see [`trajectory_args`], whose ports are overridden); an
/// `--audit-port 0` among them gives an ephemeral audit socket too.
pub fn start_trajectory(args: &[String]) -> (Proc, BoundPorts) {
    let mut proc = Proc::start("trajectory", &ephemeral(args));
    let ports = proc.bound_ports();
    (proc, ports)
}

/// [`start_trajectory`] with the trajectory's stderr (its log) written to `log`.
pub fn start_trajectory_logged(args: &[String], log: &std::path::Path) -> (Proc, BoundPorts) {
    let mut proc = Proc::start_logged("trajectory", &ephemeral(args), log);
    let ports = proc.bound_ports();
    (proc, ports)
}

/// Starts a `trajectory` again on the ports an earlier run bound (`ports`, from its LISTENING
/// line), as a restarted service does on site: the clients keep their addresses. Not a probe race:
/// the test owned these ports until it stopped the first run. Checks that the same ports were
/// bound, and returns the new process.
pub fn restart_trajectory(args: &[String], ports: BoundPorts) -> Proc {
    let mut args = args.to_vec();
    set_flag(&mut args, "--pull-port", ports.pull.to_string());
    set_flag(&mut args, "--pub-port", ports.publish.to_string());
    if ports.audit != 0 {
        set_flag(&mut args, "--audit-port", ports.audit.to_string());
    }
    let mut proc = Proc::start("trajectory", &args);
    let again = proc.bound_ports();
    assert_eq!(again, ports, "the restarted trajectory bound other ports");
    proc
}

/// `args` with `--pull-port 0 --pub-port 0`.
fn ephemeral(args: &[String]) -> Vec<String> {
    let mut args = args.to_vec();
    for flag in ["--pull-port", "--pub-port"] {
        set_flag(&mut args, flag, "0".into());
    }
    args
}

/// Sets `flag`'s value in `args` (replacing the one given, or appending the flag).
pub fn set_flag(args: &mut Vec<String>, flag: &str, value: String) {
    match args.iter().position(|a| a == flag) {
        Some(i) if i + 1 < args.len() => args[i + 1] = value,
        _ => args.extend([flag.to_owned(), value]),
    }
}

/// Starts `name` and waits for the `LISTENING <address>` line it prints on stdout once its server
/// is bound (uwb and agv-emulator do, so a test gives them port 0 and no other test can take the
/// port first). Returns the process and the bound address.
pub fn start_listening(name: &str, args: &[String]) -> (Proc, String) {
    let (proc, mut lines) = start_printing(name, args, &["LISTENING"]);
    (proc, lines.remove(0))
}

/// Starts `name` and waits (30 s at most) for one stdout line starting with each of `keys`
/// (`LISTENING 127.0.0.1:4100`, `CONTROL ...`); returns the process and each line's value, in the
/// order of `keys`. The rest of stdout is drained so the child never blocks on the pipe.
pub fn start_printing(name: &str, args: &[String], keys: &[&str]) -> (Proc, Vec<String>) {
    let mut proc = Proc::start(name, args);
    let values = proc.printed(keys);
    (proc, values)
}

/// The bus flags for a mesh on 127.0.0.1 with these ports.
pub fn bus_args(pull: u16, publish: u16) -> Vec<String> {
    vec![
        "--main".into(),
        "127.0.0.1".into(),
        "--pull-port".into(),
        pull.to_string(),
        "--pub-port".into(),
        publish.to_string(),
    ]
}

/// A client-side bus for the test itself (a real libzmq peer).
pub fn test_bus(pull: u16, publish: u16) -> Bus {
    test_bus_with(pull, publish, BusOptions::default())
}

/// [`test_bus`] with chosen options (queues, linger, message size, security), on 127.0.0.1.
pub fn test_bus_with(pull: u16, publish: u16, options: BusOptions) -> Bus {
    Bus::new(
        Endpoints {
            main: "127.0.0.1".into(),
            pull_port: pull,
            pub_port: publish,
        },
        options,
    )
}

/// Waits (up to 20 s) for the key `name` that a launcher started with `run_dir` makes in
/// `<run_dir>/keys`, and returns its path and the trajectory's public key path.
pub fn launched_key(run_dir: &std::path::Path, name: &str) -> (PathBuf, PathBuf) {
    let keys = run_dir.join("keys");
    let (key, server) = (
        keys.join(format!("{name}.key")),
        keys.join("trajectory.pub"),
    );
    let ready = eventually(Duration::from_secs(20), || {
        (key.exists() && server.exists() && keys.join("clients.toml").exists()).then_some(())
    });
    assert!(
        ready.is_some(),
        "the launcher made no key `{name}` in {}",
        keys.display()
    );
    (key, server)
}

/// The `--key`/`--server-key` flags of a tool (send, tap) joining a launched mesh as `name`.
pub fn launched_key_args(run_dir: &std::path::Path, name: &str) -> Vec<String> {
    let (key, server) = launched_key(run_dir, name);
    vec![
        "--key".into(),
        key.display().to_string(),
        "--server-key".into(),
        server.display().to_string(),
    ]
}

/// Makes CURVE keys in `dir/keys` with the real `transhumus keygen`: the given operator, module and
/// viewer names (comma-separated lists, as the flags take them), the trajectory's key and the
/// allowlist. Returns the key folder.
pub fn keygen(dir: &std::path::Path, operators: &str, modules: &str, viewers: &str) -> PathBuf {
    let keys = dir.join("keys");
    let status = Command::new(bin("transhumus"))
        .args(["keygen", "--out"])
        .arg(&keys)
        .args([
            "--operator",
            operators,
            "--module",
            modules,
            "--viewer",
            viewers,
        ])
        .status()
        .expect("run keygen");
    assert!(status.success(), "keygen failed");
    keys
}

/// `--key KEYS/NAME.key --server-key KEYS/trajectory.pub`: the flags of a client with key `name`.
pub fn key_args(keys: &std::path::Path, name: &str) -> Vec<String> {
    vec![
        "--key".into(),
        keys.join(format!("{name}.key")).display().to_string(),
        "--server-key".into(),
        keys.join("trajectory.pub").display().to_string(),
    ]
}

/// A client-side bus for the test, joining a launched (authenticated) mesh with the launcher's key
/// `name` (`operator` may push anything, `viewer` only reads).
pub fn launched_bus(run_dir: &std::path::Path, pull: u16, publish: u16, name: &str) -> Bus {
    let (key, server) = launched_key(run_dir, name);
    keyed_bus(pull, publish, &key, &server)
}

/// A client-side bus for the test with a CURVE key pair and the trajectory's public key.
pub fn keyed_bus(pull: u16, publish: u16, key: &std::path::Path, server: &std::path::Path) -> Bus {
    test_bus_with(
        pull,
        publish,
        BusOptions {
            security: Security::Client {
                own: KeyPair::load(key).expect("client key"),
                server: PublicKey::load(server).expect("server key").public,
            },
            ..BusOptions::default()
        },
    )
}

/// A child process killed (SIGKILL) when dropped, so a failing test leaves nothing running.
pub struct Proc {
    /// The running child.
    pub child: Child,
    /// Binary name, for messages.
    pub name: String,
}

impl Proc {
    /// Starts `name` (a workspace binary) with `args`; its stderr goes to the test's stderr.
    pub fn start(name: &str, args: &[String]) -> Proc {
        let child = Command::new(bin(name))
            .args(args)
            .env(
                "RUST_LOG",
                std::env::var("RUST_LOG").unwrap_or_else(|_| "info".into()),
            )
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("start {name}: {e}"));
        Proc {
            child,
            name: name.to_owned(),
        }
    }

    /// Starts `name` with its stderr (the tracing log) written to `log`, for tests that read the log.
    pub fn start_logged(name: &str, args: &[String], log: &std::path::Path) -> Proc {
        let file =
            std::fs::File::create(log).unwrap_or_else(|e| panic!("create {}: {e}", log.display()));
        let child = Command::new(bin(name))
            .args(args)
            .env("RUST_LOG", "info")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(file)
            .spawn()
            .unwrap_or_else(|e| panic!("start {name}: {e}"));
        Proc {
            child,
            name: name.to_owned(),
        }
    }

    /// Waits (30 s at most) for one stdout line starting with each of `keys` (`LISTENING
    /// 127.0.0.1:4100`, `CONTROL ...`) and returns each line's value, in the order of `keys`. The
    /// rest of stdout is drained so the child never blocks on the pipe; call it once.
    pub fn printed(&mut self, keys: &[&str]) -> Vec<String> {
        let name = self.name.clone();
        let stdout = self
            .child
            .stdout
            .take()
            .unwrap_or_else(|| panic!("{name}: stdout is not piped or was read already"));
        let (tx, rx) = std::sync::mpsc::channel::<(String, String)>();
        std::thread::spawn(move || {
            use std::io::BufRead;
            for line in std::io::BufReader::new(stdout)
                .lines()
                .map_while(Result::ok)
            {
                if let Some((key, value)) = line.split_once(' ') {
                    let _ = tx.send((key.to_owned(), value.trim().to_owned()));
                }
            }
        });
        let mut values: Vec<Option<String>> = vec![None; keys.len()];
        let end = Instant::now() + Duration::from_secs(30);
        while values.iter().any(Option::is_none) {
            let left = end.saturating_duration_since(Instant::now());
            let Ok((key, value)) = rx.recv_timeout(left) else {
                panic!("{name} did not print {keys:?} on stdout within 30 s (did it start?)");
            };
            if let Some(i) = keys.iter().position(|k| *k == key) {
                values[i] = Some(value);
            }
        }
        values.into_iter().flatten().collect()
    }

    /// The ports of the `LISTENING pull=P pub=Q audit=R` line a trajectory (or the launcher) prints
    /// once its sockets are bound.
    pub fn bound_ports(&mut self) -> BoundPorts {
        let line = self.printed(&["LISTENING"]).remove(0);
        parse_listening(&format!("LISTENING {line}"))
            .unwrap_or_else(|| panic!("{} printed an unreadable LISTENING line: {line}", self.name))
    }

    /// The port of the `LISTENING <addr>` line a server prints once it is bound.
    pub fn listening_port(&mut self) -> u16 {
        let addr = self.printed(&["LISTENING"]).remove(0);
        addr.parse::<std::net::SocketAddr>()
            .unwrap_or_else(|e| panic!("{}: LISTENING {addr}: {e}", self.name))
            .port()
    }

    /// Process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Sends a signal (`"TERM"`, `"INT"`, `"STOP"`, `"CONT"`, `"KILL"`) with the system's `kill`.
    pub fn signal(&self, signal: &str) {
        let status = Command::new("kill")
            .arg(format!("-{signal}"))
            .arg(self.pid().to_string())
            .status()
            .expect("run kill");
        assert!(status.success(), "kill -{signal} {} failed", self.name);
    }

    /// Waits up to `timeout` for the process to exit; its exit code, or `None` if still running.
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<i32> {
        let end = Instant::now() + timeout;
        loop {
            if let Ok(Some(status)) = self.child.try_wait() {
                return Some(status.code().unwrap_or(-1));
            }
            if Instant::now() >= end {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Resident memory of the process, kilobytes (from /proc).
    pub fn rss_kb(&self) -> u64 {
        let status =
            std::fs::read_to_string(format!("/proc/{}/status", self.pid())).unwrap_or_default();
        status
            .lines()
            .find_map(|l| l.strip_prefix("VmRSS:"))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or(0)
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Arguments of a `trajectory` on 127.0.0.1 with these ports and state file (`None`: no state file),
/// without audit socket unless `extra` gives `--audit-port` (0: an ephemeral one). Give it to
/// [`start_trajectory`], which binds ports the system picks whatever `pull` and `publish` say.
pub fn trajectory_args(
    pull: u16,
    publish: u16,
    state_file: Option<&std::path::Path>,
    extra: &[&str],
) -> Vec<String> {
    let mut args: Vec<String> = vec![
        "--bind".into(),
        "127.0.0.1".into(),
        "--pull-port".into(),
        pull.to_string(),
        "--pub-port".into(),
        publish.to_string(),
    ];
    match state_file {
        Some(path) => args.extend(["--state-file".to_owned(), path.display().to_string()]),
        None => args.push("--no-state".into()),
    }
    // No audit socket unless the test asks for one on its own port: parallel trajectories would all
    // try the default 1339.
    if !extra.contains(&"--audit-port") {
        args.extend(["--audit-port".to_owned(), "off".to_owned()]);
    }
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

/// Arguments of the `transhumus` launcher on 127.0.0.1 with this run directory, every port (PULL,
/// PUB, audit, dashboard) one the system picks, and no build step (the binaries are this `cargo
/// test`'s). Give them to [`start_launcher`], which reads the bound ports back.
pub fn launcher_args(run_dir: &std::path::Path, extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = vec![
        "--no-build".into(),
        "--run-dir".into(),
        run_dir.display().to_string(),
        "--pull-port".into(),
        "0".into(),
        "--pub-port".into(),
        "0".into(),
        "--dashboard".into(),
        "127.0.0.1:0".into(),
        "--audit-port".into(),
        "0".into(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

/// Starts the `transhumus` launcher with [`launcher_args`] and returns it with the ports its
/// trajectory bound (the launcher prints them as `LISTENING pull=P pub=Q audit=R` before it starts
/// the other children, which it gives the same ports).
pub fn start_launcher(run_dir: &std::path::Path, extra: &[&str]) -> (Proc, BoundPorts) {
    let mut launcher = Proc::start("transhumus", &launcher_args(run_dir, extra));
    let ports = launcher.bound_ports();
    (launcher, ports)
}

/// Reads published states until one satisfies `check` or `timeout` passes.
pub fn wait_state(
    sub: &transhumus_bus::Subscriber,
    timeout: Duration,
    mut check: impl FnMut(&transhumus_proto::Snapshot) -> bool,
) -> Option<transhumus_proto::Snapshot> {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if let Ok(Some(snapshot)) = sub.recv(Duration::from_millis(100)) {
            if check(&snapshot) {
                return Some(snapshot);
            }
        }
    }
    None
}

/// How many states `sub` receives during `window` (the publish rate, measured from outside).
pub fn count_states(sub: &transhumus_bus::Subscriber, window: Duration) -> usize {
    let start = Instant::now();
    let mut count = 0;
    while start.elapsed() < window {
        if let Ok(Some(_)) = sub.recv(Duration::from_millis(200)) {
            count += 1;
        }
    }
    count
}

/// Polls `check` every 20 ms until it returns `Some` or `timeout` passes.
pub fn eventually<T>(timeout: Duration, mut check: impl FnMut() -> Option<T>) -> Option<T> {
    let end = Instant::now() + timeout;
    loop {
        if let Some(value) = check() {
            return Some(value);
        }
        if Instant::now() >= end {
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Path of the repository's reference data folder (`data/`, copies of the shared reference data
/// with their attributions in `data/README.md`), so a fresh clone has every test input.
pub fn repo_data() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data")
}

/// Checks a binary's command line: `--help` succeeds and mentions each of `words`, `--version` works,
/// and an unknown flag is a usage error (exit code 2) with a message on stderr.
///
/// Every crate with binaries calls this from a `tests/cli.rs` with `env!("CARGO_BIN_EXE_<name>")`,
/// which also makes `cargo test --workspace` build those binaries for the workspace-level tests.
pub fn check_cli(exe: &str, words: &[&str]) {
    let help = Command::new(exe)
        .arg("--help")
        .output()
        .unwrap_or_else(|e| panic!("run {exe}: {e}"));
    assert!(help.status.success(), "{exe} --help failed");
    let text = String::from_utf8_lossy(&help.stdout);
    for word in words {
        assert!(
            text.contains(word),
            "{exe} --help does not mention `{word}`:\n{text}"
        );
    }
    let version = Command::new(exe)
        .arg("--version")
        .output()
        .unwrap_or_else(|e| panic!("run {exe}: {e}"));
    assert!(version.status.success(), "{exe} --version failed");
    let bad = Command::new(exe)
        .arg("--no-such-flag")
        .output()
        .unwrap_or_else(|e| panic!("run {exe}: {e}"));
    assert_eq!(
        bad.status.code(),
        Some(2),
        "{exe} with an unknown flag must exit 2"
    );
    assert!(
        String::from_utf8_lossy(&bad.stderr).contains("--no-such-flag"),
        "{exe} must name the unknown flag"
    );
}

/// The value at fraction `p` (0..=1) of an ascending slice (NaN when empty), for benchmark tables.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let index = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[index]
}

/// CPU time a process used so far, in clock ticks (`utime + stime` of `/proc/<pid>/stat`; 0 when
/// it cannot be read), for benchmark tables.
pub fn cpu_ticks(pid: u32) -> u64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // Fields after the command name (which is in parentheses): utime is 14th, stime 15th overall.
    let rest = stat.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: u64 = fields.get(11).and_then(|v| v.parse().ok()).unwrap_or(0);
    let stime: u64 = fields.get(12).and_then(|v| v.parse().ok()).unwrap_or(0);
    utime + stime
}
