//! The dashboard bridge attacked from outside as in issue 13, on the real `ws-bridge` binary over real
//! sockets on 127.0.0.0/8: each attack that used to exhaust or fool it now fails, and the legitimate
//! page path still works.
//!
//! The bridge runs without a trajectory (the bus is connected lazily, the pages get states with
//! `age: null`), except where a command must reach the bus: it dials a silent hub of the test's own,
//! on ports the system picked, so no other test's trajectory can be on the address it dials.

use std::io::{Read, Write};
use std::net::{Ipv4Addr, SocketAddr, TcpStream};
use std::path::Path;
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use transhumus_bus::Hub;
use transhumus_tests::web::{connect_from, http_get, ws_connect};
use transhumus_tests::{bus_args, eventually, test_bus, wait_state, Proc};
use tungstenite::protocol::frame::coding::CloseCode;
use tungstenite::{Message, WebSocket};

const TOKEN: &str = "a-test-operator-token-long-enough";

struct Bridge {
    proc: Proc,
    port: u16,
    /// The silent hub the bridge dials when no trajectory is needed.
    _hub: Option<Hub>,
}

/// A hub of the test's own that publishes nothing (no trajectory), bound on ports the system picks.
fn silent_hub() -> (Hub, (u16, u16)) {
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("bind the test hub");
    let ports = hub.ports();
    (hub, ports)
}

impl Bridge {
    /// Starts a bridge on a port of 127.0.0.1 the system picks, dialling a silent hub, with `extra` flags (logging to `log` if given) and
    /// waits for `/healthz`.
    fn start(extra: &[&str], log: Option<&Path>) -> Bridge {
        let (hub, ports) = silent_hub();
        let mut bridge = Bridge::start_with_bus(ports, extra, log);
        bridge._hub = Some(hub);
        bridge
    }

    fn start_with_bus((pull, publish): (u16, u16), extra: &[&str], log: Option<&Path>) -> Bridge {
        let mut args = bus_args(pull, publish);
        args.extend(
            [
                "--site",
                "venice-2015",
                "--listen",
                "127.0.0.1:0",
                "--token",
                TOKEN,
            ]
            .iter()
            .chain(extra)
            .map(|s| s.to_string()),
        );
        let mut proc = match log {
            Some(log) => Proc::start_logged("ws-bridge", &args, log),
            None => Proc::start("ws-bridge", &args),
        };
        let port = proc.listening_port();
        let bridge = Bridge {
            proc,
            port,
            _hub: None,
        };
        eventually(Duration::from_secs(20), || bridge.health())
            .expect("the bridge answers /healthz");
        bridge
    }

    fn addr(&self) -> SocketAddr {
        SocketAddr::from((Ipv4Addr::LOCALHOST, self.port))
    }

    /// `/healthz` from 127.0.0.1, or `None` if it does not answer within 2 s.
    fn health(&self) -> Option<Value> {
        let (status, body) = http_get(Ipv4Addr::LOCALHOST, self.addr(), "/healthz").ok()?;
        (status == 200).then(|| serde_json::from_str(&body).ok())?
    }

    fn pages(&self) -> Option<u64> {
        self.health()?["pages"].as_u64()
    }

    /// Open descriptors of the bridge process.
    fn descriptors(&self) -> usize {
        std::fs::read_dir(format!("/proc/{}/fd", self.proc.pid()))
            .map(|d| d.count())
            .unwrap_or(0)
    }
}

/// The HTTP status a refused handshake got.
fn refused_status(result: Result<WebSocket<TcpStream>, tungstenite::Error>) -> u16 {
    match result {
        Err(tungstenite::Error::Http(response)) => response.status().as_u16(),
        Err(e) => panic!("expected an HTTP refusal, got {e}"),
        Ok(_) => panic!("the handshake was accepted"),
    }
}

/// The next JSON text message (pings are answered by the library while reading).
fn next_json(socket: &mut WebSocket<TcpStream>) -> Result<Value, tungstenite::Error> {
    loop {
        match socket.read()? {
            Message::Text(text) => return Ok(serde_json::from_str(text.as_str()).expect("json")),
            Message::Close(_) => return Err(tungstenite::Error::ConnectionClosed),
            _ => {}
        }
    }
}

/// The next reply (`ack` or `error`) to a command, skipping states; `Err` when the page was closed.
fn reply(socket: &mut WebSocket<TcpStream>) -> Result<Value, tungstenite::Error> {
    loop {
        let message = next_json(socket)?;
        if message["type"] == "ack" || message["type"] == "error" {
            return Ok(message);
        }
    }
}

