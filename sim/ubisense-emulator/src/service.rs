//! The emulator's loop: keep a connection to `uwb` (reconnecting like the module does), read the true
//! poses, send one round of records per period.

use std::collections::BTreeMap;
use std::io::Write;
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use transhumus_bus::{Shutdown, Subscriber};
use transhumus_proto::geometry::Pose;
use transhumus_proto::{HostId, Timestamp};

use crate::scene::{scripted_pose, Scene};

/// Delay between two connection attempts.
const RECONNECT: Duration = Duration::from_millis(500);

/// Where the poses come from, resolved.
pub enum Poses {
    /// The latest published pose of each host: `<prefix>x, <prefix>y, <prefix>a` (prefix empty for
    /// the state's own `x, y, a`).
    Bus(Subscriber, Vec<HostId>, String),
    /// The scripted circle from each start pose: radius (m) and speed (m/s).
    Script(BTreeMap<HostId, Pose>, f64, f64),
}

/// The true pose of one AGV in a published state: its own `x, y, a`, or the `<prefix>x, <prefix>y,
/// <prefix>a` fields a ground-truth source added (`None` while they are missing or not numbers).
pub fn true_pose(state: &transhumus_proto::AgvState, prefix: &str) -> Option<Pose> {
    if prefix.is_empty() {
        return Some(Pose {
            x: state.x,
            y: state.y,
            heading: state.a,
        });
    }
    let field = |name: &str| {
        state
            .extra
            .get(&format!("{prefix}{name}"))
            .and_then(|v| v.as_f64())
    };
    Some(Pose {
        x: field("x")?,
        y: field("y")?,
        heading: field("a")?,
    })
}

/// Runs until `shutdown`: connects to `to`, streams rounds every `period`.
pub fn run(
    to: SocketAddr,
    mut scene: Scene,
    mut poses: Poses,
    period: Duration,
    shutdown: &Shutdown,
) {
    let start = Instant::now();
    let mut stream: Option<TcpStream> = None;
    let mut truth: BTreeMap<HostId, Pose> = BTreeMap::new();
    let mut next = start;
    let mut last_report = start;
    while !shutdown.requested() {
        let wait = next.saturating_duration_since(Instant::now());
        match &mut poses {
            Poses::Bus(sub, hosts, prefix) => {
                if let Ok(Some(snapshot)) = sub.recv(wait.min(Duration::from_millis(20))) {
                    for host in hosts.iter() {
                        if let Some(pose) =
                            snapshot.agvs.get(host).and_then(|s| true_pose(s, prefix))
                        {
                            truth.insert(*host, pose);
                        }
                    }
                }
            }
            Poses::Script(..) => {
                shutdown.sleep(wait);
            }
        }
        if Instant::now() < next {
            continue;
        }
        next += period;
        let t = start.elapsed().as_secs_f64();
        if let Poses::Script(starts, radius, speed) = &poses {
            truth = starts
                .iter()
                .map(|(h, p)| (*h, scripted_pose(*p, *radius, *speed, t)))
                .collect();
        }
        if stream.is_none() {
            stream = connect(to);
            if stream.is_none() {
                shutdown.sleep(RECONNECT);
                continue;
            }
        }
        let stamp = Timestamp::now_local().to_string();
        let (day, hour) = stamp.split_once(' ').unwrap_or((&stamp, ""));
        let bytes = scene.round(&truth, t, day, hour);
        if let Some(s) = stream.as_mut() {
            if let Err(e) = s.write_all(&bytes) {
                tracing::warn!(%to, "connection to uwb lost ({e}); reconnecting");
                stream = None;
            }
        }
        if last_report.elapsed() >= Duration::from_secs(10) {
            last_report = Instant::now();
            let st = scene.stats();
            tracing::info!(
                records = st.records,
                outliers = st.outliers,
                glitched = st.glitched,
                dropped = st.dropped,
                garbage = st.garbage,
                "sent"
            );
        }
    }
}

fn connect(to: SocketAddr) -> Option<TcpStream> {
    match TcpStream::connect_timeout(&to, Duration::from_secs(1)) {
        Ok(stream) => {
            tracing::info!(%to, "connected to uwb");
            let _ = stream.set_nodelay(true);
            Some(stream)
        }
        Err(e) => {
            tracing::debug!(%to, "cannot connect to uwb: {e}");
            None
        }
    }
}
