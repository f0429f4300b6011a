//! The attacks of a hostile peer on the museum's network, each tried against the real binaries on
//! 127.0.0.1, and the legitimate paths that must keep working (README, Security).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use transhumus_bus::{Bus, BusOptions};
use transhumus_proto::Patch;
use transhumus_tests::{
    bus_args, keyed_bus, keygen, refused_port, start_trajectory, start_trajectory_logged, test_bus,
    test_bus_with, trajectory_args, wait_state, Proc,
};

/// A keyed trajectory on ports the system picks, logging to `log`; with its (PULL, PUB) ports.
fn keyed_trajectory(keys: &Path, log: &Path) -> (Proc, (u16, u16)) {
    let mut args = trajectory_args(0, 0, None, &[]);
    args.extend([
        "--key".into(),
        keys.join("trajectory.key").display().to_string(),
        "--clients".into(),
        keys.join("clients.toml").display().to_string(),
    ]);
    let (proc, ports) = start_trajectory_logged(&args, log);
    (proc, (ports.pull, ports.publish))
}

fn as_client(keys: &Path, name: &str, pull: u16, publish: u16) -> Bus {
    keyed_bus(
        pull,
        publish,
        &keys.join(format!("{name}.key")),
        &keys.join("trajectory.pub"),
    )
}

/// A plain pyzmq peer pushing `[3, {"stop": false, ...}]` at 20 Hz for `seconds`, and counting the
/// states it manages to read; prints that count.
const PLAIN_ATTACKER: &str = r#"
import json, sys, time, zmq
pull, pub, seconds = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
ctx = zmq.Context()
push = ctx.socket(zmq.PUSH); push.setsockopt(zmq.LINGER, 0); push.setsockopt(zmq.SNDHWM, 10)
push.connect(f"tcp://127.0.0.1:{pull}")
sub = ctx.socket(zmq.SUB); sub.setsockopt_string(zmq.SUBSCRIBE, ""); sub.connect(f"tcp://127.0.0.1:{pub}")
read = 0
end = time.monotonic() + seconds
while time.monotonic() < end:
    try:
        push.send_json([3, {"stop": False, "destination": [20, 10], "boost": True}], zmq.NOBLOCK)
    except zmq.Again:
        pass
    if sub.poll(50):
        sub.recv(); read += 1
print(read)
"#;

#[test]
fn nobody_but_an_operator_can_lift_a_stop_on_a_keyed_bus() {
    let dir = tempfile::tempdir().expect("tempdir");
    let keys = keygen(dir.path(), "ws-bridge", "sim,mod-any", "screen");
    let log = dir.path().join("trajectory.log");
    let (_trajectory, (pull, publish)) = keyed_trajectory(&keys, &log);
    let operator = as_client(&keys, "ws-bridge", pull, publish);
    let screen = as_client(&keys, "screen", pull, publish)
        .subscriber()
        .expect("viewer subscribes");
    let stop = operator.pusher().expect("operator pusher");
    let stopped = wait_state(&screen, Duration::from_secs(10), |s| {
        let _ = stop.send(3, &Patch::new().stop(true));
        s.agvs[&3].stop
    });
    assert!(stopped.is_some(), "the operator's stop was not published");

    // Three attackers at once: plaintext pyzmq, a module's key, a viewer's key.
    let plain = Command::new("python3")
        .args([
            "-c",
            PLAIN_ATTACKER,
            &pull.to_string(),
            &publish.to_string(),
            "4",
        ])
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3 with pyzmq");
    let module = as_client(&keys, "mod-any", pull, publish)
        .pusher()
        .expect("module pusher");
    let viewer = as_client(&keys, "screen", pull, publish)
        .pusher()
        .expect("viewer pusher");
    let resume = Patch::new()
        .stop(false)
        .destination([20.0, 10.0])
        .boost(true);
    let end = Instant::now() + Duration::from_secs(4);
    let (mut states, mut moving) = (0, 0);
    while Instant::now() < end {
        let _ = module.send(3, &resume);
        let _ = viewer.send(3, &resume);
        if let Some(s) = screen.recv(Duration::from_millis(50)).expect("recv") {
            states += 1;
            if !s.agvs[&3].stop || s.agvs[&3].boost || s.agvs[&3].v > 0.0 {
                moving += 1;
            }
        }
    }
    let plain = plain.wait_with_output().expect("attacker ran");
    assert!(
        plain.status.success(),
        "{}",
        String::from_utf8_lossy(&plain.stderr)
    );
    let plain_read: u32 = String::from_utf8_lossy(&plain.stdout)
        .trim()
        .parse()
        .expect("count");
    assert!(states >= 30, "only {states} states in 4 s");
    assert_eq!(moving, 0, "{moving} of {states} states had the stop lifted");
    assert_eq!(plain_read, 0, "a plaintext peer read the state");

    // A module may still set its own fields; the operator may resume.
    let echoed = wait_state(&screen, Duration::from_secs(5), |s| {
        let _ = module.send(3, &Patch::new().granier([1.0, 2.0, 3.0]));
        s.agvs[&3].granier == [1.0, 2.0, 3.0]
    });
    assert!(echoed.is_some(), "a module's own field was not merged");
    // A batch from the module: its own field is merged, the operator field in the same message
    // refused, each on its own.
    let batch = br#"[[3, {"stop": false, "boost": true}], [3, {"granier": [4.0, 5.0, 6.0]}]]"#;
    let batched = wait_state(&screen, Duration::from_secs(5), |s| {
        let _ = module.send_raw(batch);
        s.agvs[&3].granier == [4.0, 5.0, 6.0]
    })
    .expect("the module's patch in a batch was not merged");
    assert!(
        batched.agvs[&3].stop && !batched.agvs[&3].boost,
        "a batch lifted the stop"
    );
    let resumed = wait_state(&screen, Duration::from_secs(5), |s| {
        let _ = stop.send(3, &Patch::new().stop(false));
        !s.agvs[&3].stop
    });
    assert!(resumed.is_some(), "the operator could not resume");

    let text = std::fs::read_to_string(&log).expect("log");
    assert!(
        text.contains("client `mod-any` (role module) may not set operator field"),
        "{text}"
    );
    // 4 s of refusals at ~20 Hz from each attacker: rate-limited to a few lines.
    let refusal_lines = text.lines().filter(|l| l.contains("refused")).count();
    assert!(
        (1..=12).contains(&refusal_lines),
        "{refusal_lines} refusal lines:\n{text}"
    );
}

