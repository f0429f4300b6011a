//! The dashboard's browser tests' harness: a headless Debian Chromium driven through chromedriver
//! (see [`crate::webdriver`]), polling page expressions, screenshots, raw websocket commands.

use std::net::{Ipv4Addr, SocketAddr};
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde_json::{json, Value};

use crate::webdriver::{self, Session};
use crate::{bin_dir, eventually, Proc};

/// The path of a browser tool (`CHROMIUM`, `CHROMEDRIVER` or `default`); fails saying how to
/// install it when missing.
pub fn tool(env: &str, default: &str) -> String {
    let path = std::env::var(env).unwrap_or_else(|_| default.to_owned());
    assert!(
        Path::new(&path).exists(),
        "{path} not found: the dashboard browser tests need Debian's chromium and chromedriver \
         (`apt-get install -y chromium chromium-driver`), or set {env}"
    );
    path
}

/// `target/dashboard-screenshots/`, created.
pub fn screenshot_dir() -> PathBuf {
    // target/debug -> target/dashboard-screenshots
    let dir = bin_dir()
        .parent()
        .map(|t| t.join("dashboard-screenshots"))
        .unwrap_or_else(|| PathBuf::from("dashboard-screenshots"));
    std::fs::create_dir_all(&dir).expect("create the screenshot folder");
    dir
}

/// Polls a page expression (a `return ...;` script) until it is truthy; its last value.
pub fn wait_js(session: &Session, script: &str, timeout: Duration, what: &str) -> Value {
    let mut last = Value::Null;
    let found = eventually(timeout, || match session.execute(script, vec![]) {
        Ok(v) => {
            let truthy = !(v.is_null() || v == json!(false) || v == json!(0) || v == json!(""));
            last = v.clone();
            truthy.then_some(v)
        }
        Err(e) => {
            last = json!(e.to_string());
            None
        }
    });
    found.unwrap_or_else(|| panic!("{what}: still not true after {timeout:?} (last value {last})"))
}

/// Saves a screenshot of the page under `name` in [`screenshot_dir`].
pub fn save_screenshot(session: &Session, name: &str) -> PathBuf {
    let png = session.screenshot().expect("screenshot");
    assert!(png.starts_with(b"\x89PNG"), "screenshot is not a PNG");
    let path = screenshot_dir().join(name);
    std::fs::write(&path, png).expect("write screenshot");
    eprintln!("screenshot: {}", path.display());
    path
}

/// A command sent from the page's origin on a fresh websocket, as a script could; the first reply.
pub fn raw_command(session: &Session, command: Value) -> Value {
    let script = r#"
        const [command, done] = arguments;
        const ws = new WebSocket(`ws://${location.host}/ws`);
        ws.onopen = () => ws.send(JSON.stringify(command));
        ws.onmessage = (e) => {
            const m = JSON.parse(e.data);
            if (m.type === "error" || m.type === "ack") { ws.close(); done(m); }
        };
        setTimeout(() => done(null), 8000);
    "#;
    session
        .execute_async(script, vec![command])
        .expect("raw websocket command")
}

/// A headless Chromium driven through chromedriver, both killed when dropped.
pub struct Browser {
    /// The WebDriver session.
    pub session: Session,
    _driver: Proc,
    _profile: tempfile::TempDir,
}

/// Starts chromedriver on a loopback port the system picks (`--port=0`; it prints `ChromeDriver was
/// started successfully on port N.` on stdout, which gives the port): the process and its address.
/// An error says what went wrong (not started, or a chromedriver too old to print its port).
pub fn spawn_chromedriver(chromedriver: &str) -> Result<(Proc, SocketAddr), String> {
    let child = std::process::Command::new(chromedriver)
        .arg("--port=0")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .map_err(|e| format!("start {chromedriver}: {e}"))?;
    let mut driver = Proc {
        child,
        name: "chromedriver".into(),
    };
    let started = driver.printed(&["ChromeDriver"]).remove(0);
    let port: u16 = started
        .strip_prefix("was started successfully on port ")
        .and_then(|rest| rest.trim_end_matches('.').parse().ok())
        .ok_or_else(|| {
            format!(
                "{chromedriver} did not say its port (`ChromeDriver {started}`): a chromedriver that \
                 prints `started successfully on port N` is needed (Debian's chromium-driver does)"
            )
        })?;
    Ok((driver, SocketAddr::from((Ipv4Addr::LOCALHOST, port))))
}

/// Starts chromedriver on a loopback port the system picks ([`spawn_chromedriver`]) and opens a
/// Chromium session on a fresh profile.
pub fn open_browser(chromium: &str, chromedriver: &str) -> Browser {
    let (driver_proc, driver) = spawn_chromedriver(chromedriver).unwrap_or_else(|e| panic!("{e}"));
    eventually(Duration::from_secs(20), || {
        webdriver::request(driver, "GET", "/status", None)
            .ok()
            .filter(|v| v["ready"] == json!(true))
    })
    .expect("chromedriver never became ready");
    let profile = tempfile::tempdir().expect("profile dir");
    let args: Vec<String> = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--disable-background-networking",
        "--no-first-run",
        "--disable-component-update",
        "--disable-sync",
        "--window-size=1366,900",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain([format!("--user-data-dir={}", profile.path().display())])
    .collect();
    let session = Session::chromium(driver, chromium, &args).expect("open a chromium session");
    Browser {
        session,
        _driver: driver_proc,
        _profile: profile,
    }
}
