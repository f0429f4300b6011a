//! The accept loop: connection caps, a header-read timeout, one request per connection.
//!
//! `axum::serve` accepts everything, keeps idle connections forever and reads headers without a
//! deadline; here each accepted connection is first counted ([`Admission`]): over the global or
//! per-address cap it is closed at once, before a byte is read (cheap, and descriptors never run out
//! because the cap stays below `RLIMIT_NOFILE`). An admitted one is served by hyper's HTTP/1 with
//!
//! - a header-read timeout (a silent or slowloris connection is closed after `--header-timeout`),
//! - a 16 KiB read buffer (headers included),
//! - no keep-alive: one request per connection, so the only long-lived connections are websockets,
//!   which the session keeps alive with pings and drops when dead (see `server`).
//!
//! The count is released when the socket is dropped, whether it served one request or became a
//! websocket (the upgraded stream is the same `Counted` stream).

use std::future::Future;
use std::net::{IpAddr, SocketAddr};
use std::pin::Pin;
use std::sync::{Arc, Mutex, MutexGuard};
use std::task::{Context, Poll};
use std::time::Duration;

use axum::extract::ConnectInfo;
use axum::Router;
use hyper::body::Incoming;
use hyper::server::conn::http1;
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tower::Service;
use tracing::debug;
use transhumus_bus::Shutdown;

use crate::bridge::Bridge;
use crate::guard::Admission;

/// Default time a client has to send its request headers, seconds.
pub const DEFAULT_HEADER_TIMEOUT: Duration = Duration::from_secs(10);
/// Largest request head read (and the connection's read buffer), bytes.
pub const MAX_REQUEST_HEAD: usize = 16 * 1024;

/// How connections are accepted.
#[derive(Debug, Clone, Copy)]
pub struct ListenConfig {
    /// Open connections at most.
    pub max_connections: usize,
    /// Open connections from one address at most.
    pub max_per_ip: usize,
    /// Time to send the request headers.
    pub header_timeout: Duration,
}

/// The shared connection count.
#[derive(Debug, Clone)]
pub struct Connections(Arc<Mutex<Admission>>);

impl Connections {
    /// Counts with these caps.
    pub fn new(max_total: usize, max_per_ip: usize) -> Connections {
        Connections(Arc::new(Mutex::new(Admission::new(max_total, max_per_ip))))
    }

    fn lock(&self) -> MutexGuard<'_, Admission> {
        self.0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Connections open now.
    pub fn open(&self) -> usize {
        self.lock().open()
    }
}

/// An accepted TCP stream that gives its slot back when dropped.
struct Counted {
    stream: TcpStream,
    connections: Connections,
    ip: IpAddr,
}

impl Drop for Counted {
    fn drop(&mut self) {
        self.connections.lock().release(self.ip);
    }
}

impl AsyncRead for Counted {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.get_mut().stream).poll_read(cx, buf)
    }
}

impl AsyncWrite for Counted {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.get_mut().stream).poll_write(cx, buf)
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.get_mut().stream).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.get_mut().stream).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.get_mut().stream).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.stream.is_write_vectored()
    }
}

/// Accepts on `listener` and serves `router` until `shutdown`; refusals are logged through `bridge`.
pub async fn accept_loop(
    listener: TcpListener,
    router: Router,
    bridge: Arc<Bridge>,
    connections: Connections,
    config: ListenConfig,
    shutdown: Shutdown,
) -> std::io::Result<()> {
    let stop = {
        let shutdown = shutdown.clone();
        async move {
            while !shutdown.requested() {
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        }
    };
    tokio::pin!(stop);
    loop {
        let accepted = tokio::select! {
            accepted = listener.accept() => accepted,
            () = &mut stop => break,
        };
        let (stream, peer) = match accepted {
            Ok(pair) => pair,
            Err(e) => {
                // EMFILE/ENFILE (descriptors exhausted despite the cap: another part of the process
                // holds them) or a connection reset before accept: wait a little, say so once.
                bridge.refuse("accept error", &e);
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        let ip = peer.ip();
        if let Err(refusal) = connections.lock().admit(ip) {
            drop(stream);
            bridge.refuse(&format!("refused connection from {ip}"), refusal);
            continue;
        }
        let _ = stream.set_nodelay(true);
        let io = Counted {
            stream,
            connections: connections.clone(),
            ip,
        };
        tokio::spawn(serve_connection(
            io,
            peer,
            router.clone(),
            bridge.clone(),
            config,
        ));
    }
    // Pages close themselves on the shutdown flag; give them a moment to say goodbye.
    for _ in 0..20 {
        if connections.open() == 0 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    Ok(())
}

fn serve_connection(
    io: Counted,
    peer: SocketAddr,
    router: Router,
    bridge: Arc<Bridge>,
    config: ListenConfig,
) -> impl Future<Output = ()> {
    let service = hyper::service::service_fn(move |mut request: hyper::Request<Incoming>| {
        request.extensions_mut().insert(ConnectInfo(peer));
        let mut router = router.clone();
        router.call(request)
    });
    let connection = http1::Builder::new()
        .timer(TokioTimer::new())
        .header_read_timeout(config.header_timeout)
        .max_buf_size(MAX_REQUEST_HEAD)
        .keep_alive(false)
        .serve_connection(TokioIo::new(io), service)
        .with_upgrades();
    async move {
        match connection.await {
            Err(e) if e.is_timeout() => bridge.refuse(
                &format!("closed a silent connection from {}", peer.ip()),
                format!(
                    "no request headers within {:.1} s (--header-timeout)",
                    config.header_timeout.as_secs_f64()
                ),
            ),
            Err(e) => debug!(%peer, "connection ended: {e}"),
            Ok(()) => {}
        }
    }
}
