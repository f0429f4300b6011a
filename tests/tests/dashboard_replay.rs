//! The dashboard's replay mode and its shared alerts, on real processes: a simulated Biennale
//! (trajectory + sim) recorded by `record`, with an operator stop in it, then `ws-bridge --replay` at
//! ×10 in a headless Chromium (banner, commands greyed and refused, the timeline moving, an incident
//! mark, seek, the trees drawn where the recorded frame says, and the recorded commands — who
//! stopped a tree, a refused command and why — listed up to the frame shown); and a live bridge whose
//! acknowledgements, shared by every page, survive its restart.
//!
//! Needs Debian's `chromium` and `chromium-driver` for the first test.

use std::net::{Ipv4Addr, SocketAddr};
use std::time::Duration;

use serde_json::{json, Value};
use transhumus_proto::{Patch, Snapshot};
use transhumus_recorder::replay::read_states;
use transhumus_tests::browser::{open_browser, raw_command, save_screenshot, tool, wait_js};
use transhumus_tests::web::{http_get, ws_connect};
use transhumus_tests::{
    bus_args, eventually, start_trajectory, test_bus, trajectory_args, wait_state, Proc,
};

fn api(port: u16, path: &str) -> Option<Value> {
    let addr: SocketAddr = ([127, 0, 0, 1], port).into();
    let (status, body) = http_get(Ipv4Addr::LOCALHOST, addr, path).ok()?;
    (status == 200).then(|| serde_json::from_str(&body).ok())?
}