/// Whether the peer closed `stream` (EOF or reset) within `timeout`.
fn closed_by_peer(mut stream: &TcpStream, timeout: Duration) -> bool {
    let end = Instant::now() + timeout;
    let mut buf = [0u8; 4096];
    while let Some(left) = end
        .checked_duration_since(Instant::now())
        .filter(|d| !d.is_zero())
    {
        let _ = stream.set_read_timeout(Some(left.min(Duration::from_millis(200))));
        match stream.read(&mut buf) {
            Ok(0) => return true,
            Ok(_) => {}
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) => {}
            Err(_) => return true,
        }
    }
    false
}

/// Whether the peer has closed `stream` (EOF or reset), looking without waiting.
fn is_closed(mut stream: &TcpStream) -> bool {
    let _ = stream.set_nonblocking(true);
    let mut buf = [0u8; 64];
    let closed = match stream.read(&mut buf) {
        Ok(0) => true,
        Ok(_) => false,
        Err(e) => e.kind() != std::io::ErrorKind::WouldBlock,
    };
    let _ = stream.set_nonblocking(false);
    closed
}

fn log_lines(log: &Path, needle: &str) -> Vec<String> {
    std::fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .filter(|l| l.contains(needle))
        .map(str::to_owned)
        .collect()
}

#[test]
fn an_announced_16_mb_frame_closes_the_page_without_growing_memory() {
    let bridge = Bridge::start(&[], None);
    let before = bridge.proc.rss_kb();
    let mut sockets = Vec::new();
    for _ in 0..20 {
        let mut socket = ws_connect(bridge.addr(), None).expect("handshake");
        // FIN + text, masked, 64-bit length 16,000,000, a mask key, then 4 KiB of the payload.
        let mut frame = vec![0x81, 0x80 | 127];
        frame.extend_from_slice(&16_000_000u64.to_be_bytes());
        frame.extend_from_slice(&[1, 2, 3, 4]);
        frame.extend(std::iter::repeat_n(b'x', 4096));
        let _ = socket.get_mut().write_all(&frame);
        sockets.push(socket);
    }
    for socket in &mut sockets {
        assert!(
            closed_by_peer(socket.get_ref(), Duration::from_secs(5)),
            "a page announcing a 16 MB frame must be closed"
        );
    }
    let after = bridge.proc.rss_kb();
    eprintln!("bridge RSS {before} kB before, {after} kB after 20 announced 16 MB frames");
    assert!(
        after < before + 20_000,
        "RSS grew from {before} kB to {after} kB (it reached 324 MB before the frame cap)"
    );
    // A message over the command size but under the frame cap gets a reply naming the size; one over
    // the frame cap closes the page.
    let mut socket = ws_connect(bridge.addr(), None).expect("handshake");
    socket
        .send(Message::Text("x".repeat(10_000).into()))
        .expect("send");
    let answer = reply(&mut socket).expect("a reply");
    assert!(
        answer["message"]
            .as_str()
            .is_some_and(|m| m.contains("10000 bytes")),
        "{answer}"
    );
    let _ = socket.send(Message::Text("x".repeat(20_000).into()));
    assert!(
        reply(&mut socket).is_err(),
        "a 20 KB message closes the page"
    );
    assert!(bridge.health().is_some());
}

