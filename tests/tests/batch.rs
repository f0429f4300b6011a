//! The real `sim-batch` binary on short exhibitions: the output files, the specification's invariants
//! read back from `summary.json`, byte-identical reruns, and `compare`.
//!
//! Run alone with `cargo build -p transhumus-sim-batch && cargo test -p transhumus-tests --test batch`.
//! Debug builds simulate about 1000× real time, so the runs are a few opening hours long; the whole
//! season is the benchmark's job (sim/batch/BENCHMARKS.md).

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;
use transhumus_tests::bin;

/// The files every run writes.
const FILES: &[&str] = &[
    "summary.json",
    "summary.txt",
    "paths.svg",
    "paths.png",
    "wheels.svg",
    "wheels.png",
    "coverage.svg",
    "coverage.png",
    "sapflow.svg",
    "sapflow.png",
    "report.html",
];

/// The shipped sap-flow week.
fn sapflow_log() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/sapflow/hyytiala-2016-07-25_31.log")
}

/// Runs `sim-batch` with `args`, asserting success; returns stdout.
fn sim_batch(args: &[&str]) -> String {
    let output = Command::new(bin("sim-batch"))
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("start sim-batch");
    assert!(
        output.status.success(),
        "sim-batch {args:?} failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8(output.stdout).expect("utf-8 output")
}

fn summary(dir: &Path) -> Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

fn f(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is a number in {v}"))
}

/// The invariants of the specification, checked on the numbers (not only on the summary's own flags).
fn check_invariants(s: &Value) {
    assert_eq!(
        s["rejected_patches"], 0,
        "the cores agree on the bus contract"
    );
    let trees = s["trees"].as_array().expect("trees");
    assert!(!trees.is_empty());
    for t in trees {
        let host = &t["host"];
        assert_eq!(t["trunk_exits"], 0, "tree {host}: trunk left its zone");
        // Waits are counted: every D-3 wait is at least one goal search that found nothing.
        assert!(
            f(t, "no_goal_searches") >= f(t, "deadlock_waits"),
            "tree {host}: {t}"
        );
        assert!(
            f(t, "max_trunk_speed_m_per_min") <= 1.0,
            "tree {host}: trunk faster than 1 m/min: {t}"
        );
        assert!(
            f(t, "max_slew_rad_s") <= f(t, "slew_limit_rad_s") + 1e-6,
            "tree {host}: turret slew over its limit: {t}"
        );
        assert_eq!(
            f(t, "max_w_translation_only"),
            0.0,
            "tree {host}: rotation ordered in a translation-only region"
        );
        assert!(
            f(t, "rotation_translation_only_rad") <= 1e-6 * f(t, "translation_only_s").max(1.0),
            "tree {host}: the tub rotated in a translation-only region: {t}"
        );
        if f(t, "deadlock_longest_s") > f(s, "alert_after_s") {
            assert!(f(t, "alerts") >= 1.0, "tree {host}: long wait, no alert");
        }
        assert_eq!(
            t["unalerted_waits"], 0,
            "tree {host}: a long wait raised no alert"
        );
        assert!(f(t, "distance_m") > 1.0, "tree {host} hardly moved: {t}");
    }
    for pair in s["pairs"].as_array().expect("pairs") {
        assert!(
            f(pair, "min_distance_m") >= 5.0,
            "trees {} came within 5 m",
            pair["hosts"]
        );
    }
    let flags = s["invariants"].as_object().expect("invariants");
    assert!(flags.values().all(|v| v == &Value::Bool(true)), "{flags:?}");
}

#[test]
fn a_short_venice_exhibition_holds_the_invariants_and_reruns_identically() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let log = sapflow_log();
    let args = |out: &Path| {
        vec![
            "run".to_owned(),
            "--days".into(),
            "3".into(),
            "--hours".into(),
            "1.5".into(),
            "--log".into(),
            log.display().to_string(),
            "--alert-after".into(),
            "120".into(),
            "--out".into(),
            out.display().to_string(),
        ]
    };
    let run = |out: &Path| {
        let a: Vec<String> = args(out);
        sim_batch(&a.iter().map(String::as_str).collect::<Vec<_>>())
    };
    let table = run(&a);
    assert!(table.contains("invariant: separation"), "{table}");
    for file in FILES {
        let len = std::fs::metadata(a.join(file))
            .unwrap_or_else(|e| panic!("{file}: {e}"))
            .len();
        assert!(len > 100, "{file} is only {len} bytes");
    }
    let s = summary(&a);
    assert_eq!(s["site"], "venice-2015");
    assert_eq!(s["days"], 3);
    assert_eq!(s["from"], "2015-05-05");
    // 5, 6 and 7 May 2015: Tuesday to Thursday.
    assert_eq!(s["to"], "2015-05-07");
    assert_eq!(f(&s, "simulated_s"), 3.0 * 5_400.0);
    assert_eq!(s["trees"].as_array().map(Vec::len), Some(3));
    for zone in s["zones"].as_array().expect("zones") {
        let per_day = zone["visited_per_day"].as_array().expect("per day");
        assert_eq!(per_day.len(), 3);
        assert!(per_day
            .iter()
            .all(|v| (0.0..=1.0).contains(&v.as_f64().unwrap_or(-1.0))));
    }
    check_invariants(&s);
    let png = std::fs::read(a.join("wheels.png")).expect("png");
    assert_eq!(&png[1..4], b"PNG");
    let svg = std::fs::read_to_string(a.join("paths.svg")).expect("svg");
    assert!(svg.starts_with("<svg") && svg.contains("<polyline"));
    // Axes in metres, a scale bar, a legend, a title with the site and the dates.
    for text in [
        "venice-2015, 2015-05-05 to 2015-05-07 (3 opening days): paths",
        ">x (m)<",
        ">y (m)<",
        ">5 m<",
        "tree 2 ",
        "disc: start of the run; square: where the tree stood at the end",
    ] {
        assert!(svg.contains(text), "paths.svg has no {text:?}");
    }
    // The report gathers the summary and every figure, and the files it points at exist.
    let report = std::fs::read_to_string(a.join("report.html")).expect("report.html");
    assert!(report.starts_with("<!DOCTYPE html>"));
    assert!(report.contains("Every invariant of the specification held."));
    assert!(
        report.contains("D-3 waits"),
        "the summary table is in the report"
    );
    for name in ["paths", "wheels", "coverage", "sapflow"] {
        assert!(
            report.contains(&format!("<img src=\"{name}.svg\"")),
            "{name}"
        );
        assert!(report.contains(&format!("href=\"{name}.png\"")), "{name}");
    }

    // Same inputs, same seed: byte-identical outputs.
    run(&b);
    for file in FILES {
        let (x, y) = (
            std::fs::read(a.join(file)).expect("a"),
            std::fs::read(b.join(file)).expect("b"),
        );
        assert!(x == y, "{file} differs between two identical runs");
    }
}

