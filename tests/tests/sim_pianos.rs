//! The real `sim` on an offroad site (abattoirs-2014) behind the real `trajectory`: the test plays the
//! planner. It pushes `wheels` and a fresh `orders_at` for piano 21 and checks the published poses
//! against eq. B-1 (r = 0.1 m, l = 1.5 m), the planner-gone watchdog, the operator stop, a wall
//! contact (one shock, never out of the room) and the simulated visitors.
//!
//! Run alone with
//! `cargo build -p transhumus-sim -p transhumus-trajectory && cargo test -p transhumus-tests --test sim_pianos`.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use transhumus_bus::{Pusher, Subscriber};
use transhumus_proto::footprint::inside_clearance;
use transhumus_proto::footprint::Footprint;
use transhumus_proto::footprint::Ring;
use transhumus_proto::geometry::pt;
use transhumus_proto::geometry::Pose;
use transhumus_proto::site::OffroadSite;
use transhumus_proto::{AgvState, HostId, Patch, Snapshot, Timestamp};
use transhumus_tests::{bus_args, start_trajectory, test_bus, trajectory_args, Proc};

/// Simulated seconds per wall second.
const SPEED: f64 = 5.0;
/// The piano the test drives.
const DRIVEN: HostId = 21;
/// How often the test's "planner" refreshes `orders_at`.
const ORDERS_EVERY: Duration = Duration::from_millis(100);

/// The test's planner: pushes orders for [`DRIVEN`] while `orders` is set, and reads the state.
struct Planner {
    pusher: Pusher,
    sub: Subscriber,
    orders: Option<[f64; 2]>,
    last_push: Option<Instant>,
    latest: Option<Snapshot>,
}

impl Planner {
    /// Pushes fresh orders when due, then waits a little for a published state.
    fn pump(&mut self) {
        if let Some(wheels) = self.orders {
            if self.last_push.is_none_or(|t| t.elapsed() >= ORDERS_EVERY) {
                let patch = Patch::new()
                    .wheels(wheels)
                    .orders_at(Timestamp::now_local());
                self.pusher.send(DRIVEN, &patch).expect("push orders");
                self.last_push = Some(Instant::now());
            }
        }
        if let Ok(Some(snapshot)) = self.sub.recv(Duration::from_millis(20)) {
            self.latest = Some(snapshot);
        }
    }

    /// Pumps until `check` holds on a published state, at most `timeout`.
    fn until(
        &mut self,
        timeout: Duration,
        what: &str,
        mut check: impl FnMut(&Snapshot) -> bool,
    ) -> Snapshot {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            self.pump();
            if let Some(s) = self.latest.take() {
                if check(&s) {
                    return s;
                }
            }
        }
        panic!("timed out after {timeout:?} waiting for {what}");
    }

    /// Pumps for `duration`, passing every published state to `each`; the last one.
    fn during(&mut self, duration: Duration, mut each: impl FnMut(&Snapshot)) -> Snapshot {
        let end = Instant::now() + duration;
        let mut last = None;
        while Instant::now() < end {
            self.pump();
            if let Some(s) = self.latest.take() {
                each(&s);
                last = Some(s);
            }
        }
        last.expect("published states")
    }

    fn stop(&mut self, stop: bool) {
        self.pusher
            .send(DRIVEN, &Patch::new().stop(stop))
            .expect("push stop");
    }
}

fn piano(s: &Snapshot, host: HostId) -> &AgvState {
    s.agvs.get(&host).expect("the piano is published")
}

fn pose(state: &AgvState) -> Pose {
    Pose::new(state.x, state.y, state.a)
}

/// The sim's report time, seconds (its own clock, `last_seen_agv`).
fn seen_s(state: &AgvState) -> f64 {
    state.last_seen_agv.0.and_utc().timestamp_micros() as f64 / 1e6
}

fn status(state: &AgvState) -> &str {
    state.status.as_str()
}

