//! `granier-serial` reading a real tty: the Granier logger emulator writes the shipped log (with NUL,
//! EOT and garbage lines) into a pseudo-terminal, granier-serial reads it through `serialport`, logs the
//! day in the replay format and pushes the values to a test hub; the emulator unplugs and replugs its
//! device and the values keep coming. And a logger spewing garbage costs one log line per kind of
//! refusal, not one per line (issue 13: 1,659 warnings in a second).

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use transhumus_tests::{bus_args, eventually, test_bus, Proc};

fn sapflow_log() -> String {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../data/sapflow/hyytiala-2016-07-25_31.log")
        .display()
        .to_string()
}

#[test]
fn probe_values_come_through_the_tty_and_survive_an_unplug() {
    let dir = tempfile::tempdir().expect("tempdir");
    let link = dir.path().join("ttyUSB0");
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("test hub");
    let (pull, publish) = hub.ports();
    let _emulator = Proc::start(
        "granier-emulator",
        &[
            "--log",
            &sapflow_log(),
            "--link",
            &link.display().to_string(),
            "--interval",
            "0.05",
            "--garbage-every",
            "5",
            "--unplug-every",
            "40",
            "--unplug-for",
            "1.5",
        ]
        .map(String::from),
    );
    assert!(
        eventually(Duration::from_secs(10), || link.exists().then_some(())).is_some(),
        "the emulator never created its pty link"
    );
    let mut args = bus_args(pull, publish);
    args.extend(
        [
            "--host",
            "3",
            "--device",
            &link.display().to_string(),
            "--log-dir",
            &dir.path().display().to_string(),
        ]
        .map(String::from),
    );
    let _serial = Proc::start("granier-serial", &args);

    // The shipped log's first values, in order: granier-serial must push them from the tty.
    let text = std::fs::read_to_string(sapflow_log()).expect("shipped log");
    let expected: Vec<[f64; 3]> = text
        .lines()
        .filter_map(|l| {
            let f: Vec<f64> = l
                .split(';')
                .skip(2)
                .filter_map(|v| v.parse().ok())
                .collect();
            (f.len() == 3).then(|| [f[0], f[1], f[2]])
        })
        .collect();
    let mut seen: Vec<[f64; 3]> = Vec::new();
    let mut skipped = 0;
    let deadline = Instant::now() + Duration::from_secs(25);
    // Lines 0..40 go before the first unplug, 40..80 after the replug: ask for values from both.
    while Instant::now() < deadline && !seen.iter().any(|v| expected[40..80].contains(v)) {
        if !hub.wait_input(Duration::from_millis(100)).unwrap_or(false) {
            continue;
        }
        while let Ok(Some(frame)) = hub.try_recv() {
            let (host, patch) = transhumus_proto::wire::decode_push(&frame).expect("a valid push");
            assert_eq!(host, 3);
            let values: Vec<f64> = patch["granier"]
                .as_array()
                .expect("granier array")
                .iter()
                .filter_map(|v| v.as_f64())
                .collect();
            seen.push([values[0], values[1], values[2]]);
            skipped = patch["granier_skipped"].as_i64().unwrap_or(0);
        }
    }
    assert!(seen.len() >= 10, "only {} samples pushed", seen.len());
    for v in &seen {
        assert!(
            expected.contains(v),
            "pushed {v:?}, which is not a line of the log"
        );
    }
    assert!(
        seen.iter().any(|v| expected[40..80].contains(v)),
        "no value after the unplug/replug reached the bus ({} pushed)",
        seen.len()
    );
    assert!(
        skipped >= 2,
        "garbage lines were not counted (granier_skipped = {skipped})"
    );

    // The day's log holds the valid lines in the replay format, and nothing else.
    let logged = std::fs::read_to_string(dir.path().join("granier-3.log")).expect("day log");
    let lines: BTreeSet<&str> = logged.lines().collect();
    assert!(
        lines.len() >= seen.len().min(10),
        "log has {} lines",
        lines.len()
    );
    let shipped: BTreeSet<&str> = text.lines().map(str::trim).collect();
    for line in &lines {
        assert!(
            shipped.contains(line),
            "logged line {line:?} is not in the replay format of the log"
        );
    }
}

/// Issue 13: granier-serial wrote one warning per bad serial line (1,659 in a second). Now 3,000
/// garbage lines in a burst give at most a couple of lines in the log (one per kind per minute, with
/// the count), are all counted, and the next valid line is still pushed.
#[test]
fn a_burst_of_garbage_lines_is_counted_but_logged_once() {
    use transhumus_pty::{Pty, WhenFull};
    let dir = tempfile::tempdir().expect("tempdir");
    let link = dir.path().join("ttyUSB1");
    let log = dir.path().join("granier-serial.log");
    let mut pty = Pty::open(WhenFull::Wait).expect("pty");
    pty.link(&link).expect("link");
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("test hub");
    let (pull, publish) = hub.ports();
    let mut args = bus_args(pull, publish);
    args.extend(
        [
            "--host",
            "2",
            "--device",
            &link.display().to_string(),
            "--log-dir",
            &dir.path().display().to_string(),
        ]
        .map(String::from),
    );
    let _serial = Proc::start_logged("granier-serial", &args, &log);
    // Wait until it has opened the device (its log says so), then spew.
    assert!(
        eventually(Duration::from_secs(10), || {
            std::fs::read_to_string(&log)
                .ok()
                .filter(|t| t.contains("probe logger connected"))
        })
        .is_some(),
        "granier-serial never opened the pty"
    );
    let garbage: String = (0..3000)
        .map(|i| match i % 3 {
            0 => format!("garbage {i} \x7f%%\n"),
            1 => format!("32-13-16 25:61:00 1.0 2.0 3.0 {i}\n"),
            _ => format!("25-07-16 00:{:02}:00 nan x 3\n", i % 60),
        })
        .collect();
    pty.write(garbage.as_bytes()).expect("write garbage");
    pty.write(b"25-07-16 12:00:00 6.5 5.5 5.25\n")
        .expect("write a valid line");
    let mut skipped = 0;
    let deadline = Instant::now() + Duration::from_secs(20);
    while Instant::now() < deadline && skipped == 0 {
        if !hub.wait_input(Duration::from_millis(100)).unwrap_or(false) {
            continue;
        }
        while let Ok(Some(frame)) = hub.try_recv() {
            let (_, patch) = transhumus_proto::wire::decode_push(&frame).expect("a valid push");
            assert_eq!(patch["granier"], serde_json::json!([6.5, 5.5, 5.25]));
            skipped = patch["granier_skipped"].as_i64().unwrap_or(0);
        }
    }
    assert_eq!(skipped, 3000, "every garbage line is counted");
    let text = std::fs::read_to_string(&log).expect("service log");
    let warnings = text
        .lines()
        .filter(|l| l.contains("WARN") && l.contains("serial line skipped"))
        .count();
    assert!(
        (1..=2).contains(&warnings),
        "{warnings} log lines for 3,000 bad serial lines:\n{text}"
    );
}
