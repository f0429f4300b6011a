//! The HTTP side: static files of `web/`, the websocket endpoint, and three small JSON endpoints.
//!
//! [`Server::router`] builds the whole axum app from a [`Bridge`] so tests drive it without a port;
//! [`Server::serve`] runs it on a bound listener until the shutdown flag is set.
//!
//! Fan-out: each state is serialised once (a `watch` channel holds the newest) and every page sends
//! that same text; a new state from the trajectory goes out at once (at most `--rate` per second); a slow page skips states instead of queueing them, and is dropped when it
//! does not take one within the send timeout. A websocket upgrade is refused (403) for a foreign or
//! `null` `Origin`, and (503) beyond `--max-pages`; incoming frames are capped at 16 KiB before they
//! are buffered.

use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::body::Bytes;
use axum::extract::ws::{close_code, CloseFrame, Message, Utf8Bytes, WebSocket, WebSocketUpgrade};
use axum::extract::{ConnectInfo, Path, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use serde_json::{json, Value};
use tokio::sync::watch;
use tracing::{debug, info_span, Instrument};
use transhumus_bus::Shutdown;

use crate::bridge::{wall_seconds, Bridge, FieldsSent, Handled};
use crate::command::MAX_COMMAND_BYTES;
use crate::guard::{
    check_origin, normalise_origin, DEFAULT_MAX_CONNECTIONS, DEFAULT_MAX_PAGES, DEFAULT_MAX_PER_IP,
};
use crate::listen::{accept_loop, Connections, ListenConfig, DEFAULT_HEADER_TIMEOUT};

/// The files of `web/`, compiled into the binary so an installed bridge needs nothing beside it.
pub const WEB_FILES: &[(&str, &str, &str)] = &[
    (
        "index.html",
        "text/html; charset=utf-8",
        include_str!("../../../web/index.html"),
    ),
    (
        "style.css",
        "text/css; charset=utf-8",
        include_str!("../../../web/style.css"),
    ),
    (
        "app.js",
        "text/javascript; charset=utf-8",
        include_str!("../../../web/app.js"),
    ),
    (
        "map.js",
        "text/javascript; charset=utf-8",
        include_str!("../../../web/map.js"),
    ),
    (
        "chart.js",
        "text/javascript; charset=utf-8",
        include_str!("../../../web/chart.js"),
    ),
    (
        "offroad.js",
        "text/javascript; charset=utf-8",
        include_str!("../../../web/offroad.js"),
    ),
];

/// Where the page's files come from.
#[derive(Debug, Clone)]
pub enum Assets {
    /// The copies compiled into the binary.
    Embedded,
    /// Read from this folder at each request (for editing the page without rebuilding); only the names
    /// of [`WEB_FILES`] are served.
    Dir(PathBuf),
}

/// How pages are admitted and kept alive.
#[derive(Debug, Clone)]
pub struct ServerOptions {
    /// Connection caps and the header-read timeout.
    pub listen: ListenConfig,
    /// Open websocket pages at most (below `listen.max_connections`, so short requests always find
    /// a slot).
    pub max_pages: usize,
    /// A ping is sent this often; a page that sent nothing (not even the pong) for two of them is
    /// dropped.
    pub ping_interval: Duration,
    /// A page that does not take a message within this time is dropped.
    pub send_timeout: Duration,
    /// Origins accepted for websockets besides the dashboard's own (normalised).
    pub allow_origins: Vec<String>,
    /// The folder of the recorder's incident files, listed on `/api/incidents`.
    pub incidents: Option<PathBuf>,
}

impl Default for ServerOptions {
    fn default() -> Self {
        ServerOptions {
            listen: ListenConfig {
                max_connections: DEFAULT_MAX_CONNECTIONS,
                max_per_ip: DEFAULT_MAX_PER_IP,
                header_timeout: DEFAULT_HEADER_TIMEOUT,
            },
            max_pages: DEFAULT_MAX_PAGES,
            ping_interval: DEFAULT_PING_INTERVAL,
            send_timeout: DEFAULT_SEND_TIMEOUT,
            allow_origins: Vec::new(),
            incidents: None,
        }
    }
}

/// Default interval between two pings to a page.
pub const DEFAULT_PING_INTERVAL: Duration = Duration::from_secs(10);
/// Default time a page has to take one message.
pub const DEFAULT_SEND_TIMEOUT: Duration = Duration::from_secs(10);
/// Largest websocket message (and frame) accepted from a page: a command is at most
/// [`MAX_COMMAND_BYTES`], anything up to this gets a reply saying it is too long, anything beyond
/// closes the page before it is buffered.
pub const MAX_INCOMING_MESSAGE: usize = MAX_COMMAND_BYTES * 4;
/// Read buffer of a page's websocket (the library's default is 128 KiB per page).
pub const WS_READ_BUFFER: usize = 4096;

/// The state of the current period, serialised once for all pages.
#[derive(Debug)]
struct Frame {
    full: Utf8Bytes,
    lean: Option<Utf8Bytes>,
    fields_version: Option<u64>,
}

#[derive(Clone)]
struct App {
    bridge: Arc<Bridge>,
    assets: Assets,
    shutdown: Shutdown,
    options: Arc<ServerOptions>,
    frames: watch::Receiver<Option<Arc<Frame>>>,
    pages: Arc<AtomicUsize>,
    connections: Connections,
}

/// The dashboard server: the router, the per-period state broadcaster and the accept loop.
pub struct Server {
    app: App,
    frames: watch::Sender<Option<Arc<Frame>>>,
}

impl Server {
    /// A server for `bridge` with these options (nothing runs before [`Server::serve`]).
    pub fn new(
        bridge: Arc<Bridge>,
        assets: Assets,
        shutdown: Shutdown,
        mut options: ServerOptions,
    ) -> Server {
        options.allow_origins = options
            .allow_origins
            .iter()
            .map(|o| normalise_origin(o))
            .collect();
        let (frames, receiver) = watch::channel(None);
        let connections =
            Connections::new(options.listen.max_connections, options.listen.max_per_ip);
        Server {
            app: App {
                bridge,
                assets,
                shutdown,
                options: Arc::new(options),
                frames: receiver,
                pages: Arc::new(AtomicUsize::new(0)),
                connections,
            },
            frames,
        }
    }

    /// The whole app: `/` and the files of `web/`, `/ws`, `/api/site`, `/api/state`, `/api/history`,
    /// `/api/alerts`, `/api/incidents`, `/healthz`.
    pub fn router(&self) -> Router {
        Router::new()
            .route("/", get(index))
            .route("/ws", get(websocket))
            .route("/api/site", get(api_site))
            .route("/api/state", get(api_state))
            .route("/api/history", get(api_history))
            .route("/api/alerts", get(api_alerts))
            .route("/api/incidents", get(api_incidents))
            .route("/healthz", get(healthz))
            .route("/{file}", get(file))
            .with_state(self.app.clone())
    }

    /// Serves on `listener` until shutdown: one state serialised per period for every page, the
    /// refusal log flushed every second, connections admitted by [`accept_loop`].
    pub async fn serve(self, listener: tokio::net::TcpListener) -> std::io::Result<()> {
        let router = self.router();
        let app = self.app;
        let broadcaster = tokio::spawn(broadcast(
            app.bridge.clone(),
            self.frames,
            app.pages.clone(),
            app.shutdown.clone(),
        ));
        let flusher = tokio::spawn({
            let (bridge, shutdown) = (app.bridge.clone(), app.shutdown.clone());
            async move {
                let mut tick = tokio::time::interval(Duration::from_secs(1));
                while !shutdown.requested() {
                    tick.tick().await;
                    bridge.flush_refusals();
                }
            }
        });
        let served = accept_loop(
            listener,
            router,
            app.bridge.clone(),
            app.connections.clone(),
            app.options.listen,
            app.shutdown.clone(),
        )
        .await;
        app.shutdown.trigger();
        let _ = broadcaster.await;
        flusher.abort();
        served
    }
}

/// Builds the state for every page while some page is open, until shutdown (then the sender is
/// dropped and every page closes): at once when a new state arrives from the trajectory, but at most
/// one per 0.9 period (`--rate`); when the trajectory is silent, every 1.5 periods (so pages see the
/// age grow).
async fn broadcast(
    bridge: Arc<Bridge>,
    frames: watch::Sender<Option<Arc<Frame>>>,
    pages: Arc<AtomicUsize>,
    shutdown: Shutdown,
) {
    let period = bridge.config().period();
    let min_gap = period.mul_f64(0.9);
    let mut last = tokio::time::Instant::now();
    loop {
        let fallback = last + period.mul_f64(1.5);
        tokio::select! {
            () = bridge.updated() => {
                tokio::time::sleep_until(last + min_gap).await;
            }
            () = tokio::time::sleep_until(fallback) => {}
        }
        last = tokio::time::Instant::now();
        if shutdown.requested() {
            break;
        }
        // Alerts exist whether a page is open or not.
        bridge.evaluate_alerts(Instant::now(), wall_seconds());
        if pages.load(Ordering::Relaxed) == 0 {
            // Nobody to serve: build nothing, and let a page that opens later wait for a fresh state.
            if frames.borrow().is_some() {
                frames.send_replace(None);
            }
            continue;
        }
        let frame = bridge.state_frame(Instant::now(), wall_seconds());
        let _ = frames.send(Some(Arc::new(Frame {
            full: Utf8Bytes::from(frame.full),
            lean: frame.lean.map(Utf8Bytes::from),
            fields_version: frame.fields_version,
        })));
    }
}

/// The router with the default options, for driving without a port.
pub fn router(bridge: Arc<Bridge>, assets: Assets, shutdown: Shutdown) -> Router {
    Server::new(bridge, assets, shutdown, ServerOptions::default()).router()
}

async fn index(State(app): State<App>) -> Response {
    asset(&app.assets, "index.html").await
}

async fn file(State(app): State<App>, Path(name): Path<String>) -> Response {
    asset(&app.assets, &name).await
}

async fn asset(assets: &Assets, name: &str) -> Response {
    let Some((_, mime, embedded)) = WEB_FILES.iter().find(|(n, _, _)| *n == name) else {
        return (StatusCode::NOT_FOUND, "not found\n").into_response();
    };
    let body = match assets {
        Assets::Embedded => (*embedded).to_owned(),
        Assets::Dir(dir) => match tokio::fs::read_to_string(dir.join(name)).await {
            Ok(text) => text,
            Err(e) => {
                return (
                    StatusCode::INTERNAL_SERVER_ERROR,
                    format!("cannot read {name} from {}: {e}\n", dir.display()),
                )
                    .into_response()
            }
        },
    };
    (
        [
            (header::CONTENT_TYPE, *mime),
            // The page is tiny; always fetch the bridge's own copy so an upgrade shows at once.
            (header::CACHE_CONTROL, "no-cache"),
        ],
        body,
    )
        .into_response()
}

async fn api_site(State(app): State<App>) -> Json<Value> {
    Json(app.bridge.site_message().clone())
}

async fn api_state(State(app): State<App>) -> Json<Value> {
    Json(app.bridge.state_message(Instant::now(), wall_seconds()))
}

async fn api_history(State(app): State<App>) -> Json<Value> {
    Json(app.bridge.history_message())
}

async fn api_alerts(State(app): State<App>) -> Json<Value> {
    Json(app.bridge.alerts_message())
}

/// The incident files of `--incidents` (`*.mcap`), newest first: name, bytes, modification time.
async fn api_incidents(State(app): State<App>) -> Response {
    let Some(dir) = app.options.incidents.clone() else {
        return Json(json!({"type": "incidents", "dir": null, "files": []})).into_response();
    };
    let listed = tokio::task::spawn_blocking(move || list_incidents(&dir).map(|f| (dir, f))).await;
    match listed {
        Ok(Ok((dir, files))) => {
            Json(json!({"type": "incidents", "dir": dir.display().to_string(), "files": files}))
                .into_response()
        }
        Ok(Err(e)) => (
            StatusCode::SERVICE_UNAVAILABLE,
            Json(json!({"type": "incidents", "error": e})),
        )
            .into_response(),
        Err(e) => (StatusCode::INTERNAL_SERVER_ERROR, format!("{e}\n")).into_response(),
    }
}

/// The `.mcap` files of `dir`, newest first.
pub fn list_incidents(dir: &std::path::Path) -> Result<Vec<Value>, String> {
    let entries = std::fs::read_dir(dir)
        .map_err(|e| format!("cannot list the incident folder {}: {e}", dir.display()))?;
    let mut files: Vec<(f64, Value)> = entries
        .filter_map(Result::ok)
        .filter(|e| e.path().extension().is_some_and(|x| x == "mcap"))
        .filter_map(|e| {
            let meta = e.metadata().ok()?;
            let modified = meta
                .modified()
                .ok()?
                .duration_since(std::time::UNIX_EPOCH)
                .ok()?
                .as_secs_f64();
            let name = e.file_name().to_string_lossy().into_owned();
            Some((
                modified,
                json!({"name": name, "bytes": meta.len(), "modified": modified}),
            ))
        })
        .collect();
    files.sort_by(|a, b| b.0.total_cmp(&a.0));
    Ok(files.into_iter().map(|(_, v)| v).collect())
}

async fn healthz(State(app): State<App>) -> Json<Value> {
    let mut health = app.bridge.health(Instant::now());
    health["pages"] = json!(app.pages.load(Ordering::Relaxed));
    health["connections"] = json!(app.connections.open());
    Json(health)
}

/// One open page, counted while it lives.
struct PageSlot(Arc<AtomicUsize>);

impl PageSlot {
    fn take(pages: &Arc<AtomicUsize>, max: usize) -> Option<PageSlot> {
        pages
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < max).then_some(n + 1)
            })
            .ok()
            .map(|_| PageSlot(pages.clone()))
    }
}

