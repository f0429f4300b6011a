//! The real `offroad-service` binary on the bus: with a real `trajectory` (site abattoirs-2014) and the test
//! playing the cameras and the weather station, and against a test that plays the trajectory and
//! publishes malformed states.
//!
//! Run alone with `cargo build -p transhumus-offroad-service -p transhumus-trajectory &&
//! cargo test -p transhumus-tests --test offroad_service`.

use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use transhumus_proto::wire::decode_push;
use transhumus_proto::{AgvState, HostId, Patch, Snapshot, Timestamp};
use transhumus_tests::{bus_args, start_trajectory, test_bus, trajectory_args, wait_state, Proc};

const PIANOS: [HostId; 3] = [21, 22, 23];
/// Start poses of abattoirs-2014 (x, y, heading).
const POSES: [(f64, f64, f64); 3] = [
    (5.0, 4.0, 0.0),
    (15.0, 8.0, std::f64::consts::FRAC_PI_2),
    (22.0, 5.0, std::f64::consts::PI),
];
/// Eq. B-1 on abattoirs-2014.
const R: f64 = 0.1;
const L: f64 = 1.5;
/// Lever arm of the tail tip, metres, as the brief states it (the farthest outline vertex, (2.05,
/// 0.62), is 2.1417 m from O: the planner's own bound is a little stricter than this check).
const TAIL: f64 = 2.14;
const TIP_BOUND: f64 = 0.35;

/// Fast steps so the test is short (the planner's horizon follows).
fn offroad_args(pull: u16, publish: u16) -> Vec<String> {
    let mut args = bus_args(pull, publish);
    args.extend(
        [
            "--site",
            "abattoirs-2014",
            "--period",
            "0.2",
            "--view-period",
            "0.5",
        ]
        .map(String::from),
    );
    args
}

/// The cameras and the weather station: every 100 ms each piano's pose with a fresh
/// `last_seen_agv` (unless frozen) and a fresh wind.
struct Cameras {
    frozen: Arc<Mutex<BTreeSet<HostId>>>,
    running: Arc<AtomicBool>,
    thread: Option<thread::JoinHandle<()>>,
}

impl Cameras {
    fn start(pull: u16, publish: u16) -> Cameras {
        let frozen = Arc::new(Mutex::new(BTreeSet::new()));
        let running = Arc::new(AtomicBool::new(true));
        let (f, r) = (frozen.clone(), running.clone());
        let thread = thread::spawn(move || {
            let bus = test_bus(pull, publish);
            let pusher = bus.pusher().expect("pusher");
            while r.load(Ordering::SeqCst) {
                let now = Timestamp::now_local();
                for (host, (x, y, a)) in PIANOS.iter().zip(POSES) {
                    if f.lock().expect("lock").contains(host) {
                        continue;
                    }
                    let patch = Patch::new().x(x).y(y).a(a).last_seen_agv(now).shocks(0_i64);
                    let _ = pusher.send(*host, &patch);
                }
                let wind = json!({"speed_m_s": 5.0, "direction_deg": 0.0,
                                  "acceleration_m_s2": 0.0, "at": now.to_string()});
                let _ = pusher.send_room(&Patch::new().with_json("wind", wind));
                thread::sleep(Duration::from_millis(100));
            }
        });
        Cameras {
            frozen,
            running,
            thread: Some(thread),
        }
    }

    fn freeze(&self, host: HostId) {
        self.frozen.lock().expect("lock").insert(host);
    }
}

