//! The black box on real processes (README, Black box): a keyed trajectory with the simulator, `record`
//! killed with `kill -9`, the file read back by an independent MCAP reader (the Python `mcap`
//! package), and `replay` at ×10 heard by a subscriber.

use std::path::Path;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde_json::Value;
use transhumus_bus::Bus;
use transhumus_proto::{Patch, Snapshot};
use transhumus_tests::{
    bus_args, eventually, key_args, keyed_bus, keygen, start_trajectory, test_bus, trajectory_args,
    Proc,
};

/// Reads an MCAP file with the Python `mcap` package and prints one JSON object: its channels with
/// their schemas, every message (topic, log time, data as text), and how many messages the streaming
/// reader got from `argv[2]` (a file cut short by a crash) before it hit the cut.
const READ_MCAP: &str = r#"
import json, sys
from mcap.reader import make_reader, NonSeekingReader
from mcap.exceptions import EndOfFile
out = {"channels": {}, "messages": []}
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    for ch in summary.channels.values():
        schema = summary.schemas[ch.schema_id]
        json.loads(schema.data)
        out["channels"][ch.topic] = {"encoding": ch.message_encoding, "schema": schema.name,
                                     "schema_encoding": schema.encoding}
    for schema, channel, message in reader.iter_messages(log_time_order=False):
        out["messages"].append({"topic": channel.topic, "log_time": message.log_time,
                                "data": message.data.decode("utf-8")})
streamed = 0
with open(sys.argv[2], "rb") as f:
    try:
        for _ in NonSeekingReader(f).iter_messages(log_time_order=False):
            streamed += 1
    except EndOfFile:
        out["cut_short"] = True
out["streamed"] = streamed
print(json.dumps(out))
"#;

/// Runs [`READ_MCAP`] with the Python `mcap` package on `file` (and `cut`, read with the streaming
/// reader); its JSON output.
fn read_mcap(file: &Path, cut: &Path) -> Value {
    let read = Command::new("python3")
        .args(["-c", READ_MCAP])
        .arg(file)
        .arg(cut)
        .output()
        .expect("python3 with the mcap package (pip install mcap)");
    assert!(
        read.status.success(),
        "python mcap reader failed: {}",
        String::from_utf8_lossy(&read.stderr)
    );
    serde_json::from_slice(&read.stdout).expect("reader output is JSON")
}

fn as_client(keys: &Path, name: &str, pull: u16, publish: u16) -> Bus {
    keyed_bus(
        pull,
        publish,
        &keys.join(format!("{name}.key")),
        &keys.join("trajectory.pub"),
    )
}

fn unix_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .expect("clock after 1970")
        .as_nanos() as u64
}