#[test]
fn silent_connections_are_capped_and_closed_and_healthz_keeps_answering() {
    let log = tempfile::NamedTempFile::new().expect("log");
    let bridge = Bridge::start(
        &[
            "--max-connections",
            "150",
            "--max-connections-per-ip",
            "50",
            "--header-timeout",
            "4",
        ],
        Some(log.path()),
    );
    let descriptors_before = bridge.descriptors();
    // 300 silent connections from one address: 50 admitted, the rest closed at once.
    let attacker = Ipv4Addr::new(127, 0, 0, 2);
    let silent: Vec<TcpStream> = (0..300)
        .map(|_| connect_from(attacker, bridge.addr()).expect("connect"))
        .collect();
    // Within a moment (well inside the header timeout) all but 50 are closed by the bridge.
    let closed_now = |streams: &[TcpStream]| streams.iter().filter(|s| is_closed(s)).count();
    let refused_at_once = eventually(Duration::from_secs(2), || {
        (closed_now(&silent) >= 250).then_some(())
    });
    assert!(
        refused_at_once.is_some(),
        "over the per-address cap connections must be closed at once: {} of 300 closed",
        closed_now(&silent)
    );
    let held = bridge.descriptors().saturating_sub(descriptors_before);
    eprintln!(
        "bridge descriptors: {descriptors_before} before, +{held} with 300 silent connections"
    );
    assert!(
        held <= 55,
        "{held} descriptors held for 300 silent connections from one address"
    );
    let health = bridge
        .health()
        .expect("/healthz answers from another address meanwhile");
    assert_eq!(health["ok"], true);
    let (refused, admitted): (Vec<TcpStream>, Vec<TcpStream>) =
        silent.into_iter().partition(is_closed);
    assert_eq!(
        (refused.len(), admitted.len()),
        (250, 50),
        "50 admitted (the per-address cap), the others closed at once"
    );
    // The admitted ones are closed once the header timeout passes.
    let closed_later = admitted
        .iter()
        .filter(|s| closed_by_peer(s, Duration::from_secs(6)))
        .count();
    assert_eq!(closed_later, 50, "silent connections must be closed");
    let timed_out = eventually(Duration::from_secs(2), || {
        let lines = log_lines(log.path(), "closed a silent connection from 127.0.0.2");
        (!lines.is_empty()).then_some(lines)
    })
    .expect("the header timeouts are logged");
    assert_eq!(
        timed_out.len(),
        1,
        "fifty timeouts, one line: {timed_out:?}"
    );
    drop((refused, admitted));

    // The global cap: three addresses fill it, a fourth is refused at once, and the slots come back
    // after the header timeout (so /healthz answers again).
    let to = bridge.addr();
    let fill: Vec<TcpStream> = (3..6)
        .flat_map(|last| {
            (0..50).map(move |_| connect_from(Ipv4Addr::new(127, 0, 0, last), to).expect("connect"))
        })
        .collect();
    std::thread::sleep(Duration::from_millis(200));
    let extra = connect_from(Ipv4Addr::new(127, 0, 0, 9), bridge.addr()).expect("connect");
    assert!(
        closed_by_peer(&extra, Duration::from_secs(1)),
        "beyond --max-connections a connection is closed at once"
    );
    let back = eventually(Duration::from_secs(8), || bridge.health());
    assert!(
        back.is_some(),
        "/healthz answers once the silent ones are gone"
    );
    assert!(fill
        .iter()
        .all(|s| closed_by_peer(s, Duration::from_secs(3))));
    // Hundreds of refusals, a few log lines.
    let lines = log_lines(log.path(), "refused connection from 127.0.0.2");
    assert!(
        (1..=2).contains(&lines.len()),
        "refused connections must be logged once per minute, got {lines:?}"
    );
}

#[test]
fn only_the_dashboard_origin_and_allowed_ones_open_the_websocket() {
    let log = tempfile::NamedTempFile::new().expect("log");
    let bridge = Bridge::start(
        &["--allow-origin", "https://dashboard.example.org"],
        Some(log.path()),
    );
    let own = format!("http://{}", bridge.addr());
    for foreign in [
        "http://evil.example.com",
        "null",
        "http://localhost.evil.example.com",
        &format!("http://127.0.0.1:{}", bridge.port + 1),
    ] {
        assert_eq!(
            refused_status(ws_connect(bridge.addr(), Some(foreign))),
            403,
            "{foreign}"
        );
    }
    for accepted in [
        Some(own.as_str()),
        Some("https://dashboard.example.org"),
        None,
    ] {
        let mut socket = ws_connect(bridge.addr(), accepted)
            .unwrap_or_else(|e| panic!("{accepted:?} refused: {e}"));
        let site = next_json(&mut socket).expect("site message");
        assert_eq!(site["type"], "site", "{accepted:?}");
    }
    assert_eq!(
        log_lines(log.path(), "refused websocket origin from 127.0.0.1").len(),
        1,
        "four refusals, one line"
    );
}

