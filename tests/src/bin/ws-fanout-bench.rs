//! `ws-fanout-bench`: the dashboard bridge's fan-out on loopback, against the real release binaries
//! (trajectory + sim on venice-2015, ws-bridge). Results go to stdout as Markdown rows for
//! BENCHMARKS.md.
//!
//! Run: `cargo build --release -p transhumus-ws-bridge -p transhumus-trajectory -p transhumus-sim
//! -p transhumus-tests --bin ws-fanout-bench && target/release/ws-fanout-bench [VIEWERS] [SECONDS] [SILENT_PAGES]`
//!
//! 1. `VIEWERS` (200) websocket pages read the states at 10 Hz while one more page, "the browser",
//!    records when each marker pushed on the bus (`bench_seq` on tree 2, every 250 ms at random phases)
//!    shows up in its states. Measured over `SECONDS` (30): the bridge's CPU (from `/proc/PID/stat`) and
//!    RSS, `/healthz` latency (one request every 20 ms from 127.0.0.2, each on a new connection), the
//!    marker's push→page latency, and its trajectory-publish→page latency (the bridge's own share).
//! 2. The attack of issue 13: `SILENT_PAGES` (2,000) pages that never read (with the caps raised to let them in): CPU and
//!    RSS while they are open, and how long until the bridge has dropped them.

use std::io::{Read, Write};
use std::net::{Ipv4Addr, SocketAddr, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use serde_json::{json, Value};
use transhumus_proto::Patch;
use transhumus_tests::{
    bus_args, cpu_ticks, percentile, start_trajectory, test_bus, trajectory_args, Proc,
};
use tungstenite::{Message, WebSocket};

use transhumus_tests::web::{connect_from, ws_connect};
use transhumus_tests::webdriver;

/// A headless Chromium (through chromedriver) with the dashboard open, when both are installed.
struct Browser {
    session: webdriver::Session,
    _driver: Proc,
    profile: std::path::PathBuf,
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.session.quit();
        let _ = std::fs::remove_dir_all(&self.profile);
    }
}

fn open_browser(dashboard: SocketAddr) -> Option<Browser> {
    let chromium = std::env::var("CHROMIUM").unwrap_or_else(|_| "/usr/bin/chromium".into());
    let chromedriver =
        std::env::var("CHROMEDRIVER").unwrap_or_else(|_| "/usr/bin/chromedriver".into());
    if !std::path::Path::new(&chromium).exists() || !std::path::Path::new(&chromedriver).exists() {
        eprintln!("no {chromium} / {chromedriver}: the browser's latency is not measured");
        return None;
    }
    let (driver, addr) = match transhumus_tests::browser::spawn_chromedriver(&chromedriver) {
        Ok(started) => started,
        Err(e) => {
            eprintln!("{e}: the browser's latency is not measured");
            return None;
        }
    };
    let end = Instant::now() + Duration::from_secs(20);
    while webdriver::request(addr, "GET", "/status", None)
        .map_or(true, |v| v["ready"] != json!(true))
    {
        if Instant::now() > end {
            return None;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let profile = std::env::temp_dir().join(format!("ws-fanout-bench-{}", std::process::id()));
    let args: Vec<String> = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--disable-background-networking",
        "--no-first-run",
        "--window-size=1366,900",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([format!("--user-data-dir={}", profile.display())])
    .collect();
    let session = webdriver::Session::chromium(addr, &chromium, &args).ok()?;
    session.goto(&format!("http://{dashboard}/")).ok()?;
    // The page's own dashboard runs; beside it, a websocket from the page notes when each marker
    // value first arrives (Date.now(), the same wall clock as this process).
    session
        .execute(
            r#"window.benchSeen = []; let last = null;
               const ws = window.benchWs = new WebSocket(`ws://${location.host}/ws`);
               ws.onmessage = (e) => {
                 const at = Date.now();
                 const m = JSON.parse(e.data);
                 const v = m.type === "state" && m.agvs["2"] ? m.agvs["2"].bench_seq : undefined;
                 if (v !== undefined && v !== last) { last = v; window.benchSeen.push([v, at]); }
               };
               return true;"#,
            vec![],
        )
        .ok()?;
    Some(Browser {
        session,
        _driver: driver,
        profile,
    })
}

fn latencies(seen: &[(i64, f64)], sent: &[(i64, f64)]) -> Vec<f64> {
    let mut out: Vec<f64> = seen
        .iter()
        .filter_map(|(value, at)| sent.iter().find(|(v, _)| v == value).map(|(_, t)| at - t))
        .collect();
    out.sort_by(f64::total_cmp);
    out
}

fn latency_row(what: &str, sorted: &[f64], target: &str) {
    println!(
        "| {what} ({} markers) | p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms | {target} |",
        sorted.len(),
        percentile(sorted, 0.5),
        percentile(sorted, 0.99),
        sorted.last().copied().unwrap_or(f64::NAN)
    );
}

const TICKS_PER_SECOND: f64 = 100.0; // USER_HZ on Linux

fn wall_ms() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64() * 1000.0)
}

