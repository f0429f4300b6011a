//! The real `trajectory` binary on loopback: malformed input, the pyzmq client, the state file across
//! kills and restarts, graceful stop.

use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use transhumus_proto::Patch;
use transhumus_tests::{
    bin, count_states, restart_trajectory, start_trajectory, start_trajectory_logged, test_bus,
    trajectory_args, wait_state,
};

#[test]
fn malformed_frames_are_rejected_logged_and_do_not_disturb_the_loop() {
    let dir = tempfile::tempdir().expect("tempdir");
    let log = dir.path().join("trajectory.log");
    let (mut trajectory, ports) = start_trajectory_logged(&trajectory_args(0, 0, None, &[]), &log);
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = test_bus(pull, publish);
    let sub = bus.subscriber().expect("subscriber");
    let pusher = bus.pusher().expect("pusher");
    let before = wait_state(&sub, Duration::from_secs(5), |_| true).expect("first state");
    let start_pose = (before.agvs[&2].x, before.agvs[&2].y);

    let ten_megabytes = format!("[2, {{\"x\": 1, \"pad\": \"{}\"}}]", "z".repeat(10 << 20));
    let frames: Vec<&[u8]> = vec![
        b"this is not json",
        b"{\"2\": {\"x\": 1}}",
        b"[2]",
        b"[\"two\", {\"x\": 1}]",
        b"[2, {\"x\": \"far away\"}]",
        b"[2, {\"vt\": [1, 2]}]",
        b"[2, {\"x\": NaN}]",
        b"[2, {\"stop\": 1}]",
        b"[77, {\"x\": 1}]",
        b"[2, {\"destination\": [500, 500]}]",
        ten_megabytes.as_bytes(),
    ];
    for frame in frames {
        pusher.send_raw(frame).expect("queue");
    }
    // The loop keeps its period and the state is untouched.
    let rate = count_states(&sub, Duration::from_secs(1));
    assert!(rate >= 8, "{rate} states/s while rejecting");
    let after = wait_state(&sub, Duration::from_secs(5), |_| true).expect("state");
    assert_eq!((after.agvs[&2].x, after.agvs[&2].y), start_pose);
    assert!(!after.agvs[&2].stop);
    // And a good patch from the same pusher still goes through.
    let good = wait_state(&sub, Duration::from_secs(8), |s| {
        let _ = pusher.send(2, &Patch::new().x(6.5));
        s.agvs[&2].x == 6.5
    });
    assert!(
        good.is_some(),
        "a valid patch was not merged after the bad ones"
    );

    trajectory.signal("TERM");
    assert_eq!(
        trajectory.wait_exit(Duration::from_secs(5)),
        Some(0),
        "graceful stop exits 0"
    );
    let text = std::fs::read_to_string(&log).expect("log");
    for expected in [
        "frame is not JSON",
        "frame must be a JSON array",
        "host id must be a non-negative integer",
        "field `x` must be a finite number, got \"far away\"",
        "field `vt` must be an array of 3 finite numbers",
        "field `stop` must be a boolean",
        "unknown host 77",
        "destination [500, 500] is outside its zone `esplanade`",
        "host 2:",
    ] {
        assert!(text.contains(expected), "log lacks `{expected}`:\n{text}");
    }
}

#[test]
fn the_python_client_round_trips() {
    let (_trajectory, ports) = start_trajectory(&trajectory_args(0, 0, None, &[]));
    let (pull, publish) = (ports.pull, ports.publish);
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../proto/examples/client.py");
    let output = Command::new("python3")
        .arg(&script)
        .args([
            "--pull-port",
            &pull.to_string(),
            "--pub-port",
            &publish.to_string(),
        ])
        .args([
            "--host",
            "3",
            "--field",
            "python_note",
            "--value",
            "{\"from\": \"pyzmq\"}",
        ])
        .output()
        .expect("run python3 (pyzmq must be installed: pip install pyzmq)");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "python client failed: {stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(
        stdout.contains("\"python_note\": {\"from\": \"pyzmq\"}"),
        "{stdout}"
    );
    assert!(stdout.contains("\"trajectory\": \"sapflow\""), "{stdout}");
}

