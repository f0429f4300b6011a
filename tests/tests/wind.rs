//! `wind` on the real bus, against a `trajectory` of the offroad site: the gusty wind, the weather
//! station through a pseudo-terminal (emulator with garbage lines, started late, killed and
//! restarted), a replayed record at high speed, a malformed record, and a trajectory that restarts
//! and gets the latest reading again.

use std::path::Path;
use std::time::{Duration, Instant};

use transhumus_proto::room::Wind;
use transhumus_tests::{
    bus_args, restart_trajectory, start_trajectory, test_bus, trajectory_args, wait_state, Proc,
};

fn trajectory_flags() -> Vec<String> {
    trajectory_args(0, 0, None, &["--site", "abattoirs-2014"])
}

/// A trajectory of the abattoirs room on ports the system picks, and its (PULL, PUB) ports.
fn trajectory() -> (Proc, (u16, u16)) {
    let (proc, ports) = start_trajectory(&trajectory_flags());
    (proc, (ports.pull, ports.publish))
}

fn wind_args(pull: u16, publish: u16, source: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = source.iter().map(|s| s.to_string()).collect();
    args.extend(bus_args(pull, publish));
    args
}

/// Every distinct published wind over `window` (consecutive duplicates folded).
fn winds_during(sub: &transhumus_bus::Subscriber, window: Duration) -> Vec<Wind> {
    let end = Instant::now() + window;
    let mut seen: Vec<Wind> = Vec::new();
    while Instant::now() < end {
        if let Ok(Some(snapshot)) = sub.recv(Duration::from_millis(50)) {
            if let Some(wind) = snapshot.room.wind {
                if seen.last() != Some(&wind) {
                    seen.push(wind);
                }
            }
        }
    }
    seen
}

fn in_range(wind: &Wind) -> bool {
    (0.0..=75.0).contains(&wind.speed_m_s)
        && (0.0..=360.0).contains(&wind.direction_deg)
        && wind.acceleration_m_s2.is_finite()
}

#[test]
fn gusty_wind_reaches_the_room_and_changes() {
    let (_trajectory, (pull, publish)) = trajectory();
    let sub = test_bus(pull, publish).subscriber().expect("subscriber");
    let _wind = Proc::start("wind", &wind_args(pull, publish, &["gusty", "--seed", "3"]));
    let first = wait_state(&sub, Duration::from_secs(15), |s| s.room.wind.is_some())
        .and_then(|s| s.room.wind)
        .expect("room.wind never published");
    assert!(in_range(&first), "{first:?}");
    let winds = winds_during(&sub, Duration::from_millis(3500));
    let fresh: Vec<&Wind> = winds.iter().filter(|w| w.at != first.at).collect();
    assert!(fresh.len() >= 2, "one reading per second: {winds:?}");
    assert!(
        fresh.iter().any(|w| w.speed_m_s != first.speed_m_s),
        "the gusty wind does not change: {winds:?}"
    );
    assert!(
        fresh.iter().any(|w| w.acceleration_m_s2 != 0.0),
        "acceleration stays 0: {winds:?}"
    );
    assert!(winds.iter().all(in_range), "{winds:?}");
}

