//! The real `sim` binary against a test that plays the trajectory (a real libzmq PULL + PUB hub).
//!
//! Run alone with `cargo build -p transhumus-sim && cargo test -p transhumus-tests --test sim`.

use std::collections::BTreeMap;
use std::f64::consts::FRAC_PI_2;
use std::time::{Duration, Instant};

use transhumus_bus::Hub;
use transhumus_proto::kinematics::turret_targets;
use transhumus_proto::site::Site;
use transhumus_proto::wire::decode_push;
use transhumus_proto::{AgvState, HostId, Snapshot};
use transhumus_tests::{bus_args, eventually, test_bus, Proc};

/// Simulated seconds per wall second.
const SPEED: f64 = 100.0;
/// Commanded linear speed, fraction of the trunk limit.
const V: f64 = 0.5;
/// The trajectory's period.
const PERIOD: Duration = Duration::from_millis(100);

/// The test's side of the mesh: what it publishes and what the sim pushed back.
struct Trajectory {
    hub: Hub,
    /// The published states (targets and flags) by host.
    published: BTreeMap<HostId, AgvState>,
    /// Whether to keep publishing every period.
    publishing: bool,
    last_publish: Option<Instant>,
    /// Every AGV's state as rebuilt from the sim's patches, with the arrival time of the last one.
    reported: BTreeMap<HostId, (Instant, AgvState)>,
}

impl Trajectory {
    /// Publishes when a period has passed, then takes every pushed patch.
    fn pump(&mut self) {
        if self.publishing && self.last_publish.is_none_or(|t| t.elapsed() >= PERIOD) {
            let snapshot = Snapshot {
                trajectory: "test".into(),
                agvs: self.published.clone(),
                room: Default::default(),
            };
            self.hub.publish(&snapshot.encode()).expect("publish");
            self.last_publish = Some(Instant::now());
        }
        while let Some(frame) = self.hub.try_recv().expect("receive on pull") {
            let (host, patch) = decode_push(&frame).expect("sim pushes [host, {patch}]");
            let (at, state) = self
                .reported
                .entry(host)
                .or_insert_with(|| (Instant::now(), AgvState::new(host)));
            state.apply(&patch).expect("sim pushes valid patches");
            *at = Instant::now();
        }
    }

    /// Pumps until `check` holds on the reported states, at most `timeout`.
    fn until<T>(
        &mut self,
        timeout: Duration,
        mut check: impl FnMut(&BTreeMap<HostId, (Instant, AgvState)>) -> Option<T>,
    ) -> Option<T> {
        eventually(timeout, || {
            self.pump();
            check(&self.reported)
        })
    }

    fn state(&self, host: HostId) -> &AgvState {
        &self.reported[&host].1
    }
}

/// A published state ordering a translation at `V` along `theta` (platform frame), eq. D-1.
fn translation(site: &Site, host: HostId, theta: f64) -> AgvState {
    let config = site.agv(host).expect("site host");
    let targets = turret_targets(V, theta, 0.0, &config.turrets, &config.limits, [0.0; 3]);
    let mut state = AgvState::new(host);
    state.vt = targets.speed;
    state.tt = targets.orientation;
    state
}

fn moving(state: &AgvState) -> bool {
    state.vm.iter().all(|v| v.abs() > 1.0)
}

fn still(state: &AgvState) -> bool {
    state.vm == [0.0; 3]
}

/// Seconds between two of the sim's own `last_seen_agv` stamps (its wall clock).
fn stamped_seconds(from: &AgvState, to: &AgvState) -> f64 {
    (to.last_seen_agv.0 - from.last_seen_agv.0).as_seconds_f64()
}