#[test]
fn mona_never_rotates_on_the_tennis_court() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("mona");
    let out_text = out.display().to_string();
    sim_batch(&[
        "run",
        "--site",
        "mona-2017",
        "--strategy",
        "random",
        "--days",
        "2",
        "--hours",
        "3",
        "--seed",
        "7",
        "--out",
        &out_text,
    ]);
    let s = summary(&out);
    check_invariants(&s);
    let tree = &s["trees"][0];
    assert!(
        f(tree, "translation_only_s") > 600.0,
        "the tree hardly crossed the court; the test proves nothing: {tree}"
    );
}

#[test]
fn random_source_seeds_and_compare_side_by_side() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let run = |seed: &str, name: &str| {
        let out = tmp.path().join(name);
        let out_text = out.display().to_string();
        sim_batch(&[
            "run", "--days", "1", "--hours", "0.5", "--seed", seed, "--out", &out_text,
        ]);
        std::fs::read(out.join("summary.json")).expect("summary")
    };
    let (one, again, other) = (run("3", "one"), run("3", "again"), run("4", "other"));
    assert_eq!(one, again, "same seed, same summary");
    assert_ne!(one, other, "another seed, another walk");

    let table = sim_batch(&[
        "compare",
        "--days",
        "1",
        "--hours",
        "0.5",
        "-a",
        "speed-limit=8",
        "-b",
        "",
    ]);
    let header = table.lines().next().expect("header");
    assert!(header.contains('A') && header.contains('B'), "{table}");
    let parameters = table
        .lines()
        .find(|l| l.starts_with("parameters"))
        .expect("parameters row");
    assert!(
        parameters.contains("speed-limit=8") && parameters.contains("site defaults"),
        "{parameters}"
    );
    assert!(
        parameters.contains('*'),
        "differing rows are marked: {parameters}"
    );
}