#[test]
fn a_recorded_biennale_replays_on_the_dashboard_with_its_timeline_and_incidents() {
    let chromium = tool("CHROMIUM", "/usr/bin/chromium");
    let chromedriver = tool("CHROMEDRIVER", "/usr/bin/chromedriver");
    let dir = tempfile::tempdir().expect("tempdir");
    // The trajectory binds ports the system picks (the audit's too) and says which.
    let (trajectory, ports) = start_trajectory(&trajectory_args(
        0,
        0,
        None,
        &["--speed", "10", "--audit-port", "0"],
    ));
    let (pull, publish, audit) = (ports.pull, ports.publish, ports.audit);
    assert_ne!(audit, 0, "the trajectory bound no audit socket");
    let bus = bus_args(pull, publish);
    let mut sim_args = bus.clone();
    sim_args.extend(["--speed", "10", "--seed", "3"].map(String::from));
    let sim = Proc::start("sim", &sim_args);
    let is_up = Proc::start("is-up", &bus);
    let sub = test_bus(pull, publish).subscriber().expect("subscriber");
    wait_state(&sub, Duration::from_secs(20), |s| {
        s.agvs.len() == 3 && s.agvs.values().all(|a| a.is_up)
    })
    .expect("the simulated trees never came up");

    // Record ~14 s of the Biennale, with an operator stop of tree 3 in the middle.
    let out = dir.path().join("biennale.mcap");
    let mut rec_args = bus.clone();
    rec_args.extend(["--audit-port".into(), audit.to_string()]);
    rec_args.extend(["--out".into(), out.display().to_string()]);
    let mut recorder = Proc::start("record", &rec_args);
    std::thread::sleep(Duration::from_secs(7));
    let pusher = test_bus(pull, publish).pusher().expect("pusher");
    pusher
        .send(3, &Patch::new().stop(true))
        .expect("push the stop");
    wait_state(&sub, Duration::from_secs(10), |s| {
        s.agvs.get(&3).is_some_and(|a| a.stop)
    })
    .expect("the stop was not published");
    // And a malformed command (stop must be a boolean): refused, recorded in the audit with why.
    std::thread::sleep(Duration::from_millis(300));
    pusher
        .send_raw(br#"[2,{"stop":"now"}]"#)
        .expect("push the malformed stop");
    std::thread::sleep(Duration::from_secs(7));
    recorder.signal("TERM");
    assert_eq!(recorder.wait_exit(Duration::from_secs(10)), Some(0));
    drop((is_up, sim, trajectory));
    let (frames, cut) = read_states(&out).expect("read the recording");
    assert!(!cut && frames.len() > 50, "{} frames", frames.len());
    let stopped_at = frames
        .iter()
        .find(|f| Snapshot::decode(&f.bytes).is_ok_and(|s| s.agvs[&3].stop))
        .map(|f| f.log_time as f64 / 1e9)
        .expect("a recorded frame with tree 3 stopped");

    // The replay: no bus flags at all, ×10.
    let mut bridge = Proc::start(
        "ws-bridge",
        &[
            "--site",
            "venice-2015",
            "--listen",
            "127.0.0.1:0",
            "--token",
            "a-token-that-cannot-help-in-replay",
            "--replay",
            &out.display().to_string(),
            "--replay-speed",
            "10",
            "--incidents",
            &dir.path().display().to_string(),
        ]
        .map(String::from),
    );
    let web_port = bridge.listening_port();
    let browser = open_browser(&chromium, &chromedriver);
    let session = &browser.session;
    eventually(Duration::from_secs(10), || api(web_port, "/healthz")).expect("bridge up");
    session
        .goto(&format!("http://127.0.0.1:{web_port}/"))
        .expect("open the dashboard");

    // 1. The banner, with the recorded time and the file.
    let banner = wait_js(
        session,
        "const b = document.querySelector('#replay-banner'); \
         return b && !b.hidden && document.querySelector('#replay-time').dataset.position && b.textContent;",
        Duration::from_secs(20),
        "the REPLAY banner shows the recorded time",
    );
    let banner = banner.as_str().unwrap_or_default().to_owned();
    assert!(
        banner.contains("REPLAY") && banner.contains("biennale.mcap") && banner.contains("UTC"),
        "{banner}"
    );

    // 2. Commands greyed out on the page, and refused by the bridge when sent anyway.
    let enabled = session
        .execute(
            "return [...document.querySelectorAll('.controls button, #stop-all, #resume-all')] \
               .filter(b => !b.disabled).length;",
            vec![],
        )
        .expect("buttons");
    assert_eq!(enabled, json!(0), "command buttons enabled in replay");
    let reply = raw_command(
        session,
        json!({"type": "stop_all", "token": "a-token-that-cannot-help-in-replay"}),
    );
    assert_eq!(reply["type"], "error", "{reply}");
    assert!(
        reply["message"]
            .as_str()
            .is_some_and(|m| m.contains("replays a recording")),
        "{reply}"
    );

    // 3. The timeline moves at about ×10 (14 s of recording last 1.4 s: start again from the start).
    let start = frames[0].log_time as f64 / 1e9;
    let reply = raw_command(
        session,
        json!({"type": "replay", "action": "seek", "at": start}),
    );
    assert_eq!(reply["type"], "ack", "{reply}");
    let position = |s: &transhumus_tests::webdriver::Session| {
        s.execute("return window.dashboard.model.playhead.position;", vec![])
            .ok()
            .and_then(|v| v.as_f64())
            .expect("playhead")
    };
    wait_js(
        session,
        &format!(
            "const r = window.dashboard.model.playhead; return r && r.position < {start} + 3;"
        ),
        Duration::from_secs(5),
        "the page follows the seek back to the start",
    );
    let p0 = position(session);
    std::thread::sleep(Duration::from_millis(500));
    let p1 = position(session);
    assert!(
        (2.0..10.0).contains(&(p1 - p0)),
        "the playhead moved {:.2} recorded s in 0.5 s at ×10",
        p1 - p0
    );

    // 4. The operator stop is an incident mark, near when tree 3 was recorded stopped.
    let mark = wait_js(
        session,
        "const m = document.querySelector('.incident-mark[data-kind=\"stop\"]'); return m && +m.dataset.at;",
        Duration::from_secs(5),
        "an incident mark for the stop",
    );
    let mark = mark.as_f64().expect("mark time");
    assert!(
        (mark - stopped_at).abs() < 1.0,
        "mark {mark}, stop {stopped_at}"
    );

    // 5. Seek: clicking the mark jumps to 5 s before it; pause there.
    session
        .execute(
            "document.querySelector('.incident-mark[data-kind=\"stop\"]').click();",
            vec![],
        )
        .expect("click the mark");
    session
        .execute("document.querySelector('#replay-play').click();", vec![])
        .ok();
    let paused = wait_js(
        session,
        "const r = window.dashboard.model.playhead; \
         return r && !r.playing && r.frame_time && [r.position, r.frame_time];",
        Duration::from_secs(10),
        "paused after the seek",
    );
    let at = paused[0].as_f64().expect("position");
    assert!(
        at >= mark - 5.5 && at < mark + 1.0,
        "position {at} after seeking to {} (mark {mark})",
        mark - 5.0
    );
    std::thread::sleep(Duration::from_millis(500));
    save_screenshot(session, "dashboard-replay.png");

    // 6. The trees are drawn where the recorded frame shown says.
    let shown = session
        .execute(
            "const r = window.dashboard.model.playhead; \
             return {frame: r.frame_time, trees: [...document.querySelectorAll('g.agv')].map(g => \
               ({host: +g.dataset.host, x: +g.dataset.x, y: +g.dataset.y}))};",
            vec![],
        )
        .expect("read the drawn trees");
    let frame_time = shown["frame"].as_f64().expect("frame time");
    let frame = frames
        .iter()
        .find(|f| (f.log_time as f64 / 1e9 - frame_time).abs() < 1e-5)
        .expect("the frame shown is a recorded frame");
    let recorded = Snapshot::decode(&frame.bytes).expect("recorded state");
    let trees = shown["trees"].as_array().expect("trees");
    assert_eq!(trees.len(), 3, "{shown}");
    for tree in trees {
        let host = u32::try_from(tree["host"].as_u64().expect("host")).expect("host id");
        let state = &recorded.agvs[&host];
        let (x, y) = (
            tree["x"].as_f64().unwrap_or(f64::NAN),
            tree["y"].as_f64().unwrap_or(f64::NAN),
        );
        assert!(
            (x - state.x).abs() < 1e-9 && (y - state.y).abs() < 1e-9,
            "tree {host} drawn at ({x}, {y}), recorded at ({}, {})",
            state.x,
            state.y
        );
    }
    // Before the stop, tree 3 is not stopped in the frame shown; the recording's end has it stopped.
    assert!(!recorded.agvs[&3].stop || at >= stopped_at);

    // 7. The recorded commands (the audit channel) up to the frame shown: none of the stop yet, as
    // the playhead is before it; after a seek past it, who stopped tree 3, and the refused command
    // with its reason.
    let listed = |s: &transhumus_tests::webdriver::Session| {
        s.execute(
            "return [...document.querySelectorAll('#audit li:not(.empty)')].map(li => \
               ({host: li.dataset.host, sender: li.dataset.sender, verdict: li.dataset.verdict, \
                 fields: li.dataset.fields, at: +li.dataset.at, text: li.textContent}));",
            vec![],
        )
        .expect("read the recorded commands")
    };
    assert_eq!(
        session
            .execute(
                "return !document.querySelector('#audit-wrap').hidden;",
                vec![]
            )
            .expect("audit section"),
        json!(true),
        "the recorded commands are shown in replay"
    );
    let before = listed(session);
    assert!(
        before
            .as_array()
            .is_some_and(|l| l.iter().all(|e| e["at"].as_f64() < Some(at + 1e-3))),
        "commands after the frame shown are listed: {before}"
    );
    assert!(
        !before
            .as_array()
            .is_some_and(|l| l.iter().any(|e| e["host"] == "3" && e["fields"] == "stop")),
        "the stop is listed before it happened: {before}"
    );
    let reply = raw_command(
        session,
        json!({"type": "replay", "action": "seek", "at": mark + 2.0}),
    );
    assert_eq!(reply["type"], "ack", "{reply}");
    let after = wait_js(
        session,
        &format!(
            "const r = window.dashboard.model.playhead; \
             const l = [...document.querySelectorAll('#audit li:not(.empty)')]; \
             return r && r.frame_time > {mark} + 1 && l.some(li => li.dataset.verdict === 'refused') && l.length;"
        ),
        Duration::from_secs(10),
        "the recorded commands after seeking past the stop",
    );
    assert!(after.as_u64().is_some_and(|n| n >= 2), "{after}");
    let commands = listed(session);
    let commands = commands.as_array().expect("list");
    let stop = commands
        .iter()
        .find(|e| e["host"] == "3" && e["fields"] == "stop" && e["verdict"] == "accepted")
        .unwrap_or_else(|| panic!("the operator stop of tree 3 is not listed: {commands:?}"));
    assert_eq!(stop["sender"], "127.0.0.1", "{stop}");
    assert!(
        (stop["at"].as_f64().expect("at") - stopped_at).abs() < 1.0,
        "{stop}, stop published at {stopped_at}"
    );
    let refused = commands
        .iter()
        .find(|e| e["verdict"] == "refused")
        .expect("the refused command");
    assert_eq!(refused["host"], "2", "{refused}");
    assert!(
        refused["text"]
            .as_str()
            .is_some_and(|t| t.contains("refused:") && t.contains("stop")),
        "{refused}"
    );
    // Newest first.
    let times: Vec<f64> = commands.iter().filter_map(|e| e["at"].as_f64()).collect();
    assert!(times.windows(2).all(|w| w[0] >= w[1]), "{times:?}");
    save_screenshot(session, "dashboard-replay-audit.png");

    // 8. The incident files of --incidents are listed (the recording itself is an .mcap there).
    let listing = api(web_port, "/api/incidents").expect("incidents");
    assert!(
        listing["files"]
            .as_array()
            .is_some_and(|f| f.iter().any(|f| f["name"] == "biennale.mcap")),
        "{listing}"
    );
    let shown = wait_js(
        session,
        "return document.querySelector('#incidents li[data-file=\"biennale.mcap\"]') !== null;",
        Duration::from_secs(5),
        "the page lists the incident files",
    );
    assert_eq!(shown, json!(true));
}

fn live_bridge(pull: u16, publish: u16, port: u16, state: &std::path::Path) -> Proc {
    let mut args = bus_args(pull, publish);
    args.extend(
        [
            "--site",
            "venice-2015",
            "--listen",
            &format!("127.0.0.1:{port}"),
            "--token",
            "an-operator-token-for-alerts",
            "--alerts-state",
            &state.display().to_string(),
        ]
        .map(String::from),
    );
    Proc::start("ws-bridge", &args)
}

/// The acknowledged `not_up` alert of tree 2 on the bridge's board: who acknowledged it.
fn acknowledged_by(port: u16) -> Option<String> {
    let board = api(port, "/api/alerts")?;
    board["alerts"]
        .as_array()?
        .iter()
        .find(|a| a["key"] == "2:not_up")?["acknowledged"]["by"]
        .as_str()
        .map(str::to_owned)
}

#[test]
fn acknowledgements_are_shared_by_every_page_and_survive_a_bridge_restart() {
    let dir = tempfile::tempdir().expect("tempdir");
    let state = dir.path().join("alerts.json");
    // A trajectory without the simulator: every tree is not up, an alert on the bridge.
    let (_trajectory, ports) = start_trajectory(&trajectory_args(0, 0, None, &[]));
    let (pull, publish) = (ports.pull, ports.publish);
    // The first bridge on a port the system picks; its restarts on the same one.
    let mut bridge = live_bridge(pull, publish, 0, &state);
    let port = bridge.listening_port();
    let addr: SocketAddr = ([127, 0, 0, 1], port).into();
    let since = eventually(Duration::from_secs(20), || {
        let board = api(port, "/api/alerts")?;
        board["alerts"]
            .as_array()?
            .iter()
            .find(|a| a["key"] == "2:not_up")?["since"]
            .as_f64()
    })
    .expect("no not_up alert on the bridge without a page");

    // Page A acknowledges with its operator's name; page B sees who did, in its next state.
    let mut a = eventually(Duration::from_secs(5), || ws_connect(addr, None).ok()).expect("page A");
    let mut b = eventually(Duration::from_secs(5), || ws_connect(addr, None).ok()).expect("page B");
    let ack = json!({"type": "ack_alert", "id": 1, "key": "2:not_up", "since": since,
                     "operator": "Anna", "token": "an-operator-token-for-alerts"});
    a.send(tungstenite::Message::text(ack.to_string()))
        .expect("send");
    let reply = eventually(Duration::from_secs(5), || {
        let m: Value = serde_json::from_str(a.read().ok()?.to_text().ok()?).ok()?;
        (m["type"] == "ack" || m["type"] == "error").then_some(m)
    })
    .expect("a reply");
    assert_eq!(
        (reply["type"].as_str(), reply["by"].as_str()),
        (Some("ack"), Some("Anna")),
        "{reply}"
    );
    let seen_by_b = eventually(Duration::from_secs(5), || {
        let m: Value = serde_json::from_str(b.read().ok()?.to_text().ok()?).ok()?;
        let entry = m["alerts"]
            .as_array()?
            .iter()
            .find(|e| e["key"] == "2:not_up")?
            .clone();
        entry["acknowledged"]["by"].as_str().map(str::to_owned)
    });
    assert_eq!(seen_by_b.as_deref(), Some("Anna"));
    drop((a, b));

    // Restart: the acknowledgement (and the alert's start) are read back from the file.
    bridge.signal("TERM");
    assert_eq!(bridge.wait_exit(Duration::from_secs(10)), Some(0));
    assert!(state.exists(), "no alert board file");
    let mut bridge = live_bridge(pull, publish, port, &state);
    let by = eventually(Duration::from_secs(20), || acknowledged_by(port));
    assert_eq!(
        by.as_deref(),
        Some("Anna"),
        "the acknowledgement was lost in the restart"
    );
    let board = api(port, "/api/alerts").expect("board");
    let entry = board["alerts"]
        .as_array()
        .and_then(|a| a.iter().find(|e| e["key"] == "2:not_up").cloned())
        .expect("alert");
    assert_eq!(entry["since"].as_f64(), Some(since), "{entry}");

    // A damaged file: the bridge starts anyway with an empty board, the file kept aside.
    bridge.signal("TERM");
    assert_eq!(bridge.wait_exit(Duration::from_secs(10)), Some(0));
    std::fs::write(&state, "{ half a board").expect("damage the file");
    let _bridge = live_bridge(pull, publish, port, &state);
    let fresh = eventually(Duration::from_secs(20), || {
        let board = api(port, "/api/alerts")?;
        let entry = board["alerts"]
            .as_array()?
            .iter()
            .find(|e| e["key"] == "2:not_up")?
            .clone();
        Some(entry)
    })
    .expect("the alert is back");
    assert_eq!(fresh["acknowledged"], Value::Null, "{fresh}");
    assert!(
        dir.path().join("alerts.json.bad").exists(),
        "the bad file was not kept aside"
    );
}