#[test]
fn published_and_pushed_frames_match_the_json_schema() {
    let (_trajectory, ports) = start_trajectory(&trajectory_args(0, 0, None, &[]));
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = test_bus(pull, publish);
    let sub = bus.subscriber().expect("subscriber");
    let pusher = bus.pusher().expect("pusher");
    let _ = pusher.send(2, &Patch::new().stop(true).destination([6.0, 6.0]));
    wait_state(&sub, Duration::from_secs(5), |s| s.agvs[&2].stop).expect("state");
    let frame = loop {
        if let Some(raw) = sub.recv_raw(Duration::from_secs(1)).expect("recv") {
            break String::from_utf8(raw).expect("utf-8");
        }
    };
    let pushed = String::from_utf8(transhumus_proto::wire::encode_push(2, &Patch::new().x(1.0)))
        .expect("utf-8");
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../proto/examples/validate.py");
    let mut child = Command::new("python3")
        .arg(&script)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("run python3 (jsonschema must be installed: pip install jsonschema)");
    {
        use std::io::Write;
        let stdin = child.stdin.as_mut().expect("stdin");
        writeln!(stdin, "{frame}").expect("write");
        writeln!(stdin, "{pushed}").expect("write");
        writeln!(stdin, "[2, {{\"vt\": [1, 2]}}]").expect("write");
    }
    let output = child.wait_with_output().expect("validator");
    let text = String::from_utf8_lossy(&output.stdout);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 3, "{text}");
    assert_eq!(lines[0], "line 1: valid", "published frame: {text}");
    assert_eq!(lines[1], "line 2: valid", "pushed frame: {text}");
    assert!(
        lines[2].starts_with("line 3: invalid"),
        "a wrong patch must not validate: {text}"
    );
}

#[test]
fn maps_and_state_survive_a_kill_and_a_restart() {
    let dir = tempfile::tempdir().expect("tempdir");
    let state_file = dir.path().join("venice.state.json");
    let args = trajectory_args(0, 0, Some(&state_file), &["--save-every", "0.2"]);
    let (mut trajectory, ports) = start_trajectory(&args);
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = test_bus(pull, publish);
    let sub = bus.subscriber().expect("subscriber");
    let pusher = bus.pusher().expect("pusher");
    // Walk tree 2 over a few cells of the esplanade, with its probes, and stop tree 3.
    for (k, (x, y)) in [(4.5, 4.5), (6.5, 4.5), (8.5, 4.5), (8.5, 6.5), (6.5, 6.5)]
        .into_iter()
        .enumerate()
    {
        let patch = Patch::new().x(x).y(y).gm([0.4, 0.5, 0.1 * k as f64]);
        let seen = wait_state(&sub, Duration::from_secs(5), |s| {
            let _ = pusher.send(2, &patch);
            s.agvs[&2].x == x && s.agvs[&2].y == y
        });
        assert!(seen.is_some(), "pose {x},{y} never published");
        std::thread::sleep(Duration::from_millis(150));
    }
    let _ = pusher.send(3, &Patch::new().stop(true));
    let before = wait_state(&sub, Duration::from_secs(5), |s| {
        s.agvs[&3].stop && s.agvs[&2].explored > 0.0
    })
    .expect("explored and stop published");
    let explored = before.agvs[&2].explored;
    assert!(explored > 0.0);
    std::thread::sleep(Duration::from_millis(600));

    trajectory.signal("KILL");
    trajectory
        .wait_exit(Duration::from_secs(2))
        .expect("killed");
    // Restarted on the ports the first run bound: the clients keep their addresses.
    let _again = restart_trajectory(&args, ports);
    let after = wait_state(&sub, Duration::from_secs(5), |_| true).expect("state after restart");
    let tree = &after.agvs[&2];
    assert!(
        tree.explored >= explored,
        "maps lost: explored {} < {explored}",
        tree.explored
    );
    assert!(
        after.agvs[&3].stop,
        "an operator stop must survive a restart"
    );
    assert!(
        (tree.x - 6.5).abs() < 1.0 && (tree.y - 6.5).abs() < 1.0,
        "pose lost: {} {}",
        tree.x,
        tree.y
    );
}

