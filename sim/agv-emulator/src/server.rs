//! The emulator's sockets and threads: the controller's TCP port, the control channel, the physics
//! clock and the optional pose pusher. Everything they decide with is in [`crate::controller`].

use std::io::{BufRead, BufReader, ErrorKind, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread;
use std::time::{Duration, Instant};

use transhumus_agv_protocol::{parse_command, CommandError};
use transhumus_bus::{Bus, Shutdown};
use transhumus_proto::{HostId, Patch};

use crate::controller::{Emulator, Fault};

/// Physics step (wall clock).
const TICK: Duration = Duration::from_millis(50);
/// How often the pose is pushed with `--pose-to-bus`.
const POSE_PERIOD: Duration = Duration::from_millis(100);
/// Read timeout of a connection, so it notices shutdown and dropped-connection requests.
const READ_POLL: Duration = Duration::from_millis(50);

/// Faults of the link rather than of the controller.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LinkFaults {
    /// Every reply is delayed by this much.
    pub slow: Duration,
    /// Every reply is replaced by non-ASCII garbage.
    pub garble: bool,
    /// Connections are refused (accepted and closed at once) until then.
    pub refuse_until: Option<Instant>,
}

/// What the threads share.
#[derive(Debug)]
pub struct Shared {
    /// The emulated controller.
    pub emulator: Emulator,
    /// Link faults.
    pub link: LinkFaults,
    /// Bumped to close every open connection.
    pub generation: u64,
    /// Connections accepted so far.
    pub connections: u64,
}

/// A handle on the shared state.
pub type Handle = Arc<Mutex<Shared>>;

fn lock(handle: &Handle) -> MutexGuard<'_, Shared> {
    // A panicking thread cannot leave the emulator half-updated in a way worth refusing to serve.
    handle
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// How the emulator runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    /// The AGV it emulates (for the pose pusher).
    pub host: HostId,
    /// Simulated seconds per wall second for the kinematics (the watchdog stays on the wall clock).
    pub speed: f64,
    /// Prefix of the pushed pose fields (`""` for `x, y, a`, `"truth_"` for the ground truth).
    pub pose_prefix: String,
}

/// Runs until `shutdown`: serves the controller on `listener`, the control channel on `control`, and
/// pushes the true pose on `bus` when given.
pub fn run(
    config: Config,
    handle: Handle,
    listener: TcpListener,
    control: Option<TcpListener>,
    bus: Option<Bus>,
    shutdown: &Shutdown,
) -> std::io::Result<()> {
    listener.set_nonblocking(true)?;
    let mut threads = Vec::new();
    {
        let (handle, shutdown) = (handle.clone(), shutdown.clone());
        threads.push(thread::spawn(move || {
            physics(&handle, config.speed, &shutdown)
        }));
    }
    if let Some(control) = control {
        control.set_nonblocking(true)?;
        let (handle, shutdown) = (handle.clone(), shutdown.clone());
        threads.push(thread::spawn(move || {
            accept_loop(&control, &shutdown, |stream| {
                let (handle, shutdown) = (handle.clone(), shutdown.clone());
                thread::spawn(move || control_connection(stream, &handle, &shutdown));
            })
        }));
    }
    if let Some(bus) = bus {
        let (handle, shutdown) = (handle.clone(), shutdown.clone());
        threads.push(thread::spawn(move || {
            push_pose(config.host, &config.pose_prefix, &bus, &handle, &shutdown)
        }));
    }
    accept_loop(&listener, shutdown, |stream| {
        let (handle, shutdown) = (handle.clone(), shutdown.clone());
        thread::spawn(move || controller_connection(stream, &handle, &shutdown));
    });
    for t in threads {
        let _ = t.join();
    }
    Ok(())
}

