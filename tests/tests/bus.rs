//! The bus's six reliability properties, each proven against a real `trajectory` process that the test
//! starts, kills, stops and restarts on loopback ports. The peers are this test's own libzmq sockets
//! (through the bus crate, or raw where a misbehaving peer is needed).

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use serde_json::json;
use transhumus_bus::BusOptions;
use transhumus_proto::Patch;
use transhumus_tests::{
    count_states, eventually, restart_trajectory, start_trajectory, test_bus, test_bus_with,
    trajectory_args, wait_state,
};

fn has(
    snapshot: &transhumus_proto::Snapshot,
    host: u32,
    field: &str,
    value: serde_json::Value,
) -> bool {
    snapshot
        .agvs
        .get(&host)
        .and_then(|s| s.extra.get(field))
        .is_some_and(|v| *v == value)
}

fn counter(snapshot: &transhumus_proto::Snapshot, host: u32) -> i64 {
    snapshot
        .agvs
        .get(&host)
        .and_then(|s| s.extra.get("counter"))
        .and_then(|v| v.as_i64())
        .unwrap_or(-1)
}

/// Property 1: A module started before the trajectory neither blocks nor fails; it connects when it appears.
#[test]
fn module_started_first_connects_when_the_trajectory_appears() {
    // The trajectory's address, from a run stopped before the module starts (the ports the system
    // gave it, so no other test holds them): the module then starts with no trajectory there.
    let args = trajectory_args(0, 0, None, &[]);
    let (mut first, ports) = start_trajectory(&args);
    first.signal("KILL");
    first.wait_exit(Duration::from_secs(2)).expect("killed");
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = test_bus(pull, publish);
    let pusher = bus.pusher().expect("pusher without a trajectory");
    let sub = bus.subscriber().expect("subscriber without a trajectory");
    let start = Instant::now();
    for _ in 0..100 {
        // Queued (or refused when full), never blocking.
        let _ = pusher.send(3, &Patch::new().with_field("early_bird", true));
    }
    assert!(
        start.elapsed() < Duration::from_secs(1),
        "sending without a peer blocked"
    );
    assert!(sub
        .recv(Duration::from_millis(300))
        .expect("recv")
        .is_none());

    let _trajectory = restart_trajectory(&args, ports);
    let seen = wait_state(&sub, Duration::from_secs(5), |s| {
        has(s, 3, "early_bird", json!(true))
    });
    assert!(
        seen.is_some(),
        "the early patch never reached the published state"
    );
    assert!(sub.connected() && pusher.connected());
}

/// Property 2: When the trajectory restarts, pushers and subscribers deliver again within 2 s by themselves.
#[test]
fn pushers_and_subscribers_recover_within_two_seconds_of_a_restart() {
    let args = trajectory_args(0, 0, None, &[]);
    let (mut trajectory, ports) = start_trajectory(&args);
    let bus = test_bus(ports.pull, ports.publish);
    let pusher = bus.pusher().expect("pusher");
    let sub = bus.subscriber().expect("subscriber");
    let mut n = 0i64;
    let mut push_next = |pusher: &transhumus_bus::Pusher| {
        n += 1;
        let _ = pusher.send(2, &Patch::new().with_field("counter", n));
        n
    };
    assert!(wait_state(&sub, Duration::from_secs(5), |s| {
        push_next(&pusher);
        counter(s, 2) > 0
    })
    .is_some());

    trajectory.signal("KILL");
    trajectory
        .wait_exit(Duration::from_secs(2))
        .expect("killed");
    std::thread::sleep(Duration::from_millis(300));
    let restarted = Instant::now();
    let _again = restart_trajectory(&args, ports);
    let mut sent_after = None;
    let seen = wait_state(&sub, Duration::from_secs(5), |s| {
        let k = push_next(&pusher);
        let first = *sent_after.get_or_insert(k);
        counter(s, 2) >= first
    });
    let took = restarted.elapsed();
    assert!(seen.is_some(), "no delivery after the restart");
    assert!(
        took < Duration::from_secs(2),
        "delivery resumed only after {took:?}"
    );
}

