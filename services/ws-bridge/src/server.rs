//! The HTTP side: static files of `web/`, the websocket endpoint, and three small JSON endpoints.
//!
//! [`router`] builds the whole axum app from a [`Bridge`] so tests drive it without a port; [`serve`]
//! runs it on a bound listener until the shutdown flag is set.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{ConnectInfo, Path, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use serde_json::{json, Value};
use tracing::{debug, info, info_span, Instrument};
use transhumus_bus::Shutdown;

use crate::bridge::{wall_seconds, Bridge, FieldsSent};
use crate::command::MAX_COMMAND_BYTES;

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

#[derive(Clone)]
struct App {
    bridge: Arc<Bridge>,
    assets: Assets,
    shutdown: Shutdown,
}

/// The whole app: `/` and the files of `web/`, `/ws`, `/api/site`, `/api/state`, `/api/history`,
/// `/healthz`.
pub fn router(bridge: Arc<Bridge>, assets: Assets, shutdown: Shutdown) -> Router {
    let app = App {
        bridge,
        assets,
        shutdown,
    };
    Router::new()
        .route("/", get(index))
        .route("/ws", get(websocket))
        .route("/api/site", get(api_site))
        .route("/api/state", get(api_state))
        .route("/api/history", get(api_history))
        .route("/healthz", get(healthz))
        .route("/{file}", get(file))
        .with_state(app)
}

/// Serves `router` on `listener` until `shutdown` is requested (open websockets are closed then).
pub async fn serve(
    listener: tokio::net::TcpListener,
    router: Router,
    shutdown: Shutdown,
) -> std::io::Result<()> {
    axum::serve(
        listener,
        router.into_make_service_with_connect_info::<SocketAddr>(),
    )
    .with_graceful_shutdown(async move {
        while !shutdown.requested() {
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    })
    .await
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

async fn healthz(State(app): State<App>) -> Json<Value> {
    Json(app.bridge.health(Instant::now()))
}

async fn websocket(
    State(app): State<App>,
    ConnectInfo(peer): ConnectInfo<SocketAddr>,
    upgrade: WebSocketUpgrade,
) -> Response {
    upgrade
        .max_message_size(MAX_COMMAND_BYTES * 4)
        .on_upgrade(move |socket| {
            let span = info_span!("page", %peer);
            session(socket, app, peer.to_string()).instrument(span)
        })
}

async fn send(socket: &mut WebSocket, value: &Value) -> bool {
    socket
        .send(Message::Text(value.to_string().into()))
        .await
        .is_ok()
}

/// One page: the site and history once, then states at the configured rate; its messages are commands.
async fn session(mut socket: WebSocket, app: App, peer: String) {
    info!("page connected");
    let bridge = &app.bridge;
    if !send(&mut socket, bridge.site_message()).await
        || !send(&mut socket, &bridge.history_message()).await
    {
        return;
    }
    // The heat maps of `room.offroad.fields` are large: this page gets them only when they change.
    let mut fields_sent = FieldsSent::default();
    let mut tick = tokio::time::interval(bridge.config().period());
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tokio::select! {
            _ = tick.tick() => {
                if app.shutdown.requested() {
                    let _ = socket.send(Message::Close(None)).await;
                    break;
                }
                let state = bridge.session_state_message(Instant::now(), wall_seconds(), &mut fields_sent);
                if !send(&mut socket, &state).await {
                    break;
                }
            }
            incoming = socket.recv() => {
                let reply = match incoming {
                    Some(Ok(Message::Text(text))) => bridge.handle(text.as_str(), &peer),
                    Some(Ok(Message::Binary(_))) => {
                        json!({"type": "error", "id": null, "message": "commands are JSON text messages, not binary"})
                    }
                    Some(Ok(Message::Ping(_) | Message::Pong(_))) => continue,
                    Some(Ok(Message::Close(_))) | None => break,
                    Some(Err(e)) => {
                        debug!("websocket error: {e}");
                        break;
                    }
                };
                if !send(&mut socket, &reply).await {
                    break;
                }
            }
        }
    }
    info!("page disconnected");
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
}
