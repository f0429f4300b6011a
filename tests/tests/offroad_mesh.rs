//! The whole *offroad* mesh from the one command a user runs: `transhumus --site abattoirs-2014` starts
//! the trajectory (routing the pianos), the simulator (pianos, visitors, contacts), the synthetic gusty
//! wind, the offroad planner and is-up as separate processes on loopback. The pianos must come up and
//! roll, the wheel orders must obey eq. B-1 and the tail-tip bound, the room must carry the wind, the
//! visitors and the planner's view; an operator stop must freeze one piano while the others go on.

use std::collections::BTreeMap;
use std::process::Command;
use std::time::Duration;

use transhumus_proto::footprint::Footprint;
use transhumus_proto::site::OffroadSite;
use transhumus_tests::{bin, launched_bus, launched_key_args, start_launcher, wait_state};

#[test]
fn the_launched_offroad_room_moves_its_pianos_and_obeys_a_stop() {
    let site = OffroadSite::abattoirs_2014();
    let hosts: Vec<u32> = site.pianos.iter().map(|p| p.host).collect();
    let dir = tempfile::tempdir().expect("tempdir");
    let (mut launcher, ports) = start_launcher(dir.path(), &["--site", "abattoirs-2014"]);
    let (pull, publish) = (ports.pull, ports.publish);
    let sub = launched_bus(dir.path(), pull, publish, "viewer")
        .subscriber()
        .expect("subscriber");

    let ready = wait_state(&sub, Duration::from_secs(30), |s| {
        hosts
            .iter()
            .all(|h| s.agvs.get(h).is_some_and(|p| p.is_up && p.wheels.is_some()))
            && s.room.wind.is_some()
            && s.room.visitors.is_some()
            && s.room.extra.contains_key("offroad")
    })
    .expect("every piano up with wheel orders, and the room's wind, visitors and planner view");
    let start: BTreeMap<u32, (f64, f64)> = hosts
        .iter()
        .map(|h| (*h, (ready.agvs[h].x, ready.agvs[h].y)))
        .collect();
    let view = &ready.room.extra["offroad"];
    for h in &hosts {
        assert!(
            view["fields"][h.to_string()]["values"].is_array(),
            "no heat map for piano {h}: {view}"
        );
    }

    // Orders follow eq. B-1 and the tail-tip bound, every piano rolls.
    let (r, l) = (site.drive.wheel_radius_m, site.drive.axle_length_m);
    let tail = Footprint::grand_piano().tail_tip_distance();
    let bound = site.limits.tail_tip_speed_m_s;
    let moved = wait_state(&sub, Duration::from_secs(60), |s| {
        for h in &hosts {
            let p = &s.agvs[h];
            if let (Some([wl, wr]), Some([v, w])) = (p.wheels, p.drive) {
                assert!((v - r * (wr + wl) / 2.0).abs() < 1e-6, "eq. B-1 v: {p:?}");
                assert!((w - r * (wr - wl) / l).abs() < 1e-6, "eq. B-1 ω: {p:?}");
                assert!(
                    v.abs() + w.abs() * tail <= bound + 1e-6,
                    "tail tip over {bound} m/s: {p:?}"
                );
            }
        }
        hosts.iter().all(|h| {
            let (x0, y0) = start[h];
            (s.agvs[h].x - x0).hypot(s.agvs[h].y - y0) > 0.3
        })
    });
    assert!(moved.is_some(), "not every piano moved 0.3 m in a minute");

    // An operator stop freezes piano 21 (the trajectory zeroes its wheels, the planner says why).
    let status = Command::new(bin("send"))
        .args([
            "--main",
            "127.0.0.1",
            "--pull-port",
            &pull.to_string(),
            "--pub-port",
            &publish.to_string(),
            "--host",
            "21",
            "stop=true",
        ])
        .args(launched_key_args(dir.path(), "operator"))
        .status()
        .expect("send");
    assert!(status.success());
    let stopped = wait_state(&sub, Duration::from_secs(5), |s| {
        s.agvs[&21].stop && s.agvs[&21].wheels == Some([0.0, 0.0])
    })
    .expect("piano 21 stopped with zero wheels");
    std::thread::sleep(Duration::from_secs(3));
    let later = wait_state(&sub, Duration::from_secs(2), |_| true).expect("state");
    let p0 = &stopped.agvs[&21];
    let p1 = &later.agvs[&21];
    assert!(
        (p1.x - p0.x).hypot(p1.y - p0.y) < 0.05,
        "a stopped piano moved: {p0:?} -> {p1:?}"
    );
    assert_eq!(p1.restraint.as_deref(), Some("operator_stop"), "{p1:?}");

    launcher.signal("INT");
    assert_eq!(launcher.wait_exit(Duration::from_secs(10)), Some(0));
}
