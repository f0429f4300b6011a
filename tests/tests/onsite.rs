//! The on-site configuration with no `sim` at all: the real drivers against the three device emulators.
//!
//! trajectory → agv-driver → (TCP ASCII) → agv-emulator, which moves the platform and pushes only its
//! ground truth (`truth_x/y/a`); ubisense-emulator turns that truth into UTF-16LE tag records for `uwb`,
//! which fits and fuses them and pushes `x, y, a`; granier-emulator writes probe lines into a
//! pseudo-terminal that `granier-serial` reads. So the pose reaches the trajectory only through the
//! Ubisense path and the probes only through the tty.

use std::time::{Duration, Instant};

use transhumus_proto::geometry::pt;
use transhumus_proto::site::Site;
use transhumus_tests::{
    bus_args, eventually, start_listening, start_trajectory, test_bus, trajectory_args, Proc,
};

const HOST: u32 = 3;
/// Simulated seconds per wall second for the motion (trajectory, controller kinematics, odometry).
const SPEED: &str = "10";

fn sapflow_log() -> String {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../data/sapflow/hyytiala-2016-07-25_31.log")
        .display()
        .to_string()
}

fn args(bus: &[String], extra: &[&str]) -> Vec<String> {
    let mut all: Vec<String> = extra.iter().map(|s| s.to_string()).collect();
    all.extend(bus.iter().cloned());
    all
}

fn truth(state: &transhumus_proto::AgvState) -> Option<(f64, f64)> {
    let field = |name: &str| state.extra.get(name).and_then(|v| v.as_f64());
    Some((field("truth_x")?, field("truth_y")?))
}

#[test]
fn the_real_drivers_run_the_tree_against_the_device_emulators() {
    let site = Site::load("mona-2017").expect("site");
    let start = site.agv(HOST).expect("host").start_pose();
    let dir = tempfile::tempdir().expect("tempdir");
    let mona = ["--site", "mona-2017"];
    let (_trajectory, ports) = start_trajectory(&trajectory_args(
        0,
        0,
        None,
        &["--site", "mona-2017", "--speed", SPEED],
    ));
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = bus_args(pull, publish);
    let (_controller, agv_address) = start_listening(
        "agv-emulator",
        &args(
            &bus,
            &[
                "--listen",
                "127.0.0.1:0",
                "--site",
                "mona-2017",
                "--host",
                "3",
                "--pose-to-bus",
                "--pose-prefix",
                "truth_",
                "--speed",
                SPEED,
            ],
        ),
    );
    let _driver = Proc::start(
        "agv-driver",
        &args(
            &bus,
            &["--host", "3", "--agv", &agv_address, "--site", "mona-2017"],
        ),
    );
    let (_uwb, uwb_address) = start_listening(
        "uwb",
        &args(
            &bus,
            &[
                "--site",
                "mona-2017",
                "--listen",
                "127.0.0.1:0",
                "--output",
                "pose",
                // The emulator's wheel odometry is in site seconds, SPEED of them per wall second.
                "--speed",
                SPEED,
            ],
        ),
    );
    let _ubisense = Proc::start(
        "ubisense-emulator",
        &args(
            &bus,
            &[
                "--connect",
                &uwb_address,
                "--site",
                "mona-2017",
                "--source",
                "bus",
                "--truth-prefix",
                "truth_",
                "--noise",
                "0.03",
                "--seed",
                "7",
            ],
        ),
    );
    let link = dir.path().join("ttyUSB0");
    let _logger = Proc::start(
        "granier-emulator",
        &[
            "--log",
            &sapflow_log(),
            "--link",
            &link.display().to_string(),
            "--interval",
            "0.2",
            "--loop",
        ]
        .map(String::from),
    );
    assert!(
        eventually(Duration::from_secs(10), || link.exists().then_some(())).is_some(),
        "no pty"
    );
    let _serial = Proc::start(
        "granier-serial",
        &args(
            &bus,
            &[
                "--host",
                "3",
                "--device",
                &link.display().to_string(),
                "--log-dir",
                &dir.path().display().to_string(),
            ],
        ),
    );
    let _normaliser = Proc::start(
        "normaliser",
        &args(&bus, &["--site", "mona-2017", "--period", "0.2"]),
    );
    let _is_up = Proc::start("is-up", &args(&bus, &mona));

    let sub = test_bus(pull, publish).subscriber().expect("subscriber");
    let zone = &site.zone_of(site.agv(HOST).expect("host")).polygon;
    let mut errors: Vec<f64> = Vec::new();
    let mut moved: f64 = 0.0;
    let mut probes = false;
    let mut running = false;
    let deadline = Instant::now() + Duration::from_secs(60);
    while Instant::now() < deadline {
        let Ok(Some(snapshot)) = sub.recv(Duration::from_millis(200)) else {
            continue;
        };
        let Some(s) = snapshot.agvs.get(&HOST) else {
            continue;
        };
        assert!(
            zone.contains(pt(s.x, s.y)),
            "the tree left its zone at ({}, {})",
            s.x,
            s.y
        );
        probes |= s.granier.iter().all(|g| *g > 3.0);
        running |= s.status == "Running" && s.is_up;
        let loc_ok = s
            .extra
            .get("loc_quality")
            .and_then(|q| q.as_f64())
            .is_some_and(|q| q > 0.3);
        if let (Some((tx, ty)), true) = (truth(s), loc_ok) {
            // The published pose is uwb's fused estimate of the platform the emulator really moves.
            errors.push((s.x - tx).hypot(s.y - ty));
            moved = moved.max((s.x - start.x).hypot(s.y - start.y));
        }
        if probes && running && errors.len() > 50 && moved > 1.0 {
            break;
        }
    }
    assert!(probes, "probe values never came through the tty to the bus");
    assert!(
        running,
        "the AGV never reported Running and up through agv-driver"
    );
    assert!(errors.len() > 50, "only {} localised states", errors.len());
    assert!(
        moved > 1.0,
        "the tree moved only {moved:.3} m through the real drivers"
    );
    // The fused pose trails the moving truth by the feed's and the filter's delay (the tree moves
    // 0.17 m/s at 10x), so the bound is on the typical error, with a looser one on the worst. With
    // uwb told the speed (its odometry prediction in wall time) the error was p90 0.03 m, worst
    // 0.04 m; without it, 10x too slow a prediction gated the fixes: p90 0.2 m, worst 0.6 m.
    errors.sort_by(f64::total_cmp);
    let p90 = errors[errors.len() * 9 / 10];
    let worst = errors[errors.len() - 1];
    eprintln!(
        "fused pose error over {} states: p90 {p90:.3} m, worst {worst:.3} m",
        errors.len()
    );
    assert!(
        p90 < 0.1,
        "the fused pose was {p90:.3} m from the truth (90th percentile)"
    );
    assert!(
        worst < 0.3,
        "the fused pose was {worst:.3} m from the truth at worst"
    );
    let logged = std::fs::read_dir(dir.path())
        .expect("log dir")
        .filter_map(Result::ok)
        .any(|e| e.file_name().to_string_lossy().starts_with("granier-"));
    assert!(logged, "granier-serial wrote no replay-format log");
}