#[test]
fn token_guessing_backs_off_and_is_disconnected_while_the_right_token_works() {
    let log = tempfile::NamedTempFile::new().expect("log");
    let (_trajectory, ports) =
        transhumus_tests::start_trajectory(&transhumus_tests::trajectory_args(0, 0, None, &[]));
    let (pull, publish) = (ports.pull, ports.publish);
    let bridge = Bridge::start_with_bus(
        (pull, publish),
        &["--token-backoff", "0.5", "--token-disconnect-after", "6"],
        Some(log.path()),
    );
    let guess = |n: usize| {
        Message::Text(
            json!({"type": "command", "id": n, "host": 3, "token": format!("guess-{n}"), "set": {"stop": true}})
                .to_string()
                .into(),
        )
    };
    let mut socket = ws_connect(bridge.addr(), None).expect("handshake");
    let start = Instant::now();
    let (mut checked, mut unchecked, mut sent) = (0, 0, 0);
    let closed = loop {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "never disconnected"
        );
        if socket.send(guess(sent)).is_err() {
            break true;
        }
        sent += 1;
        match reply(&mut socket) {
            Ok(answer) => {
                let message = answer["message"].as_str().unwrap_or_default().to_owned();
                if message.starts_with("wrong operator token") {
                    checked += 1;
                } else {
                    assert!(message.contains("too many wrong tokens"), "{message}");
                    unchecked += 1;
                }
            }
            Err(_) => break true,
        }
    };
    let elapsed = start.elapsed().as_secs_f64();
    eprintln!(
        "{sent} guesses sent in {elapsed:.2} s: {checked} checked, {unchecked} refused unchecked"
    );
    assert!(closed);
    assert_eq!(checked, 6, "the sixth wrong token closes the page");
    // A new page from the same address during the back-off: refused unchecked and closed again, even
    // with the right token.
    let mut again = ws_connect(bridge.addr(), None).expect("handshake");
    let right =
        json!({"type": "command", "id": 99, "host": 3, "token": TOKEN, "set": {"stop": true}});
    again
        .send(Message::Text(right.to_string().into()))
        .expect("send");
    let answer = reply(&mut again).expect("a refusal before the close");
    assert!(
        answer["message"]
            .as_str()
            .is_some_and(|m| m.contains("too many wrong tokens")),
        "{answer}"
    );
    match again.read() {
        Ok(Message::Close(Some(frame))) => assert_eq!(frame.code, CloseCode::Policy),
        other => panic!("expected a policy close, got {other:?}"),
    }
    // After the back-off the operator's right token works and reaches the bus.
    // The sixth wrong token set a back-off of 0.5 × 2² = 2 s.
    std::thread::sleep(Duration::from_millis(2500));
    let sub = test_bus(pull, publish).subscriber().expect("subscriber");
    let mut operator =
        ws_connect(bridge.addr(), Some(&format!("http://{}", bridge.addr()))).expect("handshake");
    operator
        .send(Message::Text(right.to_string().into()))
        .expect("send");
    let answer = reply(&mut operator).expect("ack");
    assert_eq!(answer["type"], "ack", "{answer}");
    wait_state(&sub, Duration::from_secs(5), |s| {
        s.agvs.get(&3).is_some_and(|a| a.stop)
    })
    .expect("the stop reached the trajectory");
    // Every guess refused, one warning line for them.
    let lines = log_lines(log.path(), "wrong operator token from 127.0.0.1");
    assert_eq!(lines.len(), 1, "{lines:?}");
}

#[test]
fn pages_that_do_not_read_are_dropped_and_a_reading_page_stays() {
    let log = tempfile::NamedTempFile::new().expect("log");
    let bridge = Bridge::start(
        &[
            "--ping-interval",
            "0.5",
            "--send-timeout",
            "1",
            "--rate",
            "50",
        ],
        Some(log.path()),
    );
    let silent: Vec<WebSocket<TcpStream>> = (0..20)
        .map(|_| ws_connect(bridge.addr(), None).expect("handshake"))
        .collect();
    let (stop_tx, stop_rx) = std::sync::mpsc::channel::<()>();
    let addr = bridge.addr();
    let reader = std::thread::spawn(move || {
        let mut socket = ws_connect(addr, None).expect("handshake");
        let mut states = 0u64;
        while stop_rx.try_recv().is_err() {
            match next_json(&mut socket) {
                Ok(m) if m["type"] == "state" => states += 1,
                Ok(_) => {}
                Err(e) => panic!("the reading page was dropped: {e}"),
            }
        }
        states
    });
    eventually(Duration::from_secs(5), || {
        (bridge.pages() == Some(21)).then_some(())
    })
    .expect("21 pages open");
    let dropped = eventually(Duration::from_secs(10), || {
        (bridge.pages() == Some(1)).then_some(())
    });
    assert!(dropped.is_some(), "pages still open: {:?}", bridge.pages());
    std::thread::sleep(Duration::from_secs(1));
    stop_tx.send(()).expect("stop the reader");
    let states = reader.join().expect("reader");
    assert!(states > 50, "the reading page got {states} states");
    drop(silent);
    let lines = log_lines(log.path(), "dropped a silent page from 127.0.0.1");
    assert_eq!(lines.len(), 1, "twenty pages dropped, one line: {lines:?}");
}

#[test]
fn beyond_max_pages_a_websocket_is_refused_but_healthz_answers() {
    let bridge = Bridge::start(&["--max-pages", "3"], None);
    let open: Vec<_> = (0..3)
        .map(|_| ws_connect(bridge.addr(), None).expect("handshake"))
        .collect();
    assert_eq!(refused_status(ws_connect(bridge.addr(), None)), 503);
    let health = bridge.health().expect("healthz");
    assert_eq!(health["pages"], 3);
    drop(open);
    eventually(Duration::from_secs(5), || {
        ws_connect(bridge.addr(), None).ok()
    })
    .expect("a slot comes back when a page closes");
}

