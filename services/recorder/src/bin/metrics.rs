//! `metrics`: the mesh's health for Prometheus. Subscribes to the trajectory's state and audit
//! sockets and serves `GET /metrics` in the Prometheus text format. See the crate README.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::process::ExitCode;
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::Context;
use clap::Parser;
use transhumus_bus::socket::DEFAULT_AUDIT_PORT;
use transhumus_bus::{exit, main_with, CommonArgs, Shutdown};
use transhumus_recorder::listen::spawn_receiver;
use transhumus_recorder::metrics::Metrics;

/// Default address of the HTTP endpoint.
const DEFAULT_LISTEN: &str = "127.0.0.1:9108";

/// Serves the mesh's health in the Prometheus text format on `GET /metrics`: frames and patches
/// counted, refused by reason, per host is_up, stop, speed, loc_quality and seconds since last seen,
/// per module whether it pushed in the last 10 s. Reads the state and audit sockets; pushes nothing.
#[derive(Parser, Debug)]
#[command(version)]
struct Cli {
    #[command(flatten)]
    bus: CommonArgs,
    /// Port of the trajectory's audit PUB socket.
    #[arg(long, env = "TRANSHUMUS_AUDIT_PORT", default_value_t = DEFAULT_AUDIT_PORT)]
    audit_port: u16,
    /// Address of the HTTP endpoint (port 0: one the system picks). The bound address is printed on
    /// stdout as `LISTENING HOST:PORT` once it is bound.
    #[arg(long, env = "TRANSHUMUS_METRICS_LISTEN", default_value = DEFAULT_LISTEN)]
    listen: SocketAddr,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    main_with(cli.bus.log_format, || run(&cli))
}

fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// Answers one HTTP request: the metrics for `GET /metrics`, 404 otherwise.
fn answer(mut stream: TcpStream, metrics: &Mutex<Metrics>) -> std::io::Result<()> {
    stream.set_read_timeout(Some(Duration::from_secs(2)))?;
    stream.set_write_timeout(Some(Duration::from_secs(2)))?;
    let mut request = Vec::new();
    let mut buf = [0u8; 1024];
    while !request.windows(4).any(|w| w == b"\r\n\r\n") && request.len() < 8192 {
        let n = stream.read(&mut buf)?;
        if n == 0 {
            break;
        }
        request.extend_from_slice(&buf[..n]);
    }
    let line = request.split(|b| *b == b'\r').next().unwrap_or_default();
    let (status, body) = if line.starts_with(b"GET /metrics ") || line == b"GET /metrics" {
        let text = metrics.lock().map(|m| m.render(now())).unwrap_or_default();
        ("200 OK", text)
    } else {
        ("404 Not Found", "only GET /metrics here\n".to_owned())
    };
    write!(
        stream,
        "HTTP/1.1 {status}\r\nContent-Type: text/plain; version=0.0.4; charset=utf-8\r\n\
         Content-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
}

fn run(cli: &Cli) -> anyhow::Result<u8> {
    let shutdown = Shutdown::install().context("install signal handlers")?;
    let listener = TcpListener::bind(cli.listen)
        .with_context(|| format!("listen on {}", cli.listen))
        .map_err(|e| transhumus_bus::ExitError {
            code: exit::UNAVAILABLE,
            message: format!("{e:#}"),
        })?;
    let bound = listener.local_addr().context("read the bound address")?;
    // The bound address on stdout, so a test (or a script) that asked for port 0 knows it.
    println!("LISTENING {bound}");
    listener
        .set_nonblocking(true)
        .context("non-blocking listener")?;
    let Some(bus) = cli.bus.connect(&shutdown) else {
        return Ok(exit::OK);
    };
    let metrics = Arc::new(Mutex::new(Metrics::default()));
    let receiver = |metrics: Arc<Mutex<Metrics>>, state: bool| {
        move |bytes: Vec<u8>| {
            let Ok(mut m) = metrics.lock() else {
                return false;
            };
            if state {
                m.on_state(&bytes, now());
            } else {
                m.on_audit(&bytes, now());
            }
            true
        }
    };
    let threads = [
        spawn_receiver(
            bus.clone(),
            cli.bus.pub_port,
            shutdown.clone(),
            receiver(metrics.clone(), true),
        ),
        spawn_receiver(
            bus,
            cli.audit_port,
            shutdown.clone(),
            receiver(metrics.clone(), false),
        ),
    ];
    tracing::info!(listen = %bound, state = cli.bus.pub_port, audit = cli.audit_port, "serving /metrics");
    while !shutdown.requested() {
        match listener.accept() {
            Ok((stream, _)) => {
                let _ = stream.set_nonblocking(false);
                if let Err(e) = answer(stream, &metrics) {
                    tracing::debug!("metrics request failed: {e}");
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => tracing::warn!("accept failed: {e}"),
        }
    }
    for thread in threads {
        match thread.join() {
            Ok(result) => result?,
            Err(_) => anyhow::bail!("a receiving thread panicked"),
        }
    }
    Ok(exit::OK)
}