impl Drop for PageSlot {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::AcqRel);
    }
}

async fn websocket(
    State(app): State<App>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    headers: HeaderMap,
    upgrade: WebSocketUpgrade,
) -> Response {
    let ip = peer.ip();
    let text =
        |name: header::HeaderName| headers.get(name).map(|v| v.to_str().unwrap_or("\u{fffd}"));
    if let Err(refusal) = check_origin(
        text(header::ORIGIN),
        text(header::HOST),
        &app.options.allow_origins,
    ) {
        app.bridge
            .refuse(&format!("refused websocket origin from {ip}"), &refusal);
        return (StatusCode::FORBIDDEN, format!("{refusal}\n")).into_response();
    }
    let Some(slot) = PageSlot::take(&app.pages, app.options.max_pages) else {
        let message = format!(
            "{} pages open, the most accepted (--max-pages)",
            app.options.max_pages
        );
        app.bridge
            .refuse(&format!("refused page from {ip}"), &message);
        return (StatusCode::SERVICE_UNAVAILABLE, format!("{message}\n")).into_response();
    };
    upgrade
        .max_message_size(MAX_INCOMING_MESSAGE)
        .max_frame_size(MAX_INCOMING_MESSAGE)
        .read_buffer_size(WS_READ_BUFFER)
        .write_buffer_size(0)
        .on_upgrade(move |socket| {
            let span = info_span!("page", %peer);
            session(socket, app, ip, slot).instrument(span)
        })
}

