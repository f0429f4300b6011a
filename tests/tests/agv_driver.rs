//! The real `agv-driver` against the `agv-emulator` over loopback TCP, with a real trajectory and no
//! `sim`: the emulator's `--pose-to-bus` stands in for the localisation.
//!
//! The emulator's control channel (one line per command, `state` answers JSON) is how the tests inject
//! faults and look at what the controller received.

use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use serde_json::Value;
use transhumus_proto::{Patch, Snapshot};
use transhumus_tests::{
    bus_args, eventually, start_printing, start_trajectory, test_bus, trajectory_args, wait_state,
    Proc,
};

/// The MONA site has a single AGV, so one driver and one emulator make the whole fleet.
const SITE: &str = "mona-2017";
const HOST: u32 = 3;

/// A line client of the emulator's control channel.
struct Control {
    reader: BufReader<TcpStream>,
    writer: TcpStream,
}

impl Control {
    fn connect(port: u16) -> Control {
        let stream = eventually(Duration::from_secs(10), || {
            TcpStream::connect(("127.0.0.1", port)).ok()
        })
        .expect("emulator control channel never came up");
        stream
            .set_read_timeout(Some(Duration::from_secs(5)))
            .expect("timeout");
        Control {
            writer: stream.try_clone().expect("clone"),
            reader: BufReader::new(stream),
        }
    }

    fn send(&mut self, line: &str) -> String {
        self.writer
            .write_all(format!("{line}\n").as_bytes())
            .expect("control write");
        let mut answer = String::new();
        self.reader.read_line(&mut answer).expect("control read");
        answer.trim().to_owned()
    }

    fn ok(&mut self, line: &str) {
        assert_eq!(self.send(line), "ok", "control command {line:?}");
    }

    fn state(&mut self) -> Value {
        serde_json::from_str(&self.send("state")).expect("state is JSON")
    }
}

struct Emulator {
    _proc: Proc,
    port: u16,
    control: Control,
}

fn start_emulator(bus: &[String], extra: &[&str]) -> Emulator {
    let mut args: Vec<String> = [
        "--listen",
        "127.0.0.1:0",
        "--control",
        "127.0.0.1:0",
        "--site",
        SITE,
        "--host",
        &HOST.to_string(),
    ]
    .map(String::from)
    .to_vec();
    args.extend(bus.iter().cloned());
    args.extend(extra.iter().map(|s| s.to_string()));
    let (proc, bound) = start_printing("agv-emulator", &args, &["LISTENING", "CONTROL"]);
    let port_of = |addr: &str| -> u16 {
        addr.rsplit(':')
            .next()
            .and_then(|p| p.parse().ok())
            .expect("a port")
    };
    let port = port_of(&bound[0]);
    let control = Control::connect(port_of(&bound[1]));
    Emulator {
        _proc: proc,
        port,
        control,
    }
}

fn start_driver(bus: &[String], agv_port: u16, extra: &[&str]) -> Proc {
    let mut args: Vec<String> = [
        "--host",
        &HOST.to_string(),
        "--agv",
        &format!("127.0.0.1:{agv_port}"),
        "--site",
        SITE,
    ]
    .map(String::from)
    .to_vec();
    args.extend(bus.iter().cloned());
    args.extend(extra.iter().map(|s| s.to_string()));
    Proc::start("agv-driver", &args)
}

fn status_of(snapshot: &Snapshot) -> String {
    snapshot
        .agvs
        .get(&HOST)
        .map(|s| s.status.clone())
        .unwrap_or_default()
}

fn numbers(value: &Value) -> Vec<f64> {
    value
        .as_array()
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default()
}

fn angle_gap(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::TAU);
    d.min(std::f64::consts::TAU - d)
}

fn sapflow_log() -> String {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../data/sapflow/hyytiala-2016-07-25_31.log")
        .display()
        .to_string()
}

