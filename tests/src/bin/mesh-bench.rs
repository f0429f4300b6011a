//! `mesh-bench`: measures the core mesh's speed and footprint on loopback, against the real release
//! binaries. Results go to stdout as a Markdown table for BENCHMARKS.md.
//!
//! Run: `cargo build --release --workspace --bins && target/release/mesh-bench`
//!
//! 1. Throughput: pushers blast small patches at the trajectory for a few seconds; how many it absorbed
//!    and how regular its 0.1 s publish period stayed meanwhile. With CURVE, also with the patches
//!    sent in batch frames (`[[host, {patch}], ...]`, 32 per message), since each message costs one
//!    encryption and one decryption.
//! 2. Push→publish latency of an ordinary patch (uniform over one period by design) and of `stop`
//!    (published at once).
//! 3. Resident memory and CPU of each idle service over 10 s.

use std::fmt::Write as _;
use std::time::{Duration, Instant};

use transhumus_bus::KeyPair;
use transhumus_bus::Pusher;
use transhumus_proto::Patch;
use transhumus_tests::{
    bus_args, cpu_ticks, keyed_bus, percentile, start_trajectory, test_bus, trajectory_args,
    wait_state, Proc,
};

/// Pushes small patches for `seconds` (at most `rate` per second if given, else as fast as possible),
/// keeps the pushers open until the trajectory merged everything, and reports the absorbed rate and the
/// publish period observed meanwhile. `batch` > 1 sends that many patches per message.
fn throughput(pushers: usize, rate: Option<f64>, seconds: f64, curve: bool, batch: usize) {
    let keys = tempfile::tempdir().expect("tempdir");
    let mut args = trajectory_args(0, 0, None, &[]);
    if curve {
        args.extend(curve_keys(keys.path()));
    }
    let (_trajectory, ports) = start_trajectory(&args);
    let (pull, publish) = (ports.pull, ports.publish);
    let client_bus = {
        let dir = keys.path().to_owned();
        move || {
            if curve {
                keyed_bus(
                    pull,
                    publish,
                    &dir.join("bench.key"),
                    &dir.join("trajectory.pub"),
                )
            } else {
                test_bus(pull, publish)
            }
        }
    };
    let sub = client_bus().subscriber().expect("subscriber");
    wait_state(&sub, Duration::from_secs(5), |_| true).expect("trajectory up");
    let begin = Instant::now();
    let stop_at = begin + Duration::from_secs_f64(seconds);
    let per_pusher = rate.map(|r| r / pushers as f64);
    let senders: Vec<_> = (0..pushers)
        .map(|k| {
            let client_bus = client_bus.clone();
            std::thread::spawn(move || {
                let bus = client_bus();
                let pusher: Pusher = bus.pusher().expect("pusher");
                let field = format!("bench_{k}");
                let mut n: i64 = 0;
                let start = Instant::now();
                let mut frame = String::new();
                while Instant::now() < stop_at {
                    if batch > 1 {
                        for _ in 0..1000 / batch {
                            frame.clear();
                            frame.push('[');
                            for i in 0..batch as i64 {
                                if i > 0 {
                                    frame.push(',');
                                }
                                let _ = write!(frame, "[2,{{\"{field}\":{}}}]", n + 1 + i);
                            }
                            frame.push(']');
                            if pusher.send_raw(frame.as_bytes()).is_ok() {
                                n += batch as i64;
                            }
                        }
                    } else {
                        for _ in 0..1000 {
                            if pusher
                                .send(2, &Patch::new().with_field(&field, n + 1))
                                .is_ok()
                            {
                                n += 1;
                            }
                        }
                    }
                    if let Some(r) = per_pusher {
                        let due = Duration::from_secs_f64(n as f64 / r);
                        if let Some(wait) = due.checked_sub(start.elapsed()) {
                            std::thread::sleep(wait);
                        }
                    }
                }
                // Keep the socket open (returned) until everything was merged.
                (field, n, bus, pusher)
            })
        })
        .collect();
    let mut arrivals = Vec::new();
    while Instant::now() < stop_at {
        if let Ok(Some(_)) = sub.recv(Duration::from_millis(200)) {
            arrivals.push(begin.elapsed().as_secs_f64());
        }
    }
    let results: Vec<_> = senders
        .into_iter()
        .map(|t| t.join().expect("sender"))
        .collect();
    let sent: i64 = results.iter().map(|r| r.1).sum();
    let merged = wait_state(&sub, Duration::from_secs(30), |s| {
        results.iter().all(|(field, n, _, _)| {
            s.agvs[&2].extra.get(field).and_then(|v| v.as_i64()) == Some(*n)
        })
    });
    let took = begin.elapsed().as_secs_f64();
    let mut gaps: Vec<f64> = arrivals
        .windows(2)
        .map(|w| (w[1] - w[0]) * 1000.0)
        .collect();
    gaps.sort_by(f64::total_cmp);
    let mean = gaps.iter().sum::<f64>() / gaps.len().max(1) as f64;
    let within = gaps.iter().filter(|g| (**g - 100.0).abs() <= 2.0).count() as f64
        / gaps.len().max(1) as f64;
    let mut label = match rate {
        Some(r) => format!("{:.0} k patches/s offered", r / 1000.0),
        None => "as fast as possible".to_owned(),
    };
    if curve {
        label.push_str(", CURVE");
    }
    if batch > 1 {
        label.push_str(&format!(", {batch} patches per message"));
    }
    println!(
        "| throughput, {pushers} pusher(s), {label} | {:.0} patches/s absorbed ({} merged{}) | period mean {:.2} ms, {:.0} % of periods within ±2 ms, p1 {:.2} ms, p99 {:.2} ms |",
        sent as f64 / took,
        sent,
        if merged.is_some() { "" } else { ", NOT all merged" },
        mean,
        within * 100.0,
        percentile(&gaps, 0.01),
        percentile(&gaps, 0.99),
    );
}

