//! `uwb` on real processes: trajectory + sim (the truth, and the wheels' vm/tm) + uwb in shadow mode
//! (its fused pose in loc_x/loc_y/loc_a) + the Ubisense emulator reading the true poses from the bus.
//! And uwb alone against the emulator's scripted circle: feed drops, garbage, reconnection.

use std::io::Write;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use transhumus_proto::{AgvState, Snapshot};
use transhumus_tests::{
    bus_args, free_port, free_ports, test_bus, trajectory_args, wait_state, Proc,
};

fn with(mut args: Vec<String>, extra: &[&str]) -> Vec<String> {
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

fn extra_f64(state: &AgvState, field: &str) -> Option<f64> {
    state.extra.get(field).and_then(|v| v.as_f64())
}

fn extra_bool(state: &AgvState, field: &str) -> Option<bool> {
    state.extra.get(field).and_then(|v| v.as_bool())
}

/// Distance between the true pose and uwb's fused one.
fn error(state: &AgvState) -> Option<f64> {
    let (x, y) = (extra_f64(state, "loc_x")?, extra_f64(state, "loc_y")?);
    Some((x - state.x).hypot(y - state.y))
}

#[test]
fn the_fused_pose_tracks_the_tags_and_a_five_metre_glitch_moves_it_less_than_30_cm() {
    let (pull, publish) = free_ports();
    let bus = bus_args(pull, publish);
    let uwb_port = free_port();
    let _trajectory = Proc::start("trajectory", &trajectory_args(pull, publish, None, &[]));
    let _sim = Proc::start("sim", &with(bus.clone(), &["--hosts", "2", "--seed", "1"]));
    let listen = format!("127.0.0.1:{uwb_port}");
    let _uwb = Proc::start(
        "uwb",
        &with(
            bus.clone(),
            &["--hosts", "2", "--listen", &listen, "--output", "shadow"],
        ),
    );
    // Noisy tags, a few outliers and dropped records, garbage, and a 5 m glitch for 2 s at t = 12 s.
    let _emulator = Proc::start(
        "ubisense-emulator",
        &with(
            bus.clone(),
            &[
                "--connect",
                &listen,
                "--source",
                "bus",
                "--hosts",
                "2",
                "--noise",
                "0.03",
                "--outlier-rate",
                "0.02",
                "--dropout-rate",
                "0.05",
                "--garbage-rate",
                "0.05",
                "--glitch-at",
                "12",
                "--glitch-for",
                "2",
                "--glitch-offset",
                "5,0",
            ],
        ),
    );
    let sub = test_bus(pull, publish).subscriber().expect("subscriber");
    let localised = wait_state(&sub, Duration::from_secs(20), |s: &Snapshot| {
        s.agvs
            .get(&2)
            .is_some_and(|a| extra_bool(a, "loc_lost") == Some(false) && error(a).is_some())
    });
    assert!(
        localised.is_some(),
        "uwb never localised host 2 from the emulated tags"
    );

    let mut worst: f64 = 0.0;
    let mut rejected_before = None;
    let mut rejected_after = 0.0;
    let mut lost_seen = false;
    let mut quality_min: f64 = 1.0;
    let mut samples = 0;
    let deadline = Instant::now() + Duration::from_secs(16);
    while Instant::now() < deadline {
        let Ok(Some(snapshot)) = sub.recv(Duration::from_millis(200)) else {
            continue;
        };
        let Some(state) = snapshot.agvs.get(&2) else {
            continue;
        };
        let Some(e) = error(state) else {
            continue;
        };
        samples += 1;
        worst = worst.max(e);
        let rejected = extra_f64(state, "loc_rejected").unwrap_or(0.0);
        rejected_before.get_or_insert(rejected);
        rejected_after = rejected;
        lost_seen |= extra_bool(state, "loc_lost") == Some(true);
        quality_min = quality_min.min(extra_f64(state, "loc_quality").unwrap_or(0.0));
    }
    eprintln!(
        "uwb: {samples} samples, worst fused error {worst:.3} m, rejected fixes {:?} -> {rejected_after}, min quality {quality_min:.2}",
        rejected_before
    );
    assert!(samples > 50, "only {samples} states with a fused pose");
    let glitch_rejections = rejected_after - rejected_before.unwrap_or(0.0);
    assert!(
        glitch_rejections >= 10.0,
        "the glitch was not refused ({glitch_rejections} fixes)"
    );
    assert!(
        worst < 0.3,
        "the fused pose moved {worst:.3} m from the truth"
    );
    assert!(!lost_seen, "a 2 s glitch must not lose the localisation");
}

#[test]
fn a_dropped_feed_is_flagged_lost_and_a_reconnected_one_recovers() {
    let (pull, publish) = free_ports();
    let bus = bus_args(pull, publish);
    let hub = test_bus(pull, publish).hub("127.0.0.1").expect("test hub");
    let uwb_port = free_port();
    let listen = format!("127.0.0.1:{uwb_port}");
    let _uwb = Proc::start(
        "uwb",
        &with(bus.clone(), &["--hosts", "3", "--listen", &listen]),
    );
    let emulator_args = with(
        bus.clone(),
        &[
            "--connect",
            &listen,
            "--source",
            "script",
            "--hosts",
            "3",
            "--noise",
            "0.02",
            "--garbage-rate",
            "0.2",
        ],
    );
    let mut emulator = Proc::start("ubisense-emulator", &emulator_args);

    // The hub receives uwb's patches directly: [3, {x, y, a, loc_*}].
    let next_patch = |timeout: Duration| -> Option<serde_json::Map<String, serde_json::Value>> {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if hub.wait_input(Duration::from_millis(100)).ok()? {
                if let Ok(Some(frame)) = hub.try_recv() {
                    let (host, patch) = transhumus_proto::wire::decode_push(&frame).ok()?;
                    assert_eq!(host, 3);
                    return Some(patch);
                }
            }
        }
        None
    };
    let wait_for =
        |what: &str,
         timeout: Duration,
         check: &dyn Fn(&serde_json::Map<String, serde_json::Value>) -> bool| {
            let end = Instant::now() + timeout;
            while Instant::now() < end {
                if let Some(p) = next_patch(Duration::from_millis(500)) {
                    if check(&p) {
                        return p;
                    }
                }
            }
            panic!("{what} not seen within {timeout:?}");
        };
    let start = transhumus_proto::site::Site::load("venice-2015").expect("site");
    let s = start.agv(3).expect("host 3").start_pose();
    let ok = wait_for("a localised pose", Duration::from_secs(15), &|p| {
        p.get("loc_lost") == Some(&false.into())
    });
    let x = ok["x"].as_f64().expect("x");
    let y = ok["y"].as_f64().expect("y");
    assert!(
        (x - s.x).hypot(y - s.y) < 0.3,
        "({x}, {y}) far from the scripted start ({}, {})",
        s.x,
        s.y
    );
    assert!(ok.get("anomaly") == Some(&false.into()) || ok.get("anomaly").is_none());

    // Raw garbage from a second client replaces the module's connection: nothing crashes.
    {
        let mut junk = TcpStream::connect(&listen).expect("connect to uwb");
        junk.write_all(&[0xff, 0xfe, 0x00, 0xd8, b'C', 0, 1, 2, 3])
            .expect("write");
        junk.write_all(&"x".repeat(5000).into_bytes())
            .expect("write");
    }
    // The module is gone (killed): after lost_after (5 s) the tree is flagged lost, anomaly set.
    emulator.signal("KILL");
    let _ = emulator.wait_exit(Duration::from_secs(2));
    let lost = wait_for("loc_lost", Duration::from_secs(12), &|p| {
        p.get("loc_lost") == Some(&true.into())
    });
    assert_eq!(lost["loc_status"], "Localisation lost");
    assert_eq!(
        lost.get("anomaly"),
        Some(&true.into()),
        "anomaly is set with the lost flag"
    );
    // The module comes back and reconnects: the localisation recovers.
    let _emulator = Proc::start("ubisense-emulator", &emulator_args);
    let back = wait_for("recovery", Duration::from_secs(15), &|p| {
        p.get("loc_lost") == Some(&false.into())
    });
    assert_eq!(
        back.get("anomaly"),
        Some(&false.into()),
        "anomaly is cleared on recovery"
    );
}