/// A truncated state file must not make a stopped tree move: it is kept for inspection and every
/// host starts stopped and flagged, until an operator resumes it.
#[test]
fn a_corrupt_state_file_is_kept_aside_and_every_host_starts_held() {
    let dir = tempfile::tempdir().expect("tempdir");
    let state_file = dir.path().join("venice.state.json");
    std::fs::write(&state_file, b"{ this is half a state file").expect("write");
    let (_trajectory, ports) = start_trajectory(&trajectory_args(0, 0, Some(&state_file), &[]));
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = test_bus(pull, publish);
    let sub = bus.subscriber().expect("subscriber");
    let first = wait_state(&sub, Duration::from_secs(5), |_| true).expect("state");
    let kept: Vec<_> = std::fs::read_dir(dir.path())
        .expect("list")
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().contains(".corrupt-"))
        .collect();
    assert_eq!(kept.len(), 1, "the corrupt file was not kept aside");
    assert_eq!(
        std::fs::read(kept[0].path()).expect("read"),
        b"{ this is half a state file"
    );
    for (host, tree) in &first.agvs {
        assert!(tree.stop, "host {host} must start stopped");
        assert!(tree.anomaly, "host {host} must be flagged");
        assert!(
            tree.errors.contains("state file unusable"),
            "{}",
            tree.errors
        );
    }
    // Two seconds later nothing moved on its own; an operator's resume moves one tree again.
    std::thread::sleep(Duration::from_secs(2));
    let later = wait_state(&sub, Duration::from_secs(5), |_| true).expect("state");
    assert!(later.agvs.values().all(|t| t.stop && t.v == 0.0));
    let pusher = bus.pusher().expect("pusher");
    let resumed = wait_state(&sub, Duration::from_secs(5), |s| {
        let _ = pusher.send(3, &Patch::new().stop(false));
        !s.agvs[&3].stop
    });
    assert!(resumed.is_some(), "an operator can resume a held tree");
}

#[test]
fn help_explains_and_bad_flags_fail_with_usage_code() {
    let help = Command::new(bin("trajectory"))
        .arg("--help")
        .output()
        .expect("run");
    assert!(help.status.success());
    let text = String::from_utf8_lossy(&help.stdout);
    for word in [
        "PULL",
        "PUB",
        "--site",
        "--strategy",
        "--state-file",
        "--speed",
    ] {
        assert!(text.contains(word), "--help lacks {word}");
    }
    let bad = Command::new(bin("trajectory"))
        .args(["--period", "-1"])
        .output()
        .expect("run");
    assert_eq!(bad.status.code(), Some(2));
    // It stops at the site, before binding anything: ephemeral ports, never bound.
    let unknown_site = Command::new(bin("trajectory"))
        .args(trajectory_args(0, 0, None, &["--site", "atlantis"]))
        .output()
        .expect("run");
    assert_eq!(unknown_site.status.code(), Some(78));
    assert!(String::from_utf8_lossy(&unknown_site.stderr).contains("unknown site `atlantis`"));
}

#[test]
fn a_planner_view_travels_once_not_in_every_frame_and_batches_merge() {
    let (_trajectory, ports) = start_trajectory(&trajectory_args(0, 0, None, &[]));
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = test_bus(pull, publish);
    let sub = bus.subscriber().expect("subscriber");
    let pusher = bus.pusher().expect("pusher");
    wait_state(&sub, Duration::from_secs(5), |_| true).expect("first state");
    // A 12 kB view (the size of offroad's) and a plan answer, in one batch message.
    let cells: Vec<String> = (0..2400).map(|i| format!("{}.25", i % 97)).collect();
    let batch = format!(
        "[[\"room\", {{\"offroad\": {{\"fields\": [{}]}}}}], [4, {{\"plan\": {{\"id\": 3, \"status\": \"done\"}}}}], [2, {{\"my_field\": 7}}]]",
        cells.join(",")
    );
    assert!(batch.len() > 12_000);
    pusher.send_raw(batch.as_bytes()).expect("push batch");
    let (mut frames, mut with_view, mut with_plan, mut bytes) = (0, 0, 0, 0);
    let end = std::time::Instant::now() + Duration::from_millis(2500);
    while std::time::Instant::now() < end {
        let Some(raw) = sub.recv_raw(Duration::from_millis(200)).expect("recv") else {
            continue;
        };
        let state: serde_json::Value = serde_json::from_slice(&raw).expect("json frame");
        frames += 1;
        bytes += raw.len();
        if state["room"].get("offroad").is_some() {
            with_view += 1;
        }
        if state["4"].get("plan").is_some() {
            with_plan += 1;
        }
        assert_eq!(
            state["2"]["my_field"],
            serde_json::json!(7),
            "the batch's state patch"
        );
    }
    assert!(frames >= 15, "{frames} frames in 2.5 s");
    assert!(
        (1..=2).contains(&with_view) && (1..=2).contains(&with_plan),
        "view in {with_view}, plan in {with_plan} of {frames} frames"
    );
    assert!(
        bytes / frames < 4000,
        "{} bytes per frame on average",
        bytes / frames
    );
    // Late joiners get it at the next refresh (every 5 s).
    let late = bus.subscriber().expect("late subscriber");
    let refreshed = wait_state(&late, Duration::from_secs(7), |s| {
        s.room.extra.contains_key("offroad") && s.agvs[&4].extra.contains_key("plan")
    });
    assert!(refreshed.is_some(), "no refresh of the views within 7 s");
}
