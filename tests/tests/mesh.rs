//! The whole simulated mesh as separate real processes on loopback: trajectory, sim, three Granier
//! replays of the shipped real sap-flow week, normaliser and is-up, at 100× real time. And the
//! launcher that starts the same mesh with one command.

use std::collections::BTreeMap;
use std::process::Command;
use std::time::{Duration, Instant};

use transhumus_proto::geometry::pt;
use transhumus_proto::kinematics::turret_targets;
use transhumus_proto::site::Site;
use transhumus_tests::{
    bus_args, eventually, launched_bus, start_launcher, start_trajectory, test_bus,
    trajectory_args, wait_state, Proc,
};

const SPEED: &str = "100";

fn sapflow_log() -> String {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../data/sapflow/hyytiala-2016-07-25_31.log")
        .display()
        .to_string()
}

fn with(mut args: Vec<String>, extra: &[&str]) -> Vec<String> {
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

#[test]
fn a_simulated_day_runs_end_to_end() {
    let site = Site::load("venice-2015").expect("site");
    let (_trajectory, ports) = start_trajectory(&trajectory_args(0, 0, None, &["--speed", SPEED]));
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = bus_args(pull, publish);
    let sim = Proc::start(
        "sim",
        &with(bus.clone(), &["--speed", SPEED, "--seed", "1"]),
    );
    let log = sapflow_log();
    let _granier: Vec<Proc> = [("2", "8h"), ("3", "56h"), ("4", "104h")]
        .into_iter()
        .map(|(host, offset)| {
            let mut args = vec!["replay".to_owned()];
            args.extend(bus.iter().cloned());
            // The probes run faster than the motion so the normaliser sees a real range within seconds.
            let replay = [
                "--host",
                host,
                "--log",
                &log,
                "--speed",
                "3000",
                "--loop",
                "--first-now",
                "--start-offset",
                offset,
            ];
            args.extend(replay.map(String::from));
            Proc::start("granier", &args)
        })
        .collect();
    let _normaliser = Proc::start("normaliser", &with(bus.clone(), &["--period", "0.2"]));
    let _is_up = Proc::start("is-up", &bus);

    let sub = test_bus(pull, publish).subscriber().expect("subscriber");
    let starts: BTreeMap<u32, (f64, f64)> = site
        .agvs
        .iter()
        .map(|a| (a.host, (a.start[0], a.start[1])))
        .collect();
    let mut moved: BTreeMap<u32, f64> = BTreeMap::new();
    let mut probes_seen = false;
    let mut up_seen = false;
    let mut states = 0;
    let deadline = Instant::now() + Duration::from_secs(40);
    while Instant::now() < deadline {
        let Ok(Some(snapshot)) = sub.recv(Duration::from_millis(200)) else {
            continue;
        };
        states += 1;
        for (host, s) in &snapshot.agvs {
            let agv = site.agv(*host).expect("site host");
            let zone = &site.zone_of(agv).polygon;
            assert!(
                zone.contains(pt(s.x, s.y)),
                "host {host} outside its zone at ({}, {})",
                s.x,
                s.y
            );
            // The published turret targets are eq. D-1 of the published (v, θ, ω).
            let expected = turret_targets(s.v, s.t, s.w, &agv.turrets, &agv.limits, s.tt);
            for i in 0..3 {
                assert!(
                    (expected.speed[i] - s.vt[i]).abs() < 1e-6,
                    "host {host} vt {:?} vs {:?}",
                    s.vt,
                    expected.speed
                );
                assert!(s.vt[i] <= agv.limits.wheel + 1e-9);
            }
            assert!(s.v <= 1.0, "trunk over its limit");
            let (x0, y0) = starts[host];
            let d = (s.x - x0).hypot(s.y - y0);
            let best = moved.entry(*host).or_insert(0.0);
            *best = best.max(d);
            probes_seen |= s.granier.iter().all(|g| *g > 3.0) && s.gm != [0.5; 3];
            up_seen |= s.is_up;
        }
        if probes_seen && up_seen && moved.values().filter(|d| **d > 1.0).count() == 3 {
            break;
        }
    }
    assert!(states > 50, "only {states} states published");
    assert!(
        probes_seen,
        "real probe values never reached gm through the normaliser"
    );
    assert!(up_seen, "is-up never reported the simulated AGVs up");
    for (host, d) in &moved {
        assert!(*d > 1.0, "tree {host} moved only {d:.2} m");
    }

    // Kill the stand-in for the AGVs: is_up turns false within 2 s of wall time.
    sim.signal("KILL");
    let killed = Instant::now();
    let down = wait_state(&sub, Duration::from_secs(4), |s| {
        s.agvs.values().all(|a| !a.is_up)
    });
    assert!(
        down.is_some(),
        "is_up still true 4 s after the simulator died"
    );
    let took = killed.elapsed();
    assert!(
        took <= Duration::from_millis(2_000),
        "is_up turned false only after {took:?}"
    );
}

#[test]
fn the_launcher_starts_restarts_and_stops_the_mesh() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (mut launcher, ports) = start_launcher(dir.path(), &["--speed", SPEED]);
    let (pull, publish) = (ports.pull, ports.publish);
    assert_ne!(
        ports.audit, 0,
        "the launched trajectory bound no audit socket"
    );
    let sub = launched_bus(dir.path(), pull, publish, "viewer")
        .subscriber()
        .expect("subscriber");
    let running = wait_state(&sub, Duration::from_secs(20), |s| {
        s.agvs.values().all(|a| a.is_up && a.granier[0] > 0.0)
    });
    assert!(
        running.is_some(),
        "the launched mesh never reported every tree up with probe values"
    );
    // The black box records by default into the run folder.
    let recording = eventually(Duration::from_secs(10), || {
        std::fs::read_dir(dir.path().join("recordings"))
            .ok()?
            .flatten()
            .find(|e| {
                let name = e.file_name().to_string_lossy().into_owned();
                name.starts_with("venice-2015-") && name.ends_with(".mcap")
            })
            .filter(|e| e.metadata().is_ok_and(|m| m.len() > 0))
    });
    assert!(recording.is_some(), "no recording in the run folder");

    // A crashed child is restarted: kill the simulator and watch the trees come back up.
    let sim_pid = || {
        let out = Command::new("pgrep")
            .args(["-P", &launcher.pid().to_string(), "-x", "sim"])
            .output()
            .expect("pgrep");
        String::from_utf8_lossy(&out.stdout).trim().to_owned()
    };
    let first = sim_pid();
    assert!(!first.is_empty(), "no sim child found");
    assert!(Command::new("kill")
        .args(["-KILL", &first])
        .status()
        .expect("kill")
        .success());
    let second = eventually(Duration::from_secs(10), || {
        let now = sim_pid();
        (!now.is_empty() && now != first).then_some(now)
    });
    assert!(second.is_some(), "sim was not restarted");
    let back = wait_state(&sub, Duration::from_secs(10), |s| {
        s.agvs.values().all(|a| a.is_up)
    });
    assert!(back.is_some(), "sim was not restarted");

    // Ctrl-C stops everything, the trajectory saving its state on the way. The children are listed
    // while the launcher runs (once it exited they would belong to init and `pgrep -P` would see
    // nothing, whatever they do); afterwards none of them may be alive.
    let children: Vec<u32> = String::from_utf8_lossy(
        &Command::new("pgrep")
            .args(["-P", &launcher.pid().to_string()])
            .output()
            .expect("pgrep")
            .stdout,
    )
    .split_whitespace()
    .filter_map(|pid| pid.parse().ok())
    .collect();
    assert!(
        children.len() >= 7,
        "the launcher runs {} children: {children:?}",
        children.len()
    );
    launcher.signal("INT");
    assert_eq!(launcher.wait_exit(Duration::from_secs(10)), Some(0));
    let alive = |pid: &u32| {
        // A zombie (state Z) has exited; its parent, now init, reaps it.
        std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|stat| {
            stat.rsplit(')')
                .next()
                .is_some_and(|r| !r.trim_start().starts_with('Z'))
        })
    };
    let leftovers: Vec<u32> = children.iter().copied().filter(alive).collect();
    assert!(leftovers.is_empty(), "children left running: {leftovers:?}");
    assert!(
        dir.path().join("venice-2015.state.json").exists(),
        "no state file saved"
    );
}
