//! `uwb` on real processes: trajectory + sim (the truth, and the wheels' vm/tm) + uwb in shadow mode
//! (its fused pose in loc_x/loc_y/loc_a) + the Ubisense emulator reading the true poses from the bus.
//! And uwb alone against the emulator's scripted circle: feed drops, garbage, reconnection; and the
//! attacks of issue 13 on its port and its odometry (a forged feed, a flood, absurd wheel speeds).

use std::io::Write;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use transhumus_proto::{AgvState, Snapshot};
use transhumus_tests::{
    bus_args, start_listening, start_trajectory, test_bus, trajectory_args, wait_state, Proc,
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
    let (_trajectory, ports) = start_trajectory(&trajectory_args(0, 0, None, &[]));
    let bus = bus_args(ports.pull, ports.publish);
    let (pull, publish) = (ports.pull, ports.publish);
    let _sim = Proc::start("sim", &with(bus.clone(), &["--hosts", "2", "--seed", "1"]));
    let (_uwb, listen) = start_listening(
        "uwb",
        &with(
            bus.clone(),
            &[
                "--hosts",
                "2",
                "--listen",
                "127.0.0.1:0",
                "--output",
                "shadow",
            ],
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
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("test hub");
    let (pull, publish) = hub.ports();
    let bus = bus_args(pull, publish);
    let (_uwb, listen) = start_listening(
        "uwb",
        &with(bus.clone(), &["--hosts", "3", "--listen", "127.0.0.1:0"]),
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

    // Raw garbage from a second client is refused while the module's feed is live: nothing crashes.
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

/// Patches uwb pushes to the test's hub, `(host, fields)`, waiting up to `timeout` for one.
fn next_patch(
    hub: &transhumus_bus::Hub,
    timeout: Duration,
) -> Option<(u32, serde_json::Map<String, serde_json::Value>)> {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if hub.wait_input(Duration::from_millis(50)).ok()? {
            if let Ok(Some(frame)) = hub.try_recv() {
                return transhumus_proto::wire::decode_push(&frame).ok();
            }
        }
    }
    None
}

fn field(patch: &serde_json::Map<String, serde_json::Value>, name: &str) -> f64 {
    patch.get(name).and_then(|v| v.as_f64()).unwrap_or(f64::NAN)
}

/// The feed's bytes for one round of the default tags of `host` (0.9 m circle at 0°, 120°, 240°) on
/// a tree at `(x, y)` heading 0: UTF-16LE, decimal commas, `C` after each record.
fn forged_round(host: u32, x: f64, y: f64) -> Vec<u8> {
    let mut text = String::new();
    for k in 0..3 {
        let angle = std::f64::consts::TAU * k as f64 / 3.0;
        let (tx, ty) = (x + 0.9 * angle.cos(), y + 0.9 * angle.sin());
        let comma = |v: f64| format!("{v:.3}").replace('.', ",");
        text.push_str(&format!(
            "tag{}-{} {} {} 0,000 2026-01-01 12:00:00C",
            k + 1,
            host - 1,
            comma(tx),
            comma(ty)
        ));
    }
    text.encode_utf16().flat_map(u16::to_le_bytes).collect()
}

/// A TCP connection to `to` from the loopback address `from` (bound before connecting).
fn connect_from(from: &str, to: &str) -> std::io::Result<TcpStream> {
    use socket2::{Domain, Socket, Type};
    let to: std::net::SocketAddr = to.parse().expect("address");
    let socket = Socket::new(Domain::IPV4, Type::STREAM, None)?;
    let from: std::net::SocketAddr = format!("{from}:0").parse().expect("address");
    socket.bind(&from.into())?;
    socket.connect_timeout(&to.into(), Duration::from_secs(2))?;
    Ok(socket.into())
}

/// An attacker's loop: sends forged rounds for `host` at `(x, y)` every 100 ms for `seconds` from
/// the loopback address `from`, reconnecting at once whenever uwb closes the connection. Returns how
/// many connections uwb closed, and the longest time one of them stayed open.
fn forge(from: &str, to: &str, host: u32, (x, y): (f64, f64), seconds: f64) -> (u32, Duration) {
    let start = Instant::now();
    let round = forged_round(host, x, y);
    let mut closed = 0;
    let mut longest = Duration::ZERO;
    while start.elapsed().as_secs_f64() < seconds {
        let Ok(mut stream) = connect_from(from, to) else {
            std::thread::sleep(Duration::from_millis(10));
            continue;
        };
        let opened = Instant::now();
        while start.elapsed().as_secs_f64() < seconds {
            if stream.write_all(&round).is_err() {
                closed += 1;
                break;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        longest = longest.max(opened.elapsed());
    }
    (closed, longest)
}

/// `uwb` for host 3 on an ephemeral loopback port; returns it and the address it listens on.
fn uwb_alone(bus: &[String], extra: &[&str]) -> (Proc, String) {
    let mut args = with(bus.to_vec(), &["--hosts", "3", "--listen", "127.0.0.1:0"]);
    args.extend(extra.iter().map(|s| s.to_string()));
    start_listening("uwb", &args)
}

fn scripted_emulator(listen: &str, bus: &[String]) -> Proc {
    Proc::start(
        "ubisense-emulator",
        &with(
            bus.to_vec(),
            &[
                "--connect",
                listen,
                "--source",
                "script",
                "--hosts",
                "3",
                "--noise",
                "0.02",
            ],
        ),
    )
}

/// Waits for a patch of host 3 localised within `radius` m of `(x, y)`.
fn wait_localised_near(hub: &transhumus_bus::Hub, x: f64, y: f64, radius: f64, timeout: Duration) {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if let Some((3, p)) = next_patch(hub, Duration::from_millis(500)) {
            if p.get("loc_lost") == Some(&false.into())
                && (field(&p, "x") - x).hypot(field(&p, "y") - y) < radius
            {
                return;
            }
        }
    }
    panic!("host 3 not localised near ({x}, {y}) within {timeout:?}");
}

/// Issue 13: a fake feed took over the port and, after ~10 s of consistent fake fixes, moved the tree.
/// Now a fake feed from an address not in --allow-from is refused, and so is one from an allowed
/// address while the module's feed is live; the believed pose stays on the module's.
#[test]
fn a_forged_feed_cannot_take_over_the_live_one() {
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("test hub");
    let (pull, publish) = hub.ports();
    let bus = bus_args(pull, publish);
    let (_uwb, listen) = uwb_alone(&bus, &["--allow-from", "127.0.0.1"]);
    let _emulator = scripted_emulator(&listen, &bus);
    // Host 3 starts at (17, 9) in venice-2015 and runs a 2 m circle from there.
    wait_localised_near(&hub, 17.0, 9.0, 0.5, Duration::from_secs(15));

    // Two forgers for 13 s (longer than reinit_after, 10 s) claiming the tree is at (5, 5), each
    // reconnecting as soon as it is closed: one from 127.0.0.2 (not allowed), one from 127.0.0.1
    // (allowed, but the module's feed is live).
    let forger = |from: &'static str| {
        let to = listen.clone();
        std::thread::spawn(move || forge(from, &to, 3, (5.0, 5.0), 13.0))
    };
    let outsider = forger("127.0.0.2");
    let insider = forger("127.0.0.1");
    let end = Instant::now() + Duration::from_secs(13);
    let mut samples = 0;
    while Instant::now() < end {
        let Some((3, p)) = next_patch(&hub, Duration::from_millis(500)) else {
            continue;
        };
        let (x, y) = (field(&p, "x"), field(&p, "y"));
        let from_start = (x - 17.0).hypot(y - 9.0);
        assert!(
            from_start < 4.5,
            "the forged feed moved the pose to ({x}, {y})"
        );
        assert_eq!(p.get("loc_lost"), Some(&false.into()), "{p:?}");
        samples += 1;
    }
    assert!(samples > 50, "only {samples} patches during the attack");
    for (who, forger) in [("127.0.0.2", outsider), ("127.0.0.1", insider)] {
        let (closed, longest) = forger.join().expect("forger thread");
        eprintln!("forger from {who}: closed {closed} times, longest connection {longest:?}");
        assert!(
            closed >= 5 && longest < Duration::from_secs(1),
            "the forged feed from {who} was kept: closed {closed} times, longest {longest:?}"
        );
    }
}

/// Issue 13: a flood of random bytes starved the loop (it read until WouldBlock) and froze the fix
/// age for seconds. Now the loop reads a bounded number of bytes per iteration, keeps pushing every
/// period, and closes a connection that sends only garbage; the module then connects and localises.
#[test]
fn a_flood_of_random_bytes_neither_freezes_the_pushes_nor_keeps_the_port() {
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("test hub");
    let (pull, publish) = hub.ports();
    let bus = bus_args(pull, publish);
    let (_uwb, listen) = uwb_alone(&bus, &["--garbage-timeout", "4"]);
    next_patch(&hub, Duration::from_secs(10)).expect("uwb pushes before any feed");

    let mut flood = TcpStream::connect(&listen).expect("connect the flood");
    let flooder = std::thread::spawn(move || {
        // xorshift bytes, 64 KiB per write, as fast as the socket takes them, for at most 20 s.
        let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut block = vec![0u8; 64 * 1024];
        let start = Instant::now();
        let mut sent: u64 = 0;
        while start.elapsed() < Duration::from_secs(20) {
            for b in block.iter_mut() {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                *b = state as u8;
            }
            match flood.write_all(&block) {
                Ok(()) => sent += block.len() as u64,
                Err(_) => return (Some(start.elapsed()), sent),
            }
        }
        (None, sent)
    });
    let start = Instant::now();
    let mut last = Instant::now();
    let mut worst_gap = Duration::ZERO;
    let mut patches = 0;
    while start.elapsed() < Duration::from_secs(4) {
        if next_patch(&hub, Duration::from_secs(2)).is_some() {
            worst_gap = worst_gap.max(last.elapsed());
            last = Instant::now();
            patches += 1;
        }
    }
    worst_gap = worst_gap.max(last.elapsed());
    let (closed_after, sent) = flooder.join().expect("flood thread");
    eprintln!(
        "flood: {patches} patches in 4 s, worst gap {worst_gap:?}, {sent} bytes sent, closed after {closed_after:?}"
    );
    assert!(
        worst_gap < Duration::from_secs(1),
        "the pushes stalled for {worst_gap:?} under the flood (period 100 ms)"
    );
    let closed_after = closed_after.expect("uwb kept the flooding connection open for 20 s");
    assert!(
        closed_after >= Duration::from_millis(3500) && closed_after < Duration::from_secs(8),
        "the garbage-only connection was closed after {closed_after:?} (--garbage-timeout 4)"
    );
    // The port is free again: the module (from an allowed address, here any loopback) is taken.
    let _emulator = scripted_emulator(&listen, &bus);
    wait_localised_near(&hub, 17.0, 9.0, 0.5, Duration::from_secs(15));
}

/// Issue 13: `vm = ±1.8e308` drove the fused pose to x ≈ −6e307. Now a wheel speed beyond the site's
/// limit is clamped to it (and counted), so the pose stays on the tags.
#[test]
fn absurd_odometry_is_clamped_and_the_pose_stays_on_the_tags() {
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("test hub");
    let (pull, publish) = hub.ports();
    let bus = bus_args(pull, publish);
    let (_uwb, listen) = uwb_alone(&bus, &[]);
    let _emulator = scripted_emulator(&listen, &bus);
    wait_localised_near(&hub, 17.0, 9.0, 0.5, Duration::from_secs(15));
    // The largest finite wheel speeds, opposite on two turrets, with a fresh last_seen_agv each time.
    let end = Instant::now() + Duration::from_secs(5);
    let mut k = 0u32;
    let mut clamped = 0.0;
    let mut samples = 0;
    while Instant::now() < end {
        k += 1;
        let mut state = AgvState::new(3);
        state.vm = [f64::MAX, -f64::MAX, 1e300];
        state.tm = [0.0, 1.0, -2.0];
        state.last_seen_agv = transhumus_proto::Timestamp::parse(&format!(
            "2026-01-01 12:{:02}:{:02}.{:03}",
            k / 600,
            (k / 10) % 60,
            (k % 10) * 100
        ))
        .expect("timestamp");
        let snapshot = Snapshot {
            trajectory: "test".into(),
            agvs: std::collections::BTreeMap::from([(3, state)]),
            ..Snapshot::default()
        };
        hub.publish(&snapshot.encode()).expect("publish");
        let pause = Instant::now() + Duration::from_millis(100);
        while let Some((3, p)) = next_patch(&hub, pause.saturating_duration_since(Instant::now())) {
            let (x, y) = (field(&p, "x"), field(&p, "y"));
            assert!(
                (x - 17.0).hypot(y - 9.0) < 4.5,
                "absurd odometry moved the pose to ({x}, {y})"
            );
            clamped = field(&p, "loc_odometry_clamped");
            samples += 1;
        }
    }
    assert!(samples > 20, "only {samples} patches");
    assert!(
        clamped >= 10.0,
        "the absurd speeds were not counted as clamped ({clamped})"
    );
}

/// Listening beyond loopback without `--allow-from` is a configuration error (exit 78), found before
/// anything is bound; an empty `TRANSHUMUS_UWB_ALLOW_FROM=` line is refused by name.
#[test]
fn listening_beyond_loopback_needs_an_allow_list() {
    // A bus of the test's own (ports the system picks), so a uwb that wrongly went on would find it.
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("test hub");
    let (pull, publish) = hub.ports();
    let bus = bus_args(pull, publish);
    let mut open = Proc::start("uwb", &with(bus.clone(), &["--listen", "0.0.0.0:0"]));
    assert_eq!(open.wait_exit(Duration::from_secs(10)), Some(78));
    let empty = std::process::Command::new(transhumus_tests::bin("uwb"))
        .args(with(bus, &["--listen", "0.0.0.0:0"]))
        .env("TRANSHUMUS_UWB_ALLOW_FROM", "")
        .output()
        .expect("run uwb");
    assert_eq!(empty.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&empty.stderr);
    assert!(
        stderr.contains("--allow-from") && stderr.contains("empty"),
        "{stderr}"
    );
}

/// Issue 15: the original installation had one tag per tree, named so that it ends with the digit
/// `host - 1`, and no configuration file. The default layout takes such a lone tag as the tree's
/// centre with the record's own heading.
#[test]
fn the_original_one_tag_per_tree_is_localised_without_a_config_file() {
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("test hub");
    let (pull, publish) = hub.ports();
    let bus = bus_args(pull, publish);
    let (mut uwb, listen) = uwb_alone(&bus, &[]);
    let comma = |v: f64| format!("{v:.3}").replace('.', ",");
    // `tag2`: digit 2, host 3, at (16.0, 8.5) heading 0.5 rad.
    let record = format!(
        "tag2 {} {} {} 2026-01-01 12:00:00C",
        comma(16.0),
        comma(8.5),
        comma(0.5)
    );
    let bytes: Vec<u8> = record.encode_utf16().flat_map(u16::to_le_bytes).collect();
    let mut stream = None;
    let end = Instant::now() + Duration::from_secs(20);
    let mut localised = None;
    while Instant::now() < end && localised.is_none() {
        if stream.is_none() {
            stream = TcpStream::connect(&listen).ok();
        }
        if let Some(s) = stream.as_mut() {
            if s.write_all(&bytes).is_err() {
                stream = None;
            }
        }
        if let Some((3, p)) = next_patch(&hub, Duration::from_millis(100)) {
            if p.get("loc_lost") == Some(&false.into()) {
                localised = Some(p);
            }
        }
    }
    let p = localised.expect("host 3 localised from its lone tag");
    let (x, y, a) = (field(&p, "x"), field(&p, "y"), field(&p, "a"));
    assert!(
        (x - 16.0).abs() < 0.05 && (y - 8.5).abs() < 0.05,
        "pose ({x}, {y})"
    );
    assert!((a - 0.5).abs() < 0.05, "heading {a} from the record");
    uwb.signal("TERM");
    assert_eq!(
        uwb.wait_exit(Duration::from_secs(10)),
        Some(0),
        "clean exit"
    );
}
