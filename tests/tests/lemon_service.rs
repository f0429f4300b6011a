//! `lemon-service` on the real bus: a plan request pushed into a robot's state is answered by a plan
//! published back; a malformed request is answered with an error and the service goes on.

use std::time::Duration;

use serde_json::{json, Value};
use transhumus_proto::Patch;
use transhumus_tests::{bus_args, free_ports, test_bus, trajectory_args, wait_state, Proc};

/// Obstacle points every 5 cm along the walls of a `w` × `h` m room.
fn room(w: f64, h: f64) -> Vec<[f64; 2]> {
    let mut points = Vec::new();
    let n = |len: f64| (len / 0.05).round() as usize;
    for i in 0..=n(w) {
        let x = i as f64 * 0.05;
        points.push([x, 0.0]);
        points.push([x, h]);
    }
    for j in 0..=n(h) {
        let y = j as f64 * 0.05;
        points.push([0.0, y]);
        points.push([w, y]);
    }
    points
}

fn plan_of(snapshot: &transhumus_proto::Snapshot) -> Option<&Value> {
    snapshot.agvs.get(&2).and_then(|s| s.extra.get("plan"))
}

#[test]
fn plan_requests_on_the_bus_are_answered() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (pull, publish) = free_ports();
    // The robot is an AGV of the site for the trajectory; `destination` keeps it still.
    let _trajectory = Proc::start(
        "trajectory",
        &trajectory_args(pull, publish, None, &["--strategy", "destination"]),
    );
    let mut args = bus_args(pull, publish);
    args.extend(
        [
            "--hosts",
            "2",
            "--out-dir",
            &dir.path().display().to_string(),
        ]
        .map(String::from),
    );
    let _service = Proc::start("lemon-service", &args);
    let bus = test_bus(pull, publish);
    let sub = bus.subscriber().expect("subscriber");
    let pusher = bus.pusher().expect("pusher");

    let request = json!({"id": 1, "points": room(6.0, 4.0), "start": [1.0, 1.0, 0.0]});
    let done = wait_state(&sub, Duration::from_secs(60), |s| {
        let _ = pusher.send(2, &Patch::new().with_json("plan_request", request.clone()));
        plan_of(s).is_some_and(|p| p["id"] == 1 && p["status"] == "done")
    })
    .expect("the plan request was never answered");
    let plan = plan_of(&done).expect("plan");
    let coverage = plan["metrics"]["coverage"].as_f64().expect("coverage");
    assert!(coverage > 0.9, "coverage {coverage}");
    let path = plan["path"].as_array().expect("path");
    assert!(
        path.len() > 10 && path.len() <= 2_001,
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
        .is_some_and(|p| p.len() >= path.len()));

    let bad = json!({"id": 2, "points": [["not", "numbers"]]});
    let refused = wait_state(&sub, Duration::from_secs(10), |s| {
        let _ = pusher.send(2, &Patch::new().with_json("plan_request", bad.clone()));
        plan_of(s).is_some_and(|p| p["id"] == 2 && p["status"] == "error")
    })
    .expect("a malformed request got no error answer");
    let message = plan_of(&refused)
        .and_then(|p| p["error"].as_str())
        .unwrap_or_default()
        .to_owned();
    assert!(message.contains("malformed plan_request"), "{message}");

    let again = json!({"id": 3, "points": room(3.0, 3.0)});
    let served = wait_state(&sub, Duration::from_secs(60), |s| {
        let _ = pusher.send(2, &Patch::new().with_json("plan_request", again.clone()));
        plan_of(s).is_some_and(|p| p["id"] == 3 && p["status"] == "done")
    });
    assert!(
        served.is_some(),
        "the service stopped answering after a bad request"
    );
}