#[test]
fn bad_flags_fail_with_a_message() {
    let output = Command::new(bin("sim-batch"))
        .args(["run", "--from", "2016-01-01", "--out", "/nonexistent/never"])
        .output()
        .expect("start sim-batch");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(
        output.status.code(),
        Some(78),
        "a bad run configuration: {stderr}"
    );
    assert!(stderr.contains("2016-01-01"), "{stderr}");
    // A sap-flow log that cannot be used is bad data (65); an unwritable output folder a failure (1).
    let dir = tempfile::tempdir().expect("tempdir");
    let missing = dir.path().join("no-such.log");
    let output = Command::new(bin("sim-batch"))
        .args(["run", "--days", "1", "--log"])
        .arg(&missing)
        .args(["--out"])
        .arg(dir.path().join("out"))
        .output()
        .expect("start sim-batch");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(65), "{stderr}");
    assert!(stderr.contains("no-such.log"), "{stderr}");
    let blocker = dir.path().join("a-file");
    std::fs::write(&blocker, "not a folder").expect("write");
    let output = Command::new(bin("sim-batch"))
        .args(["run", "--days", "1", "--quiet", "--log"])
        .arg(sapflow_log())
        .args(["--out"])
        .arg(blocker.join("out"))
        .output()
        .expect("start sim-batch");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("writing"), "{stderr}");
}

/// Issue 15: `run --trace` writes one published state per simulated second, and every one of them
/// validates against the published frame of the JSON Schema (checked by Python's `jsonschema`, not
/// by our own code).
#[test]
fn the_state_trace_has_a_state_per_simulated_second_that_the_schema_accepts() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let trace = tmp.path().join("trace.jsonl");
    let out = tmp.path().join("out");
    sim_batch(&[
        "run",
        "--days",
        "1",
        "--hours",
        "0.25",
        "--quiet",
        "--out",
        &out.display().to_string(),
        "--trace",
        &trace.display().to_string(),
    ]);
    let text = std::fs::read_to_string(&trace).expect("trace written");
    let lines: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).expect("each line is JSON"))
        .collect();
    // A quarter of an hour: 900 s, one line at t = 0 and one per second after.
    assert!(
        (899..=901).contains(&lines.len()),
        "{} lines for 900 simulated seconds",
        lines.len()
    );
    let times: Vec<f64> = lines.iter().map(|l| f(l, "t")).collect();
    assert_eq!(times[0], 0.0);
    assert!(
        times
            .windows(2)
            .all(|w| w[1] - w[0] >= 1.0 - 1e-9 && w[1] - w[0] < 2.0),
        "one line per simulated second"
    );
    assert!(lines.iter().all(|l| l["state"]["trajectory"] == "sapflow"));
    assert!(
        lines.last().expect("lines")["state"]["2"]["x"] != lines[0]["state"]["2"]["x"],
        "the tree moved during the trace"
    );
    let states: String = lines.iter().map(|l| format!("{}\n", l["state"])).collect();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../proto/examples/validate.py");
    let mut child = Command::new("python3")
        .arg(&script)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("python3 (pip install jsonschema)");
    use std::io::Write;
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(states.as_bytes())
        .expect("feed the validator");
    let output = child.wait_with_output().expect("validator ran");
    let report = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "the schema refused a traced state: {}",
        report.lines().find(|l| !l.ends_with("valid")).unwrap_or("")
    );
    assert_eq!(
        report.lines().filter(|l| l.ends_with(": valid")).count(),
        lines.len()
    );
    // Never overwritten.
    let again = Command::new(bin("sim-batch"))
        .args(["run", "--days", "1", "--hours", "0.1", "--quiet", "--out"])
        .arg(tmp.path().join("out2"))
        .arg("--trace")
        .arg(&trace)
        .output()
        .expect("sim-batch");
    assert_eq!(
        again.status.code(),
        Some(1),
        "an existing trace is not overwritten"
    );
}

/// The cells of one line of the sweep table (columns are separated by two spaces or more).
fn cells(line: &str) -> Vec<String> {
    line.split("  ")
        .map(str::trim)
        .filter(|c| !c.is_empty())
        .map(str::to_owned)
        .collect()
}

