//! `send` and `tap` on real processes, with the test playing the trajectory on loopback ports.

use std::io::Read;
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use transhumus_bus::Hub;
use transhumus_proto::wire::decode_push;
use transhumus_proto::{AgvState, Snapshot};
use transhumus_tests::{bus_args, test_bus, Proc};

fn args(bin_args: &[&str], pull: u16, publish: u16) -> Vec<String> {
    let mut all: Vec<String> = bin_args.iter().map(|s| (*s).to_owned()).collect();
    all.extend(bus_args(pull, publish));
    all
}

/// The next pushed frame within `timeout`, as JSON.
fn next_push(hub: &Hub, timeout: Duration) -> Option<Value> {
    if !hub.wait_input(timeout).expect("poll pull") {
        return None;
    }
    let frame = hub.try_recv().expect("receive")?;
    let (host, patch) = decode_push(&frame).expect("valid frame");
    Some(json!([host, patch]))
}

fn mesh(hosts: &[u32]) -> Snapshot {
    let mut snapshot = Snapshot {
        trajectory: "destination".into(),
        ..Snapshot::default()
    };
    for &host in hosts {
        let mut state = AgvState::new(host);
        state.x = f64::from(host) + 0.5;
        state.is_up = true;
        snapshot.agvs.insert(host, state);
    }
    snapshot
}

#[test]
fn send_pushes_the_typed_patch() {
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("bind hub");
    let (pull, publish) = hub.ports();
    let mut send = Proc::start(
        "send",
        &args(
            &[
                "--host",
                "3",
                "stop=true",
                "destination=[12,9]",
                "status=Parked",
            ],
            pull,
            publish,
        ),
    );
    assert_eq!(send.wait_exit(Duration::from_secs(10)), Some(0));
    let pushed = next_push(&hub, Duration::from_secs(2)).expect("the patch arrived");
    assert_eq!(
        pushed,
        json!([3, {"stop": true, "destination": [12, 9], "status": "Parked"}])
    );
}

#[test]
fn send_refuses_a_wrong_type_and_sends_nothing() {
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("bind hub");
    let (pull, publish) = hub.ports();
    let mut send = Proc::start(
        "send",
        &args(&["--host", "3", "x=1", "stop=yes"], pull, publish),
    );
    assert_eq!(send.wait_exit(Duration::from_secs(10)), Some(65));
    assert_eq!(
        next_push(&hub, Duration::from_millis(500)),
        None,
        "nothing on the wire"
    );
}

#[test]
fn send_wait_echo_sees_the_published_values() {
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("bind hub");
    let (pull, publish) = hub.ports();
    let mut send = Proc::start(
        "send",
        &args(
            &["--host", "3", "--wait-echo", "destination=[12,9]"],
            pull,
            publish,
        ),
    );
    // A minimal trajectory: apply what is pushed, publish every 100 ms.
    let mut state = mesh(&[3]);
    let end = Instant::now() + Duration::from_secs(10);
    let mut code = None;
    while code.is_none() && Instant::now() < end {
        hub.publish(&state.encode()).expect("publish");
        if let Some(push) = next_push(&hub, Duration::from_millis(100)) {
            let patch = push[1].as_object().expect("patch").clone();
            state
                .agvs
                .get_mut(&3)
                .expect("host 3")
                .apply(&patch)
                .expect("valid patch");
        }
        code = send.wait_exit(Duration::from_millis(30));
    }
    assert_eq!(code, Some(0), "send --wait-echo did not see its echo");
    assert_eq!(state.agvs[&3].destination, [12.0, 9.0]);
}

#[test]
fn tap_json_prints_the_selected_hosts_and_fields() {
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("bind hub");
    let (pull, publish) = hub.ports();
    let mut tap = Proc::start(
        "tap",
        &args(
            &[
                "--json", "--count", "2", "--host", "3", "--fields", "x,is_up",
            ],
            pull,
            publish,
        ),
    );
    let snapshot = mesh(&[2, 3]);
    let end = Instant::now() + Duration::from_secs(10);
    let mut code = None;
    while code.is_none() && Instant::now() < end {
        hub.publish(&snapshot.encode()).expect("publish");
        std::thread::sleep(Duration::from_millis(100));
        code = tap.wait_exit(Duration::from_millis(30));
    }
    assert_eq!(code, Some(0), "tap did not exit after --count 2");
    let mut out = String::new();
    tap.child
        .stdout
        .take()
        .expect("piped stdout")
        .read_to_string(&mut out)
        .expect("read stdout");
    let lines: Vec<Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    assert_eq!(lines.len(), 2, "{out}");
    for line in lines {
        assert_eq!(
            line,
            json!({"3": {"x": 3.5, "is_up": true}, "trajectory": "destination"})
        );
    }
}

#[test]
fn send_room_pushes_a_checked_room_patch_to_a_real_trajectory() {
    let (_trajectory, ports) = transhumus_tests::start_trajectory(
        &transhumus_tests::trajectory_args(0, 0, None, &["--site", "abattoirs-2014"]),
    );
    let (pull, publish) = (ports.pull, ports.publish);
    let wind = r#"{"wind": {"speed_m_s": 4.5, "direction_deg": 270, "acceleration_m_s2": 0, "at": "2014-06-01 10:00:00"}}"#;
    let mut send = Proc::start(
        "send",
        &args(&["--room", "--wait-echo", "--json", wind], pull, publish),
    );
    assert_eq!(
        send.wait_exit(Duration::from_secs(15)),
        Some(0),
        "send --room --wait-echo did not see the room's wind"
    );
    let sub = test_bus(pull, publish).subscriber().expect("subscriber");
    let state =
        transhumus_tests::wait_state(&sub, Duration::from_secs(5), |s| s.room.wind.is_some())
            .expect("the room's wind is published");
    assert_eq!(state.room.wind.expect("wind").speed_m_s, 4.5);

    // Out of range: refused before anything is sent (exit 65), the published wind unchanged.
    let mut bad = Proc::start(
        "send",
        &args(
            &["--room", "--json", r#"{"wind": {"speed_m_s": 99.0}}"#],
            pull,
            publish,
        ),
    );
    assert_eq!(bad.wait_exit(Duration::from_secs(10)), Some(65));
    let later =
        transhumus_tests::wait_state(&sub, Duration::from_secs(2), |_| true).expect("state");
    assert_eq!(later.room.wind.expect("wind").speed_m_s, 4.5);
}