#[test]
fn the_agv_follows_the_trajectory_through_the_driver() {
    let site = ["--site", SITE];
    // The trajectory binds ports the system picks (no race with the other tests' servers).
    let (_trajectory, ports) = start_trajectory(&trajectory_args(
        0,
        0,
        None,
        &[&site[..], &["--speed", "20"]].concat(),
    ));
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = bus_args(pull, publish);
    let mut emulator = start_emulator(&bus, &["--pose-to-bus", "--speed", "20"]);
    let _driver = start_driver(&bus, emulator.port, &[]);
    let mut granier = vec!["replay".to_owned()];
    granier.extend(bus.iter().cloned());
    granier.extend(
        [
            "--host",
            "3",
            "--log",
            &sapflow_log(),
            "--speed",
            "3000",
            "--loop",
            "--first-now",
        ]
        .map(String::from),
    );
    let _granier = Proc::start("granier", &granier);
    let mut with_site = bus.clone();
    with_site.extend(site.map(String::from));
    let _normaliser = Proc::start(
        "normaliser",
        &[&with_site[..], &["--period".into(), "0.2".into()]].concat(),
    );
    let _is_up = Proc::start("is-up", &with_site);

    let sub = test_bus(pull, publish).subscriber().expect("subscriber");
    let running = wait_state(&sub, Duration::from_secs(30), |s| {
        s.agvs
            .get(&HOST)
            .is_some_and(|a| a.status == "Running" && a.is_up && a.errors == "-")
    });
    assert!(
        running.is_some(),
        "the driven AGV never reported Running and up"
    );

    // The controller executes the orders the driver publishes (vc, tc), and they come from the
    // trajectory's targets: the turrets close on tt.
    let start = emulator.control.state();
    let start_pose = numbers(&start["pose"]);
    let mut consistent = 0;
    let mut closing = false;
    let mut first_gap: Option<f64> = None;
    let deadline = Instant::now() + Duration::from_secs(40);
    let mut moved = 0.0;
    let mut last = String::new();
    while Instant::now() < deadline && !(consistent >= 5 && closing && moved > 0.3) {
        let Ok(Some(snapshot)) = sub.recv(Duration::from_millis(200)) else {
            continue;
        };
        let Some(agv) = snapshot.agvs.get(&HOST) else {
            continue;
        };
        let state = emulator.control.state();
        let ordered = numbers(&state["ordered_orientation"]);
        if state["last_order"]
            .as_str()
            .is_some_and(|c| c.starts_with("setSpeedAndPosition"))
            && (0..3).all(|i| angle_gap(ordered[i], agv.tc[i]) < 0.15)
        {
            consistent += 1;
        }
        if agv.vt.iter().any(|v| *v > 1.0) {
            let gap: f64 = (0..3).map(|i| angle_gap(agv.tm[i], agv.tt[i])).sum();
            let first = *first_gap.get_or_insert(gap);
            closing |= gap < first - 0.05 || gap < 0.05;
        }
        last = format!(
            "emulator {state}; vt {:?} tt {:?} tm {:?} vc {:?} tc {:?}",
            agv.vt, agv.tt, agv.tm, agv.vc, agv.tc
        );
        let pose = numbers(&state["pose"]);
        moved = (pose[0] - start_pose[0]).hypot(pose[1] - start_pose[1]);
        assert!(
            agv.status == "Running" || agv.status == "Stopped (operator)",
            "unexpected status {:?} ({})",
            agv.status,
            agv.errors
        );
    }
    assert!(
        consistent >= 5,
        "the controller's orders never matched the published tc: {last}"
    );
    assert!(
        closing,
        "the turrets never closed on the trajectory's tt: {last}"
    );
    assert!(moved > 0.3, "the platform moved only {moved:.2} m: {last}");
}

fn wait_status(
    sub: &transhumus_bus::Subscriber,
    timeout: Duration,
    check: impl Fn(&str) -> bool,
) -> Option<String> {
    wait_state(sub, timeout, |s| check(&status_of(s))).map(|s| status_of(&s))
}

#[test]
fn every_controller_error_reaches_status() {
    // The trajectory binds ports the system picks (no race with the other tests' servers).
    let (_trajectory, ports) = start_trajectory(&trajectory_args(
        0,
        0,
        None,
        &["--site", SITE, "--strategy", "random"],
    ));
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = bus_args(pull, publish);
    let mut emulator = start_emulator(&bus, &["--pose-to-bus", "--init-time", "2"]);
    let _driver = start_driver(&bus, emulator.port, &["--reply-timeout", "500ms"]);
    let sub = test_bus(pull, publish).subscriber().expect("subscriber");

    let initialising = wait_status(&sub, Duration::from_secs(15), |s| {
        s == "AGV initialising: wait"
    });
    assert!(
        initialising.is_some(),
        "the initialisation never reached status"
    );
    let healthy = |s: &str| s == "Running" || s == "Stopped (operator)";
    assert!(
        wait_status(&sub, Duration::from_secs(10), healthy).is_some(),
        "status never became healthy after the initialisation"
    );

    for (fault, message, code) in [
        (
            "bad-arguments",
            "AGV refused the orders: wrong number or format of arguments (driver bug, report it)",
            2,
        ),
        ("joystick", "Joystick connected: disconnect it", 3),
        (
            "kill-switch",
            "Kill switch armed: disarm it and push the green button",
            4,
        ),
        (
            "too-high",
            "AGV refused the orders: velocity or angle too high",
            5,
        ),
        ("initialising", "AGV initialising: wait", 6),
        (
            "too-many-turns",
            "Too many turns of the turrets: unwind them before driving on",
            7,
        ),
    ] {
        emulator.control.ok(&format!("fault {fault}"));
        let seen = wait_state(&sub, Duration::from_secs(5), |s| {
            s.agvs.get(&HOST).is_some_and(|a| {
                a.status == message && a.errors.starts_with(&format!("AGV error {code}: "))
            })
        });
        assert!(
            seen.is_some(),
            "fault {fault} never reached status as {message:?}"
        );
        emulator.control.ok(&format!("clear {fault}"));
        assert!(
            wait_status(&sub, Duration::from_secs(5), healthy).is_some(),
            "status did not recover after clearing {fault}"
        );
    }

    // Link faults: garbage, a controller too slow to answer, a dropped connection.
    emulator.control.ok("garble on");
    assert!(
        wait_status(&sub, Duration::from_secs(5), |s| s
            == "AGV controller replies are unreadable")
        .is_some(),
        "garbled replies never reached status"
    );
    emulator.control.ok("garble off");
    assert!(wait_status(&sub, Duration::from_secs(5), healthy).is_some());

    emulator.control.ok("slow 800");
    assert!(
        wait_status(&sub, Duration::from_secs(5), |s| s
            .starts_with("Disconnected from AGV controller (retrying in "))
        .is_some(),
        "a slow controller never showed as disconnected"
    );
    emulator.control.ok("slow 0");
    assert!(
        wait_status(&sub, Duration::from_secs(15), healthy).is_some(),
        "the driver never reconnected after slow replies"
    );

    let before = emulator.control.state()["connections"]
        .as_u64()
        .unwrap_or(0);
    emulator.control.ok("drop 2");
    assert!(
        wait_status(&sub, Duration::from_secs(5), |s| s
            .starts_with("Disconnected from AGV controller (retrying in "))
        .is_some(),
        "a dropped connection never reached status"
    );
    assert!(
        wait_status(&sub, Duration::from_secs(15), healthy).is_some(),
        "the driver never reconnected after the drop"
    );
    let after = emulator.control.state()["connections"]
        .as_u64()
        .unwrap_or(0);
    assert!(after > before, "no new connection after the drop");
}

