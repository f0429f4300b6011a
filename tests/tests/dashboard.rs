//! The operator dashboard in a real headless Chromium, against the simulated mesh as real processes:
//! trajectory, sim, Granier replays, normaliser, is-up and ws-bridge on loopback; and an *offroad*
//! site (abattoirs-2014) whose pianos, room and planner view the test pushes as sim and offroad would.
//!
//! Needs Debian's `chromium` and `chromium-driver` (`apt-get install -y chromium chromium-driver`); the
//! test fails, saying so, when they are missing. Screenshots go to `target/dashboard-screenshots/`.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use transhumus_proto::site::Site;
use transhumus_tests::browser::{open_browser, raw_command, save_screenshot, tool, wait_js};
use transhumus_tests::{
    bus_args, restart_trajectory, start_trajectory, test_bus, trajectory_args, wait_state, Proc,
};

const SPEED: &str = "20";
const TOKEN: &str = "test-operator-token";

fn with(mut args: Vec<String>, extra: &[&str]) -> Vec<String> {
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

/// A bridge for venice-2015 on a port the system picks; the process and its port.
fn bridge(pull: u16, publish: u16) -> (Proc, u16) {
    bridge_on("venice-2015", pull, publish)
}

/// A bridge for `site` on a port the system picks; the process and its port.
fn bridge_on(site: &str, pull: u16, publish: u16) -> (Proc, u16) {
    let mut proc = bridge_at(site, pull, publish, 0);
    let port = proc.listening_port();
    (proc, port)
}

/// A bridge for `site` on `port` (0: the system picks).
fn bridge_at(site: &str, pull: u16, publish: u16, port: u16) -> Proc {
    Proc::start(
        "ws-bridge",
        &with(
            bus_args(pull, publish),
            &[
                "--site",
                site,
                "--listen",
                &format!("127.0.0.1:{port}"),
                "--token",
                TOKEN,
                "--stale",
                "2",
            ],
        ),
    )
}

#[test]
fn the_dashboard_shows_and_steers_the_simulated_mesh_in_chromium() {
    let chromium = tool("CHROMIUM", "/usr/bin/chromium");
    let chromedriver = tool("CHROMEDRIVER", "/usr/bin/chromedriver");
    let site = Site::load("venice-2015").expect("site");
    let trajectory_flags = trajectory_args(0, 0, None, &["--speed", SPEED]);
    let (mut trajectory, ports) = start_trajectory(&trajectory_flags);
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = bus_args(pull, publish);
    let sim = Proc::start(
        "sim",
        &with(bus.clone(), &["--speed", SPEED, "--seed", "3"]),
    );
    let log = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../data/sapflow/hyytiala-2016-07-25_31.log")
        .display()
        .to_string();
    let _granier: Vec<Proc> = [("2", "8h"), ("3", "56h"), ("4", "104h")]
        .into_iter()
        .map(|(host, offset)| {
            let mut args = vec!["replay".to_owned()];
            args.extend(bus.iter().cloned());
            args.extend(
                [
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
                ]
                .map(String::from),
            );
            Proc::start("granier", &args)
        })
        .collect();
    let _normaliser = Proc::start("normaliser", &with(bus.clone(), &["--period", "0.2"]));
    let _is_up = Proc::start("is-up", &bus);
    let (mut ws_bridge, web_port) = bridge(pull, publish);
    let sub = test_bus(pull, publish).subscriber().expect("subscriber");

    let browser = open_browser(&chromium, &chromedriver);
    let session = &browser.session;
    session
        .goto(&format!("http://127.0.0.1:{web_port}/"))
        .expect("open the dashboard");

    // 1. Every AGV is drawn at the pose published on the bus.
    wait_js(
        session,
        "const m = window.dashboard && window.dashboard.model; \
         return m && m.connection === 'connected' && Object.keys(m.agvs).length === 3 \
           && Object.values(m.agvs).every(a => a.is_up);",
        Duration::from_secs(30),
        "the page shows three connected, up AGVs",
    );
    let snapshot =
        wait_state(&sub, Duration::from_secs(5), |s| s.agvs.len() == 3).expect("bus state");
    let drawn = session
        .execute(
            "return [...document.querySelectorAll('g.agv')].map(g => { \
               const r = g.querySelector('.outline').getBoundingClientRect(); \
               const x = +g.dataset.x, y = +g.dataset.y; \
               const [sx, sy] = window.dashboard.toScreen(x, y); \
               return {host: +g.dataset.host, x, y, cx: r.left + r.width / 2, cy: r.top + r.height / 2, sx, sy}; });",
            vec![],
        )
        .expect("read the drawn AGVs");
    let drawn = drawn.as_array().expect("array");
    assert_eq!(drawn.len(), site.agvs.len(), "AGVs drawn: {drawn:?}");
    for d in drawn {
        let host = d["host"].as_u64().expect("host") as u32;
        let bus_state = &snapshot.agvs[&host];
        let (x, y) = (d["x"].as_f64().expect("x"), d["y"].as_f64().expect("y"));
        let off = (x - bus_state.x).hypot(y - bus_state.y);
        assert!(
            off < 0.5,
            "AGV {host} drawn at ({x}, {y}), bus says ({}, {})",
            bus_state.x,
            bus_state.y
        );
        // The octagon is drawn where the map puts that pose on screen (within a few pixels).
        let px = (d["cx"].as_f64().unwrap_or(0.0) - d["sx"].as_f64().unwrap_or(1e9))
            .hypot(d["cy"].as_f64().unwrap_or(0.0) - d["sy"].as_f64().unwrap_or(1e9));
        assert!(
            px < 6.0,
            "AGV {host} outline is {px:.1} px from its pose on screen: {d}"
        );
    }

    // 2. Without the token the controls are disabled, and a command is refused with nothing on the bus.
    let stop3 = session
        .find("#agv-3 button[data-field='stop']")
        .expect("stop button");
    assert!(
        !session.enabled(&stop3).expect("enabled"),
        "stop enabled without a token"
    );
    let reply = raw_command(
        session,
        json!({"type": "command", "host": 2, "set": {"boost": true}}),
    );
    assert_eq!(reply["type"], "error", "{reply}");
    assert!(
        reply["message"]
            .as_str()
            .unwrap_or_default()
            .contains("token"),
        "{reply}"
    );
    let reply = raw_command(
        session,
        json!({"type": "command", "host": 2, "token": "guess", "set": {"boost": true}}),
    );
    assert_eq!(reply["message"], "wrong operator token", "{reply}");
    let reply = raw_command(
        session,
        json!({"type": "command", "host": 2, "token": TOKEN, "set": {"x": 100.0}}),
    );
    assert!(
        reply["message"]
            .as_str()
            .unwrap_or_default()
            .contains("not an operator field"),
        "{reply}"
    );
    let boosted = wait_state(&sub, Duration::from_millis(1500), |s| {
        s.agvs[&2].boost || s.agvs[&2].x > 90.0
    });
    assert!(boosted.is_none(), "a refused command reached the bus");

    // 3. The token is entered once; tapping stop sets `stop` on the bus.
    session
        .click(&session.find("#token-button").expect("token button"))
        .expect("open token dialog");
    let input = session.find("#token-input").expect("token input");
    session.send_keys(&input, TOKEN).expect("type the token");
    session
        .click(&session.find("#token-save").expect("save"))
        .expect("save token");
    wait_js(
        session,
        "return !document.querySelector(\"#agv-3 button[data-field='stop']\").disabled;",
        Duration::from_secs(5),
        "the stop button is enabled with the token",
    );
    assert_eq!(
        session
            .execute(
                "return localStorage.getItem('transhumus.operatorToken');",
                vec![]
            )
            .expect("ls"),
        json!(TOKEN)
    );
    session.click(&stop3).expect("tap stop");
    wait_state(&sub, Duration::from_secs(5), |s| s.agvs[&3].stop)
        .expect("stop never reached the bus");
    wait_js(
        session,
        "return document.querySelector(\"#agv-3 button[data-field='stop']\").getAttribute('aria-pressed') === 'true';",
        Duration::from_secs(5),
        "the stop button shows the stop",
    );
    // Labels from the site message: the goal state's words and the stop button's "on" text.
    wait_js(
        session,
        "const dd = document.querySelector(\"#agv-3 dd[data-field='goal']\"); \
         const b = document.querySelector(\"#agv-3 button[data-field='stop']\"); \
         return !!dd && /^(no goal yet|seeking |operator destination|random)/.test(dd.textContent) \
           && b.textContent === 'Stopped — Resume';",
        Duration::from_secs(5),
        "the panel shows the goal-state label and the stop button's text sent by the bridge",
    );

    // 4. A tap on the map (with a confirmation) sets the selected AGV's destination.
    session
        .click(&session.find("#agv-2 .select").expect("select 2"))
        .expect("select AGV 2");
    let agv2 = site.agv(2).expect("AGV 2");
    let target = [agv2.start[0] + 2.0, agv2.start[1] + 1.0];
    assert!(site
        .zone_of(agv2)
        .polygon
        .contains(transhumus_proto::geometry::pt(target[0], target[1])));
    let screen = session
        .execute(
            "return window.dashboard.toScreen(arguments[0], arguments[1]);",
            vec![json!(target[0]), json!(target[1])],
        )
        .expect("to screen");
    let (sx, sy) = (
        screen[0].as_f64().expect("sx"),
        screen[1].as_f64().expect("sy"),
    );
    session.tap_at(sx, sy, "mouse").expect("tap the map");
    wait_js(
        session,
        "return document.querySelector('#confirm').open;",
        Duration::from_secs(3),
        "the confirmation opens",
    );
    save_screenshot(session, "dashboard-confirm.png");
    session
        .click(&session.find("#confirm-ok").expect("confirm"))
        .expect("confirm");
    let moved = wait_state(&sub, Duration::from_secs(5), |s| {
        let d = s.agvs[&2].destination;
        (d[0] - target[0]).hypot(d[1] - target[1]) < 0.3
    });
    assert!(
        moved.is_some(),
        "the destination tapped never reached the bus"
    );
    // A tap outside every zone: the bridge's verdict (the site's rule), no confirmation.
    let far = session
        .execute(
            "return window.dashboard.toScreen(arguments[0], arguments[1]);",
            vec![json!(-5.0), json!(5.0)],
        )
        .expect("to screen");
    assert!(!site.zones.iter().any(|z| z
        .polygon
        .contains(transhumus_proto::geometry::pt(-5.0, 5.0))));
    session
        .tap_at(
            far[0].as_f64().expect("sx"),
            far[1].as_f64().expect("sy"),
            "mouse",
        )
        .expect("tap outside");
    wait_js(
        session,
        "const t = document.querySelector('#toast'); return !t.hidden && t.textContent.includes('outside every zone') && !document.querySelector('#confirm').open;",
        Duration::from_secs(3),
        "the bridge's refusal is shown for a tap outside every zone",
    );

    // Let traces and the sap-flow charts fill a little, then keep a picture of the page.
    std::thread::sleep(Duration::from_secs(4));
    let shot = save_screenshot(session, "dashboard.png");
    assert!(std::fs::metadata(&shot).map(|m| m.len()).unwrap_or(0) > 10_000);

    // 5. The fail-safe stop: a trajectory restarted without its state gets the held stop back. A field
    // only the old trajectory knows tells its states from the new one's.
    let pusher = test_bus(pull, publish).pusher().expect("pusher");
    pusher
        .send(
            2,
            &transhumus_proto::Patch::new().with_field("old_trajectory", true),
        )
        .expect("mark");
    wait_state(&sub, Duration::from_secs(5), |s| {
        s.agvs[&2].extra.contains_key("old_trajectory")
    })
    .expect("marker on the bus");
    trajectory.signal("KILL");
    let _ = trajectory.wait_exit(Duration::from_secs(5));
    let restarted = Instant::now();
    let _trajectory2 = restart_trajectory(&trajectory_flags, ports);
    let fresh = |s: &transhumus_proto::Snapshot| {
        s.agvs
            .get(&2)
            .is_some_and(|a| !a.extra.contains_key("old_trajectory"))
    };
    wait_state(&sub, Duration::from_secs(10), fresh).expect("the restarted trajectory publishes");
    let held = wait_state(&sub, Duration::from_secs(5), |s| {
        fresh(s)
            && s.agvs.get(&3).is_some_and(|a| a.stop)
            && s.agvs.get(&4).is_some_and(|a| !a.stop)
    });
    assert!(
        held.is_some(),
        "the held stop was not pushed again to the restarted trajectory"
    );
    eprintln!(
        "held stop back on the bus {:?} after the trajectory restart",
        restarted.elapsed()
    );

    // 6. After the bridge restarts, the page reconnects by itself and the stop is still held.
    drop(ws_bridge);
    wait_js(
        session,
        "return window.dashboard.model.connection !== 'connected';",
        Duration::from_secs(5),
        "the page notices the bridge is gone",
    );
    assert!(
        session
            .execute(
                "return document.querySelector('#stop-all').disabled;",
                vec![]
            )
            .expect("stop-all")
            == json!(true),
        "controls stay enabled while disconnected"
    );
    // The same address again, so the open page reconnects by itself.
    ws_bridge = bridge_at("venice-2015", pull, publish, web_port);
    wait_js(
        session,
        "return window.dashboard.model.connection === 'connected';",
        Duration::from_secs(30),
        "the page reconnects to the restarted bridge",
    );
    wait_js(
        session,
        "return window.dashboard.model.held.includes(3);",
        Duration::from_secs(30),
        "the page reconnects and the restarted bridge holds the stop found on the bus",
    );

    // 7. Killing the simulator (the AGVs) raises an alert that stays until acknowledged.
    drop(sim);
    let alert = wait_js(
        session,
        "const a = document.querySelector('#alerts .alert[data-kind=\"not_up\"]'); return a && a.textContent;",
        Duration::from_secs(15),
        "an alert appears when the AGVs stop reporting",
    );
    assert!(
        alert.as_str().unwrap_or_default().contains("not seen"),
        "{alert}"
    );
    save_screenshot(session, "dashboard-alert.png");
    // The same page on a tablet held upright.
    session.set_window_size(800, 1280).expect("portrait window");
    std::thread::sleep(Duration::from_millis(500));
    save_screenshot(session, "dashboard-portrait.png");
    drop(ws_bridge);
}

/// Obstacle points every 5 cm along the walls of a room with corners `(x0, y0)`, `(x1, y1)`.
fn room_points(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<[f64; 2]> {
    let mut points = Vec::new();
    let steps = |len: f64| (len / 0.05).round() as usize;
    for i in 0..=steps(x1 - x0) {
        let x = x0 + i as f64 * 0.05;
        points.extend([[x, y0], [x, y1]]);
    }
    for j in 0..=steps(y1 - y0) {
        let y = y0 + j as f64 * 0.05;
        points.extend([[x0, y], [x1, y]]);
    }
    points
}

#[test]
fn a_coverage_plan_from_lemon_service_is_drawn_on_the_map() {
    let chromium = tool("CHROMIUM", "/usr/bin/chromium");
    let chromedriver = tool("CHROMEDRIVER", "/usr/bin/chromedriver");
    let (_trajectory, ports) =
        start_trajectory(&trajectory_args(0, 0, None, &["--strategy", "destination"]));
    let (pull, publish) = (ports.pull, ports.publish);
    let bus = bus_args(pull, publish);
    let plans = tempfile::tempdir().expect("plan dir");
    let _lemon = Proc::start(
        "lemon-service",
        &with(
            bus.clone(),
            &[
                "--hosts",
                "4",
                "--out-dir",
                &plans.path().display().to_string(),
            ],
        ),
    );
    let (_ws_bridge, web_port) = bridge(pull, publish);
    let bus_client = test_bus(pull, publish);
    let pusher = bus_client.pusher().expect("pusher");
    let sub = bus_client.subscriber().expect("subscriber");
    // Plan the pavilion room of tree 4 (-20..-12 × 2..8.3 m).
    let request = json!({"id": 11, "points": room_points(-20.0, 2.0, -12.0, 8.3), "start": [-16.0, 5.0, 0.0]});
    let answered = transhumus_tests::wait_state(&sub, Duration::from_secs(60), |s| {
        let _ = pusher.send(
            4,
            &transhumus_proto::Patch::new().with_json("plan_request", request.clone()),
        );
        s.agvs[&4]
            .extra
            .get("plan")
            .is_some_and(|p| p["id"] == 11 && p["status"] == "done")
    })
    .expect("lemon-service never answered");
    let samples = answered.agvs[&4].extra["plan"]["path"]
        .as_array()
        .map_or(0, Vec::len);
    assert!(samples > 10, "plan has {samples} samples");

    let browser = open_browser(&chromium, &chromedriver);
    let session = &browser.session;
    session
        .goto(&format!("http://127.0.0.1:{web_port}/"))
        .expect("open the dashboard");
    let drawn = wait_js(
        session,
        r#"const p = document.querySelector('.plan-path[data-host="4"]');
           return p && p.points.numberOfItems > 10 ? p.points.numberOfItems : 0;"#,
        Duration::from_secs(20),
        "the plan is drawn",
    );
    assert_eq!(
        drawn.as_u64(),
        Some(samples as u64),
        "every bus sample of the plan is drawn"
    );
    // Every drawn point lies in the pavilion room.
    let outside = session
        .execute(
            r#"const p = document.querySelector('.plan-path[data-host="4"]');
               let n = 0;
               for (let i = 0; i < p.points.numberOfItems; i++) {
                 const q = p.points.getItem(i);
                 if (q.x < -20 || q.x > -12 || q.y < 2 || q.y > 8.3) n++;
               }
               return n;"#,
            vec![],
        )
        .expect("count");
    assert_eq!(outside, json!(0));
    save_screenshot(session, "dashboard-plan.png");
    let _ = session.quit();
}

/// The grand-piano outline of `transhumus-offroad` (piano frame), as `offroad` publishes it.
fn piano_outline() -> Vec<[f64; 2]> {
    let origin = transhumus_proto::geometry::Pose::new(0.0, 0.0, 0.0);
    transhumus_proto::footprint::Footprint::grand_piano()
        .placed(&origin)
        .iter()
        .map(|p| [p.x, p.y])
        .collect()
}

/// Poses pushed for the three pianos of abattoirs-2014: (host, x, y, a).
const PIANO_POSES: [(u32, f64, f64, f64); 3] = [
    (21, 6.0, 4.5, 0.3),
    (22, 15.0, 8.0, 1.6),
    (23, 21.0, 5.0, 3.0),
];

/// A small heat map of the L-shaped room (30 × 16 m, cells of 2 m, null in the cut-out corner): walls
/// repulsive, an attractive bump at `(ax, ay)`.
fn field_grid(ax: f64, ay: f64) -> Value {
    let (x0, y0, step, nx, ny) = (0.0, 0.0, 2.0, 15usize, 8usize);
    let mut values = Vec::with_capacity(nx * ny);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for j in 0..ny {
        for i in 0..nx {
            let (x, y) = (x0 + (i as f64 + 0.5) * step, y0 + (j as f64 + 0.5) * step);
            if x < 8.0 && y > 12.0 {
                values.push(Value::Null);
                continue;
            }
            let wall = x.min(30.0 - x).min(y).min(16.0 - y);
            let c = -4.0 / (wall + 1.0) + 10.0 / ((x - ax).hypot(y - ay) + 1.0);
            lo = lo.min(c);
            hi = hi.max(c);
            values.push(json!(c));
        }
    }
    json!({"x0": x0, "y0": y0, "step": step, "nx": nx, "ny": ny, "values": values, "min": lo, "max": hi})
}

/// Pushes, every 200 ms until `stop`, what sim, offroad and a tracker would: the pianos' poses and
/// orders, a room wind (while `wind` holds), visitors and the planner's view.
fn feed_offroad(
    pull: u16,
    publish: u16,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    wind: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> std::thread::JoinHandle<()> {
    use std::sync::atomic::Ordering;
    use transhumus_proto::wire::Timestamp;
    std::thread::spawn(move || {
        let pusher = test_bus(pull, publish).pusher().expect("pusher");
        let fields = json!({"21": field_grid(20.0, 6.0), "22": field_grid(4.0, 4.0), "23": field_grid(14.0, 14.0)});
        let outline = piano_outline();
        let mut tick = 0u64;
        while !stop.load(Ordering::Relaxed) {
            let now = Timestamp::now_local().to_string();
            for (host, x, y, a) in PIANO_POSES {
                let (restraint, anomaly, up) = match host {
                    21 => ("none", false, true),
                    22 => ("blocked", true, true),
                    _ => ("speed_bound", false, false),
                };
                let patch = transhumus_proto::Patch::new()
                    .with_json("x", json!(x))
                    .with_json("y", json!(y))
                    .with_json("a", json!(a))
                    .with_json("last_seen_agv", json!(now))
                    .with_json("is_up", json!(up))
                    .with_json("status", json!("Running"))
                    .with_json("anomaly", json!(anomaly))
                    .with_json("shocks", json!(host - 20))
                    .with_json("wheels", json!([1.25, 1.75]))
                    .with_json("drive", json!([0.15, 0.33]))
                    .with_json("orders_at", json!(now))
                    .with_json("restraint", json!(restraint));
                let _ = pusher.send(host, &patch);
            }
            let mut room = transhumus_proto::Patch::new()
                .with_json(
                    "visitors",
                    json!({"at": now, "points": [
                        {"id": 7, "x": 10.0, "y": 3.0}, {"id": 8, "x": 18.5, "y": 11.0}, {"id": 9, "x": 3.0, "y": 9.0}]}),
                )
                .with_json(
                    "offroad",
                    json!({"at": now, "outline": outline, "wind_run_m": 12.5,
                           "designated_visitor": 8, "potentials": {}, "fields": fields}),
                );
            if wind.load(Ordering::Relaxed) {
                room = room.with_json(
                    "wind",
                    json!({"speed_m_s": 3.4, "direction_deg": 271.0,
                           "acceleration_m_s2": 0.1 * (tick % 3) as f64, "at": now}),
                );
            }
            let _ = pusher.send_room(&room);
            tick += 1;
            std::thread::sleep(Duration::from_millis(200));
        }
    })
}

#[test]
fn an_offroad_site_shows_pianos_visitors_field_and_wind_in_chromium() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let chromium = tool("CHROMIUM", "/usr/bin/chromium");
    let chromedriver = tool("CHROMEDRIVER", "/usr/bin/chromedriver");
    let (_trajectory, ports) =
        start_trajectory(&trajectory_args(0, 0, None, &["--site", "abattoirs-2014"]));
    let (pull, publish) = (ports.pull, ports.publish);
    let (_ws_bridge, web_port) = bridge_on("abattoirs-2014", pull, publish);
    let sub = test_bus(pull, publish).subscriber().expect("subscriber");
    let (stop, wind) = (
        Arc::new(AtomicBool::new(false)),
        Arc::new(AtomicBool::new(true)),
    );
    let feeder = feed_offroad(pull, publish, stop.clone(), wind.clone());
    wait_state(&sub, Duration::from_secs(15), |s| {
        s.agvs.get(&21).is_some_and(|a| a.is_up) && s.room.wind.is_some()
    })
    .expect("the trajectory publishes the pushed pianos and room");

    let browser = open_browser(&chromium, &chromedriver);
    let session = &browser.session;
    session
        .goto(&format!("http://127.0.0.1:{web_port}/"))
        .expect("open the dashboard");

    // 1. The three pianos, by name, at the pushed poses, with the outline of room.offroad and their state.
    wait_js(
        session,
        "const m = window.dashboard && window.dashboard.model; \
         return m && m.connection === 'connected' && m.agvs['21'] && m.agvs['21'].is_up \
           && document.querySelectorAll('g.piano').length === 3;",
        Duration::from_secs(20),
        "the page shows the pianos",
    );
    let pianos = wait_js(
        session,
        "const ps = [...document.querySelectorAll('g.piano')].map(g => ({host: +g.dataset.host, \
           name: g.querySelector('.piano-label').textContent, x: +g.dataset.x, y: +g.dataset.y, a: +g.dataset.a, \
           state: g.dataset.state, vertices: g.querySelector('.piano-outline').points.numberOfItems})); \
         return ps.every(p => p.vertices === 14) && ps.find(p => p.host === 22).state === 'restrained' ? ps : null;",
        Duration::from_secs(10),
        "pianos drawn with their published outline and state",
    );
    let pianos = pianos.as_array().expect("array");
    let names = [
        (21, "pleyel", "ok"),
        (22, "erard", "restrained"),
        (23, "gaveau", "down"),
    ];
    for (host, name, state) in names {
        let p = pianos
            .iter()
            .find(|p| p["host"] == json!(host))
            .unwrap_or_else(|| panic!("piano {host} not drawn: {pianos:?}"));
        assert_eq!(p["name"], json!(name), "{p}");
        assert_eq!(p["state"], json!(state), "{p}");
        let (_, x, y, a) = PIANO_POSES.iter().find(|t| t.0 == host).expect("pose");
        let off = (p["x"].as_f64().unwrap_or(1e9) - x).hypot(p["y"].as_f64().unwrap_or(1e9) - y);
        assert!(off < 1e-6, "piano {host} drawn at {p}, pushed ({x}, {y})");
        assert!((p["a"].as_f64().unwrap_or(1e9) - a).abs() < 1e-6, "{p}");
    }
    // The room walls and the staircase.
    let room = session
        .execute(
            "return [document.querySelector('.room-walls').points.numberOfItems, \
                     document.querySelector('.forbidden').dataset.name];",
            vec![],
        )
        .expect("room");
    assert_eq!(room, json!([6, "staircase"]));

    // 2. The visitors with their ids.
    let visitors = wait_js(
        session,
        "const v = [...document.querySelectorAll('g.visitor')].map(g => g.textContent.trim()); \
         return v.length === 3 ? v : null;",
        Duration::from_secs(5),
        "three visitors drawn",
    );
    assert_eq!(visitors, json!(["7", "8", "9"]));

    // 3. The heat map: non-background pixels; another piano's field paints differently.
    let pixels = "const c = document.getElementById('heatmap'); \
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; \
        let n = 0, h = 0; for (let i = 3; i < d.length; i += 4) if (d[i]) { n++; h = (h * 31 + d[i - 3] + 7 * d[i - 1]) % 1000003; } \
        return n > 1000 ? [n, h, document.getElementById('field-min').textContent] : null;";
    let first = wait_js(
        session,
        pixels,
        Duration::from_secs(10),
        "the heat map is painted",
    );
    assert!(
        first[2].as_str().unwrap_or_default().starts_with("min -"),
        "legend min: {first}"
    );
    session
        .execute(
            "const s = document.getElementById('field-host'); s.value = '22'; \
             s.dispatchEvent(new Event('change')); return s.options.length;",
            vec![],
        )
        .expect("select piano 22");
    let second = wait_js(
        session,
        &format!(
            "const r = (() => {{ {pixels} }})(); return r && r[1] !== {} ? r : null;",
            first[1]
        ),
        Duration::from_secs(5),
        "the selected piano's field is painted",
    );
    assert!(second[0].as_u64().unwrap_or(0) > 1000, "{second}");

    // 4. The wind with the pushed speed; alerts for the piano not up and the piano with an anomaly.
    let speed = wait_js(
        session,
        "const w = document.getElementById('wind'); \
         return w && w.dataset.state === 'fresh' ? document.getElementById('wind-speed').textContent : null;",
        Duration::from_secs(5),
        "the wind is shown",
    );
    assert_eq!(speed, json!("3.4 m/s"));
    for (kind, host) in [("not_up", 23), ("anomaly", 22)] {
        wait_js(
            session,
            &format!("return !!document.querySelector('#alerts .alert[data-kind=\"{kind}\"][data-host=\"{host}\"]');"),
            Duration::from_secs(5),
            &format!("a {kind} alert for piano {host}"),
        );
    }
    // The panel line of a piano.
    let panel = session
        .execute(
            "const p = document.getElementById('agv-21'); \
             return [...p.querySelectorAll('dd')].map(d => d.dataset.field + '=' + d.textContent).join('|');",
            vec![],
        )
        .expect("panel");
    let panel = panel.as_str().unwrap_or_default();
    for needle in [
        "wheels L / R=1.25 / 1.75 rad/s",
        "drive v / ω=0.15 m/s / 0.33 rad/s",
        "restraint=none",
        "shocks=1",
        "is up=yes",
    ] {
        assert!(panel.contains(needle), "`{needle}` not in {panel}");
    }

    // 5. A destination for a piano is refused with a message, nothing reaches the bus.
    let reply = raw_command(
        session,
        json!({"type": "command", "host": 21, "token": TOKEN, "set": {"destination": [6.0, 5.0]}}),
    );
    assert_eq!(reply["type"], "error", "{reply}");
    assert!(
        reply["message"]
            .as_str()
            .unwrap_or_default()
            .contains("makes no sense for piano 21"),
        "{reply}"
    );
    let moved = wait_state(&sub, Duration::from_millis(800), |s| {
        s.agvs[&21].destination != [0.0, 0.0]
    });
    assert!(moved.is_none(), "a refused destination reached the bus");

    // 6. Stop for one piano from its panel: `stop` on the bus, its wheel orders zeroed, drawn red.
    session
        .click(&session.find("#token-button").expect("token button"))
        .expect("open token dialog");
    let input = session.find("#token-input").expect("token input");
    session.send_keys(&input, TOKEN).expect("type the token");
    session
        .click(&session.find("#token-save").expect("save"))
        .expect("save token");
    let stop21 = session
        .find("#agv-21 button[data-field='stop']")
        .expect("stop button of piano 21");
    wait_js(
        session,
        "return !document.querySelector(\"#agv-21 button[data-field='stop']\").disabled;",
        Duration::from_secs(5),
        "the piano's stop button is enabled with the token",
    );
    session.click(&stop21).expect("tap stop");
    let stopped = wait_state(&sub, Duration::from_secs(5), |s| {
        s.agvs[&21].stop && s.agvs[&21].wheels == Some([0.0, 0.0])
    })
    .expect("the piano's stop never reached the bus");
    assert!(!stopped.agvs[&22].stop && !stopped.agvs[&23].stop);
    wait_js(
        session,
        "return document.querySelector('g.piano[data-host=\"21\"]').dataset.state === 'stop' \
           && window.dashboard.model.held.includes(21);",
        Duration::from_secs(5),
        "the stopped piano is drawn red and its stop held",
    );
    save_screenshot(session, "dashboard-offroad.png");

    // 7. The wind stops updating: stale on the page's clock after 5 s, with an alert.
    wind.store(false, Ordering::Relaxed);
    wait_js(
        session,
        "return document.getElementById('wind').dataset.state === 'stale' \
           && !!document.querySelector('#alerts .alert[data-kind=\"wind_stale\"]');",
        Duration::from_secs(10),
        "the wind goes stale with an alert",
    );
    let shot = save_screenshot(session, "dashboard-offroad-stale-wind.png");
    assert!(std::fs::metadata(&shot).map(|m| m.len()).unwrap_or(0) > 10_000);
    stop.store(true, Ordering::Relaxed);
    let _ = feeder.join();
    let _ = session.quit();
}