/// Property 3: A subscriber that stops reading neither blocks the trajectory nor makes its memory grow: its queue
/// holds a few states at most, and since it no longer answers heartbeats it is dropped.
#[test]
fn a_stalled_subscriber_is_bounded_and_blocks_nobody() {
    let (trajectory, ports) = start_trajectory(&trajectory_args(0, 0, None, &[]));
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = test_bus(pull, publish);
    let pusher = bus.pusher().expect("pusher");
    let healthy = bus.subscriber().expect("subscriber");
    // The trajectory is up (bound) before the raw peer dials it.
    assert!(
        healthy
            .recv(Duration::from_secs(5))
            .expect("recv")
            .is_some(),
        "trajectory never published"
    );
    // Each published state carries ~170 kB (near the room's and a host's caps on unknown fields):
    // 1.7 MB/s at 10 Hz towards a peer that never reads.
    pusher
        .send_room(&Patch::new().with_field("ballast", "x".repeat(150_000)))
        .expect("push room ballast");
    pusher
        .send(4, &Patch::new().with_field("ballast", "x".repeat(20_000)))
        .expect("push ballast");
    // A subscriber that completes the ZMTP handshake, subscribes to everything, then never reads.
    let mut stalled = TcpStream::connect(("127.0.0.1", publish)).expect("connect pub");
    stalled.write_all(&zmtp_greeting()).expect("greeting");
    let mut their_greeting = [0u8; 64];
    stalled
        .set_read_timeout(Some(Duration::from_secs(5)))
        .expect("timeout");
    stalled
        .read_exact(&mut their_greeting)
        .expect("server greeting");
    stalled.write_all(&ready_command("SUB")).expect("ready");
    stalled
        .write_all(&[0x00, 0x01, 0x01])
        .expect("subscribe to everything");
    assert!(wait_state(&healthy, Duration::from_secs(5), |s| s.agvs[&4]
        .extra
        .contains_key("ballast")
        && s.room.extra.contains_key("ballast"))
    .is_some());
    let rss_before = trajectory.rss_kb();
    let received = count_states(&healthy, Duration::from_secs(8));
    let rss_after = trajectory.rss_kb();
    // 14 MB were produced for the stalled peer; the queue keeps a handful of states at most.
    assert!(
        rss_after < rss_before + 40_000,
        "trajectory grew from {rss_before} kB to {rss_after} kB behind a stalled subscriber"
    );
    assert!(
        received >= 40,
        "the healthy subscriber got only {received} states in 8 s"
    );
    // Not reading, it cannot answer heartbeats either: the trajectory dropped it.
    assert!(
        closed_by_peer(&mut stalled, Duration::from_secs(5)),
        "the stalled subscriber was never dropped"
    );
}

fn zmtp_greeting() -> Vec<u8> {
    let mut g = vec![0xFF, 0, 0, 0, 0, 0, 0, 0, 1, 0x7F, 3, 0];
    let mut mechanism = b"NULL".to_vec();
    mechanism.resize(20, 0);
    g.extend(mechanism);
    g.push(0);
    g.resize(64, 0);
    g
}

fn ready_command(socket_type: &str) -> Vec<u8> {
    let mut body = vec![5];
    body.extend(b"READY");
    body.push(11);
    body.extend(b"Socket-Type");
    body.extend((socket_type.len() as u32).to_be_bytes());
    body.extend(socket_type.as_bytes());
    let mut frame = vec![0x04, body.len() as u8];
    frame.extend(body);
    frame
}

/// Reads until the peer closes (true) or `timeout` passes (false).
fn closed_by_peer(stream: &mut TcpStream, timeout: Duration) -> bool {
    stream
        .set_read_timeout(Some(Duration::from_millis(100)))
        .expect("timeout");
    let end = Instant::now() + timeout;
    let mut buffer = [0u8; 4096];
    while Instant::now() < end {
        match stream.read(&mut buffer) {
            Ok(0) => return true,
            Ok(_) => {}
            Err(e)
                if e.kind() == std::io::ErrorKind::WouldBlock
                    || e.kind() == std::io::ErrorKind::TimedOut => {}
            Err(_) => return true,
        }
    }
    false
}

