//! `record-bench`: what the black box costs. Runs the simulated Biennale (the launcher: trajectory,
//! sim, three Granier replays, normaliser, is-up; at the real pace, `--speed 1`), records it with one
//! or more `record` processes at once for a while, and reports each recorder's CPU (% of one core),
//! its peak resident memory and the bytes on disk per hour, as a Markdown table for BENCHMARKS.md.
//!
//! The recorders (each one process on the same mesh, so one run compares them):
//! - `out`: `record --out FILE` (a file, no rotation);
//! - `ring`: `record --ring W --dump-on-alert DIR` (black-box mode only, no file);
//! - `both`: `record --out FILE --split-every 1h --ring W --dump-on-alert DIR`, as compose and
//!   systemd run it.
//!
//! Each may name another `record` binary after `@` (`out@/tmp/record-old`), to compare two builds in
//! one run. The ring holds the last W (`--window W`, default 15m): run 900 s or more to see its
//! plateau, or `--window 3m` to see one in 3 minutes while trying a change. Each recorder's RSS is
//! printed to stderr every `--every S` seconds (default 60), so a growth shows as a curve, not only
//! as the peak. `--stop-at S` stops tree 2 from the operator's key S seconds into the run (and lifts
//! the stop 30 s later), so the black-box recorders write an incident file (10 s after the alert)
//! while they are measured.
//!
//! Run: `cargo build --release --workspace --bins && target/release/record-bench [SECONDS]
//! [out|ring|both[@BIN]]... [--window W] [--every S] [--stop-at S]` (default: 120 s, `out`). `--ring` alone is
//! `ring`, as before.

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use transhumus_proto::Patch;
use transhumus_tests::{
    bin, bus_args, cpu_ticks, keyed_bus, launched_key, launched_key_args, launcher_args, Proc,
};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    Out,
    Ring,
    Both,
}

struct Recorder {
    label: String,
    mode: Mode,
    proc: Proc,
    out: Option<PathBuf>,
    incidents: PathBuf,
    ticks0: u64,
    size0: u64,
    peak_rss: u64,
}