#[test]
fn pyzmq_clients_join_a_keyed_bus_with_keys_and_only_with_keys() {
    let dir = tempfile::tempdir().expect("tempdir");
    let keys = keygen(dir.path(), "ws-bridge", "sim,mod-any", "screen");
    let (_trajectory, (pull, publish)) = keyed_trajectory(&keys, &dir.path().join("t.log"));
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../proto/examples/client.py");
    let run = |extra: &[String]| {
        Command::new("python3")
            .arg(&script)
            .args(["--pull-port", &pull.to_string()])
            .args(["--pub-port", &publish.to_string()])
            .args(["--host", "2", "--field", "py_note", "--value", "\"curve\""])
            .args(["--timeout", "4"])
            .args(extra)
            .output()
            .expect("python3")
    };
    let keyed = run(&[
        "--key".into(),
        keys.join("mod-any.key").display().to_string(),
        "--server-key".into(),
        keys.join("trajectory.pub").display().to_string(),
    ]);
    assert!(
        keyed.status.success(),
        "a pyzmq client with CURVE keys failed: {}{}",
        String::from_utf8_lossy(&keyed.stdout),
        String::from_utf8_lossy(&keyed.stderr)
    );
    assert!(String::from_utf8_lossy(&keyed.stdout).contains("\"py_note\": \"curve\""));
    let plain = run(&[]);
    assert_eq!(
        plain.status.code(),
        Some(1),
        "a plaintext client got through"
    );
}

#[test]
fn the_trajectory_refuses_an_exposed_bus_without_keys() {
    // Refused before binding anything; the ports would be ephemeral ones.
    let mut exposed = Proc::start(
        "trajectory",
        &[
            "--bind".into(),
            "0.0.0.0".into(),
            "--pull-port".into(),
            "0".into(),
            "--pub-port".into(),
            "0".into(),
            "--audit-port".into(),
            "off".into(),
            "--no-state".into(),
        ],
    );
    assert_eq!(exposed.wait_exit(Duration::from_secs(5)), Some(78));
}

