//! The input and processor modules on real processes: `granier`, `normaliser`, `is-up`.
//!
//! Each test binds a real PULL + PUB pair on free loopback ports and plays the trajectory itself:
//! it publishes the states and reads what the module pushes. Every wait is bounded.

use std::time::{Duration, Instant};

use serde_json::{json, Map, Value};
use transhumus_bus::Hub;
use transhumus_proto::wire::decode_push;
use transhumus_proto::{AgvState, HostId, Snapshot, Timestamp};
use transhumus_tests::{bus_args, repo_data, test_bus, Proc};

/// Every push received within `timeout`, stopping early once `enough` have arrived.
fn pushes(hub: &Hub, timeout: Duration, enough: usize) -> Vec<(HostId, Map<String, Value>)> {
    let end = Instant::now() + timeout;
    let mut out = Vec::new();
    while out.len() < enough && Instant::now() < end {
        if !hub
            .wait_input(Duration::from_millis(50))
            .expect("poll pull")
        {
            continue;
        }
        while let Some(frame) = hub.try_recv().expect("receive") {
            out.push(decode_push(&frame).expect("a module pushes valid frames"));
        }
    }
    out
}

/// Publishes `snapshot` every 100 ms until a push satisfies `wanted` (returned) or `timeout` passes.
fn play_until(
    hub: &Hub,
    snapshot: &Snapshot,
    timeout: Duration,
    mut wanted: impl FnMut(HostId, &Map<String, Value>) -> bool,
) -> Option<Map<String, Value>> {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        hub.publish(&snapshot.encode()).expect("publish");
        for (host, patch) in pushes(hub, Duration::from_millis(100), usize::MAX) {
            if wanted(host, &patch) {
                return Some(patch);
            }
        }
    }
    None
}

fn args(bin_args: &[&str], pull: u16, publish: u16) -> Vec<String> {
    let mut all: Vec<String> = bin_args.iter().map(|s| (*s).to_owned()).collect();
    all.extend(bus_args(pull, publish));
    all
}

fn granier_of(patch: &Map<String, Value>) -> [f64; 3] {
    let values = patch["granier"].as_array().expect("granier is an array");
    assert_eq!(values.len(), 3);
    let v: Vec<f64> = values.iter().map(|x| x.as_f64().expect("number")).collect();
    [v[0], v[1], v[2]]
}

#[test]
fn granier_replay_pushes_the_first_rows_in_order() {
    let log = repo_data().join("sapflow/hyytiala-2016-07-25_31.log");
    let text = std::fs::read_to_string(&log).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (the sap-flow sample of data/, SMEAR II, Hyytiälä, CC BY 4.0)",
            log.display()
        )
    });
    let expected: Vec<[f64; 3]> = text
        .lines()
        .take(5)
        .map(|line| {
            let f: Vec<f64> = line
                .split(';')
                .skip(2)
                .map(|x| x.parse().expect("number"))
                .collect();
            [f[0], f[1], f[2]]
        })
        .collect();
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("bind hub");
    let (pull, publish) = hub.ports();
    let log = log.display().to_string();
    // 6000×: ten recorded minutes are 0.1 s.
    let _granier = Proc::start(
        "granier",
        &args(
            &[
                "replay",
                "--host",
                "3",
                "--log",
                &log,
                "--speed",
                "6000",
                "--first-now",
            ],
            pull,
            publish,
        ),
    );
    let got = pushes(&hub, Duration::from_secs(10), 5);
    assert!(got.len() >= 5, "only {} pushes", got.len());
    for ((host, patch), want) in got.iter().zip(&expected) {
        assert_eq!(*host, 3);
        assert_eq!(patch.len(), 1, "only granier is pushed: {patch:?}");
        assert_eq!(granier_of(patch), *want);
    }
}

