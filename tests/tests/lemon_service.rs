//! `lemon-service` on the real bus: a plan request pushed into a robot's state is answered by a plan
//! published back; maps are read by name from the maps folder only, and every attack on that edge
//! (paths, FIFOs, devices, symbolic links, huge maps, a busy planner) is answered with its reason
//! while the service goes on planning.

use std::path::Path;
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use transhumus_proto::Patch;
use transhumus_tests::{bus_args, start_trajectory, test_bus, trajectory_args, wait_state, Proc};

/// Obstacle points every 5 cm along the walls of a `w` × `h` m room.
fn room(w: f64, h: f64) -> Vec<[f64; 2]> {
    room_every(w, h, 0.05)
}

/// Obstacle points every `step` metres along the walls of a `w` × `h` m room, rounded to the
/// centimetre (an inline request must fit the trajectory's 24 KiB of unknown fields per host).
fn room_every(w: f64, h: f64, step: f64) -> Vec<[f64; 2]> {
    let mut points = Vec::new();
    let n = |len: f64| (len / step).round() as usize;
    let cm = |v: f64| (v * 100.0).round() / 100.0;
    for i in 0..=n(w) {
        let x = cm(i as f64 * step);
        points.push([x, 0.0]);
        points.push([x, h]);
    }
    for j in 0..=n(h) {
        let y = cm(j as f64 * step);
        points.push([0.0, y]);
        points.push([w, y]);
    }
    points
}

fn plan_of(snapshot: &transhumus_proto::Snapshot, host: u32) -> Option<&Value> {
    snapshot.agvs.get(&host).and_then(|s| s.extra.get("plan"))
}

/// A trajectory (robots keep still) and a lemon-service with these extra flags.
fn start(extra: &[&str]) -> (Proc, Proc, transhumus_bus::Bus, tempfile::TempDir) {
    let out = tempfile::tempdir().expect("tempdir");
    let (trajectory, ports) =
        start_trajectory(&trajectory_args(0, 0, None, &["--strategy", "destination"]));
    let (pull, publish) = (ports.pull, ports.publish);
    let mut args = bus_args(pull, publish);
    args.extend(["--out-dir", &out.path().display().to_string()].map(String::from));
    args.extend(extra.iter().map(|s| s.to_string()));
    let service = Proc::start("lemon-service", &args);
    (trajectory, service, test_bus(pull, publish), out)
}

/// Pushes `request` to `host` until the answer with its id reaches a final status; returns it.
fn ask(bus: &transhumus_bus::Bus, host: u32, request: &Value, timeout: Duration) -> Value {
    let sub = bus.subscriber().expect("subscriber");
    let pusher = bus.pusher().expect("pusher");
    let id = request["id"].clone();
    let answered = wait_state(&sub, timeout, |s| {
        let _ = pusher.send(
            host,
            &Patch::new().with_json("plan_request", request.clone()),
        );
        plan_of(s, host)
            .is_some_and(|p| p["id"] == id && (p["status"] == "done" || p["status"] == "error"))
    })
    .unwrap_or_else(|| panic!("no final answer to {request}"));
    plan_of(&answered, host).cloned().expect("plan")
}

#[test]
fn plan_requests_on_the_bus_are_answered() {
    let (_trajectory, _service, bus, _out) = start(&["--hosts", "2"]);
    let request = json!({"id": 1, "points": room(6.0, 4.0), "start": [1.0, 1.0, 0.0]});
    let plan = ask(&bus, 2, &request, Duration::from_secs(60));
    assert_eq!(plan["status"], "done", "{plan}");
    let coverage = plan["metrics"]["coverage"].as_f64().expect("coverage");
    assert!(coverage > 0.9, "coverage {coverage}");
    // The answer stays small enough for the trajectory's per-host cap.
    let bytes = serde_json::to_vec(&plan).expect("json").len();
    assert!(bytes <= 16 * 1024, "answer of {bytes} bytes");
    let path = plan["path"].as_array().expect("path");
    assert!(
        path.len() > 10 && path.len() <= 301,
        "{} samples",
        path.len()
    );
    for sample in path {
        let (x, y) = (
            sample[0].as_f64().expect("x"),
            sample[1].as_f64().expect("y"),
        );
        assert!(
            (0.0..=6.0).contains(&x) && (0.0..=4.0).contains(&y),
            "sample outside the room: {sample}"
        );
    }
    let file = plan["file"].as_str().expect("file");
    let document: Value =
        serde_json::from_slice(&std::fs::read(file).expect("plan file")).expect("json");
    assert!(document["path"]
        .as_array()
        .is_some_and(|p| p.len() > 2 * path.len()));

    let refused = ask(
        &bus,
        2,
        &json!({"id": 2, "points": [["not", "numbers"]]}),
        Duration::from_secs(10),
    );
    assert_eq!(refused["status"], "error");
    let message = refused["error"].as_str().unwrap_or_default();
    assert!(message.contains("malformed plan_request"), "{message}");

    // A time budget: the answer comes at once with what was cut.
    let quick = json!({"id": 3, "points": room(20.0, 12.0), "time_limit_s": 0.05});
    let t0 = Instant::now();
    let cut = ask(&bus, 2, &quick, Duration::from_secs(60));
    assert_eq!(cut["status"], "done", "{cut}");
    let what = cut["metrics"]["cut"].as_array().expect("cut");
    assert!(!what.is_empty(), "nothing cut in 0.05 s: {cut}");
    eprintln!(
        "20 m x 12 m with a 0.05 s budget: answered in {:?}, cut {what:?}",
        t0.elapsed()
    );
}