/// Sends `message` within the send timeout; false when the page is gone or does not read.
async fn send(socket: &mut WebSocket, message: Message, app: &App, ip: IpAddr) -> bool {
    match tokio::time::timeout(app.options.send_timeout, socket.send(message)).await {
        Ok(Ok(())) => true,
        Ok(Err(e)) => {
            debug!("page gone: {e}");
            false
        }
        Err(_) => {
            app.bridge.refuse(
                &format!("dropped a page not reading from {ip}"),
                format!(
                    "a message was not taken within {:.1} s (--send-timeout)",
                    app.options.send_timeout.as_secs_f64()
                ),
            );
            false
        }
    }
}

fn text(value: &Value) -> Message {
    Message::Text(value.to_string().into())
}

/// One page: the site and history once, then the state of each period; its messages are commands.
/// Pinged every `ping_interval`, dropped when silent for two of them or when it does not take a
/// message within `send_timeout`.
async fn session(mut socket: WebSocket, app: App, ip: IpAddr, _slot: PageSlot) {
    debug!("page connected");
    let bridge = app.bridge.clone();
    if !send(&mut socket, text(bridge.site_message()), &app, ip).await
        || !send(&mut socket, text(&bridge.history_message()), &app, ip).await
    {
        return;
    }
    // The heat maps of `room.offroad.fields` are large: this page gets them only when they change.
    let mut fields_sent = FieldsSent::default();
    let mut frames = app.frames.clone();
    let ping_interval = app.options.ping_interval;
    let mut ping =
        tokio::time::interval_at(tokio::time::Instant::now() + ping_interval, ping_interval);
    ping.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut heard = Instant::now();
    loop {
        tokio::select! {
            changed = frames.changed() => {
                if changed.is_err() || app.shutdown.requested() {
                    let _ = tokio::time::timeout(Duration::from_secs(1), socket.send(Message::Close(None))).await;
                    break;
                }
                let Some(frame) = frames.borrow_and_update().clone() else { continue };
                let message = match (&frame.lean, frame.fields_version) {
                    (Some(lean), Some(version)) if fields_sent == FieldsSent::of(version) => lean.clone(),
                    (_, version) => {
                        if let Some(version) = version {
                            fields_sent = FieldsSent::of(version);
                        }
                        frame.full.clone()
                    }
                };
                if !send(&mut socket, Message::Text(message), &app, ip).await {
                    break;
                }
            }
            _ = ping.tick() => {
                if heard.elapsed() >= ping_interval * 2 {
                    bridge.refuse(
                        &format!("dropped a silent page from {ip}"),
                        format!("no pong for {:.1} s", heard.elapsed().as_secs_f64()),
                    );
                    break;
                }
                if !send(&mut socket, Message::Ping(Bytes::new()), &app, ip).await {
                    break;
                }
            }
            incoming = socket.recv() => {
                heard = Instant::now();
                let handled = match incoming {
                    Some(Ok(Message::Text(text))) => bridge.handle(text.as_str(), ip, Instant::now()),
                    Some(Ok(Message::Binary(_))) => {
                        bridge.refuse(&format!("refused command from {ip}"), "a binary message");
                        Handled {
                            reply: json!({"type": "error", "id": null, "message": "commands are JSON text messages, not binary"}),
                            disconnect: false,
                        }
                    }
                    Some(Ok(Message::Ping(_) | Message::Pong(_))) => continue,
                    Some(Ok(Message::Close(_))) | None => break,
                    Some(Err(e)) => {
                        // A tab closed without the closing handshake is ordinary; anything else (a
                        // frame over the cap, bad masking, invalid UTF-8) is refused input.
                        let text = e.to_string();
                        if text.contains("without closing handshake") || text.contains("reset by peer") {
                            debug!("page gone: {text}");
                        } else {
                            bridge.refuse(&format!("websocket protocol error from {ip}"), text);
                        }
                        break;
                    }
                };
                if !send(&mut socket, text(&handled.reply), &app, ip).await {
                    break;
                }
                if handled.disconnect {
                    let close = Message::Close(Some(CloseFrame {
                        code: close_code::POLICY,
                        reason: "too many wrong operator tokens".into(),
                    }));
                    let _ = tokio::time::timeout(Duration::from_secs(1), socket.send(close)).await;
                    break;
                }
            }
        }
    }
    debug!("page disconnected");
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bridge::BridgeConfig;
    use crate::command::Token;
    use axum::body::Body;
    use axum::http::Request;
    use http_body_util::BodyExt;
    use std::sync::mpsc;
    use tower::ServiceExt;
    use transhumus_proto::site::Site;
    use transhumus_proto::wire::{AgvState, Snapshot};

    fn app() -> (Router, Arc<Bridge>) {
        let (tx, rx) = mpsc::channel();
        // Keep the receiver alive for the test's duration: a closed outbox refuses commands.
        std::mem::forget(rx);
        let site = Site::load("venice-2015").expect("site");
        let bridge = Arc::new(Bridge::new(BridgeConfig::new(site, Token::new("t")), tx));
        (
            router(bridge.clone(), Assets::Embedded, Shutdown::manual()),
            bridge,
        )
    }

    async fn get(router: Router, uri: &str) -> (StatusCode, String, String) {
        let response = router
            .oneshot(Request::get(uri).body(Body::empty()).expect("request"))
            .await
            .expect("infallible");
        let status = response.status();
        let mime = response
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .unwrap_or_default()
            .to_owned();
        let bytes = response
            .into_body()
            .collect()
            .await
            .expect("body")
            .to_bytes();
        (status, mime, String::from_utf8_lossy(&bytes).into_owned())
    }

    #[tokio::test]
    async fn serves_the_page_and_its_modules() {
        let (router, _) = app();
        let (status, mime, body) = get(router.clone(), "/").await;
        assert_eq!(status, StatusCode::OK);
        assert!(mime.starts_with("text/html"));
        assert!(body.contains("app.js"));
        for (name, _, _) in WEB_FILES {
            let (status, _, body) = get(router.clone(), &format!("/{name}")).await;
            assert_eq!(status, StatusCode::OK, "{name}");
            assert!(!body.is_empty(), "{name}");
        }
        let (status, mime, _) = get(router.clone(), "/app.js").await;
        assert_eq!(status, StatusCode::OK);
        assert!(mime.starts_with("text/javascript"));
        for missing in ["/secret.txt", "/..%2FCargo.toml", "/api/nothing"] {
            assert_eq!(
                get(router.clone(), missing).await.0,
                StatusCode::NOT_FOUND,
                "{missing}"
            );
        }
    }

    #[tokio::test]
    async fn json_endpoints_report_site_state_history_and_health() {
        let (router, bridge) = app();
        let (status, _, body) = get(router.clone(), "/api/site").await;
        assert_eq!(status, StatusCode::OK);
        let site: Value = serde_json::from_str(&body).expect("json");
        assert_eq!(site["type"], "site");

        let mut snapshot = Snapshot::default();
        let mut s = AgvState::new(3);
        s.x = 4.5;
        snapshot.agvs.insert(3, s);
        bridge.observe(snapshot, Instant::now(), wall_seconds());
        let (_, _, body) = get(router.clone(), "/api/state").await;
        let state: Value = serde_json::from_str(&body).expect("json");
        assert_eq!(state["agvs"]["3"]["x"], 4.5);
        let (_, _, body) = get(router.clone(), "/api/history").await;
        let history: Value = serde_json::from_str(&body).expect("json");
        assert_eq!(history["agvs"]["3"].as_array().map(Vec::len), Some(1));
        let (status, _, body) = get(router.clone(), "/healthz").await;
        assert_eq!(status, StatusCode::OK);
        let health: Value = serde_json::from_str(&body).expect("json");
        assert_eq!(health["ok"], true);
        assert_eq!(health["site"], "venice-2015");
    }

    #[tokio::test]
    async fn a_web_dir_overrides_the_embedded_files_but_only_for_known_names() {
        let dir = std::env::temp_dir().join(format!("ws-bridge-assets-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        std::fs::write(dir.join("app.js"), "// edited").expect("write");
        std::fs::write(dir.join("other.js"), "// not served").expect("write");
        let (_, bridge) = app();
        let router = router(bridge, Assets::Dir(dir.clone()), Shutdown::manual());
        assert_eq!(get(router.clone(), "/app.js").await.2, "// edited");
        assert_eq!(
            get(router.clone(), "/other.js").await.0,
            StatusCode::NOT_FOUND
        );
        assert_eq!(
            get(router, "/map.js").await.0,
            StatusCode::INTERNAL_SERVER_ERROR
        );
        let _ = std::fs::remove_dir_all(dir);
    }

    #[tokio::test]
    async fn incident_files_are_listed_newest_first() {
        let dir = std::env::temp_dir().join(format!("ws-bridge-incidents-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        std::fs::write(dir.join("incident-a-2-stop.mcap"), b"12345").expect("write");
        std::fs::write(dir.join("notes.txt"), b"not listed").expect("write");
        let (_, bridge) = app();
        let options = ServerOptions {
            incidents: Some(dir.clone()),
            ..ServerOptions::default()
        };
        let router = Server::new(
            bridge.clone(),
            Assets::Embedded,
            Shutdown::manual(),
            options,
        )
        .router();
        let (status, _, body) = get(router, "/api/incidents").await;
        assert_eq!(status, StatusCode::OK);
        let listing: Value = serde_json::from_str(&body).expect("json");
        assert_eq!(
            listing["files"].as_array().map(Vec::len),
            Some(1),
            "{listing}"
        );
        assert_eq!(listing["files"][0]["name"], "incident-a-2-stop.mcap");
        assert_eq!(listing["files"][0]["bytes"], 5);
        let options = ServerOptions {
            incidents: Some(dir.join("missing")),
            ..ServerOptions::default()
        };
        let router = Server::new(
            bridge.clone(),
            Assets::Embedded,
            Shutdown::manual(),
            options,
        )
        .router();
        let (status, _, body) = get(router, "/api/incidents").await;
        assert_eq!(status, StatusCode::SERVICE_UNAVAILABLE);
        assert!(body.contains("cannot list the incident folder"), "{body}");
        let (status, _, body) = get(router_of(bridge), "/api/alerts").await;
        assert_eq!(status, StatusCode::OK);
        assert!(body.contains(r#""type":"alerts""#), "{body}");
        let _ = std::fs::remove_dir_all(dir);
    }

    fn router_of(bridge: Arc<Bridge>) -> Router {
        router(bridge, Assets::Embedded, Shutdown::manual())
    }
}