fn wait_for_link(link: &Path) {
    let end = Instant::now() + Duration::from_secs(10);
    while std::fs::symlink_metadata(link).is_err() {
        assert!(
            Instant::now() < end,
            "the emulator never made {}",
            link.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn emulator(link: &Path, seed: &str) -> Proc {
    let link = link.display().to_string();
    Proc::start(
        "weather-station-emulator",
        &[
            "--link",
            &link,
            "--rate",
            "10",
            "--seed",
            seed,
            "--garbage-every",
            "3",
        ]
        .map(String::from),
    )
}

#[test]
fn the_station_through_a_tty_survives_garbage_and_a_restart_of_the_emulator() {
    let dir = tempfile::tempdir().expect("tempdir");
    let link = dir.path().join("ttyWind");
    let log = dir.path().join("wind.log");
    let (_trajectory, (pull, publish)) = trajectory();
    let sub = test_bus(pull, publish).subscriber().expect("subscriber");
    // The device does not exist yet when the service starts.
    let device = link.display().to_string();
    let mut wind = Proc::start_logged(
        "wind",
        &wind_args(pull, publish, &["serial", "--device", &device]),
        &log,
    );
    std::thread::sleep(Duration::from_millis(700));
    let station = emulator(&link, "5");
    wait_for_link(&link);
    wait_state(&sub, Duration::from_secs(15), |s| s.room.wind.is_some())
        .expect("no reading from the station reached the room");
    // 10 lines a second, a malformed one after every third: readings keep coming.
    let winds = winds_during(&sub, Duration::from_secs(3));
    assert!(
        winds.len() >= 8,
        "only {} distinct readings in 3 s",
        winds.len()
    );
    assert!(winds.iter().all(in_range), "{winds:?}");
    assert!(
        winds.iter().all(|w| w.speed_m_s < 20.0),
        "a garbage line (99 m/s) was pushed: {winds:?}"
    );
    let mut ats: Vec<_> = winds.iter().map(|w| w.at).collect();
    ats.dedup();
    assert!(ats.len() >= 8, "timestamps: {ats:?}");

    // Unplug: the emulator dies; the latest reading is repeated with its own `at` (not refreshed).
    drop(station);
    std::thread::sleep(Duration::from_millis(300));
    let quiet = winds_during(&sub, Duration::from_millis(1500));
    let last = *quiet.last().expect("the room keeps its wind");
    assert_eq!(
        quiet.len(),
        1,
        "readings while the station is gone: {quiet:?}"
    );
    assert_eq!(wind.wait_exit(Duration::ZERO), None, "wind serial died");

    // Replug: a new emulator, a new pty behind the same link.
    let _station = emulator(&link, "6");
    let after = wait_state(&sub, Duration::from_secs(15), |s| {
        s.room.wind.is_some_and(|w| w.at > last.at)
    });
    assert!(after.is_some(), "no reading after the emulator came back");
    let winds = winds_during(&sub, Duration::from_secs(2));
    assert!(winds.len() >= 5, "readings after the replug: {winds:?}");

    wind.signal("TERM");
    assert_eq!(
        wind.wait_exit(Duration::from_secs(5)),
        Some(0),
        "SIGTERM is a clean stop"
    );
    let text = std::fs::read_to_string(&log).expect("wind log");
    for expected in [
        "cannot open the weather station",
        "weather station connected",
        "line skipped",
        "refused, not pushed",
        "weather station lost",
    ] {
        assert!(text.contains(expected), "log lacks {expected:?}:\n{text}");
    }
    assert!(
        text.matches("weather station connected").count() >= 2,
        "reconnected:\n{text}"
    );
    // A malformed line every third one for seconds, yet one warning per kind per minute (issue 13).
    let skipped_lines = text
        .lines()
        .filter(|l| l.contains("WARN") && l.contains("line skipped"))
        .count();
    assert_eq!(skipped_lines, 1, "skipped lines are rate-limited:\n{text}");
}

#[test]
fn a_replay_at_high_speed_is_followed_and_a_bad_record_exits_65() {
    let dir = tempfile::tempdir().expect("tempdir");
    // Speeds all different; one 2 s gap so accelerations are not all over 1 s.
    let record: Vec<(f64, f64, f64)> = (0..12)
        .map(|i| {
            let at = if i < 6 { i as f64 } else { i as f64 + 1.0 };
            (at, 1.0 + (i * i) as f64 / 8.0, (i * 29 % 360) as f64)
        })
        .collect();
    let mut text = String::from("# test record\n");
    for (at, speed, direction) in &record {
        text.push_str(&format!("{at};{speed};{direction}\n"));
    }
    let file = dir.path().join("wind.txt");
    std::fs::write(&file, text).expect("write record");

    let (_trajectory, (pull, publish)) = trajectory();
    let sub = test_bus(pull, publish).subscriber().expect("subscriber");
    // Let the subscription settle so the first readings are seen.
    wait_state(&sub, Duration::from_secs(10), |_| true).expect("trajectory publishes");
    let path = file.display().to_string();
    let mut wind = Proc::start(
        "wind",
        &wind_args(pull, publish, &["replay", "--file", &path, "--speed", "4"]),
    );
    let started = Instant::now();
    let mut seen: Vec<Wind> = Vec::new();
    while wind.wait_exit(Duration::ZERO).is_none() && started.elapsed() < Duration::from_secs(20) {
        seen.extend(winds_during(&sub, Duration::from_millis(100)));
        seen.dedup();
    }
    seen.extend(winds_during(&sub, Duration::from_millis(500)));
    seen.dedup();
    assert_eq!(
        wind.wait_exit(Duration::from_secs(5)),
        Some(0),
        "the replay ends cleanly"
    );
    let elapsed = started.elapsed();
    assert!(
        elapsed >= Duration::from_millis(2500),
        "12 s of record at 4x cannot take {elapsed:?}"
    );
    let mut previous_index = None;
    for wind in &seen {
        let index = record
            .iter()
            .position(|r| r.1 == wind.speed_m_s)
            .unwrap_or_else(|| panic!("published {wind:?} is not in the record"));
        assert_eq!(wind.direction_deg, record[index].2);
        let expected = match index {
            0 => 0.0,
            i => (record[i].1 - record[i - 1].1) / (record[i].0 - record[i - 1].0),
        };
        assert!(
            (wind.acceleration_m_s2 - expected).abs() < 1e-9,
            "reading {index}: acceleration {} instead of {expected} (record time)",
            wind.acceleration_m_s2
        );
        assert!(
            previous_index.is_none_or(|p| index > p),
            "out of order: {seen:?}"
        );
        previous_index = Some(index);
    }
    assert!(
        seen.len() >= 8,
        "only {} of 12 readings seen: {seen:?}",
        seen.len()
    );
    assert_eq!(previous_index, Some(11), "the last reading is published");

    // A malformed record: exit 65 naming the line, before any bus traffic.
    let bad = dir.path().join("bad.txt");
    std::fs::write(&bad, "0;1;10\n1;2;20\n2;fast;30\n").expect("write");
    let log = dir.path().join("bad.log");
    let bad = bad.display().to_string();
    let mut wind = Proc::start_logged(
        "wind",
        &wind_args(pull, publish, &["replay", "--file", &bad]),
        &log,
    );
    assert_eq!(wind.wait_exit(Duration::from_secs(10)), Some(65));
    let text = std::fs::read_to_string(&log).expect("log");
    assert!(
        text.contains("line 3") && text.contains("bad.txt") && text.contains("fast"),
        "the message names the file, the line and the field: {text}"
    );
    let missing = dir.path().join("missing.txt").display().to_string();
    let mut wind = Proc::start(
        "wind",
        &wind_args(pull, publish, &["replay", "--file", &missing]),
    );
    assert_eq!(wind.wait_exit(Duration::from_secs(10)), Some(65));
}

#[test]
fn a_restarted_trajectory_gets_the_latest_reading_again() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("slow.txt");
    // The second reading is due in 10 minutes: only the repetition brings the first one again.
    std::fs::write(&file, "0;3.25;123\n600;4;100\n").expect("write");
    // The wind starts before the trajectory: on the ports of a run stopped before it (the ports the
    // system gave it), on which the trajectory is then started, and later restarted.
    let (mut earlier, ports) = start_trajectory(&trajectory_flags());
    earlier.signal("KILL");
    earlier.wait_exit(Duration::from_secs(2)).expect("killed");
    let (pull, publish) = (ports.pull, ports.publish);
    let path = file.display().to_string();
    let _wind = Proc::start(
        "wind",
        &wind_args(pull, publish, &["replay", "--file", &path]),
    );
    let first = restart_trajectory(&trajectory_flags(), ports);
    let sub = test_bus(pull, publish).subscriber().expect("subscriber");
    let wind = wait_state(&sub, Duration::from_secs(15), |s| s.room.wind.is_some())
        .and_then(|s| s.room.wind)
        .expect("the first trajectory never got the wind");
    assert_eq!(wind.speed_m_s, 3.25);
    drop(first);
    std::thread::sleep(Duration::from_millis(300));
    let _second = restart_trajectory(&trajectory_flags(), ports);
    let again = wait_state(&sub, Duration::from_secs(15), |s| s.room.wind.is_some())
        .and_then(|s| s.room.wind)
        .expect("the restarted trajectory never got the wind");
    assert_eq!(again, wind, "the same reading, with its own `at`");
}