fn latency(samples: usize) {
    let (_trajectory, ports) = start_trajectory(&trajectory_args(0, 0, None, &[]));
    let bus = test_bus(ports.pull, ports.publish);
    let sub = bus.subscriber().expect("subscriber");
    let pusher = bus.pusher().expect("pusher");
    wait_state(&sub, Duration::from_secs(5), |_| true).expect("trajectory up");
    let mut plain = Vec::new();
    let mut stop = Vec::new();
    for k in 0..samples {
        // A random phase relative to the period.
        std::thread::sleep(Duration::from_micros(13_000 + (k as u64 * 7_919) % 50_000));
        let sent = Instant::now();
        pusher
            .send(3, &Patch::new().with_field("probe", k as i64))
            .expect("send");
        if wait_state(&sub, Duration::from_secs(2), |s| {
            s.agvs[&3].extra.get("probe").and_then(|v| v.as_i64()) == Some(k as i64)
        })
        .is_some()
        {
            plain.push(sent.elapsed().as_secs_f64() * 1000.0);
        }
        let wanted = k % 2 == 0;
        let sent = Instant::now();
        pusher.send(3, &Patch::new().stop(wanted)).expect("send");
        if wait_state(&sub, Duration::from_secs(2), |s| s.agvs[&3].stop == wanted).is_some() {
            stop.push(sent.elapsed().as_secs_f64() * 1000.0);
        }
    }
    plain.sort_by(f64::total_cmp);
    stop.sort_by(f64::total_cmp);
    println!(
        "| push→publish, ordinary patch ({} samples) | p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms | target p99 ≤ 101 ms |",
        plain.len(),
        percentile(&plain, 0.5),
        percentile(&plain, 0.99),
        plain.last().copied().unwrap_or(f64::NAN)
    );
    println!(
        "| push→publish, `stop` ({} samples) | p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms | target ≤ 5 ms |",
        stop.len(),
        percentile(&stop, 0.5),
        percentile(&stop, 0.99),
        stop.last().copied().unwrap_or(f64::NAN)
    );
}

fn idle_footprint(seconds: u64) {
    let (trajectory, ports) = start_trajectory(&trajectory_args(0, 0, None, &[]));
    let bus = bus_args(ports.pull, ports.publish);
    let log = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../data/sapflow/hyytiala-2016-07-25_31.log");
    let mut granier = vec!["replay".to_owned()];
    granier.extend(bus.iter().cloned());
    granier.extend(["--host", "2", "--log", &log.display().to_string()].map(String::from));
    let procs = [
        trajectory,
        Proc::start("sim", &bus),
        Proc::start("granier", &granier),
        Proc::start("normaliser", &bus),
        Proc::start("is-up", &bus),
    ];
    std::thread::sleep(Duration::from_secs(2));
    let before: Vec<u64> = procs.iter().map(|p| cpu_ticks(p.pid())).collect();
    std::thread::sleep(Duration::from_secs(seconds));
    let ticks_per_second = 100.0; // USER_HZ on Linux
    for (p, b) in procs.iter().zip(before) {
        let cpu = (cpu_ticks(p.pid()) - b) as f64 / ticks_per_second / seconds as f64 * 100.0;
        println!(
            "| idle `{}` | {:.1} MB RSS | {:.2} % CPU over {seconds} s |",
            p.name,
            p.rss_kb() as f64 / 1024.0,
            cpu
        );
    }
}

/// Makes a trajectory key and an operator key `bench` in `dir`; returns the trajectory's key flags.
fn curve_keys(dir: &std::path::Path) -> Vec<String> {
    let server = KeyPair::generate("trajectory").expect("CURVE");
    server.save(dir, "server").expect("save");
    let client = KeyPair::generate("bench").expect("CURVE");
    client.save(dir, "operator").expect("save");
    let clients = dir.join("clients.toml");
    std::fs::write(
        &clients,
        format!(
            "[[client]]\nname = \"bench\"\npublic = \"{}\"\nrole = \"operator\"\n",
            client.public
        ),
    )
    .expect("write allowlist");
    vec![
        "--key".into(),
        dir.join("trajectory.key").display().to_string(),
        "--clients".into(),
        clients.display().to_string(),
    ]
}

fn main() {
    println!("| measurement | result | notes |");
    println!("|---|---|---|");
    let only_curve = std::env::args().any(|a| a == "--curve-only");
    if !only_curve {
        throughput(1, Some(550_000.0), 5.0, false, 1);
        throughput(1, None, 5.0, false, 1);
        throughput(2, None, 5.0, false, 1);
    }
    throughput(1, Some(550_000.0), 5.0, true, 1);
    throughput(1, None, 5.0, true, 1);
    throughput(1, Some(550_000.0), 5.0, true, 32);
    throughput(1, None, 5.0, true, 32);
    if only_curve {
        return;
    }
    latency(200);
    idle_footprint(10);
}