#[test]
fn killing_the_bus_makes_the_driver_stop_the_agv() {
    // The trajectory binds ports the system picks (no race with the other tests' servers).
    let (trajectory, ports) = start_trajectory(&trajectory_args(
        0,
        0,
        None,
        &["--site", SITE, "--strategy", "random", "--speed", "20"],
    ));
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = bus_args(pull, publish);
    let mut emulator = start_emulator(&bus, &["--pose-to-bus", "--speed", "20"]);
    let _driver = start_driver(
        &bus,
        emulator.port,
        &["--bus-silence-warn", "1s", "--bus-silence-stop", "2s"],
    );
    let sub = test_bus(pull, publish).subscriber().expect("subscriber");
    // Calibration mode: the turrets slew at the mechanical rate, so the tree is under way quickly.
    let pusher = test_bus(pull, publish).pusher().expect("pusher");
    let count = |state: &Value, key: &str| state[key].as_u64().unwrap_or(0);
    // Under way and steady: orders keep coming and no stop() for a whole second.
    let steady = eventually(Duration::from_secs(40), || {
        let _ = pusher.send(HOST, &Patch::new().boost(true));
        let before = emulator.control.state();
        let rolling = numbers(&before["speed"]).iter().any(|s| s.abs() > 1.0);
        if !rolling {
            return None;
        }
        std::thread::sleep(Duration::from_secs(1));
        let after = emulator.control.state();
        (count(&after, "stops") == count(&before, "stops")
            && count(&after, "orders") > count(&before, "orders") + 2)
            .then_some(())
    });
    assert!(steady.is_some(), "the AGV never got steadily under way");
    assert!(
        wait_status(&sub, Duration::from_secs(5), |s| s
            == "Running (calibration)")
        .is_some(),
        "calibration mode never reached status"
    );

    let at_kill = emulator.control.state();
    drop(trajectory);
    let killed = Instant::now();
    let mut last_order_seen = Duration::ZERO;
    let mut orders = count(&at_kill, "orders");
    let stopped = eventually(Duration::from_secs(6), || {
        let state = emulator.control.state();
        let elapsed = killed.elapsed();
        if count(&state, "orders") > orders {
            orders = count(&state, "orders");
            last_order_seen = elapsed;
        }
        (count(&state, "stops") > count(&at_kill, "stops")).then_some(elapsed)
    })
    .expect("the driver never stopped the AGV after the bus died");
    // The driver kept ordering through the warning time (so the emulator's own 1 s watchdog is not
    // what stopped it), then sent stop() once --bus-silence-stop had passed.
    assert!(
        last_order_seen >= Duration::from_millis(1_500),
        "orders stopped {last_order_seen:?} after the kill, before --bus-silence-stop"
    );
    assert!(
        (Duration::from_millis(1_800)..=Duration::from_millis(2_800)).contains(&stopped),
        "stop() {stopped:?} after the bus died (--bus-silence-stop 2s)"
    );
    let settled = emulator.control.state();
    assert_eq!(settled["last_order"], "stop", "{settled}");
    let halted = eventually(Duration::from_secs(5), || {
        let state = emulator.control.state();
        numbers(&state["speed"])
            .iter()
            .all(|s| s.abs() < 1e-9)
            .then_some(())
    });
    assert!(halted.is_some(), "the wheels never stopped");
}