/// Junk in unknown fields is refused before it can make the frame too big for any subscriber;
/// `null` deletes a field; every subscriber keeps hearing.
#[test]
fn oversized_state_is_refused_and_null_deletes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let log = dir.path().join("trajectory.log");
    let (_trajectory, ports) = start_trajectory_logged(&trajectory_args(0, 0, None, &[]), &log);
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = test_bus(pull, publish);
    let sub = bus.subscriber().expect("sub");
    let pusher = bus.pusher().expect("pusher");
    assert!(wait_state(&sub, Duration::from_secs(5), |_| true).is_some());
    // Above the PULL socket's 256 KiB: the sender is disconnected before anything is read.
    let junk = "j".repeat(600_000);
    pusher
        .send(2, &Patch::new().with_field("junk", junk.clone()))
        .expect("queue");
    pusher
        .send(2, &Patch::new().with_field("junk2", junk))
        .expect("queue");
    // Under it, but over the host's 24 KiB of unknown fields, or too many of them.
    let other = bus.pusher().expect("pusher");
    other
        .send(2, &Patch::new().with_field("junk", "j".repeat(200_000)))
        .expect("queue");
    let mut many = Patch::new();
    for i in 0..100 {
        many.set_field(&format!("f{i}"), i as f64);
    }
    other.send(2, &many).expect("queue");
    other
        .send(2, &Patch::new().status("s".repeat(5_000)))
        .expect("queue");
    let kept = wait_state(&sub, Duration::from_secs(5), |s| {
        let _ = other.send(2, &Patch::new().with_field("note", "x".repeat(10_000)));
        s.agvs[&2].extra.contains_key("note")
    })
    .expect("a 10 kB field fits");
    assert!(!kept.agvs[&2].extra.contains_key("junk"));
    assert!(!kept.agvs[&2].extra.contains_key("f0"));
    assert_eq!(kept.agvs[&2].status.len(), "Not connected".len());
    let frame = sub
        .recv_raw(Duration::from_secs(2))
        .expect("recv")
        .expect("frame");
    assert!(frame.len() < 64 << 10, "frame of {} bytes", frame.len());
    let deleted = wait_state(&sub, Duration::from_secs(5), |s| {
        let _ = other.send_raw(br#"[2, {"note": null}]"#);
        !s.agvs[&2].extra.contains_key("note")
    });
    assert!(deleted.is_some(), "null did not delete the field");
    let text = std::fs::read_to_string(&log).expect("log");
    for expected in [
        "more than the 24576 allowed",
        "100 unknown fields, more than the 64 allowed",
        "a 5000-byte string, longer than the 1024 allowed",
    ] {
        assert!(text.contains(expected), "log lacks `{expected}`:\n{text}");
    }
}

/// A flood of large frames from one pusher: the publication keeps its period, the memory stays
/// bounded, and SIGTERM is honoured at once.
#[test]
fn a_flood_of_large_frames_neither_delays_publication_nor_grows_memory() {
    let (mut trajectory, ports) = start_trajectory(&trajectory_args(0, 0, None, &[]));
    let (pull, publish) = (ports.pull, ports.publish);
    let sub = test_bus(pull, publish).subscriber().expect("sub");
    assert!(wait_state(&sub, Duration::from_secs(5), |_| true).is_some());
    let flood = |size: usize, count: usize| {
        let bus = test_bus_with(
            pull,
            publish,
            BusOptions {
                push_queue: 1_000,
                ..BusOptions::default()
            },
        );
        std::thread::spawn(move || {
            let pusher = bus.pusher().expect("pusher");
            let frame = format!("[2, {{\"junk\": \"{}\"}}]", "j".repeat(size));
            let end = Instant::now() + Duration::from_secs(6);
            let mut sent = 0;
            while sent < count && Instant::now() < end {
                if pusher.send_raw(frame.as_bytes()).is_ok() {
                    sent += 1;
                } else {
                    std::thread::sleep(Duration::from_millis(1));
                }
            }
        })
    };
    // 1 MB frames (refused by size before they are read) and 250 kB frames (read, then refused by
    // the caps) at once.
    let floods = [
        flood(1_000_000, 400),
        flood(250_000, 400),
        flood(250_000, 400),
    ];
    let start = Instant::now();
    let mut last = Instant::now();
    let mut worst = Duration::ZERO;
    let mut peak_rss = 0;
    while start.elapsed() < Duration::from_secs(5) {
        if sub
            .recv_raw(Duration::from_secs(2))
            .expect("recv")
            .is_some()
        {
            worst = worst.max(last.elapsed());
            last = Instant::now();
        }
        peak_rss = peak_rss.max(trajectory.rss_kb());
    }
    worst = worst.max(last.elapsed());
    // Loose bounds for a loaded test machine; BENCHMARKS.md has the measured figures.
    assert!(
        worst < Duration::from_millis(600),
        "a publication gap of {worst:?} under the flood"
    );
    assert!(
        peak_rss < 100_000,
        "RSS reached {peak_rss} kB under the flood"
    );
    let asked = Instant::now();
    trajectory.signal("TERM");
    let code = trajectory.wait_exit(Duration::from_secs(3));
    let took = asked.elapsed();
    assert_eq!(code, Some(0), "SIGTERM under a flood");
    assert!(
        took < Duration::from_millis(1500),
        "SIGTERM honoured after {took:?}"
    );
    for f in floods {
        let _ = f.join();
    }
}