fn accept_loop(listener: &TcpListener, shutdown: &Shutdown, mut serve: impl FnMut(TcpStream)) {
    while !shutdown.requested() {
        match listener.accept() {
            Ok((stream, _)) => {
                if stream.set_nonblocking(false).is_ok() {
                    serve(stream);
                }
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => thread::sleep(Duration::from_millis(20)),
            Err(e) => {
                tracing::warn!("accept failed: {e}");
                thread::sleep(Duration::from_millis(100));
            }
        }
    }
}

fn physics(handle: &Handle, speed: f64, shutdown: &Shutdown) {
    let mut last = Instant::now();
    while !shutdown.sleep(TICK) {
        let now = Instant::now();
        let dt = now.saturating_duration_since(last).min(TICK * 10);
        last = now;
        lock(handle).emulator.step(now, dt.as_secs_f64() * speed);
    }
}

fn push_pose(host: HostId, prefix: &str, bus: &Bus, handle: &Handle, shutdown: &Shutdown) {
    let pusher = match bus.pusher() {
        Ok(p) => p,
        Err(e) => {
            tracing::error!("cannot push the pose: {e}");
            return;
        }
    };
    while !shutdown.sleep(POSE_PERIOD) {
        let pose = lock(handle).emulator.platform().pose;
        let patch = Patch::new()
            .with_field(&format!("{prefix}x"), pose.x)
            .with_field(&format!("{prefix}y"), pose.y)
            .with_field(&format!("{prefix}a"), pose.heading);
        if let Err(e) = pusher.send(host, &patch) {
            tracing::debug!("pose not pushed: {e}");
        }
    }
}

/// One connection to the controller port: commands in (cut at `)`), one reply per command.
fn controller_connection(mut stream: TcpStream, handle: &Handle, shutdown: &Shutdown) {
    let peer = stream
        .peer_addr()
        .map(|a| a.to_string())
        .unwrap_or_default();
    let span = tracing::info_span!("connection", peer);
    let _entered = span.enter();
    let generation = {
        let mut shared = lock(handle);
        if shared.link.refuse_until.is_some_and(|t| Instant::now() < t) {
            tracing::info!("connection refused (dropped-connection fault)");
            return;
        }
        shared.connections += 1;
        shared.generation
    };
    tracing::info!("driver connected");
    if stream.set_read_timeout(Some(READ_POLL)).is_err() {
        return;
    }
    let mut buffer = Vec::new();
    let mut chunk = [0u8; 512];
    while !shutdown.requested() {
        if lock(handle).generation != generation {
            tracing::info!("dropping the connection (fault)");
            return;
        }
        match stream.read(&mut chunk) {
            Ok(0) => {
                tracing::info!("driver disconnected");
                return;
            }
            Ok(n) => buffer.extend_from_slice(&chunk[..n]),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => continue,
            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
            Err(e) => {
                tracing::info!("connection failed: {e}");
                return;
            }
        }
        loop {
            let (reply, used, link) = {
                let mut shared = lock(handle);
                let link = shared.link;
                match parse_command(&buffer) {
                    Ok((command, used)) => {
                        let reply = shared.emulator.handle(&command, Instant::now());
                        (reply, used, link)
                    }
                    Err(CommandError::Incomplete) => break,
                    Err(CommandError::Invalid { consumed, reason }) => {
                        tracing::warn!("invalid command: {reason}");
                        (shared.emulator.invalid(), consumed, link)
                    }
                }
            };
            buffer.drain(..used);
            if !link.slow.is_zero() {
                thread::sleep(link.slow);
            }
            let bytes = if link.garble {
                b"\xff\x13#garbled\x00%".to_vec()
            } else {
                reply
            };
            if let Err(e) = stream.write_all(&bytes) {
                tracing::info!("reply not sent: {e}");
                return;
            }
        }
    }
}

/// A control-channel command (one per line).
#[derive(Debug, Clone, PartialEq)]
pub enum ControlCommand {
    /// `fault NAME`: turn a controller fault on.
    Fault(Fault),
    /// `clear NAME` (or `clear` for every fault and link fault).
    Clear(Option<Fault>),
    /// `slow MS`: delay every reply (0: off).
    Slow(Duration),
    /// `garble on|off`.
    Garble(bool),
    /// `drop [SECONDS]`: close the open connections, and refuse new ones for SECONDS.
    Drop(Duration),
    /// `state`: one JSON line describing the controller and the platform.
    State,
}

impl ControlCommand {
    /// Parses one line.
    pub fn parse(line: &str) -> Result<ControlCommand, String> {
        let mut words = line.split_whitespace();
        let verb = words.next().unwrap_or_default();
        let arg = words.next();
        let seconds = |text: Option<&str>| -> Result<Duration, String> {
            match text {
                None => Ok(Duration::ZERO),
                Some(t) => t
                    .parse::<f64>()
                    .ok()
                    .and_then(|s| Duration::try_from_secs_f64(s).ok())
                    .ok_or_else(|| format!("not a duration in seconds: {t:?}")),
            }
        };
        match (verb, arg) {
            ("fault", Some(name)) => Ok(ControlCommand::Fault(name.parse()?)),
            ("clear", None) => Ok(ControlCommand::Clear(None)),
            ("clear", Some(name)) => Ok(ControlCommand::Clear(Some(name.parse()?))),
            ("slow", Some(ms)) => ms
                .parse::<u64>()
                .map(|ms| ControlCommand::Slow(Duration::from_millis(ms)))
                .map_err(|_| format!("slow takes milliseconds, got {ms:?}")),
            ("garble", Some("on")) => Ok(ControlCommand::Garble(true)),
            ("garble", Some("off")) => Ok(ControlCommand::Garble(false)),
            ("drop", arg) => Ok(ControlCommand::Drop(seconds(arg)?)),
            ("state", None) => Ok(ControlCommand::State),
            _ => Err(format!(
                "unknown command {line:?}; use fault NAME, clear [NAME], slow MS, garble on|off, drop [SECONDS], state"
            )),
        }
    }
}

/// Applies a control command; the line to answer.
pub fn apply(shared: &mut Shared, command: &ControlCommand, now: Instant) -> String {
    match command {
        ControlCommand::Fault(f) => shared.emulator.set_fault(*f, true),
        ControlCommand::Clear(Some(f)) => shared.emulator.set_fault(*f, false),
        ControlCommand::Clear(None) => {
            for f in Fault::ALL {
                shared.emulator.set_fault(f, false);
            }
            shared.link = LinkFaults::default();
        }
        ControlCommand::Slow(d) => shared.link.slow = *d,
        ControlCommand::Garble(on) => shared.link.garble = *on,
        ControlCommand::Drop(d) => {
            shared.generation += 1;
            shared.link.refuse_until = Some(now + *d);
        }
        ControlCommand::State => return state_json(shared, now).to_string(),
    }
    "ok".to_owned()
}

/// The `state` line.
pub fn state_json(shared: &Shared, now: Instant) -> serde_json::Value {
    let e = &shared.emulator;
    let p = e.platform();
    let c = e.counters();
    serde_json::json!({
        "pose": [p.pose.x, p.pose.y, p.pose.heading],
        "speed": p.speed,
        "orientation": p.orientation,
        "ordered_speed": e.orders().speed,
        "ordered_orientation": e.orders().orientation,
        "last_command": c.last_command,
        "last_order": c.last_order,
        "orders": c.orders,
        "stops": c.stops,
        "refused": c.refused,
        "watchdog_tripped": e.watchdog_tripped(now),
        "faults": e.faults(now).iter().map(|f| f.name()).collect::<Vec<_>>(),
        "connections": shared.connections,
    })
}

fn control_connection(stream: TcpStream, handle: &Handle, shutdown: &Shutdown) {
    let Ok(mut writer) = stream.try_clone() else {
        return;
    };
    let mut reader = BufReader::new(stream);
    let mut line = String::new();
    while !shutdown.requested() {
        line.clear();
        match reader.read_line(&mut line) {
            Ok(0) | Err(_) => return,
            Ok(_) => {}
        }
        if line.trim().is_empty() {
            continue;
        }
        let answer = match ControlCommand::parse(line.trim()) {
            Ok(command) => {
                if command != ControlCommand::State {
                    tracing::info!(command = line.trim(), "control");
                }
                apply(&mut lock(handle), &command, Instant::now())
            }
            Err(e) => format!("error: {e}"),
        };
        if writer.write_all(format!("{answer}\n").as_bytes()).is_err() {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_lines_parse() {
        assert_eq!(
            ControlCommand::parse("fault joystick"),
            Ok(ControlCommand::Fault(Fault::Joystick))
        );
        assert_eq!(
            ControlCommand::parse("clear"),
            Ok(ControlCommand::Clear(None))
        );
        assert_eq!(
            ControlCommand::parse("slow 1500"),
            Ok(ControlCommand::Slow(Duration::from_millis(1500)))
        );
        assert_eq!(
            ControlCommand::parse("drop 2.5"),
            Ok(ControlCommand::Drop(Duration::from_millis(2500)))
        );
        assert_eq!(
            ControlCommand::parse("drop"),
            Ok(ControlCommand::Drop(Duration::ZERO))
        );
        for bad in [
            "",
            "fault",
            "fault fire",
            "slow fast",
            "garble maybe",
            "dance",
        ] {
            assert!(ControlCommand::parse(bad).is_err(), "{bad:?}");
        }
    }
}