#[test]
fn granier_replay_skips_bad_and_out_of_range_lines() {
    let dir = std::env::temp_dir().join(format!("transhumus-granier-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let log = dir.join("bad.log");
    std::fs::write(
        &log,
        "25-07-16;00:00:00;6.1;5.1;5.0\r\n\
         25-07-16;00:10:00;6.2;5.2\n\
         25-07-16;00:20:00;6.3;99.0;5.0\n\
         25-07-16;00:30:00;NaN;5.3;5.0\n\
         \0\x04\n\
         31-02-16;00:40:00;6.4;5.4;5.0\n\
         25-07-16;00:50:00;6.5;5.5;5.0\n",
    )
    .expect("write log");
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("bind hub");
    let (pull, publish) = hub.ports();
    let path = log.display().to_string();
    let mut granier = Proc::start(
        "granier",
        &args(
            &[
                "replay",
                "--host",
                "2",
                "--log",
                &path,
                "--speed",
                "6000",
                "--first-now",
            ],
            pull,
            publish,
        ),
    );
    assert_eq!(
        granier.wait_exit(Duration::from_secs(10)),
        Some(0),
        "ends after the last line"
    );
    let got = pushes(&hub, Duration::from_secs(2), 3);
    let values: Vec<[f64; 3]> = got.iter().map(|(_, p)| granier_of(p)).collect();
    assert_eq!(values, vec![[6.1, 5.1, 5.0], [6.5, 5.5, 5.0]]);

    // A log without one valid line is bad data.
    std::fs::write(&log, "garbage\n25-07-16;00:00:00;60;1;1\n").expect("write log");
    let mut granier = Proc::start(
        "granier",
        &args(&["replay", "--host", "2", "--log", &path], pull, publish),
    );
    assert_eq!(granier.wait_exit(Duration::from_secs(10)), Some(65));
    assert!(pushes(&hub, Duration::from_millis(300), 1).is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}

fn with_granier(host: HostId, granier: [f64; 3], gmi: [f64; 3], gma: [f64; 3]) -> Snapshot {
    let mut state = AgvState::new(host);
    state.granier = granier;
    state.gmi = gmi;
    state.gma = gma;
    let mut snapshot = Snapshot {
        trajectory: "sapflow".into(),
        ..Snapshot::default()
    };
    snapshot.agvs.insert(host, state);
    snapshot
}

fn gm_of(patch: &Map<String, Value>, field: &str) -> Vec<f64> {
    patch[field]
        .as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

#[test]
fn normaliser_scales_to_the_unit_interval_and_resumes_after_a_restart() {
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("bind hub");
    let (pull, publish) = hub.ports();
    let flags = args(&["--hosts", "3", "--period", "0.2"], pull, publish);
    let normaliser = Proc::start("normaliser", &flags);
    let (mut gmi, mut gma) = ([0.0; 3], [0.0; 3]);
    // Readings 4, 6, then 5: the last one sits in the middle of the observed range.
    for (reading, want_gm) in [(4.0, 0.5), (6.0, 1.0), (5.0, 0.5)] {
        let snapshot = with_granier(3, [reading; 3], gmi, gma);
        let patch = play_until(&hub, &snapshot, Duration::from_secs(10), |host, p| {
            host == 3
                && p.get("gm").is_some()
                && gm_of(p, "gma")[0] >= reading
                && gm_of(p, "gmi")[0] <= reading
                && (gm_of(p, "gm")[0] - want_gm).abs() < 1e-9
        })
        .unwrap_or_else(|| panic!("no gm {want_gm} for reading {reading}"));
        for g in gm_of(&patch, "gm") {
            assert!((0.0..=1.0).contains(&g));
        }
        gmi = [gm_of(&patch, "gmi")[0]; 3];
        gma = [gm_of(&patch, "gma")[0]; 3];
    }
    assert_eq!((gmi, gma), ([4.0; 3], [6.0; 3]));
    drop(normaliser);

    // A new normaliser reads gmi/gma back from the bus and continues from them.
    let _normaliser = Proc::start("normaliser", &flags);
    let snapshot = with_granier(3, [5.5; 3], [4.0; 3], [6.0; 3]);
    let patch = play_until(&hub, &snapshot, Duration::from_secs(10), |host, p| {
        host == 3 && p.get("gm").is_some()
    })
    .expect("the restarted normaliser pushes");
    assert_eq!(Value::Object(patch.clone())["gmi"], json!([4.0, 4.0, 4.0]));
    assert_eq!(Value::Object(patch.clone())["gma"], json!([6.0, 6.0, 6.0]));
    assert_eq!(gm_of(&patch, "gm"), vec![0.75; 3]);
}

#[test]
fn is_up_follows_changes_of_last_seen_not_the_clock() {
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("bind hub");
    let (pull, publish) = hub.ports();
    let _is_up = Proc::start("is-up", &args(&["--hosts", "3"], pull, publish));
    // The AGV's clock is stuck in 2001: only the changes of its timestamp matter.
    let snapshot_at = |tick: u64| {
        let mut state = AgvState::new(3);
        let (seconds, tenths) = (tick / 10, tick % 10);
        let text = format!(
            "2001-01-01 00:{:02}:{:02}.{tenths}",
            seconds / 60,
            seconds % 60
        );
        state.last_seen_agv = Timestamp::parse(&text).expect("valid timestamp");
        let mut s = Snapshot::default();
        s.agvs.insert(3, state);
        s
    };
    let mut tick = 0;
    let end = Instant::now() + Duration::from_secs(10);
    let mut up = false;
    while !up && Instant::now() < end {
        tick += 1;
        hub.publish(&snapshot_at(tick).encode()).expect("publish");
        up = pushes(&hub, Duration::from_millis(100), usize::MAX)
            .iter()
            .any(|(h, p)| *h == 3 && p.get("is_up") == Some(&Value::Bool(true)));
    }
    assert!(up, "is_up never became true while last_seen_agv changed");

    // Freeze the timestamp (the trajectory keeps publishing): false within about 2 s.
    let frozen = snapshot_at(tick);
    let frozen_at = Instant::now();
    let went_down = play_until(&hub, &frozen, Duration::from_secs(5), |h, p| {
        h == 3 && p.get("is_up") == Some(&Value::Bool(false))
    });
    let after = frozen_at.elapsed();
    assert!(
        went_down.is_some(),
        "is_up stayed true with a frozen timestamp"
    );
    assert!(
        after >= Duration::from_millis(1_500),
        "went down too early: {after:?}"
    );
    assert!(
        after <= Duration::from_millis(2_600),
        "went down too late: {after:?}"
    );
}

#[test]
fn granier_random_walks_in_range_and_stops_on_sigterm() {
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("bind hub");
    let (pull, publish) = hub.ports();
    // 250×: a step every 0.1 s.
    let mut granier = Proc::start(
        "granier",
        &args(
            &["random", "--host", "4", "--speed", "250", "--seed", "7"],
            pull,
            publish,
        ),
    );
    let got = pushes(&hub, Duration::from_secs(10), 3);
    assert!(got.len() >= 3, "only {} pushes", got.len());
    for (host, patch) in &got {
        assert_eq!(*host, 4);
        assert!(granier_of(patch).iter().all(|v| (0.0..=5.0).contains(v)));
    }
    granier.signal("TERM");
    assert_eq!(
        granier.wait_exit(Duration::from_secs(5)),
        Some(0),
        "clean stop on SIGTERM"
    );
}