#[test]
fn sim_drives_stops_and_times_out_like_the_agvs() {
    let site = Site::load("venice-2015").expect("built-in site");
    // The test's hub binds ports the system picks; the simulator dials the ones it got.
    let hub = test_bus(0, 0).hub("127.0.0.1").expect("bind the test hub");
    let (pull, publish) = hub.ports();
    assert!(pull != 0 && publish != 0, "the hub's bound ports");
    let mut trajectory = Trajectory {
        hub,
        // Host 2 (heading 0) goes north (θ = π/2, its turrets must slew); host 4 (heading 0) goes east.
        published: BTreeMap::from([
            (2, translation(&site, 2, FRAC_PI_2)),
            (4, translation(&site, 4, 0.0)),
        ]),
        publishing: true,
        last_publish: None,
        reported: BTreeMap::new(),
    };
    let mut args = bus_args(pull, publish);
    args.extend(["--speed", "100", "--hosts", "2,4", "--seed", "7"].map(String::from));
    let mut sim = Proc::start("sim", &args);

    // Both AGVs report, starting from their site poses.
    let first = trajectory
        .until(Duration::from_secs(10), |r| {
            (r.len() == 2).then(|| r.values().map(|(_, s)| (s.x, s.y)).collect::<Vec<_>>())
        })
        .expect("patches from both simulated AGVs");
    assert!(
        (first[0].0 - 5.0).abs() < 1.0 && (first[0].1 - 5.0).abs() < 1.0,
        "{first:?}"
    );
    assert!(
        (first[1].0 + 16.0).abs() < 1.0 && (first[1].1 - 5.0).abs() < 1.0,
        "{first:?}"
    );
    assert_eq!(
        trajectory.reported.keys().copied().collect::<Vec<_>>(),
        vec![2, 4]
    );

    // Once the turrets are aligned and the wheels up to speed, both translate as commanded, SPEED× fast.
    trajectory
        .until(Duration::from_secs(10), |r| {
            let s2 = &r.get(&2)?.1;
            let aligned = s2.tm.iter().all(|t| (t - FRAC_PI_2).abs() < 1e-3);
            (aligned && moving(s2) && moving(&r.get(&4)?.1)).then_some(())
        })
        .expect("host 2 aligned its turrets and both drive");
    let before = [trajectory.state(2).clone(), trajectory.state(4).clone()];
    trajectory.until(Duration::from_millis(1500), |_| None::<()>);
    let after = [trajectory.state(2).clone(), trajectory.state(4).clone()];
    let expected = SPEED * V * site.agv(2).expect("2").limits.trunk / 1000.0;
    for (host, (b, a), along) in [
        (2, (&before[0], &after[0]), (0.0, 1.0)),
        (4, (&before[1], &after[1]), (1.0, 0.0)),
    ] {
        let seconds = stamped_seconds(b, a);
        assert!(
            seconds > 1.0,
            "host {host}: patches kept coming ({seconds} s)"
        );
        let (dx, dy) = (a.x - b.x, a.y - b.y);
        let forward = dx * along.0 + dy * along.1;
        let sideways = (dx * along.1 - dy * along.0).abs();
        let speed = forward / seconds;
        assert!(
            (0.7 * expected..1.3 * expected).contains(&speed),
            "host {host}: {speed} m/s, expected about {expected} m/s (moved {dx}, {dy} in {seconds} s)"
        );
        assert!(
            sideways < 0.05 * forward,
            "host {host}: drifted {sideways} m sideways"
        );
        assert!(
            (a.a - b.a).abs() < 1e-6,
            "host {host}: turned while translating"
        );
        assert_eq!(a.status, "Running (simulated)");
        assert_eq!(a.errors, "-");
    }

    // The operator stops host 2: its wheels come to rest, host 4 keeps going.
    trajectory.published.get_mut(&2).expect("2").stop = true;
    trajectory
        .until(Duration::from_secs(5), |r| {
            let s2 = &r.get(&2)?.1;
            (still(s2) && s2.status == "Stopped (operator)").then_some(())
        })
        .expect("stop=true brings host 2's wheels to 0");
    assert!(moving(trajectory.state(4)));
    trajectory.published.get_mut(&2).expect("2").stop = false;
    trajectory
        .until(Duration::from_secs(5), |r| {
            moving(&r.get(&2)?.1).then_some(())
        })
        .expect("host 2 drives again once the stop is released");

    // The trajectory goes silent: the AGVs keep their last targets for the 1 s wall-clock watchdog...
    trajectory.publishing = false;
    let silent_since = trajectory.last_publish.expect("published before");
    trajectory.until(Duration::from_millis(600), |_| None::<()>);
    // A patch read before the watchdog could trip must still show the wheels driving (skipped when this
    // machine was too loaded to look in time).
    if silent_since.elapsed() < Duration::from_millis(950) {
        for host in [2, 4] {
            let state = trajectory.state(host);
            assert!(
                moving(state),
                "host {host} stopped before the watchdog tripped: {:?}",
                state.vm
            );
        }
    } else {
        eprintln!("skipped the watchdog-delay check: the test looked too late");
    }
    // ...then every AGV stops by itself.
    trajectory
        .until(Duration::from_secs(5), |r| {
            r.values()
                .all(|(_, s)| still(s) && s.status == "Waiting for orders")
                .then_some(())
        })
        .expect("without snapshots for > 1 s the sim stops the wheels");

    sim.signal("TERM");
    assert_eq!(
        sim.wait_exit(Duration::from_secs(5)),
        Some(0),
        "clean exit on SIGTERM"
    );
}