/// Property 4: Garbage, an HTTP request, a frame header announcing a terabyte, or an oversized message never crash
/// or stall the trajectory: the connection is dropped and the loop goes on.
#[test]
fn hostile_bytes_are_dropped_and_the_loop_goes_on() {
    let (mut trajectory, ports) = start_trajectory(&trajectory_args(0, 0, None, &[]));
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = test_bus(pull, publish);
    let sub = bus.subscriber().expect("subscriber");
    assert!(sub.recv(Duration::from_secs(5)).expect("recv").is_some());

    let mut garbage = TcpStream::connect(("127.0.0.1", pull)).expect("connect pull");
    garbage
        .write_all(&[0x13, 0x37, 0xde, 0xad, 0xbe, 0xef].repeat(100))
        .expect("write");
    assert!(
        closed_by_peer(&mut garbage, Duration::from_secs(5)),
        "garbage connection kept open"
    );

    let mut http = TcpStream::connect(("127.0.0.1", publish)).expect("connect pub");
    http.write_all(b"GET / HTTP/1.1\r\nHost: localhost\r\n\r\n")
        .expect("write");
    assert!(
        closed_by_peer(&mut http, Duration::from_secs(5)),
        "HTTP connection kept open"
    );

    let mut huge = TcpStream::connect(("127.0.0.1", pull)).expect("connect pull");
    huge.write_all(&zmtp_greeting()).expect("greeting");
    let mut their_greeting = [0u8; 64];
    huge.set_read_timeout(Some(Duration::from_secs(5)))
        .expect("timeout");
    huge.read_exact(&mut their_greeting)
        .expect("server greeting");
    huge.write_all(&ready_command("PUSH")).expect("ready");
    let mut header = vec![0x02];
    header.extend((1u64 << 40).to_be_bytes());
    header.extend([b'['; 64]);
    huge.write_all(&header).expect("terabyte header");
    assert!(
        closed_by_peer(&mut huge, Duration::from_secs(5)),
        "terabyte frame not refused"
    );

    // A real pusher sending 10 MB (over the 1 MiB limit), then a normal patch.
    let pusher = bus.pusher().expect("pusher");
    let big = format!("[2, {{\"blob\": \"{}\"}}]", "y".repeat(10 << 20));
    pusher
        .send_raw(big.as_bytes())
        .expect("queue the big frame");
    let after = Instant::now();
    let seen = wait_state(&sub, Duration::from_secs(8), |s| {
        let _ = pusher.send(2, &Patch::new().with_field("after_big", true));
        has(s, 2, "after_big", json!(true))
    })
    .expect("the pusher recovered after its oversized message was refused");
    assert!(
        !seen.agvs[&2].extra.contains_key("blob"),
        "the 10 MB message was accepted"
    );
    assert!(after.elapsed() < Duration::from_secs(8));

    // Still publishing at its period.
    let count = count_states(&sub, Duration::from_secs(1));
    assert!(count >= 7, "only {count} states in 1 s after the attacks");
    assert_eq!(
        trajectory.wait_exit(Duration::from_millis(10)),
        None,
        "trajectory died"
    );
}

/// Property 5: A clean shutdown delivers what was accepted for sending (bounded linger).
#[test]
fn closing_a_pusher_delivers_what_it_queued() {
    let (_trajectory, ports) = start_trajectory(&trajectory_args(0, 0, None, &[]));
    let (pull, publish) = (ports.pull, ports.publish);
    let watcher = test_bus(pull, publish);
    let sub = watcher.subscriber().expect("subscriber");
    assert!(sub.recv(Duration::from_secs(5)).expect("recv").is_some());
    {
        // The default linger (1 s) bounds how long a closing module waits; 20 000 messages drain in
        // about 0.5 s on a free machine but not always in 1 s on a loaded one (the trajectory
        // reads its PULL socket at its own pace), so this test gives the drain 10 s: the property
        // is that what was accepted goes out on close, within the linger.
        let bus = test_bus_with(
            pull,
            publish,
            BusOptions {
                linger: Duration::from_secs(10),
                ..BusOptions::default()
            },
        );
        let pusher = bus.pusher().expect("pusher");
        assert!(eventually(Duration::from_secs(5), || pusher.connected().then_some(())).is_some());
        for n in 1..=20_000i64 {
            pusher
                .send(3, &Patch::new().with_field("counter", n))
                .expect("queue");
        }
        // Dropping the pusher and its bus here waits for the queue to drain (linger).
    }
    let last = wait_state(&sub, Duration::from_secs(10), |s| counter(s, 3) == 20_000);
    assert!(last.is_some(), "messages queued before close were lost");
}

/// Property 6: Dead peers are detected by heartbeats: a frozen trajectory (SIGSTOP keeps its TCP connections
/// open, the half-open case) is noticed by its peers, which resume when it comes back.
#[test]
fn heartbeats_detect_a_frozen_trajectory() {
    let (trajectory, ports) = start_trajectory(&trajectory_args(0, 0, None, &[]));
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = test_bus(pull, publish);
    let sub = bus.subscriber().expect("subscriber");
    let pusher = bus.pusher().expect("pusher");
    assert!(sub.recv(Duration::from_secs(5)).expect("recv").is_some());
    assert!(eventually(Duration::from_secs(5), || pusher.connected().then_some(())).is_some());
    trajectory.signal("STOP");
    let detected = eventually(Duration::from_secs(6), || {
        (sub.disconnections() >= 1 && pusher.disconnections() >= 1).then_some(())
    });
    trajectory.signal("CONT");
    assert!(
        detected.is_some(),
        "a frozen trajectory was not detected by heartbeats"
    );
    let back = wait_state(&sub, Duration::from_secs(6), |s| {
        let _ = pusher.send(2, &Patch::new().with_field("after_freeze", true));
        has(s, 2, "after_freeze", json!(true))
    });
    assert!(
        back.is_some(),
        "peers did not resume after the trajectory thawed"
    );
}