/// Collects every frame a non-conflating subscriber on `port` receives, with its receive time, until
/// `stop` is set.
fn collect(
    bus: Bus,
    port: u16,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<Vec<(u64, Vec<u8>)>> {
    std::thread::spawn(move || {
        let sub = bus.recording_subscriber(port).expect("subscribe");
        let mut got = Vec::new();
        while !stop.load(Ordering::Relaxed) {
            if let Some(bytes) = sub.recv_raw(Duration::from_millis(50)).expect("receive") {
                got.push((unix_ns(), bytes));
            }
        }
        got
    })
}

/// Starts `replay` with `args` on a PUB port the system picks (held for a subscriber 30 s, so the
/// test's subscriber, which needs the port first, is there before playback); the process and port.
fn start_replay(args: &[String]) -> (Proc, u16) {
    let mut args = args.to_vec();
    args.extend(["--pub-port", "0", "--hold", "30s"].map(String::from));
    let mut replay = Proc::start("replay", &args);
    let port = replay.listening_port();
    (replay, port)
}

/// Whether `needle` appears in `haystack` in order (not necessarily contiguous).
fn is_subsequence(needle: &[&[u8]], haystack: &[&[u8]]) -> bool {
    let mut it = haystack.iter();
    needle.iter().all(|n| it.any(|h| h == n))
}

#[test]
fn a_killed_recording_reads_back_with_the_bytes_heard_and_the_operator_stop_and_replays() {
    let dir = tempfile::tempdir().expect("tempdir");
    let keys = keygen(dir.path(), "ws-bridge", "mod-any", "recorder,screen");
    // Every port, the audit's included, is one the system picks.
    let mut args = trajectory_args(0, 0, None, &["--audit-port", "0"]);
    args.extend([
        "--key".into(),
        keys.join("trajectory.key").display().to_string(),
        "--clients".into(),
        keys.join("clients.toml").display().to_string(),
    ]);
    let (_trajectory, ports) = start_trajectory(&args);
    let (pull, publish, audit) = (ports.pull, ports.publish, ports.audit);
    assert_ne!(audit, 0, "the trajectory bound no audit socket");
    let mut sim_args = bus_args(pull, publish);
    sim_args.extend(["--hosts", "2,3", "--speed", "10", "--seed", "5"].map(String::from));
    sim_args.extend(key_args(&keys, "mod-any"));
    let _sim = Proc::start("sim", &sim_args);

    // What a viewer hears, from before the recorder starts to its kill.
    let stop_listening = Arc::new(AtomicBool::new(false));
    let heard = collect(
        as_client(&keys, "screen", pull, publish),
        publish,
        stop_listening.clone(),
    );
    let out = dir.path().join("biennale.mcap");
    let mut rec_args = bus_args(pull, publish);
    rec_args.extend(["--audit-port".into(), audit.to_string()]);
    rec_args.extend(["--out".into(), out.display().to_string()]);
    rec_args.extend(key_args(&keys, "recorder"));
    let mut recorder = Proc::start("record", &rec_args);
    assert!(
        eventually(Duration::from_secs(10), || out.exists().then_some(())).is_some(),
        "the recorder wrote no file"
    );
    std::thread::sleep(Duration::from_secs(2));

    // The operator stops tree 2; a module tries to lift the stop and is refused.
    let operator = as_client(&keys, "ws-bridge", pull, publish)
        .pusher()
        .expect("operator pusher");
    let module = as_client(&keys, "mod-any", pull, publish)
        .pusher()
        .expect("module pusher");
    let watcher = as_client(&keys, "screen", pull, publish)
        .subscriber()
        .expect("viewer");
    let moving = transhumus_tests::wait_state(&watcher, Duration::from_secs(10), |s| {
        s.agvs.get(&2).is_some_and(|a| !a.stop)
    });
    assert!(moving.is_some(), "tree 2 never came up");
    operator
        .send(2, &Patch::new().stop(true))
        .expect("push stop");
    let stopped = transhumus_tests::wait_state(&watcher, Duration::from_secs(10), |s| {
        s.agvs.get(&2).is_some_and(|a| a.stop)
    });
    assert!(stopped.is_some(), "the operator's stop was not published");
    module
        .send(2, &Patch::new().stop(false))
        .expect("push resume");
    std::thread::sleep(Duration::from_secs(3));

    // kill -9 while recording.
    recorder.signal("KILL");
    let killed_at = unix_ns();
    assert!(recorder.wait_exit(Duration::from_secs(5)).is_some());
    stop_listening.store(true, Ordering::Relaxed);
    let heard = heard.join().expect("listener");

    // The documented path for a file cut short: `record recover`.
    let recovered = dir.path().join("biennale.recovered.mcap");
    let mut recover = Proc::start("record", &["recover".into(), out.display().to_string()]);
    assert_eq!(recover.wait_exit(Duration::from_secs(20)), Some(0));
    assert!(recovered.exists());

    let file = read_mcap(&recovered, &out);
    for (topic, schema) in [
        ("state", "transhumus.published"),
        ("patches", "transhumus.audit"),
    ] {
        let channel = &file["channels"][topic];
        assert_eq!(channel["encoding"], "json", "{topic}: {channel}");
        assert_eq!(channel["schema"], schema, "{topic}: {channel}");
        assert_eq!(
            channel["schema_encoding"], "jsonschema",
            "{topic}: {channel}"
        );
    }
    let messages = file["messages"].as_array().expect("messages");
    let states: Vec<(u64, &str)> = messages
        .iter()
        .filter(|m| m["topic"] == "state")
        .map(|m| {
            (
                m["log_time"].as_u64().expect("ns"),
                m["data"].as_str().expect("text"),
            )
        })
        .collect();
    let patches: Vec<Value> = messages
        .iter()
        .filter(|m| m["topic"] == "patches")
        .map(|m| serde_json::from_str(m["data"].as_str().expect("text")).expect("audit json"))
        .collect();
    // The streaming reader tolerates the cut file up to the cut and sees the same messages.
    assert_eq!(
        file["cut_short"], true,
        "the killed file should have no footer"
    );
    assert_eq!(file["streamed"].as_u64(), Some(messages.len() as u64));

    // The recorded states are the very bytes the viewer received, in order, and at most about one
    // second before the kill is lost. Both are ordinary subscribers of a PUB socket that drops a
    // frame for a subscriber that lags (a loaded machine), so the comparison is over the time both
    // listened and tolerates a few frames missed by either.
    assert!(states.len() >= 40, "only {} states recorded", states.len());
    let heard_bytes: Vec<&[u8]> = heard.iter().map(|(_, b)| b.as_slice()).collect();
    let recorded_bytes: Vec<&[u8]> = states.iter().map(|(_, s)| s.as_bytes()).collect();
    let heard_set: std::collections::HashSet<&[u8]> = heard_bytes.iter().copied().collect();
    let both_from = heard[0].0 + 300_000_000;
    let in_window: Vec<&[u8]> = states
        .iter()
        .filter(|(t, _)| *t >= both_from)
        .map(|(_, s)| s.as_bytes())
        .collect();
    let matched: Vec<&[u8]> = in_window
        .iter()
        .copied()
        .filter(|b| heard_set.contains(b))
        .collect();
    assert!(
        matched.len() >= 30 && matched.len() * 10 >= in_window.len() * 9,
        "{} of {} recorded states were heard byte for byte by the subscriber",
        matched.len(),
        in_window.len()
    );
    assert!(
        is_subsequence(&matched, &heard_bytes),
        "recorded states are not in the order a subscriber received them"
    );
    let last = states.iter().map(|(t, _)| *t).max().expect("states");
    let lost = killed_at.saturating_sub(last);
    assert!(
        lost < 1_600_000_000,
        "{} ms lost before the kill",
        lost / 1_000_000
    );
    let heard_meanwhile = heard
        .iter()
        .filter(|(t, _)| *t <= last && *t >= both_from)
        .count();
    assert!(
        in_window.len() * 10 >= heard_meanwhile * 9,
        "{} states recorded, {heard_meanwhile} heard over the same time",
        in_window.len()
    );

    // The operator's stop, with its sender; the module's refused resume, with the reason.
    let stop = patches
        .iter()
        .find(|p| p["frame"] == serde_json::json!([2, {"stop": true}]))
        .unwrap_or_else(|| panic!("no stop in patches: {patches:?}"));
    assert_eq!(stop["verdict"], "accepted");
    assert_eq!(stop["client"], "ws-bridge");
    assert_eq!(stop["peer"], "127.0.0.1");
    assert_eq!(stop["urgent"], true);
    let refused = patches
        .iter()
        .find(|p| p["frame"] == serde_json::json!([2, {"stop": false}]))
        .unwrap_or_else(|| panic!("no refused resume in patches: {patches:?}"));
    assert_eq!(refused["verdict"], "refused");
    assert_eq!(refused["client"], "mod-any");
    assert!(
        refused["kind"]
            .as_str()
            .is_some_and(|k| k.starts_with("unauthorised")),
        "{refused}"
    );
    // The simulator's own patches are there too, under its key's name.
    assert!(patches
        .iter()
        .any(|p| p["client"] == "mod-any" && p["verdict"] == "accepted"));
    // Tree 2 moved with stop false before the stop's log time, and is stopped in every later state.
    let stop_line = messages
        .iter()
        .find(|m| {
            m["topic"] == "patches"
                && m["data"]
                    .as_str()
                    .is_some_and(|d| d.contains("\"client\":\"ws-bridge\""))
        })
        .and_then(|m| m["log_time"].as_u64())
        .expect("stop log time");
    let tree2 = |s: &str| Snapshot::decode(s.as_bytes()).expect("state").agvs[&2].stop;
    assert!(states.iter().any(|(t, s)| *t < stop_line && !tree2(s)));
    let after: Vec<bool> = states
        .iter()
        .filter(|(t, _)| *t > stop_line + 200_000_000)
        .map(|(_, s)| tree2(s))
        .collect();
    assert!(
        !after.is_empty() && after.iter().all(|s| *s),
        "tree 2 not stopped after the stop"
    );

    // Replay at ×10 on its own port (one the system picks; the replay holds its frames until a
    // subscriber comes): a subscriber hears the recorded frames, in order.
    let stop_replay_listener = Arc::new(AtomicBool::new(false));
    let started = Instant::now();
    let (mut replay, port) = start_replay(&[
        recovered.display().to_string(),
        "--rate".into(),
        "10".into(),
    ]);
    let replay_bus = test_bus(0, port);
    let replayed = collect(replay_bus, port, stop_replay_listener.clone());
    assert_eq!(
        replay.wait_exit(Duration::from_secs(30)),
        Some(0),
        "replay failed"
    );
    let took = started.elapsed();
    stop_replay_listener.store(true, Ordering::Relaxed);
    let replayed = replayed.join().expect("replay listener");
    let replayed_bytes: Vec<&[u8]> = replayed.iter().map(|(_, b)| b.as_slice()).collect();
    assert!(
        replayed_bytes.len() * 10 >= recorded_bytes.len() * 9,
        "{} of {} frames replayed",
        replayed_bytes.len(),
        recorded_bytes.len()
    );
    assert!(
        recorded_bytes.ends_with(&replayed_bytes),
        "the replayed frames are not the recorded ones in order"
    );
    // Paced, not dumped: ×10 of the recorded span (a lower bound only; never faster).
    let span = Duration::from_nanos(last - states[0].0);
    assert!(took >= span / 10, "replayed {span:?} in {took:?} at ×10");
    let replay_span = Duration::from_nanos(replayed.last().expect("some").0 - replayed[0].0);
    assert!(
        replay_span >= span / 20,
        "replayed frames came in {replay_span:?} for {span:?}"
    );
}

#[test]
fn tap_stats_counts_frames_patches_senders_refusals_and_probe_latency() {
    use std::io::Read;
    let (_trajectory, ports) =
        start_trajectory(&trajectory_args(0, 0, None, &["--audit-port", "0"]));
    let (pull, publish, audit) = (ports.pull, ports.publish, ports.audit);
    assert_ne!(audit, 0, "the trajectory bound no audit socket");
    let bus = transhumus_tests::test_bus(pull, publish);
    let pusher = bus.pusher().expect("pusher");
    let mut args = bus_args(pull, publish);
    args.extend(
        [
            "--stats",
            "--count",
            "3",
            "--probe",
            "3",
            "--audit-port",
            &audit.to_string(),
        ]
        .map(String::from),
    );
    let mut tap = Proc::start("tap", &args);
    let end = Instant::now() + Duration::from_secs(8);
    let mut i = 0.0;
    while Instant::now() < end && tap.child.try_wait().expect("wait").is_none() {
        i += 0.1;
        let _ = pusher.send(3, &Patch::new().x(10.0 + i));
        let _ = pusher.send(3, &Patch::new().with_json("v", "fast".into()));
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(
        tap.wait_exit(Duration::from_secs(10)),
        Some(0),
        "tap --stats did not finish"
    );
    let mut text = String::new();
    tap.child
        .stdout
        .take()
        .expect("stdout")
        .read_to_string(&mut text)
        .expect("read");
    let reports: Vec<&str> = text
        .split("\n\n")
        .filter(|r| !r.trim().is_empty())
        .collect();
    assert_eq!(reports.len(), 3, "{text}");
    let last = reports[2];
    // About 10 frames/s at the default 0.1 s period.
    let rate: f64 = last
        .strip_prefix("state: ")
        .and_then(|l| l.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no state rate in {last}"));
    assert!((5.0..=30.0).contains(&rate), "{rate} frames/s: {last}");
    assert!(
        last.lines()
            .any(|l| l.trim_start().starts_with("x ") && l.contains("127.0.0.1")),
        "{last}"
    );
    assert!(last.contains("patch:3:v"), "{last}");
    assert!(text.contains("probe push→publish"), "{text}");
}

#[test]
fn the_ring_writes_an_incident_file_when_a_tree_is_stopped() {
    let dir = tempfile::tempdir().expect("tempdir");
    let incidents = dir.path().join("incidents");
    let (_trajectory, ports) =
        start_trajectory(&trajectory_args(0, 0, None, &["--audit-port", "0"]));
    let (pull, publish, audit) = (ports.pull, ports.publish, ports.audit);
    assert_ne!(audit, 0, "the trajectory bound no audit socket");
    let mut args = bus_args(pull, publish);
    args.extend(["--audit-port".into(), audit.to_string()]);
    args.extend(["--ring", "1m", "--after", "1s", "--dump-on-alert"].map(String::from));
    args.push(incidents.display().to_string());
    let mut recorder = Proc::start("record", &args);
    let bus = transhumus_tests::test_bus(pull, publish);
    let pusher = bus.pusher().expect("pusher");
    let watcher = bus.subscriber().expect("subscriber");
    // Some ordinary traffic first, seen in the state.
    let seen = transhumus_tests::wait_state(&watcher, Duration::from_secs(10), |s| {
        let _ = pusher.send(3, &Patch::new().with_json("errors", "-".into()));
        s.agvs.get(&3).is_some_and(|a| a.errors == "-")
    });
    assert!(seen.is_some(), "the trajectory did not merge the patch");
    std::thread::sleep(Duration::from_secs(1));
    assert!(
        std::fs::read_dir(&incidents)
            .expect("incident folder")
            .next()
            .is_none(),
        "an incident file without an alert"
    );
    pusher.send(3, &Patch::new().stop(true)).expect("stop");
    let file = eventually(Duration::from_secs(10), || {
        std::fs::read_dir(&incidents)
            .ok()?
            .filter_map(Result::ok)
            .map(|e| e.path())
            .find(|p| p.to_string_lossy().ends_with("-3-stop.mcap"))
    })
    .expect("no incident file for the stop of tree 3");
    let content = read_mcap(&file, &file);
    assert!(
        content.get("cut_short").is_none(),
        "an incident file is complete"
    );
    let messages = content["messages"].as_array().expect("messages");
    let stops: Vec<bool> = messages
        .iter()
        .filter(|m| m["topic"] == "state")
        .map(|m| {
            Snapshot::decode(m["data"].as_str().expect("text").as_bytes())
                .expect("state")
                .agvs[&3]
                .stop
        })
        .collect();
    // The lead-up (moving) and what followed (stopped), with the command in between.
    assert!(stops.len() >= 15, "{} states", stops.len());
    assert!(!stops[0] && *stops.last().expect("some"), "{stops:?}");
    assert!(messages.iter().any(|m| m["topic"] == "patches"
        && m["data"]
            .as_str()
            .is_some_and(|d| d.contains(r#""frame":[3,{"stop":true}]"#))));
    recorder.signal("TERM");
    assert_eq!(recorder.wait_exit(Duration::from_secs(10)), Some(0));
}

#[test]
fn sim_batch_records_the_simulated_days_that_replay_plays() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("season.mcap");
    let mut batch = Proc::start(
        "sim-batch",
        &["run", "--days", "1", "--hours", "0.1", "--quiet", "--out"]
            .iter()
            .map(|s| s.to_string())
            .chain([
                dir.path().join("out").display().to_string(),
                "--record".into(),
                file.display().to_string(),
            ])
            .collect::<Vec<_>>(),
    );
    assert_eq!(
        batch.wait_exit(Duration::from_secs(60)),
        Some(0),
        "sim-batch failed"
    );
    let content = read_mcap(&file, &file);
    let messages = content["messages"].as_array().expect("messages");
    let states: Vec<u64> = messages
        .iter()
        .filter(|m| m["topic"] == "state")
        .map(|m| m["log_time"].as_u64().expect("ns"))
        .collect();
    // 6 simulated minutes at one step a second, stamped from 2015-05-05 10:00:01 UTC.
    assert_eq!(states.len(), 360);
    assert_eq!(states[0], 1_430_820_001_000_000_000);
    assert!(states.windows(2).all(|w| w[1] - w[0] == 1_000_000_000));
    assert!(messages.iter().any(|m| m["topic"] == "patches"
        && m["data"]
            .as_str()
            .is_some_and(|d| d.contains(r#""client":"sim""#))));

    // Replayed at ×360 (a simulated minute in 1/6 s): heard in order.
    let stop = Arc::new(AtomicBool::new(false));
    let (mut replay, port) =
        start_replay(&[file.display().to_string(), "--rate".into(), "360".into()]);
    let heard = collect(transhumus_tests::test_bus(0, port), port, stop.clone());
    assert_eq!(replay.wait_exit(Duration::from_secs(30)), Some(0));
    stop.store(true, Ordering::Relaxed);
    let heard = heard.join().expect("listener");
    assert!(
        heard.len() >= 324,
        "{} of 360 simulated states replayed",
        heard.len()
    );
    let times: Vec<f64> = heard
        .iter()
        .map(|(_, b)| {
            let s = Snapshot::decode(b).expect("state");
            s.agvs[&2].last_seen_agv.0.and_utc().timestamp_micros() as f64
        })
        .collect();
    assert!(
        times.windows(2).all(|w| w[1] >= w[0]),
        "replayed out of order"
    );
}

/// A GET on 127.0.0.1:`port` with a plain TCP socket; the body, or `None` if nothing answered.
fn http_get(port: u16, path: &str) -> Option<String> {
    use std::io::{Read, Write};
    let mut stream = std::net::TcpStream::connect(("127.0.0.1", port)).ok()?;
    stream.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
    write!(stream, "GET {path} HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n").ok()?;
    let mut text = String::new();
    stream.read_to_string(&mut text).ok()?;
    let (head, body) = text.split_once("\r\n\r\n")?;
    head.starts_with("HTTP/1.").then(|| body.to_owned())
}

#[test]
fn a_real_prometheus_scrapes_metrics_and_loads_the_alert_rules() {
    let prometheus = ["/usr/bin/prometheus", "/usr/local/bin/prometheus"]
        .into_iter()
        .find(|p| Path::new(p).exists())
        .expect("prometheus (Debian's `prometheus` package; .ci/run installs it)");
    let rules =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/prometheus/transhumus-rules.yml");
    let check = Command::new(Path::new(prometheus).with_file_name("promtool"))
        .args(["check", "rules"])
        .arg(&rules)
        .output()
        .expect("promtool");
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stdout)
    );

    let dir = tempfile::tempdir().expect("tempdir");
    let (_trajectory, ports) =
        start_trajectory(&trajectory_args(0, 0, None, &["--audit-port", "0"]));
    let (pull, publish, audit) = (ports.pull, ports.publish, ports.audit);
    assert_ne!(audit, 0, "the trajectory bound no audit socket");
    let mut args = bus_args(pull, publish);
    args.extend([
        "--audit-port".into(),
        audit.to_string(),
        "--listen".into(),
        "127.0.0.1:0".into(),
    ]);
    let mut metrics = Proc::start("metrics", &args);
    let metrics_port = metrics.listening_port();
    let bus = transhumus_tests::test_bus(pull, publish);
    let pusher = bus.pusher().expect("pusher");
    // Our own endpoint first: it counts the frames and the refused patch.
    let text = eventually(Duration::from_secs(10), || {
        let _ = pusher.send(3, &Patch::new().stop(true));
        let _ = pusher.send(3, &Patch::new().with_json("v", "fast".into()));
        http_get(metrics_port, "/metrics").filter(|t| {
            t.contains("transhumus_host_stop{host=\"3\"} 1")
                && t.contains("transhumus_refused_total{reason=\"patch\"}")
        })
    })
    .expect("/metrics never showed the stop and the refusal");
    assert!(
        text.contains("# TYPE transhumus_frames_total counter"),
        "{text}"
    );
    assert!(http_get(metrics_port, "/other").is_some_and(|b| b.contains("only GET /metrics")));

    let config = dir.path().join("prometheus.yml");
    std::fs::write(
        &config,
        format!(
            "global: {{scrape_interval: 1s, evaluation_interval: 1s}}\n\
             rule_files: [\"{}\"]\n\
             scrape_configs:\n  - job_name: transhumus\n    static_configs:\n      - targets: [\"127.0.0.1:{metrics_port}\"]\n",
            rules.display()
        ),
    )
    .expect("write config");
    let server = Command::new(prometheus)
        .arg(format!("--config.file={}", config.display()))
        .arg(format!(
            "--storage.tsdb.path={}",
            dir.path().join("tsdb").display()
        ))
        .arg("--web.listen-address=127.0.0.1:0")
        .stdout(std::process::Stdio::null())
        .stderr(std::fs::File::create(dir.path().join("prometheus.log")).expect("log"))
        .spawn()
        .expect("start prometheus");
    let _server = Proc {
        child: server,
        name: "prometheus".into(),
    };
    // Its port, one the system picked, from its log: `msg="Listening on" address=127.0.0.1:PORT`.
    let prom_port = eventually(Duration::from_secs(30), || {
        let log = std::fs::read_to_string(dir.path().join("prometheus.log")).ok()?;
        log.lines()
            .filter(|l| l.contains(r#"msg="Listening on""#))
            .find_map(|l| {
                l.rsplit_once("address=")?
                    .1
                    .split_whitespace()
                    .next()?
                    .parse::<std::net::SocketAddr>()
                    .ok()
            })
            .map(|a| a.port())
    })
    .unwrap_or_else(|| {
        panic!(
            "prometheus logged no `Listening on` address: {}",
            std::fs::read_to_string(dir.path().join("prometheus.log")).unwrap_or_default()
        )
    });
    // Read the series back through Prometheus's HTTP API.
    let stop = eventually(Duration::from_secs(30), || {
        let body = http_get(prom_port, "/api/v1/query?query=transhumus_host_stop")?;
        let answer: Value = serde_json::from_str(&body).ok()?;
        answer["data"]["result"]
            .as_array()?
            .iter()
            .find(|r| r["metric"]["host"] == "3")
            .map(|r| r["value"][1].clone())
    });
    assert_eq!(
        stop,
        Some(Value::from("1")),
        "prometheus never scraped tree 3's stop: {}",
        std::fs::read_to_string(dir.path().join("prometheus.log")).unwrap_or_default()
    );
    let frames = http_get(prom_port, "/api/v1/query?query=transhumus_frames_total")
        .and_then(|b| serde_json::from_str::<Value>(&b).ok())
        .expect("query frames");
    let count: f64 = frames["data"]["result"][0]["value"][1]
        .as_str()
        .and_then(|v| v.parse().ok())
        .expect("a frame count");
    assert!(count >= 10.0, "{frames}");
    // The rules are loaded and the stopped tree fires its alert.
    let firing = eventually(Duration::from_secs(20), || {
        let body = http_get(prom_port, "/api/v1/alerts")?;
        let answer: Value = serde_json::from_str(&body).ok()?;
        answer["data"]["alerts"]
            .as_array()?
            .iter()
            .any(|a| a["labels"]["alertname"] == "TreeStopped" && a["labels"]["host"] == "3")
            .then_some(())
    });
    assert!(firing.is_some(), "the TreeStopped alert did not fire");
    let rules_loaded = http_get(prom_port, "/api/v1/rules").expect("rules");
    for name in ["TreeNotSeen", "LocalisationLost", "TrajectorySilent"] {
        assert!(
            rules_loaded.contains(name),
            "{name} not loaded: {rules_loaded}"
        );
    }
}