/// A ROS map of a `w` × `h` m room at 5 cm with an unknown band around it, origin (x0, y0).
fn ros_room(dir: &Path, name: &str, w: f64, h: f64, x0: f64, y0: f64) {
    let (pw, ph) = ((w / 0.05) as usize + 20, (h / 0.05) as usize + 20);
    let mut pgm = format!("P5\n{pw} {ph}\n255\n").into_bytes();
    for j in 0..ph {
        for i in 0..pw {
            let edge = |k: usize, n: usize| k < 10 || k >= n - 10;
            let wall = |k: usize, n: usize| k == 10 || k == n - 11;
            pgm.push(if edge(i, pw) || edge(j, ph) {
                205
            } else if wall(i, pw) || wall(j, ph) {
                0
            } else {
                254
            });
        }
    }
    std::fs::write(dir.join(format!("{name}.pgm")), pgm).expect("pgm");
    // The image's bottom-left corner is 10 pixels (0.5 m) outside the room's wall.
    std::fs::write(
        dir.join(format!("{name}.yaml")),
        format!(
            "image: {name}.pgm\nmode: trinary\nresolution: 0.05\norigin: [{}, {}, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
            x0 - 0.5,
            y0 - 0.5
        ),
    )
    .expect("yaml");
}

#[test]
fn maps_are_read_by_name_from_the_folder_only() {
    let maps = tempfile::tempdir().expect("maps");
    let dir = maps.path();
    ros_room(dir, "room", 6.0, 4.0, -3.0, -2.0);
    let points: String = room(5.0, 3.0)
        .iter()
        .map(|[x, y]| format!("{x} {y}\n"))
        .collect();
    std::fs::write(dir.join("room.txt"), points).expect("points");
    let fifo = std::process::Command::new("mkfifo")
        .arg(dir.join("fifo.txt"))
        .status()
        .expect("mkfifo");
    assert!(fifo.success());
    std::os::unix::fs::symlink("/dev/zero", dir.join("zero.pgm")).expect("symlink");
    std::os::unix::fs::symlink("/etc/passwd", dir.join("passwd.txt")).expect("symlink");
    std::fs::write(dir.join("huge.pgm"), b"P5\n100000 100000\n255\n").expect("huge");
    std::fs::write(dir.join("big.txt"), "0 0\n".repeat(100_000)).expect("big");
    std::fs::write(
        dir.join("escape.yaml"),
        "image: /etc/passwd\nresolution: 0.05\norigin: [0, 0, 0]\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
    .expect("escape");
    let maps_dir = dir.display().to_string();
    let (_trajectory, service, bus, _out) = start(&[
        "--hosts",
        "2",
        "--maps-dir",
        &maps_dir,
        "--max-file-bytes",
        "200000",
        "--max-pixels",
        "4000000",
    ]);
    let attacks = [
        (json!({"map": "/etc/passwd"}), "file name"),
        (json!({"map": "../../../../etc/passwd"}), "file name"),
        (json!({"points_file": "/etc/passwd"}), "not accepted"),
        (json!({"points_file": "/proc/self/environ"}), "not accepted"),
        (
            json!({"image_file": "/dev/zero", "scale": 0.05}),
            "not accepted",
        ),
        (json!({"map": "fifo.txt"}), "not a regular file"),
        (json!({"map": "zero.pgm", "scale": 0.05}), "no such map"),
        (json!({"map": "passwd.txt"}), "no such map"),
        (json!({"map": "escape.yaml"}), "file name"),
        (json!({"map": "huge.pgm", "scale": 0.05}), "budget"),
        (
            json!({"map": "big.txt"}),
            "larger than the limit of 200000 bytes",
        ),
        // 6 m x 4 m at 0.5 mm: 96 M pixels.
        (
            json!({"points": room(6.0, 4.0), "resolution": 0.0005}),
            "budget",
        ),
    ];
    // Each is refused before any file is read or any grid is built (the memory check below); the
    // wait is generous because a test machine may be busy (CI under load took over 20 s once).
    for (k, (attack, needle)) in attacks.into_iter().enumerate() {
        let mut request = attack.clone();
        request["id"] = json!(100 + k);
        let answer = ask(&bus, 2, &request, Duration::from_secs(60));
        let message = answer["error"].as_str().unwrap_or_default();
        assert_eq!(answer["status"], "error", "{attack}: {answer}");
        assert!(message.contains(needle), "{attack}: {message}");
        assert!(
            !message.contains("root:") && !message.contains("PATH="),
            "{attack} leaked: {message}"
        );
    }
    // The service's memory stayed small through all of it (no /dev/zero read, no huge grid).
    let status =
        std::fs::read_to_string(format!("/proc/{}/status", service.pid())).expect("status");
    let peak_kb: u64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .expect("VmHWM");
    assert!(peak_kb < 300_000, "peak RSS {peak_kb} kB");

    // Legitimate maps of the folder are planned: the ROS map in its own frame (origin applied)...
    let plan = ask(
        &bus,
        2,
        &json!({"id": 200, "map": "room.yaml"}),
        Duration::from_secs(60),
    );
    assert_eq!(plan["status"], "done", "{plan}");
    assert!(
        plan["metrics"]["coverage"]
            .as_f64()
            .is_some_and(|c| c > 0.8),
        "{plan}"
    );
    for sample in plan["path"].as_array().expect("path") {
        let (x, y) = (
            sample[0].as_f64().expect("x"),
            sample[1].as_f64().expect("y"),
        );
        assert!(
            (-3.0..=3.0).contains(&x) && (-2.0..=2.0).contains(&y),
            "sample outside the room in the map frame: {sample}"
        );
    }
    assert!(std::fs::metadata(plan["file"].as_str().expect("file")).is_ok());
    // ... and a points file.
    let plan = ask(
        &bus,
        2,
        &json!({"id": 201, "map": "room.txt"}),
        Duration::from_secs(60),
    );
    assert_eq!(plan["status"], "done", "{plan}");
}

#[test]
fn a_busy_planner_refuses_with_its_reason() {
    let (_trajectory, _service, bus, _out) = start(&["--hosts", "2,3", "--queue", "0"]);
    let sub = bus.subscriber().expect("subscriber");
    let pusher = bus.pusher().expect("pusher");
    // 60 m x 30 m on a 10 cm grid: big enough to keep the planner busy, small enough to travel inline.
    let long = json!({"id": 1, "points": room_every(60.0, 30.0, 0.1), "resolution": 0.1, "time_limit_s": 5});
    let started = wait_state(&sub, Duration::from_secs(20), |s| {
        let _ = pusher.send(2, &Patch::new().with_json("plan_request", long.clone()));
        plan_of(s, 2).is_some_and(|p| p["id"] == 1 && p["status"] == "planning")
    });
    assert!(started.is_some(), "the long request never started");
    let refused = ask(
        &bus,
        3,
        &json!({"id": 7, "points": room(3.0, 3.0)}),
        Duration::from_secs(4),
    );
    assert_eq!(refused["status"], "error", "{refused}");
    assert!(
        refused["error"]
            .as_str()
            .is_some_and(|e| e.contains("busy")),
        "{refused}"
    );
    let done = ask(&bus, 2, &long, Duration::from_secs(60));
    assert_eq!(done["status"], "done", "{done}");
    let later = ask(
        &bus,
        3,
        &json!({"id": 8, "points": room(3.0, 3.0)}),
        Duration::from_secs(60),
    );
    assert_eq!(later["status"], "done", "{later}");
}