#[test]
fn simulated_pianos_obey_eq_b1_walls_watchdog_and_stop() {
    let site = OffroadSite::abattoirs_2014();
    let footprint = Footprint::grand_piano();
    let room = Ring::from(&site.room);
    let stairs: Vec<Ring> = site.forbidden_rings();
    let (r, l) = (site.drive.wheel_radius_m, site.drive.axle_length_m);
    assert_eq!((r, l), (0.1, 1.5));
    let starts: BTreeMap<HostId, Pose> = site
        .pianos
        .iter()
        .map(|p| (p.host, p.start_pose()))
        .collect();

    let (_trajectory, ports) =
        start_trajectory(&trajectory_args(0, 0, None, &["--site", "abattoirs-2014"]));
    let (pull, publish) = (ports.pull, ports.publish);
    let mut args = bus_args(pull, publish);
    args.extend(["--site", "abattoirs-2014", "--speed", "5"].map(String::from));
    let mut sim = Proc::start("sim", &args);
    let bus = test_bus(pull, publish);
    let mut planner = Planner {
        pusher: bus.pusher().expect("pusher"),
        sub: bus.subscriber().expect("subscriber"),
        orders: None,
        last_push: None,
        latest: None,
    };

    // Every piano reports its start pose, without orders; visitors are published.
    let first = planner.until(Duration::from_secs(30), "the pianos' start poses", |s| {
        starts.keys().all(|h| {
            s.agvs
                .get(h)
                .is_some_and(|p| p.last_seen_agv != Timestamp::EPOCH && status(p) == "No orders")
        }) && s.room.visitors.is_some()
    });
    for (host, start) in &starts {
        let p = piano(&first, *host);
        assert_eq!(pose(p), *start, "piano {host}");
        assert_eq!(p.shocks, Some(0));
    }
    let still_others = |s: &Snapshot| {
        for host in [22, 23] {
            let p = piano(s, host);
            assert_eq!(pose(p), starts[&host], "piano {host} moved without orders");
            assert_eq!(status(p), "No orders");
            assert_eq!(p.shocks, Some(0));
        }
    };

    // Visitors: pushed at least 5 times a second, moving, in the room and out of the staircase.
    let mut stamps: Vec<Timestamp> = Vec::new();
    let mut seen: BTreeMap<u32, Vec<(f64, f64)>> = BTreeMap::new();
    planner.during(Duration::from_secs(3), |s| {
        let visitors = s.room.visitors.as_ref().expect("visitors");
        if stamps.last() != Some(&visitors.at) {
            stamps.push(visitors.at);
        }
        assert_eq!(visitors.points.len(), 4, "--visitors defaults to 4");
        for v in &visitors.points {
            let p = pt(v.x, v.y);
            assert!(room.contains(p), "visitor {} outside the room: {v:?}", v.id);
            assert!(
                !stairs.iter().any(|a| a.contains(p)),
                "visitor on the stairs"
            );
            seen.entry(v.id).or_default().push((v.x, v.y));
        }
    });
    let span = (stamps[stamps.len() - 1].0 - stamps[0].0).num_milliseconds() as f64 / 1e3;
    let mean_gap = span / (stamps.len() - 1) as f64;
    assert!(
        mean_gap <= 0.2,
        "visitors every {mean_gap:.3} s on average ({} stamps)",
        stamps.len()
    );
    for (id, track) in &seen {
        let (a, b) = (track[0], track[track.len() - 1]);
        assert!(
            (a.0 - b.0).hypot(a.1 - b.1) > 0.05,
            "visitor {id} did not move: {track:?}"
        );
    }

    // Equal wheels, 1 rad/s: v = r(1 + 1)/2 = 0.1 m/s straight along the heading (0: east).
    planner.orders = Some([1.0, 1.0]);
    let a = planner.until(Duration::from_secs(10), "piano 21 running", |s| {
        status(piano(s, DRIVEN)) == "Running" && piano(s, DRIVEN).x > starts[&DRIVEN].x
    });
    let b = planner.during(Duration::from_secs(2), still_others);
    let (pa, pb) = (piano(&a, DRIVEN), piano(&b, DRIVEN));
    let dt = (seen_s(pb) - seen_s(pa)) * SPEED;
    let v = (pb.x - pa.x) / dt;
    assert!((v - 0.1).abs() < 0.005, "straight at {v} m/s, not 0.1");
    assert!((pb.y - pa.y).abs() < 1e-9 && pb.a.abs() < 1e-9, "{pb:?}");

    // ω_l = 1, ω_r = 2: v = 0.15 m/s, ω = r(2 − 1)/l = 1/15 rad/s, on a circle of radius 2.25 m.
    planner.orders = Some([1.0, 2.0]);
    let a = planner.until(Duration::from_secs(5), "piano 21 turning", |s| {
        piano(s, DRIVEN).a > 0.01
    });
    let b = planner.during(Duration::from_secs(2), still_others);
    let (pa, pb) = (piano(&a, DRIVEN), piano(&b, DRIVEN));
    let dt = (seen_s(pb) - seen_s(pa)) * SPEED;
    let turned = pb.a - pa.a;
    let omega = turned / dt;
    assert!(
        (omega - 1.0 / 15.0).abs() < 0.004,
        "turning at {omega} rad/s"
    );
    let chord = (pb.x - pa.x).hypot(pb.y - pa.y);
    let expected = 2.0 * 2.25 * (turned / 2.0).sin();
    assert!(
        (chord - expected).abs() < 1e-6,
        "chord {chord} vs {expected}"
    );

    // The planner goes away: orders_at stops changing, the piano stops within about 1.5 s.
    planner.orders = None;
    let gone = Instant::now();
    let stopped = planner.until(Duration::from_secs(5), "the watchdog", |s| {
        status(piano(s, DRIVEN)) == "No orders"
    });
    assert!(
        gone.elapsed() < Duration::from_millis(1600),
        "stopped after {:?}",
        gone.elapsed()
    );
    let later = planner.during(Duration::from_secs(1), still_others);
    assert_eq!(pose(piano(&later, DRIVEN)), pose(piano(&stopped, DRIVEN)));

    // Fresh orders again, then the operator's stop: it stops although orders keep coming.
    planner.orders = Some([1.0, 2.0]);
    planner.until(Duration::from_secs(5), "running again", |s| {
        status(piano(s, DRIVEN)) == "Running"
    });
    planner.stop(true);
    let stopped = planner.until(Duration::from_secs(5), "the operator stop", |s| {
        status(piano(s, DRIVEN)) == "Stopped"
    });
    let later = planner.during(Duration::from_secs(1), still_others);
    assert_eq!(status(piano(&later, DRIVEN)), "Stopped");
    assert_eq!(pose(piano(&later, DRIVEN)), pose(piano(&stopped, DRIVEN)));
    planner.stop(false);

    // Backwards at 4 rad/s into the south-west walls: it stops at the wall with one shock and its
    // outline never leaves the room.
    planner.orders = Some([-4.0, -4.0]);
    let mut last: Option<Pose> = None;
    let mut still_since = Instant::now();
    let end = Instant::now() + Duration::from_secs(30);
    let against = loop {
        assert!(Instant::now() < end, "the piano never reached a wall");
        planner.pump();
        let Some(s) = planner.latest.take() else {
            continue;
        };
        let p = piano(&s, DRIVEN);
        let now = pose(p);
        let clearance = inside_clearance(&room, &footprint.outline(&now).ring);
        assert!(clearance > 0.0, "the outline left the room at {now:?}");
        if last != Some(now) {
            last = Some(now);
            still_since = Instant::now();
        } else if status(p) == "Running" && still_since.elapsed() > Duration::from_millis(700) {
            assert!(clearance < 0.05, "stopped {clearance} m from the wall");
            break s;
        }
    };
    assert_eq!(piano(&against, DRIVEN).shocks, Some(1), "one shock");
    let later = planner.during(Duration::from_secs(1), still_others);
    let p = piano(&later, DRIVEN);
    assert_eq!(
        pose(p),
        pose(piano(&against, DRIVEN)),
        "pressed, not moving"
    );
    assert_eq!(p.shocks, Some(1), "pressing on is not a new shock");
    assert!(!p.anomaly);

    planner.orders = None;
    sim.signal("TERM");
    assert_eq!(sim.wait_exit(Duration::from_secs(5)), Some(0));
}
