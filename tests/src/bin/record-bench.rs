//! `record-bench`: what the black box costs. Runs the simulated Biennale (the launcher: trajectory,
//! sim, three Granier replays, normaliser, is-up; at the real pace, `--speed 1`), records it with
//! `record` for a while, and reports the recorder's CPU (% of one core), its peak resident memory and
//! the bytes on disk per hour, as a Markdown row for BENCHMARKS.md.
//!
//! With `--ring`, `record` runs in black-box mode only (`--ring 15m --dump-on-alert DIR`, no --out):
//! the row is its CPU and peak RSS while the ring fills (the ring holds the last 15 min, so run it
//! 900 s or more to see the plateau).
//!
//! Run: `cargo build --release --workspace --bins && target/release/record-bench [SECONDS] [--ring]`
//! (default 120 s).

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use transhumus_tests::{
    bin, bus_args, cpu_ticks, free_port, free_ports, launched_key_args, launcher_args, Proc,
};

fn main() {
    let ring = std::env::args().any(|a| a == "--ring");
    let seconds: u64 = std::env::args()
        .skip(1)
        .find(|a| a != "--ring")
        .map(|s| s.parse().expect("SECONDS must be a whole number"))
        .unwrap_or(120);
    let run = tempfile::tempdir().expect("tempdir");
    let (pull, publish) = free_ports();
    let audit = free_port();
    // The launcher's trajectory takes its audit port from the environment.
    // The launcher's trajectory publishes its audit on `audit` (launcher_args picks a free port of
    // its own: replace it), and the launcher's own recorder stays off so only ours is measured.
    let mut launch = launcher_args(run.path(), pull, publish, &["--speed", "1", "--no-record"]);
    if let Some(i) = launch.iter().position(|a| a == "--audit-port") {
        launch[i + 1] = audit.to_string();
    }
    let launcher = Command::new(bin("transhumus"))
        .args(launch)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .expect("start the launcher");
    let _launcher = Proc {
        child: launcher,
        name: "transhumus".into(),
    };
    let out = run.path().join("bench.mcap");
    let mut args = bus_args(pull, publish);
    args.extend(["--audit-port".into(), audit.to_string()]);
    let incidents = run.path().join("incidents");
    if ring {
        args.extend(["--ring", "15m", "--dump-on-alert"].map(String::from));
        args.push(incidents.display().to_string());
    } else {
        args.extend(["--out".into(), out.display().to_string()]);
    }
    args.extend(launched_key_args(run.path(), "viewer"));
    let mut recorder = Proc::start("record", &args);
    // Let the mesh settle (every module connected) before measuring.
    std::thread::sleep(Duration::from_secs(5));
    let ticks0 = cpu_ticks(recorder.pid());
    let size0 = std::fs::metadata(&out).map_or(0, |m| m.len());
    let start = Instant::now();
    let mut peak_rss = 0;
    while start.elapsed() < Duration::from_secs(seconds) {
        std::thread::sleep(Duration::from_millis(500));
        peak_rss = peak_rss.max(recorder.rss_kb());
    }
    let elapsed = start.elapsed().as_secs_f64();
    let ticks = cpu_ticks(recorder.pid()) - ticks0;
    recorder.signal("TERM");
    assert_eq!(recorder.wait_exit(Duration::from_secs(10)), Some(0));
    if ring {
        let cpu = ticks as f64 / 100.0 / elapsed * 100.0;
        println!("| recorder | trees | seconds | CPU (% of a core) | peak RSS |");
        println!("|---|---|---|---|---|");
        println!(
            "| `record --ring 15m --dump-on-alert` (no --out), simulated Biennale at --speed 1 | 3 | {elapsed:.0} | {cpu:.2} % | {:.1} MB |",
            peak_rss as f64 / 1024.0
        );
        return;
    }
    let size = std::fs::metadata(&out).expect("recording").len();
    // Clock ticks are 1/100 s on Linux (`getconf CLK_TCK`).
    let cpu = ticks as f64 / 100.0 / elapsed * 100.0;
    let per_hour = (size - size0.min(size)) as f64 / elapsed * 3600.0;
    println!("| recorder | trees | seconds | CPU (% of a core) | peak RSS | on disk per hour | per day |");
    println!("|---|---|---|---|---|---|---|");
    println!(
        "| `record` (zstd chunks closed every 1 s), simulated Biennale at --speed 1 | 3 | {elapsed:.0} | {cpu:.2} % | {:.1} MB | {:.1} MB | {:.2} GB |",
        peak_rss as f64 / 1024.0,
        per_hour / 1e6,
        per_hour * 24.0 / 1e9
    );
}