/// A frame above every subscriber's limit makes libzmq drop the connection for good; the bus
/// crate re-creates the socket, so every module hears the next frames within two seconds.
#[test]
fn subscribers_hear_again_after_an_oversized_frame() {
    let dir = tempfile::tempdir().expect("tempdir");
    // A stand-in trajectory whose PUB socket will send anything, on ports the system picks.
    let hub = test_bus_with(
        0,
        0,
        BusOptions {
            max_message_size: 8 << 20,
            ..BusOptions::default()
        },
    )
    .hub("127.0.0.1")
    .expect("hub");
    let (pull, publish) = hub.ports();
    let bus = bus_args(pull, publish);
    let with_bus = |extra: &[&str]| -> Vec<String> {
        let mut args: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
        args.extend(bus.iter().cloned());
        args
    };
    // The servers bind ports the system picks; the AGV driver dials a port nothing listens on, held
    // by the test so that no other test's server can be there.
    let (_held, agv_port) = refused_port();
    let plans = dir.path().join("plans").display().to_string();
    let services: Vec<(&str, Vec<String>)> = vec![
        ("tap", with_bus(&["--json"])),
        ("normaliser", with_bus(&["--site", "venice-2015"])),
        ("is-up", with_bus(&["--site", "venice-2015"])),
        (
            "ws-bridge",
            with_bus(&["--site", "venice-2015", "--listen", "127.0.0.1:0"]),
        ),
        (
            "agv-driver",
            with_bus(&[
                "--host",
                "2",
                "--site",
                "venice-2015",
                "--agv",
                &format!("127.0.0.1:{agv_port}"),
            ]),
        ),
        (
            "uwb",
            with_bus(&["--site", "venice-2015", "--listen", "127.0.0.1:0"]),
        ),
        ("offroad-service", with_bus(&["--site", "abattoirs-2014"])),
        ("lemon-service", with_bus(&["--out-dir", &plans])),
    ];
    let mut logs: Vec<(String, PathBuf, Proc)> = services
        .into_iter()
        .map(|(name, args)| {
            let log = dir.path().join(format!("{name}.log"));
            let proc = Proc::start_logged(name, &args, &log);
            (name.to_owned(), log, proc)
        })
        .collect();
    // `x` tells the frames apart: 5.0 before the oversized frame, 7.25 after it.
    let normal = |n: u32, x: f64| -> Vec<u8> {
        format!(
            r#"{{"2": {{"host": 2, "x": {x}, "y": 5.0, "last_seen_agv": "2015-05-09 10:00:{:02}.000000"}}, "trajectory": "sapflow"}}"#,
            n % 60
        )
        .into_bytes()
    };
    let recreated = |log: &Path| {
        std::fs::read_to_string(log).is_ok_and(|t| t.contains("bus socket re-created"))
    };
    for n in 0..30 {
        hub.publish(&normal(n, 5.0)).expect("publish");
        std::thread::sleep(Duration::from_millis(100));
    }
    // tap prints every state it hears on stdout: read it aside.
    let (_, _, tap) = logs.iter_mut().find(|(n, _, _)| n == "tap").expect("tap");
    let tap_out = tap.child.stdout.take().expect("tap stdout");
    let (lines_tx, lines_rx) = std::sync::mpsc::channel::<String>();
    std::thread::spawn(move || {
        for line in BufReader::new(tap_out).lines().map_while(Result::ok) {
            if lines_tx.send(line).is_err() {
                return;
            }
        }
    });
    let oversized = format!(r#"{{"2": {{"junk": "{}"}}}}"#, "j".repeat(2 << 20));
    hub.publish(oversized.as_bytes())
        .expect("publish oversized");
    let sent = Instant::now();
    let mut recovered: Vec<(String, Duration)> = Vec::new();
    let mut tap_heard: Option<Duration> = None;
    let mut n = 100;
    while sent.elapsed() < Duration::from_secs(6)
        && (recovered.len() < logs.len() || tap_heard.is_none())
    {
        hub.publish(&normal(n, 7.25)).expect("publish");
        n += 1;
        for (name, log, _) in &logs {
            if !recovered.iter().any(|(r, _)| r == name) && recreated(log) {
                recovered.push((name.clone(), sent.elapsed()));
            }
        }
        while let Ok(line) = lines_rx.try_recv() {
            if line.contains("7.25") && tap_heard.is_none() {
                tap_heard = Some(sent.elapsed());
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let missing: Vec<&String> = logs
        .iter()
        .map(|(name, _, _)| name)
        .filter(|name| !recovered.iter().any(|(r, _)| r == *name))
        .collect();
    assert!(
        missing.is_empty(),
        "never re-created their subscriber: {missing:?}"
    );
    for (name, took) in &recovered {
        assert!(
            *took < Duration::from_secs(2),
            "{name} re-created only after {took:?}"
        );
    }
    let heard = tap_heard.expect("tap never printed a frame sent after the oversized one");
    assert!(
        heard < Duration::from_secs(2),
        "tap heard again only after {heard:?}"
    );
}