#[test]
fn the_deployments_give_the_bridge_descriptors_beyond_its_connection_cap() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let units = std::fs::read_dir(root.join("deploy/systemd")).expect("deploy/systemd");
    let mut checked = 0;
    for unit in units.flatten() {
        let path = unit.path();
        if path.extension().is_none_or(|e| e != "service") {
            continue;
        }
        let text = std::fs::read_to_string(&path).expect("unit");
        let limit: Option<u64> = text
            .lines()
            .find_map(|l| l.trim().strip_prefix("LimitNOFILE="))
            .and_then(|v| v.trim().parse().ok());
        assert!(
            limit.is_some_and(|n| n >= 4096),
            "{} sets no LimitNOFILE ≥ 4096",
            path.display()
        );
        checked += 1;
    }
    assert!(checked >= 10, "only {checked} units found");
    for compose in [
        "docker-compose.yml",
        "docker/lemon.yml",
        "docker/offroad.yml",
    ] {
        let text = std::fs::read_to_string(root.join(compose)).expect("compose file");
        let (_, service) = text
            .split_once("\n  ws-bridge:\n")
            .expect("a ws-bridge service");
        let block: String = service
            .lines()
            .take_while(|l| l.is_empty() || l.starts_with("    "))
            .collect::<Vec<_>>()
            .join("\n");
        assert!(
            block.contains("nofile") && block.contains("16384"),
            "{compose}: the ws-bridge service has no nofile ulimit:\n{block}"
        );
    }
}

#[test]
fn under_a_tight_open_files_limit_the_cap_is_lowered_and_descriptors_never_run_out() {
    // The descriptor exhaustion of issue 13 in small: a bridge with 128 descriptors (the cap of 512
    // would not fit) and 400 silent connections.
    let log = tempfile::NamedTempFile::new().expect("log");
    let (hub, (pull, publish)) = silent_hub();
    let mut args: Vec<String> = [
        "--nofile=128:128".to_owned(),
        transhumus_tests::bin("ws-bridge").display().to_string(),
    ]
    .into_iter()
    .chain(bus_args(pull, publish))
    .collect();
    args.extend(
        [
            "--listen",
            "127.0.0.1:0",
            "--header-timeout",
            "3",
            "--token",
            "short",
        ]
        .map(String::from),
    );
    let child = std::process::Command::new("prlimit")
        .args(&args)
        .env("RUST_LOG", "info")
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(log.reopen().expect("log file"))
        .spawn()
        .expect("run prlimit (util-linux)");
    let mut proc = Proc {
        child,
        name: "ws-bridge".into(),
    };
    let port = proc.listening_port();
    let bridge = Bridge {
        proc,
        port,
        _hub: Some(hub),
    };
    eventually(Duration::from_secs(20), || bridge.health()).expect("the bridge answers");
    let lowered = log_lines(
        log.path(),
        "lowered to 64 to fit the open-files limit of 128",
    );
    assert_eq!(lowered.len(), 1, "a warning says the cap was lowered");
    assert_eq!(
        log_lines(log.path(), "the operator token is 5 characters long").len(),
        1,
        "a short token draws a warning"
    );
    let silent: Vec<TcpStream> = (0..400)
        .map(|i| {
            connect_from(Ipv4Addr::new(127, 0, 1, (i % 200) as u8 + 1), bridge.addr())
                .expect("connect")
        })
        .collect();
    let closed_now = |streams: &[TcpStream]| streams.iter().filter(|s| is_closed(s)).count();
    let refused = eventually(Duration::from_secs(2), || {
        (closed_now(&silent) >= 400 - 64).then_some(())
    });
    assert!(refused.is_some(), "{} of 400 closed", closed_now(&silent));
    assert!(
        bridge.descriptors() < 128,
        "{} descriptors",
        bridge.descriptors()
    );
    // Once the silent ones are timed out the bridge serves again; it never ran out of descriptors.
    assert!(eventually(Duration::from_secs(8), || bridge.health()).is_some());
    let all_closed = eventually(Duration::from_secs(5), || {
        (closed_now(&silent) == 400).then_some(())
    });
    assert!(
        all_closed.is_some(),
        "{} of 400 closed",
        closed_now(&silent)
    );
    assert!(
        log_lines(log.path(), "accept error").is_empty(),
        "no accept error (EMFILE) was logged"
    );
}