#[test]
fn sweep_runs_every_set_and_prints_one_table_with_a_chart() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let sets = tmp.path().join("sets.txt");
    std::fs::write(
        &sets,
        "# the artist's file: one set per line\nspeed-limit=8\n\nseparation=7,wait=20 # wider\n",
    )
    .expect("sets file");
    let out = tmp.path().join("sweep");
    let (sets_text, out_text) = (sets.display().to_string(), out.display().to_string());
    let table = sim_batch(&[
        "sweep",
        "--days",
        "2",
        "--hours",
        "0.5",
        "--threads",
        "2",
        "--set",
        "site",
        "--sets",
        &sets_text,
        "--out",
        &out_text,
    ]);
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(lines.len(), 4, "a header and one line per set:\n{table}");
    let header = cells(lines[0]);
    for column in [
        "set",
        "parameters",
        "distance m",
        "coverage/day mean",
        "cusps",
        "waits",
        "no goal",
        "speed margin",
        "separation margin",
        "invariants",
    ] {
        assert!(header.iter().any(|h| h == column), "{column} in {header:?}");
    }
    let col = |name: &str| header.iter().position(|h| h == name).expect("column");
    let rows: Vec<Vec<String>> = lines[1..].iter().map(|l| cells(l)).collect();
    let parameters: Vec<&str> = rows.iter().map(|r| r[col("parameters")].as_str()).collect();
    assert_eq!(
        parameters,
        ["site", "speed-limit=8", "separation=7,wait=20"]
    );
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row.len(), header.len(), "{row:?}");
        assert_eq!(row[col("set")], (k + 1).to_string());
        let distance: f64 = row[col("distance m")].parse().expect("distance");
        assert!(distance > 1.0, "set {} drove {distance} m", k + 1);
        let coverage = &row[col("coverage/day mean")];
        let pct: f64 = coverage.trim_end_matches(" %").parse().expect("coverage");
        assert!((0.0..=100.0).contains(&pct) && pct > 0.0, "{coverage}");
        assert_eq!(row[col("invariants")], "ok", "{row:?}");
        // Against the site's 16.5 mm/s (0.990 m/min): `+x %` under it, `over by x %` over it (the
        // known overshoot, issue 15), never past the specification's 1 m/min (1.01 × the site's).
        let speed = &row[col("speed margin")];
        let signed: f64 = match speed.strip_prefix("over by ") {
            Some(over) => -over.trim_end_matches(" %").parse::<f64>().expect("margin"),
            None => speed.trim_end_matches(" %").parse().expect("margin"),
        };
        assert!(signed > -1.0 && signed < 100.0, "{row:?}");
    }
    // The slower set drives less than the site's 16.5 mm/s over the same two half-hours.
    let distance = |k: usize| -> f64 { rows[k][col("distance m")].parse().expect("distance") };
    assert!(distance(1) < distance(0) * 0.8, "{table}");
    // The same table is written, with the summaries and the chart.
    let written = std::fs::read_to_string(out.join("sweep.txt")).expect("sweep.txt");
    assert_eq!(written, table);
    let json: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("sweep.json")).expect("json"))
            .expect("sweep.json is JSON");
    assert_eq!(json["summaries"].as_array().map(Vec::len), Some(3));
    assert_eq!(json["rows"][1]["parameters"], "speed-limit=8");
    let svg = std::fs::read_to_string(out.join("coverage.svg")).expect("svg");
    assert!(svg.contains("speed-limit=8") && svg.matches("<polyline").count() >= 3);
    let png = std::fs::read(out.join("coverage.png")).expect("png");
    assert_eq!(&png[1..4], b"PNG");
    // A set run alone gives the numbers of its sweep line.
    let alone = tmp.path().join("alone");
    let alone_text = alone.display().to_string();
    sim_batch(&[
        "run",
        "--days",
        "2",
        "--hours",
        "0.5",
        "--speed-limit",
        "8",
        "--out",
        &alone_text,
    ]);
    assert_eq!(json["summaries"][1], summary(&alone));

    // A bad line is named.
    std::fs::write(&sets, "site\nspeed=3\n").expect("sets file");
    let output = Command::new(bin("sim-batch"))
        .args([
            "sweep", "--days", "1", "--hours", "0.1", "--sets", &sets_text,
        ])
        .output()
        .expect("start sim-batch");
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("line 2") && stderr.contains("speed"),
        "{stderr}"
    );
}