impl Drop for Cameras {
    fn drop(&mut self) {
        self.running.store(false, Ordering::SeqCst);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

fn order(state: &AgvState) -> Option<([f64; 2], [f64; 2], Timestamp, &str)> {
    Some((
        state.wheels?,
        state.drive?,
        state.orders_at?,
        state.restraint.as_deref()?,
    ))
}

/// Eq. B-1 and the tail-tip bound on one published order.
fn check_order(host: HostId, state: &AgvState) {
    let Some(([left, right], [v, w], _, _)) = order(state) else {
        return;
    };
    let (v1, w1) = (R * (right + left) / 2.0, R * (right - left) / L);
    assert!(
        (v - v1).abs() < 1e-9 && (w - w1).abs() < 1e-9,
        "piano {host}: drive [{v}, {w}] vs wheels [{left}, {right}] → [{v1}, {w1}]"
    );
    assert!(
        v.abs() + w.abs() * TAIL <= TIP_BOUND + 1e-9,
        "piano {host}: tail tip at {} m/s",
        v.abs() + w.abs() * TAIL
    );
}

fn moving(state: &AgvState) -> bool {
    order(state).is_some_and(|(wheels, _, _, _)| wheels != [0.0, 0.0])
}

/// Watches the published states for `window`, checking every order, and returns which pianos had
/// changing orders_at and which moved.
fn watch(
    sub: &transhumus_bus::Subscriber,
    window: Duration,
) -> (BTreeSet<HostId>, BTreeSet<HostId>, Snapshot) {
    let end = Instant::now() + window;
    let mut first: [Option<Timestamp>; 3] = [None; 3];
    let (mut fresh, mut moved) = (BTreeSet::new(), BTreeSet::new());
    let mut last = Snapshot::default();
    while Instant::now() < end {
        let Ok(Some(snapshot)) = sub.recv(Duration::from_millis(200)) else {
            continue;
        };
        for (i, host) in PIANOS.iter().enumerate() {
            let Some(state) = snapshot.agvs.get(host) else {
                continue;
            };
            check_order(*host, state);
            if let Some((_, _, at, _)) = order(state) {
                if first[i].is_some_and(|t| t != at) {
                    fresh.insert(*host);
                }
                first[i].get_or_insert(at);
            }
            if moving(state) {
                moved.insert(*host);
            }
        }
        last = snapshot;
    }
    (fresh, moved, last)
}

fn restraint(snapshot: &Snapshot, host: HostId) -> Option<String> {
    snapshot.agvs.get(&host).and_then(|s| s.restraint.clone())
}

#[test]
fn offroad_drives_the_pianos_of_a_real_trajectory() {
    let (_trajectory, ports) =
        start_trajectory(&trajectory_args(0, 0, None, &["--site", "abattoirs-2014"]));
    let (pull, publish) = (ports.pull, ports.publish);
    // --status: this test has no simulator writing the pianos' status, so the planner may.
    let mut args = offroad_args(pull, publish);
    args.push("--status".into());
    let mut offroad = Proc::start("offroad-service", &args);
    let cameras = Cameras::start(pull, publish);
    let bus = test_bus(pull, publish);
    let sub = bus.subscriber().expect("subscriber");
    let pusher = bus.pusher().expect("pusher");

    // Orders for the three pianos, with fresh poses.
    wait_state(&sub, Duration::from_secs(20), |s| {
        PIANOS.iter().all(|h| {
            s.agvs
                .get(h)
                .and_then(order)
                .is_some_and(|(_, _, _, r)| r != "stale_pose")
        })
    })
    .expect("no orders with fresh poses for the three pianos");
    let (fresh, moved, last) = watch(&sub, Duration::from_secs(2));
    assert_eq!(
        fresh.len(),
        3,
        "orders_at changes for every piano: {fresh:?}"
    );
    // At their start poses, a 5 m/s north wind moves all three (the planner is deterministic).
    assert_eq!(moved.len(), 3, "the wind moves the pianos: {moved:?}");
    for host in PIANOS {
        let status = &last.agvs[&host].status;
        assert!(status.starts_with("offroad:"), "{host}: {status}");
    }

    // The room view, for the three hosts.
    let view = wait_state(&sub, Duration::from_secs(5), |s| {
        s.room
            .extra
            .get("offroad")
            .is_some_and(|v| v["fields"].is_object())
    })
    .expect("no offroad view in the room");
    let view = &view.room.extra["offroad"];
    assert!(Timestamp::parse(view["at"].as_str().expect("at")).is_some());
    assert_eq!(view["outline"].as_array().expect("outline").len(), 14);
    assert!(
        view["wind_run_m"].as_f64().is_some_and(|w| w > 0.0),
        "{}",
        view["wind_run_m"]
    );
    assert!(view.get("designated_visitor").is_some_and(Value::is_null));
    for host in ["21", "22", "23"] {
        let field = &view["fields"][host];
        let (nx, ny) = (
            field["nx"].as_u64().expect("nx"),
            field["ny"].as_u64().expect("ny"),
        );
        let values = field["values"].as_array().expect("values");
        assert_eq!(values.len() as u64, nx * ny, "{host}");
        assert!(values.iter().any(Value::is_null) && values.iter().any(Value::is_number));
        assert!(field["min"].as_f64() < field["max"].as_f64());
        let kinds: BTreeSet<&str> = view["potentials"][host]
            .as_array()
            .expect("potentials")
            .iter()
            .filter_map(|p| p["kind"].as_str())
            .collect();
        assert_eq!(
            kinds,
            BTreeSet::from(["wall", "forbidden", "wind", "piano"]),
            "{host}"
        );
    }

    // Malformed room and host data: refused by the trajectory, never a crash of offroad.
    for bad in [
        r#"["room", {"wind": "garbage"}]"#,
        r#"["room", {"wind": {"speed_m_s": 1e9, "direction_deg": 0, "acceleration_m_s2": 0, "at": "2014-06-01 10:00:00"}}]"#,
        r#"["room", {"visitors": {"at": "never", "points": 3}}]"#,
        r#"["room", {"visitors": {"at": "2014-06-01 10:00:00", "points": [{"id": 1, "x": 1e308, "y": -1e308}]}}]"#,
        r#"["room", {"offroad": "not a view"}]"#,
        r#"["room", 5]"#,
        r#"[21, {"x": "far", "shocks": 1.5}]"#,
        "not json",
    ] {
        let _ = pusher.send_raw(bad.as_bytes());
    }
    thread::sleep(Duration::from_millis(500));
    assert_eq!(offroad.wait_exit(Duration::ZERO), None, "offroad died");
    let (fresh, _, _) = watch(&sub, Duration::from_secs(2));
    assert_eq!(
        fresh.len(),
        3,
        "orders go on after malformed data: {fresh:?}"
    );
    // The view is published when it changes (each push, every second) and at each refresh, not in
    // every frame.
    wait_state(&sub, Duration::from_secs(6), |s| {
        s.room
            .extra
            .get("offroad")
            .is_some_and(|v| v["fields"].is_object())
    })
    .expect("the view is back");

    // A camera that freezes: its piano stops with stale_pose, the others go on.
    cameras.freeze(23);
    let stale = wait_state(&sub, Duration::from_secs(5), |s| {
        restraint(s, 23).as_deref() == Some("stale_pose")
    })
    .expect("piano 23 never got stale_pose");
    assert_eq!(stale.agvs[&23].wheels, Some([0.0, 0.0]));
    assert_eq!(stale.agvs[&23].drive, Some([0.0, 0.0]));

    // The operator stops one moving piano: zero, operator_stop; the other keeps moving.
    let (stopped, other) = (22, 21);
    pusher
        .send(stopped, &Patch::new().stop(true))
        .expect("push stop");
    wait_state(&sub, Duration::from_secs(5), |s| {
        restraint(s, stopped).as_deref() == Some("operator_stop")
    })
    .expect("the stopped piano never got operator_stop");
    let end = Instant::now() + Duration::from_secs(2);
    let mut other_moving = false;
    let mut other_fresh = BTreeSet::new();
    while Instant::now() < end {
        let Ok(Some(s)) = sub.recv(Duration::from_millis(200)) else {
            continue;
        };
        let state = &s.agvs[&stopped];
        assert_eq!(
            state.wheels,
            Some([0.0, 0.0]),
            "stopped piano {stopped} moves"
        );
        assert_eq!(state.restraint.as_deref(), Some("operator_stop"));
        assert_eq!(restraint(&s, 23).as_deref(), Some("stale_pose"));
        let o = &s.agvs[&other];
        assert_ne!(o.restraint.as_deref(), Some("operator_stop"));
        assert_ne!(o.restraint.as_deref(), Some("stale_pose"));
        other_moving |= moving(o);
        other_fresh.insert(o.orders_at);
    }
    assert!(other_moving, "piano {other} stopped moving");
    assert!(
        other_fresh.len() > 2,
        "piano {other}'s orders_at stopped changing"
    );

    // Resume.
    pusher
        .send(stopped, &Patch::new().stop(false))
        .expect("push resume");
    wait_state(&sub, Duration::from_secs(5), |s| {
        restraint(s, stopped).as_deref() != Some("operator_stop")
    })
    .expect("the piano never resumed");
    assert_eq!(offroad.wait_exit(Duration::ZERO), None, "offroad died");
    offroad.signal("TERM");
    assert_eq!(
        offroad.wait_exit(Duration::from_secs(5)),
        Some(0),
        "clean stop"
    );
}

#[test]
fn malformed_published_states_do_not_crash_it_and_silence_pushes_nothing() {
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("hub");
    let (pull, publish) = hub.ports();
    let mut offroad = Proc::start("offroad-service", &offroad_args(pull, publish));
    let good = |t: f64| {
        let stamp = format!("2014-06-01 10:00:{t:09.6}");
        let mut frame = serde_json::Map::new();
        for (host, (x, y, a)) in PIANOS.iter().zip(POSES) {
            frame.insert(
                host.to_string(),
                json!({"host": host, "x": x, "y": y, "a": a, "last_seen_agv": stamp, "shocks": 0}),
            );
        }
        frame.insert(
            "room".into(),
            json!({"wind": {"speed_m_s": 5.0, "direction_deg": 0.0, "acceleration_m_s2": 0.0, "at": stamp}}),
        );
        frame.insert("trajectory".into(), json!("test"));
        Value::Object(frame).to_string()
    };
    let bad = [
        "not json".to_owned(),
        "[1, 2, 3]".to_owned(),
        r#"{"21": {"x": "far"}, "22": 7, "room": {"wind": "calm", "visitors": {"at": 3}}, "trajectory": 1}"#.to_owned(),
        r#"{"room": [], "23": {"shocks": "many", "last_seen_agv": "yesterday"}}"#.to_owned(),
    ];
    let start = Instant::now();
    let mut received: Vec<(Instant, HostId, serde_json::Map<String, Value>)> = Vec::new();
    let pump = |until: Duration, publishing: bool, received: &mut Vec<_>| {
        let end = Instant::now() + until;
        let mut k = 0;
        while Instant::now() < end {
            // One frame per 100 ms, good and bad in turn (the subscriber is conflated: two frames
            // at once would leave it only the second).
            if publishing {
                let frame = if k % 2 == 0 {
                    good(start.elapsed().as_secs_f64() % 59.0)
                } else {
                    bad[(k / 2) % bad.len()].clone()
                };
                hub.publish(frame.as_bytes()).expect("publish");
                k += 1;
            }
            thread::sleep(Duration::from_millis(100));
            while let Some(frame) = hub.try_recv().expect("receive") {
                if let Ok((host, patch)) = decode_push(&frame) {
                    received.push((Instant::now(), host, patch));
                }
            }
        }
    };
    pump(Duration::from_secs(4), true, &mut received);
    assert_eq!(
        offroad.wait_exit(Duration::ZERO),
        None,
        "offroad died on malformed states"
    );
    let fresh: BTreeSet<HostId> = received
        .iter()
        .filter(|(_, _, p)| p.get("restraint").is_some_and(|r| r != "stale_pose"))
        .map(|(_, h, _)| *h)
        .collect();
    assert_eq!(
        fresh,
        BTreeSet::from(PIANOS),
        "orders with fresh poses for all"
    );
    // The bus goes silent: after a second, nothing more is pushed.
    let silent_from = Instant::now();
    received.clear();
    pump(Duration::from_secs(3), false, &mut received);
    let late = received
        .iter()
        .filter(|(at, _, _)| at.duration_since(silent_from) > Duration::from_millis(1_500))
        .count();
    assert_eq!(late, 0, "offroad pushed while the bus was silent");
    offroad.signal("INT");
    assert_eq!(offroad.wait_exit(Duration::from_secs(5)), Some(0));
}