fn page(addr: SocketAddr) -> WebSocket<TcpStream> {
    try_page(addr).expect("websocket handshake")
}

/// A websocket page, or `None` when the bridge refused it (a cap).
fn try_page(addr: SocketAddr) -> Option<WebSocket<TcpStream>> {
    ws_connect(addr, None).ok()
}

/// `/healthz` on a new connection from 127.0.0.2; its latency in ms, or `None` when it failed.
fn healthz_ms(addr: SocketAddr) -> Option<f64> {
    let start = Instant::now();
    let mut stream = connect_from(Ipv4Addr::new(127, 0, 0, 2), addr).ok()?;
    stream.set_read_timeout(Some(Duration::from_secs(5))).ok()?;
    write!(
        stream,
        "GET /healthz HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )
    .ok()?;
    let mut response = String::new();
    stream.read_to_string(&mut response).ok()?;
    response
        .starts_with("HTTP/1.1 200")
        .then(|| start.elapsed().as_secs_f64() * 1000.0)
}

fn start_bridge(pull: u16, publish: u16, extra: &[&str]) -> (Proc, SocketAddr) {
    let mut args = bus_args(pull, publish);
    args.extend(
        [
            "--site",
            "venice-2015",
            "--listen",
            "127.0.0.1:0",
            "--token",
            "bench-operator-token-0123456789",
        ]
        .iter()
        .chain(extra)
        .map(|s| s.to_string()),
    );
    let mut bridge = Proc::start("ws-bridge", &args);
    let addr = SocketAddr::from((Ipv4Addr::LOCALHOST, bridge.listening_port()));
    let end = Instant::now() + Duration::from_secs(20);
    while healthz_ms(addr).is_none() {
        assert!(Instant::now() < end, "the bridge does not answer /healthz");
        std::thread::sleep(Duration::from_millis(100));
    }
    (bridge, addr)
}

fn fan_out(viewers: usize, seconds: u64) {
    let (_trajectory, ports) = start_trajectory(&trajectory_args(0, 0, None, &[]));
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = bus_args(pull, publish);
    let _sim = Proc::start("sim", &bus);
    let caps = (viewers + 50).to_string();
    let (bridge, addr) = start_bridge(
        pull,
        publish,
        &[
            "--max-connections",
            &(viewers + 200).to_string(),
            "--max-connections-per-ip",
            &caps,
            "--max-pages",
            &caps,
        ],
    );
    let rss_idle = bridge.rss_kb();
    let running = Arc::new(AtomicBool::new(true));
    let (states, bytes) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
    let dropped = Arc::new(AtomicU64::new(0));
    let readers: Vec<_> = (0..viewers)
        .map(|_| {
            let (running, states, bytes) = (running.clone(), states.clone(), bytes.clone());
            let dropped = dropped.clone();
            let mut socket = page(addr);
            std::thread::spawn(move || {
                while running.load(Ordering::Relaxed) {
                    match socket.read() {
                        Ok(Message::Text(t)) => {
                            states.fetch_add(1, Ordering::Relaxed);
                            bytes.fetch_add(t.len() as u64, Ordering::Relaxed);
                        }
                        Ok(_) => {}
                        Err(_) => {
                            if running.load(Ordering::Relaxed) {
                                dropped.fetch_add(1, Ordering::Relaxed);
                            }
                            break;
                        }
                    }
                }
            })
        })
        .collect();
    // The browser: when each marker value first shows up in its states (wall clock, ms).
    let seen: Arc<Mutex<Vec<(i64, f64)>>> = Arc::default();
    let browser = {
        let (running, seen) = (running.clone(), seen.clone());
        let mut socket = page(addr);
        std::thread::spawn(move || {
            let mut last = None;
            while running.load(Ordering::Relaxed) {
                if let Ok(Message::Text(t)) = socket.read() {
                    let at = wall_ms();
                    let value: Value = serde_json::from_str(t.as_str()).unwrap_or_default();
                    let marker = value["agvs"]["2"]["bench_seq"].as_i64();
                    if marker.is_some() && marker != last {
                        last = marker;
                        seen.lock().expect("seen").push((marker.unwrap_or(0), at));
                    }
                }
            }
        })
    };
    // When the trajectory published each marker value.
    let published: Arc<Mutex<Vec<(i64, f64)>>> = Arc::default();
    let subscriber = {
        let (running, published) = (running.clone(), published.clone());
        std::thread::spawn(move || {
            let sub = test_bus(pull, publish).subscriber().expect("subscriber");
            let mut last = None;
            while running.load(Ordering::Relaxed) {
                if let Ok(Some(s)) = sub.recv(Duration::from_millis(100)) {
                    let at = wall_ms();
                    let marker = s
                        .agvs
                        .get(&2)
                        .and_then(|a| a.to_json().get("bench_seq").and_then(Value::as_i64));
                    if marker.is_some() && marker != last {
                        last = marker;
                        published
                            .lock()
                            .expect("published")
                            .push((marker.unwrap_or(0), at));
                    }
                }
            }
        })
    };
    let chromium = open_browser(addr);
    std::thread::sleep(Duration::from_secs(3));
    let pusher = test_bus(pull, publish).pusher().expect("pusher");
    let (ticks0, states0, bytes0) = (
        cpu_ticks(bridge.pid()),
        states.load(Ordering::Relaxed),
        bytes.load(Ordering::Relaxed),
    );
    let start = Instant::now();
    let mut pushed = Vec::new();
    let mut health = Vec::new();
    let mut health_failed = 0;
    let mut next_push = Instant::now();
    let mut seq = 0i64;
    let mut phase = 0x2545_f491_u64;
    while start.elapsed() < Duration::from_secs(seconds) {
        if Instant::now() >= next_push {
            seq += 1;
            pushed.push((seq, wall_ms()));
            pusher
                .send(2, &Patch::new().with_field("bench_seq", seq))
                .expect("push");
            // 250 ms plus a pseudo-random 0–100 ms, so pushes fall at every phase of the periods.
            phase ^= phase << 13;
            phase ^= phase >> 7;
            phase ^= phase << 17;
            next_push = Instant::now() + Duration::from_millis(250 + phase % 100);
        }
        match healthz_ms(addr) {
            Some(ms) => health.push(ms),
            None => health_failed += 1,
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let elapsed = start.elapsed().as_secs_f64();
    let cpu = (cpu_ticks(bridge.pid()) - ticks0) as f64 / TICKS_PER_SECOND / elapsed * 100.0;
    let rate = (states.load(Ordering::Relaxed) - states0) as f64 / elapsed / viewers as f64;
    let kib = (bytes.load(Ordering::Relaxed) - bytes0) as f64 / elapsed / 1024.0;
    let rss = bridge.rss_kb();
    std::thread::sleep(Duration::from_millis(500));
    let in_chromium: Option<Vec<(i64, f64)>> = chromium.as_ref().and_then(|b| {
        let value = b.session.execute("return window.benchSeen;", vec![]).ok()?;
        Some(
            value
                .as_array()?
                .iter()
                .filter_map(|p| Some((p[0].as_i64()?, p[1].as_f64()?)))
                .collect(),
        )
    });
    drop(chromium);
    let dropped = dropped.load(Ordering::Relaxed);
    running.store(false, Ordering::Relaxed);
    let _ = browser.join();
    let _ = subscriber.join();
    drop(bridge);
    for reader in readers {
        let _ = reader.join();
    }
    health.sort_by(f64::total_cmp);
    let (seen, published) = (
        seen.lock().expect("seen"),
        published.lock().expect("published"),
    );
    println!(
        "| {viewers} viewers at 10 Hz, {elapsed:.0} s | bridge **{cpu:.1} % of a core**, RSS **{:.1} MB** ({:.1} MB idle); {rate:.2} states/s per viewer, {kib:.0} KiB/s in all, {dropped} viewers dropped | ≤ 25 % of a core |",
        rss as f64 / 1024.0,
        rss_idle as f64 / 1024.0
    );
    println!(
        "| `/healthz` during it ({} requests, new connection each) | p50 {:.2} ms, **p99 {:.2} ms**, max {:.2} ms, {health_failed} failed | p99 ≤ 20 ms |",
        health.len(),
        percentile(&health, 0.5),
        percentile(&health, 0.99),
        health.last().copied().unwrap_or(f64::NAN)
    );
    match in_chromium {
        Some(in_chromium) => {
            latency_row(
                "Chromium page's update latency, push → page",
                &latencies(&in_chromium, &pushed),
                "≤ 2 periods (trajectory + bridge)",
            );
            latency_row(
                "same, trajectory publish → Chromium page (the bridge's share)",
                &latencies(&in_chromium, &published),
                "≤ 1 period",
            );
        }
        None => println!(
            "| Chromium page's update latency | not measured (no chromium/chromedriver) | |"
        ),
    }
    latency_row(
        "a websocket client's update latency, push → page",
        &latencies(&seen, &pushed),
        "≤ 2 periods",
    );
    latency_row(
        "same, trajectory publish → client",
        &latencies(&seen, &published),
        "≤ 1 period",
    );
}

/// `pages` pages that never read, from 127.0.0.1; with `raised` caps every one is let in, else the
/// defaults apply.
fn non_reading(pages: usize, raised: bool) {
    let (_trajectory, ports) = start_trajectory(&trajectory_args(0, 0, None, &[]));
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = bus_args(pull, publish);
    let _sim = Proc::start("sim", &bus);
    let caps = (pages + 50).to_string();
    let total = (pages + 200).to_string();
    let flags: &[&str] = if raised {
        &[
            "--max-connections",
            &total,
            "--max-connections-per-ip",
            &caps,
            "--max-pages",
            &caps,
        ]
    } else {
        &[]
    };
    let (bridge, addr) = start_bridge(pull, publish, flags);
    let rss_idle = bridge.rss_kb();
    let start = Instant::now();
    let sockets: Vec<_> = (0..pages).filter_map(|_| try_page(addr)).collect();
    let admitted = sockets.len();
    let opened = start.elapsed().as_secs_f64();
    let ticks0 = cpu_ticks(bridge.pid());
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs(5));
    let cpu =
        (cpu_ticks(bridge.pid()) - ticks0) as f64 / TICKS_PER_SECOND / t0.elapsed().as_secs_f64()
            * 100.0;
    let rss = bridge.rss_kb();
    let mut health: Vec<f64> = (0..50)
        .filter_map(|_| {
            std::thread::sleep(Duration::from_millis(20));
            healthz_ms(addr)
        })
        .collect();
    health.sort_by(f64::total_cmp);
    let pages_open = || {
        let mut stream = connect_from(Ipv4Addr::new(127, 0, 0, 2), addr).ok()?;
        write!(
            stream,
            "GET /healthz HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
        )
        .ok()?;
        let mut response = String::new();
        stream.read_to_string(&mut response).ok()?;
        let body: Value = serde_json::from_str(response.split_once("\r\n\r\n")?.1).ok()?;
        body["pages"].as_u64()
    };
    let end = Instant::now() + Duration::from_secs(60);
    let dropped_after = loop {
        if pages_open() == Some(0) {
            break Some(start.elapsed().as_secs_f64());
        }
        if Instant::now() > end {
            break None;
        }
        std::thread::sleep(Duration::from_millis(200));
    };
    let rss_after = bridge.rss_kb();
    drop(sockets);
    println!(
        "| {pages} pages that never read from one address, {} | {admitted} admitted in {opened:.1} s; while open: bridge {cpu:.1} % of a core, RSS {:.1} MB ({:.1} MB idle), `/healthz` p50 {:.2} ms / p99 {:.2} ms; all dropped {} after opening; RSS then {:.1} MB | before: a whole core, 298 MB, `/healthz` 300–380 ms, never dropped |",
        if raised {
            "caps raised to let all in"
        } else {
            "default caps"
        },
        rss as f64 / 1024.0,
        rss_idle as f64 / 1024.0,
        percentile(&health, 0.5),
        percentile(&health, 0.99),
        dropped_after.map_or("— not within 60 s".to_owned(), |s| format!("{s:.1} s")),
        rss_after as f64 / 1024.0,
    );
}

fn main() {
    let mut args = std::env::args().skip(1);
    let viewers: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(200);
    let seconds: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(30);
    let silent: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(2000);
    println!("| measurement | result | target |");
    println!("|---|---|---|");
    fan_out(viewers, seconds);
    non_reading(silent, true);
    non_reading(silent, false);
}