fn main() {
    let mut window = "15m".to_owned();
    let mut every = 60u64;
    let mut stop_at: Option<u64> = None;
    let mut seconds = 120u64;
    let mut specs: Vec<(Mode, Option<PathBuf>)> = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--window" => window = args.next().expect("--window W (15m, 3m, 90s)"),
            "--every" => {
                every = args
                    .next()
                    .and_then(|s| s.parse().ok())
                    .expect("--every S (whole seconds)");
            }
            "--ring" => specs.push((Mode::Ring, None)),
            "--stop-at" => {
                stop_at = Some(
                    args.next()
                        .and_then(|s| s.parse().ok())
                        .expect("--stop-at S (whole seconds)"),
                );
            }
            s if s.chars().all(|c| c.is_ascii_digit()) => {
                seconds = s.parse().expect("SECONDS must be a whole number");
            }
            s => {
                let (mode, binary) = s.split_once('@').map_or((s, None), |(m, b)| (m, Some(b)));
                let mode = match mode {
                    "out" => Mode::Out,
                    "ring" => Mode::Ring,
                    "both" => Mode::Both,
                    other => panic!("unknown recorder `{other}`: out, ring or both (with @BIN)"),
                };
                specs.push((mode, binary.map(PathBuf::from)));
            }
        }
    }
    if specs.is_empty() {
        specs.push((Mode::Out, None));
    }
    let run = tempfile::tempdir().expect("tempdir");
    // The launcher binds every port by the system and prints them; its own recorder stays off so
    // only ours are measured.
    let launch = launcher_args(run.path(), &["--speed", "1", "--no-record"]);
    let launcher = Command::new(bin("transhumus"))
        .args(launch)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .expect("start the launcher");
    let mut launcher = Proc {
        child: launcher,
        name: "transhumus".into(),
    };
    let ports = launcher.bound_ports();
    let (pull, publish, audit) = (ports.pull, ports.publish, ports.audit);
    let mut recorders: Vec<Recorder> = specs
        .iter()
        .enumerate()
        .map(|(i, (mode, binary))| {
            let dir = run.path().join(format!("recorder-{i}"));
            std::fs::create_dir_all(&dir).expect("recorder folder");
            let mut args = bus_args(pull, publish);
            args.extend(["--audit-port".into(), audit.to_string()]);
            let out = dir.join("bench.mcap");
            let ring_args = [
                "--ring".into(),
                window.clone(),
                "--dump-on-alert".into(),
                dir.join("incidents").display().to_string(),
            ];
            let (label, out) = match mode {
                Mode::Out => {
                    args.extend(["--out".into(), out.display().to_string()]);
                    ("`record --out`".to_owned(), Some(out))
                }
                Mode::Ring => {
                    args.extend(ring_args);
                    (format!("`record --ring {window}` (no --out)"), None)
                }
                Mode::Both => {
                    // Rotation on, so the file is found by its numbered name below.
                    args.extend(["--out".into(), out.display().to_string()]);
                    args.extend(["--split-every".into(), "1h".into()]);
                    args.extend(ring_args);
                    (
                        format!("`record --out --split-every 1h --ring {window}`"),
                        Some(dir.clone()),
                    )
                }
            };
            args.extend(launched_key_args(run.path(), "viewer"));
            let label = match binary {
                Some(b) => format!("{label} ({})", b.display()),
                None => label,
            };
            let proc = match binary {
                Some(b) => Proc {
                    child: Command::new(b)
                        .args(&args)
                        .env("RUST_LOG", "info")
                        .stdin(Stdio::null())
                        .stdout(Stdio::null())
                        .spawn()
                        .unwrap_or_else(|e| panic!("start {}: {e}", b.display())),
                    name: "record".into(),
                },
                None => Proc::start("record", &args),
            };
            Recorder {
                label,
                mode: *mode,
                proc,
                out,
                incidents: dir.join("incidents"),
                ticks0: 0,
                size0: 0,
                peak_rss: 0,
            }
        })
        .collect();
    // Let the mesh settle (every module connected) before measuring.
    std::thread::sleep(Duration::from_secs(5));
    for r in &mut recorders {
        r.ticks0 = cpu_ticks(r.proc.pid());
        r.size0 = r.out.as_deref().map_or(0, bytes_written);
    }
    let start = Instant::now();
    let mut next_print = every;
    let operator = stop_at.map(|_| {
        let (key, server) = launched_key(run.path(), "operator");
        keyed_bus(pull, publish, &key, &server)
            .pusher()
            .expect("the operator's pusher")
    });
    let mut stops = stop_at.map_or(Vec::new(), |s| vec![(s, true), (s + 30, false)]);
    while start.elapsed() < Duration::from_secs(seconds) {
        std::thread::sleep(Duration::from_millis(500));
        if let (Some(pusher), Some(&(at, stop))) = (&operator, stops.first()) {
            if start.elapsed().as_secs() >= at {
                pusher
                    .send(2, &Patch::new().stop(stop))
                    .expect("push the stop");
                eprintln!("record-bench: {at:>5} s  tree 2 stop = {stop}");
                stops.remove(0);
            }
        }
        for r in &mut recorders {
            r.peak_rss = r.peak_rss.max(r.proc.rss_kb());
        }
        if start.elapsed().as_secs() >= next_print {
            let line: Vec<String> = recorders
                .iter()
                .enumerate()
                .map(|(i, r)| format!("#{i} {:.1} MB", r.proc.rss_kb() as f64 / 1024.0))
                .collect();
            eprintln!("record-bench: {next_print:>5} s  RSS {}", line.join("  "));
            next_print += every;
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    println!(
        "| recorder (simulated Biennale at --speed 1, 3 trees) | seconds | CPU (% of a core) | peak RSS | on disk per hour | per day |"
    );
    println!("|---|---|---|---|---|---|");
    for r in &mut recorders {
        let ticks = cpu_ticks(r.proc.pid()) - r.ticks0;
        let size = r.out.as_deref().map_or(0, bytes_written);
        r.proc.signal("TERM");
        assert_eq!(r.proc.wait_exit(Duration::from_secs(20)), Some(0));
        // Clock ticks are 1/100 s on Linux (`getconf CLK_TCK`).
        let cpu = ticks as f64 / 100.0 / elapsed * 100.0;
        let disk = if r.mode == Mode::Ring {
            ("—".to_owned(), "—".to_owned())
        } else {
            let per_hour = (size - r.size0.min(size)) as f64 / elapsed * 3600.0;
            (
                format!("{:.1} MB", per_hour / 1e6),
                format!("{:.2} GB", per_hour * 24.0 / 1e9),
            )
        };
        if r.mode != Mode::Out {
            let files = std::fs::read_dir(&r.incidents).map_or(0, Iterator::count);
            eprintln!("record-bench: {}: {files} incident file(s)", r.label);
        }
        println!(
            "| {} | {elapsed:.0} | {cpu:.2} % | {:.1} MB | {} | {} |",
            r.label,
            r.peak_rss as f64 / 1024.0,
            disk.0,
            disk.1
        );
    }
}

/// Bytes of the recording at `path`: the file, or every `.mcap` file of a rotation's folder.
fn bytes_written(path: &std::path::Path) -> u64 {
    if path.is_dir() {
        std::fs::read_dir(path).map_or(0, |entries| {
            entries
                .filter_map(Result::ok)
                .filter(|e| e.path().extension().is_some_and(|x| x == "mcap"))
                .filter_map(|e| e.metadata().ok())
                .map(|m| m.len())
                .sum()
        })
    } else {
        std::fs::metadata(path).map_or(0, |m| m.len())
    }
}
