//! The four roles of the mesh on libzmq: [`Pusher`], [`Subscriber`], and the trajectory's [`Hub`]
//! (PULL + PUB).
//!
//! Every socket gets the options that give the mesh its reliability properties (see the crate README):
//! short reconnect intervals, ZMTP heartbeats, a maximum message size, bounded queues and a bounded linger.

use std::cell::{Cell, RefCell};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use transhumus_proto::auth::{Allowlist, Z85Key};
use transhumus_proto::wire::{encode_push, Patch, Snapshot};
use transhumus_proto::HostId;

use crate::error::zmq_err;
pub use crate::error::BusError;
use crate::keys::KeyPair;
use crate::monitor::{spawn_monitor, MonitorHandle, Role};
use crate::zap;

/// Default port of the trajectory's PULL socket (inputs).
pub const DEFAULT_PULL_PORT: u16 = 1337;
/// Default port of the trajectory's PUB socket (state).
pub const DEFAULT_PUB_PORT: u16 = 1338;
/// Default port of the trajectory's audit PUB socket (every pushed frame, merged or refused, with its
/// sender; see `transhumus_proto::audit`).
pub const DEFAULT_AUDIT_PORT: u16 = 1339;
/// Messages an audit or recording socket queues per peer: a burst of patches is kept, not conflated.
pub const RECORDING_QUEUE: i32 = 10_000;
/// Default largest accepted message, bytes (1 MiB): what every subscriber accepts.
pub const DEFAULT_MAX_MESSAGE_SIZE: i64 = 1 << 20;
/// Default largest patch the trajectory's PULL socket accepts, bytes (256 KiB): a patch is small, and a
/// peer announcing a larger frame is disconnected before anything is allocated.
pub const DEFAULT_MAX_PATCH_SIZE: i64 = 256 << 10;
/// Default bytes the trajectory's PULL socket may hold per pusher connection (32 MiB): its queue length
/// is this divided by the largest patch, so a flood of large frames is bounded in memory, not only in
/// message count.
pub const DEFAULT_PULL_QUEUE_BYTES: i64 = 32 << 20;
/// A client socket that lost its connection and that libzmq does not retry (a protocol error: an
/// oversized message, a refused CURVE handshake) is re-created after this long.
pub const ABANDONED_AFTER: Duration = Duration::from_millis(800);
/// Longest wait between two re-creations of a socket that keeps failing (a wrong key).
pub const RECREATE_BACKOFF_MAX: Duration = Duration::from_secs(30);

/// How a bus authenticates and encrypts its connections.
#[derive(Debug, Clone, Default)]
pub enum Security {
    /// No authentication, no encryption: the original Python modules' bus. Anybody who reaches the
    /// ports may push anything; keep it on loopback.
    #[default]
    Plain,
    /// A client (a module, a tool): CURVE with its own key pair, trusting only the trajectory's key.
    Client {
        /// This client's key pair (its name is how the trajectory knows it).
        own: KeyPair,
        /// The trajectory's public key.
        server: Z85Key,
    },
    /// The trajectory: CURVE server with its key pair, accepting only the listed client keys.
    Server {
        /// The trajectory's key pair.
        own: KeyPair,
        /// The client keys it accepts and what each may do.
        clients: Allowlist,
    },
}

impl Security {
    /// Whether connections are authenticated.
    pub fn is_authenticated(&self) -> bool {
        !matches!(self, Security::Plain)
    }
}

/// Socket options shared by every role. The defaults are the ones the property tests prove.
#[derive(Debug, Clone)]
pub struct BusOptions {
    /// Largest message accepted from a peer, bytes; a peer sending more is disconnected.
    pub max_message_size: i64,
    /// Messages a pusher queues while the trajectory is away or slow; beyond it sends are refused.
    pub push_queue: i32,
    /// Messages the trajectory holds for one subscriber before dropping new ones.
    pub publish_queue: i32,
    /// Messages the trajectory's PULL socket buffers per pusher.
    pub pull_queue: i32,
    /// How long a closing socket keeps trying to deliver what it accepted.
    pub linger: Duration,
    /// First reconnection delay after a peer went away.
    pub reconnect: Duration,
    /// Longest reconnection delay (back-off cap).
    pub reconnect_max: Duration,
    /// Interval of ZMTP heartbeats (PING) on every connection.
    pub heartbeat: Duration,
    /// A connection whose peer answered no heartbeat for this long is dropped and re-dialled.
    pub heartbeat_timeout: Duration,
    /// libzmq I/O threads of the context (the trajectory uses 2 so a flood of pushes does not delay
    /// publishing).
    pub io_threads: i32,
    /// Authentication and encryption of every connection.
    pub security: Security,
}

impl BusOptions {
    /// A PULL queue length (messages per connection) that holds at most `bytes` of the largest
    /// accepted message: the queue is bounded in bytes, whatever the peer sends.
    pub fn pull_queue_for(bytes: i64, max_message_size: i64) -> i32 {
        let n = bytes / max_message_size.max(1);
        i32::try_from(n.clamp(16, 100_000)).unwrap_or(16)
    }
}

impl Default for BusOptions {
    fn default() -> Self {
        BusOptions {
            max_message_size: DEFAULT_MAX_MESSAGE_SIZE,
            push_queue: 10_000,
            publish_queue: 8,
            pull_queue: 100_000,
            linger: Duration::from_millis(1_000),
            reconnect: Duration::from_millis(100),
            reconnect_max: Duration::from_millis(500),
            heartbeat: Duration::from_millis(500),
            heartbeat_timeout: Duration::from_millis(1_500),
            io_threads: 1,
            security: Security::Plain,
        }
    }
}

/// Where the trajectory is: its host and ports.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoints {
    /// Host name or address of the trajectory (`--main`).
    pub main: String,
    /// Port of its PULL socket.
    pub pull_port: u16,
    /// Port of its PUB socket.
    pub pub_port: u16,
}

impl Default for Endpoints {
    fn default() -> Self {
        Endpoints {
            main: "127.0.0.1".to_owned(),
            pull_port: DEFAULT_PULL_PORT,
            pub_port: DEFAULT_PUB_PORT,
        }
    }
}

impl Endpoints {
    /// URL a pusher connects to.
    pub fn push_url(&self) -> String {
        format!("tcp://{}:{}", bracket(&self.main), self.pull_port)
    }
    /// URL a subscriber connects to.
    pub fn sub_url(&self) -> String {
        format!("tcp://{}:{}", bracket(&self.main), self.pub_port)
    }
}

/// The URL a server socket binds: port 0 asks libzmq for an ephemeral port (`tcp://host:*`); the
/// bound one is read back with [`bound_port`].
fn bind_url(bind: &str, port: u16) -> String {
    if port == 0 {
        format!("tcp://{}:*", bracket(bind))
    } else {
        format!("tcp://{}:{}", bracket(bind), port)
    }
}

/// The port a bound socket listens on (from libzmq's last endpoint, `tcp://host:port`).
fn bound_port(socket: &zmq::Socket) -> Option<u16> {
    let endpoint = socket.get_last_endpoint().ok()?.ok()?;
    endpoint.rsplit(':').next()?.parse().ok()
}

fn bracket(host: &str) -> String {
    if host.contains(':') && !host.starts_with('[') {
        format!("[{host}]")
    } else {
        host.to_owned()
    }
}

fn millis(d: Duration) -> i32 {
    i32::try_from(d.as_millis()).unwrap_or(i32::MAX)
}

/// One process's handle on the bus: a ZeroMQ context plus the options and endpoints.
///
/// Dropping the last socket and the `Bus` waits up to [`BusOptions::linger`] for queued messages to go.
#[derive(Clone)]
pub struct Bus {
    context: zmq::Context,
    /// Socket options for every socket made from this bus.
    pub options: BusOptions,
    /// Where the trajectory is.
    pub endpoints: Endpoints,
}

impl Bus {
    /// A bus reaching the trajectory at `endpoints`.
    pub fn new(endpoints: Endpoints, options: BusOptions) -> Bus {
        let context = zmq::Context::new();
        if options.io_threads > 1 {
            // Only fails for a negative count, which the field's users never pass.
            let _ = context.set_io_threads(options.io_threads);
        }
        Bus {
            context,
            options,
            endpoints,
        }
    }

    fn socket(&self, kind: zmq::SocketType, what: &str) -> Result<zmq::Socket, BusError> {
        let o = &self.options;
        let socket = self
            .context
            .socket(kind)
            .map_err(zmq_err(format!("create {what} socket")))?;
        let set =
            |r: zmq::Result<()>, opt: &str| r.map_err(zmq_err(format!("set {opt} on {what}")));
        set(socket.set_linger(millis(o.linger)), "linger")?;
        set(socket.set_maxmsgsize(o.max_message_size), "maxmsgsize")?;
        set(
            socket.set_reconnect_ivl(millis(o.reconnect)),
            "reconnect_ivl",
        )?;
        set(
            socket.set_reconnect_ivl_max(millis(o.reconnect_max)),
            "reconnect_ivl_max",
        )?;
        set(
            socket.set_heartbeat_ivl(millis(o.heartbeat)),
            "heartbeat_ivl",
        )?;
        set(
            socket.set_heartbeat_timeout(millis(o.heartbeat_timeout)),
            "heartbeat_timeout",
        )?;
        set(
            socket.set_heartbeat_ttl(millis(o.heartbeat_timeout)),
            "heartbeat_ttl",
        )?;
        set(socket.set_handshake_ivl(2_000), "handshake_ivl")?;
        set(socket.set_tcp_keepalive(1), "tcp_keepalive")?;
        match &o.security {
            Security::Plain => {}
            Security::Client { own, server } if kind != zmq::PULL && kind != zmq::PUB => {
                set(
                    socket.set_curve_serverkey(server.as_str().as_bytes()),
                    "curve_serverkey",
                )?;
                set(
                    socket.set_curve_publickey(own.public.as_str().as_bytes()),
                    "curve_publickey",
                )?;
                set(
                    socket.set_curve_secretkey(own.secret().as_bytes()),
                    "curve_secretkey",
                )?;
            }
            Security::Server { own, .. } if kind == zmq::PULL || kind == zmq::PUB => {
                set(socket.set_curve_server(true), "curve_server")?;
                set(
                    socket.set_curve_secretkey(own.secret().as_bytes()),
                    "curve_secretkey",
                )?;
                let domain = if kind == zmq::PULL {
                    zap::PULL_DOMAIN
                } else {
                    zap::PUB_DOMAIN
                };
                set(socket.set_zap_domain(domain), "zap_domain")?;
            }
            Security::Client { .. } | Security::Server { .. } => {}
        }
        Ok(socket)
    }

    fn connect_push(&self) -> Result<Connection, BusError> {
        let socket = self.socket(zmq::PUSH, "push")?;
        socket
            .set_sndhwm(self.options.push_queue)
            .map_err(zmq_err("set sndhwm on push"))?;
        let url = self.endpoints.push_url();
        let monitor = spawn_monitor(&self.context, &socket, Role::Pusher, &url)?;
        socket
            .connect(&url)
            .map_err(zmq_err(format!("connect push to {url}")))?;
        Ok(Connection { socket, monitor })
    }

    fn connect_sub(&self, feed: Feed) -> Result<Connection, BusError> {
        let socket = self.socket(zmq::SUB, "sub")?;
        match feed {
            Feed::Latest => socket
                .set_conflate(true)
                .map_err(zmq_err("set conflate on sub"))?,
            Feed::Every { .. } => socket
                .set_rcvhwm(RECORDING_QUEUE)
                .map_err(zmq_err("set rcvhwm on sub"))?,
        }
        socket
            .set_subscribe(b"")
            .map_err(zmq_err("subscribe on sub"))?;
        let url = match feed {
            Feed::Latest => self.endpoints.sub_url(),
            Feed::Every { port } => Endpoints {
                pub_port: port,
                ..self.endpoints.clone()
            }
            .sub_url(),
        };
        let monitor = spawn_monitor(&self.context, &socket, Role::Subscriber, &url)?;
        socket
            .connect(&url)
            .map_err(zmq_err(format!("connect sub to {url}")))?;
        Ok(Connection { socket, monitor })
    }

    /// A PUSH socket connected to the trajectory's PULL socket. Never blocks, even if nobody listens yet.
    pub fn pusher(&self) -> Result<Pusher, BusError> {
        Ok(Pusher {
            link: Box::new(Link::new(
                self.clone(),
                self.connect_push()?,
                Role::Pusher,
                Feed::Latest,
            )),
            dropped: Arc::new(AtomicU64::new(0)),
        })
    }

    /// A SUB socket connected to the trajectory's PUB socket, subscribed to everything.
    ///
    /// It keeps only the newest state (`ZMQ_CONFLATE`): a reader that falls behind skips stale states
    /// instead of queueing them, and the trajectory never waits for it.
    pub fn subscriber(&self) -> Result<Subscriber, BusError> {
        Ok(Subscriber {
            link: Box::new(Link::new(
                self.clone(),
                self.connect_sub(Feed::Latest)?,
                Role::Subscriber,
                Feed::Latest,
            )),
        })
    }

    /// A SUB socket connected to the PUB socket on `port` of the trajectory's host that keeps every
    /// message (up to [`RECORDING_QUEUE`] queued), for the recorder and the audit: nothing is
    /// conflated away.
    pub fn recording_subscriber(&self, port: u16) -> Result<Subscriber, BusError> {
        let feed = Feed::Every { port };
        Ok(Subscriber {
            link: Box::new(Link::new(
                self.clone(),
                self.connect_sub(feed)?,
                Role::Subscriber,
                feed,
            )),
        })
    }

    /// A PUB socket bound on `bind`:`port` with this bus's server-side security (on a CURVE bus it is
    /// checked by the ZAP handler of this bus's [`Hub`], which must be open), queueing `queue`
    /// messages per subscriber. The trajectory's audit socket; `replay`'s own state socket.
    pub fn publisher(&self, bind: &str, port: u16, queue: i32) -> Result<Publisher, BusError> {
        let socket = self.socket(zmq::PUB, "pub")?;
        socket
            .set_sndhwm(queue)
            .map_err(zmq_err("set sndhwm on pub"))?;
        let url = bind_url(bind, port);
        let monitor = spawn_monitor(&self.context, &socket, Role::Publish, &url)?;
        socket
            .bind(&url)
            .map_err(zmq_err(format!("bind pub on {url}")))?;
        Ok(Publisher { socket, monitor })
    }

    /// The trajectory's side: PULL and PUB sockets bound on `bind` (e.g. `*` or `127.0.0.1`). With
    /// [`Security::Server`], a ZAP handler accepts only the allowlisted keys. A port of 0 binds an
    /// ephemeral port ([`Hub::ports`] tells which).
    pub fn hub(&self, bind: &str) -> Result<Hub, BusError> {
        let zap = match &self.options.security {
            Security::Server { clients, .. } => Some(zap::spawn(&self.context, clients.clone())?),
            _ => None,
        };
        let pull = self.socket(zmq::PULL, "pull")?;
        pull.set_rcvhwm(self.options.pull_queue)
            .map_err(zmq_err("set rcvhwm on pull"))?;
        let publish = self.socket(zmq::PUB, "pub")?;
        publish
            .set_sndhwm(self.options.publish_queue)
            .map_err(zmq_err("set sndhwm on pub"))?;
        let pull_url = bind_url(bind, self.endpoints.pull_port);
        let pub_url = bind_url(bind, self.endpoints.pub_port);
        let pull_monitor = spawn_monitor(&self.context, &pull, Role::Pull, &pull_url)?;
        let pub_monitor = spawn_monitor(&self.context, &publish, Role::Publish, &pub_url)?;
        pull.bind(&pull_url)
            .map_err(zmq_err(format!("bind pull on {pull_url}")))?;
        publish
            .bind(&pub_url)
            .map_err(zmq_err(format!("bind pub on {pub_url}")))?;
        Ok(Hub {
            pull,
            publish,
            _monitors: [pull_monitor, pub_monitor],
            _zap: zap,
        })
    }
}

/// What a SUB socket keeps.
#[derive(Debug, Clone, Copy)]
enum Feed {
    /// Only the newest state, on the trajectory's state port.
    Latest,
    /// Every message, on this port.
    Every { port: u16 },
}

/// One client socket and its monitor.
struct Connection {
    socket: zmq::Socket,
    monitor: MonitorHandle,
}

/// A client socket that re-creates itself when libzmq gave up on it: after a protocol error (an
/// oversized frame, a refused CURVE handshake) libzmq closes the connection for good, and the module
/// would stay deaf (or mute) until restarted. Re-created with back-off, and reported.
struct Link {
    bus: Bus,
    role: Role,
    feed: Feed,
    current: RefCell<Connection>,
    recreations: Cell<u64>,
    next_attempt: Cell<Instant>,
    backoff: Cell<Duration>,
}

impl Link {
    fn new(bus: Bus, connection: Connection, role: Role, feed: Feed) -> Link {
        Link {
            bus,
            role,
            feed,
            current: RefCell::new(connection),
            recreations: Cell::new(0),
            next_attempt: Cell::new(Instant::now()),
            backoff: Cell::new(ABANDONED_AFTER),
        }
    }

    /// Re-creates the socket if libzmq abandoned it long enough ago and the back-off allows.
    fn maintain(&self) {
        let abandoned = self.current.borrow().monitor.abandoned_for();
        let Some(abandoned) = abandoned else {
            if self.current.borrow().monitor.connected() {
                self.backoff.set(ABANDONED_AFTER);
            }
            return;
        };
        let now = Instant::now();
        if abandoned < ABANDONED_AFTER || now < self.next_attempt.get() {
            return;
        }
        let fresh = match self.role {
            Role::Pusher => self.bus.connect_push(),
            _ => self.bus.connect_sub(self.feed),
        };
        match fresh {
            Ok(connection) => {
                *self.current.borrow_mut() = connection;
                self.recreations.set(self.recreations.get() + 1);
                tracing::warn!(
                    socket = self.role.name(),
                    recreations = self.recreations.get(),
                    "bus socket re-created: libzmq had dropped the connection for good (an oversized \
                     message, or a refused CURVE handshake: check the keys)"
                );
            }
            Err(e) => tracing::warn!(
                socket = self.role.name(),
                "cannot re-create bus socket: {e}"
            ),
        }
        let backoff = self.backoff.get();
        self.next_attempt.set(now + backoff);
        self.backoff.set((backoff * 2).min(RECREATE_BACKOFF_MAX));
    }
}

/// One frame received on the trajectory's PULL socket, with who sent it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Inbound {
    /// The frame's bytes.
    pub bytes: Vec<u8>,
    /// The name of the sender's key (CURVE bus); `None` on a plaintext bus.
    pub client: Option<String>,
    /// The sender's IP address as libzmq saw it.
    pub peer: Option<String>,
}

/// Sends patches to the trajectory.
pub struct Pusher {
    // Boxed: a link holds the bus's options (keys included), and callers keep pushers in enums.
    link: Box<Link>,
    dropped: Arc<AtomicU64>,
}

impl Pusher {
    /// Pushes `[host, {patch}]`. Never blocks: when the queue is full the patch is dropped and counted.
    pub fn send(&self, host: HostId, patch: &Patch) -> Result<(), BusError> {
        self.send_raw(&encode_push(host, patch))
    }

    /// Pushes `["room", {patch}]`: fields of the room shared by the site (wind, visitors, planner views).
    pub fn send_room(&self, patch: &Patch) -> Result<(), BusError> {
        self.send_raw(&transhumus_proto::wire::encode_room_push(patch))
    }

    /// Pushes an already encoded frame (tools and tests).
    pub fn send_raw(&self, frame: &[u8]) -> Result<(), BusError> {
        self.link.maintain();
        let sent = self.link.current.borrow().socket.send(frame, zmq::DONTWAIT);
        match sent {
            Ok(()) => Ok(()),
            Err(zmq::Error::EAGAIN | zmq::Error::EINTR) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
                Err(BusError::QueueFull)
            }
            Err(source) => Err(BusError::Zmq {
                what: "push".into(),
                source,
            }),
        }
    }

    /// How many patches were dropped because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Whether a connection to the trajectory is currently established (from socket events).
    pub fn connected(&self) -> bool {
        self.link.maintain();
        self.link.current.borrow().monitor.connected()
    }

    /// How many times the connection was lost (including heartbeat time-outs) on the current socket.
    pub fn disconnections(&self) -> u64 {
        self.link.current.borrow().monitor.disconnections()
    }

    /// How many times the socket was re-created after libzmq abandoned it.
    pub fn recreations(&self) -> u64 {
        self.link.recreations.get()
    }
}

/// Receives the trajectory's published states.
pub struct Subscriber {
    // Boxed: a link holds the bus's options (keys included), and callers keep subscribers in enums.
    link: Box<Link>,
}

impl Subscriber {
    /// Waits up to `timeout` for the next published frame; `None` when nothing arrived.
    pub fn recv_raw(&self, timeout: Duration) -> Result<Option<Vec<u8>>, BusError> {
        self.link.maintain();
        // Wait in slices so an abandoned socket is noticed and replaced within a long wait too.
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let slice = left.min(Duration::from_millis(250));
            if let Some(frame) = self.recv_slice(slice)? {
                return Ok(Some(frame));
            }
            if left <= slice {
                return Ok(None);
            }
            self.link.maintain();
        }
    }

    fn recv_slice(&self, timeout: Duration) -> Result<Option<Vec<u8>>, BusError> {
        let connection = self.link.current.borrow();
        let socket = &connection.socket;
        let timeout_ms = i64::try_from(timeout.as_millis()).unwrap_or(i64::MAX);
        let ready = match socket.poll(zmq::POLLIN, timeout_ms) {
            Ok(n) => n,
            // A signal (SIGTERM, SIGINT) interrupted the wait: nothing arrived, let the caller look at
            // its shutdown flag.
            Err(zmq::Error::EINTR) => return Ok(None),
            Err(source) => {
                return Err(BusError::Zmq {
                    what: "poll sub".into(),
                    source,
                })
            }
        };
        if ready == 0 {
            return Ok(None);
        }
        match socket.recv_bytes(zmq::DONTWAIT) {
            Ok(bytes) => Ok(Some(bytes)),
            Err(zmq::Error::EAGAIN | zmq::Error::EINTR) => Ok(None),
            Err(source) => Err(BusError::Zmq {
                what: "receive on sub".into(),
                source,
            }),
        }
    }

    /// Waits up to `timeout` for the next state and decodes it.
    pub fn recv(&self, timeout: Duration) -> Result<Option<Snapshot>, BusError> {
        match self.recv_raw(timeout)? {
            Some(bytes) => Ok(Some(Snapshot::decode(&bytes)?)),
            None => Ok(None),
        }
    }

    /// Whether a connection to the trajectory is currently established (from socket events).
    pub fn connected(&self) -> bool {
        self.link.maintain();
        self.link.current.borrow().monitor.connected()
    }

    /// How many times the connection was lost (including heartbeat time-outs) on the current socket.
    pub fn disconnections(&self) -> u64 {
        self.link.current.borrow().monitor.disconnections()
    }

    /// How many times the socket was re-created after libzmq abandoned it.
    pub fn recreations(&self) -> u64 {
        self.link.recreations.get()
    }
}

/// A bound PUB socket apart from the [`Hub`]'s (the audit socket, `replay`'s state socket).
pub struct Publisher {
    socket: zmq::Socket,
    monitor: MonitorHandle,
}

impl Publisher {
    /// The port actually bound (the ephemeral one when asked for port 0).
    pub fn port(&self) -> u16 {
        bound_port(&self.socket).unwrap_or(0)
    }

    /// Publishes a frame to every subscriber. Never blocks: a subscriber whose queue is full misses it.
    pub fn publish(&self, frame: &[u8]) -> Result<(), BusError> {
        match self.socket.send(frame, zmq::DONTWAIT) {
            Ok(()) | Err(zmq::Error::EAGAIN | zmq::Error::EINTR) => Ok(()),
            Err(source) => Err(BusError::Zmq {
                what: "publish".into(),
                source,
            }),
        }
    }

    /// Whether at least one subscriber is connected right now (from socket events).
    pub fn has_subscribers(&self) -> bool {
        self.monitor.connected()
    }
}

/// The trajectory's two bound sockets (and, on a CURVE bus, its ZAP handler).
pub struct Hub {
    pull: zmq::Socket,
    publish: zmq::Socket,
    _monitors: [MonitorHandle; 2],
    _zap: Option<zap::ZapHandle>,
}

impl Hub {
    /// The ports actually bound, (PULL, PUB): the configured ones, or the ephemeral ones for port 0.
    pub fn ports(&self) -> (u16, u16) {
        (
            bound_port(&self.pull).unwrap_or(0),
            bound_port(&self.publish).unwrap_or(0),
        )
    }

    /// Waits up to `timeout` for pushed input; true when at least one frame is ready.
    pub fn wait_input(&self, timeout: Duration) -> Result<bool, BusError> {
        let timeout_ms = i64::try_from(timeout.as_millis()).unwrap_or(i64::MAX);
        match self.pull.poll(zmq::POLLIN, timeout_ms) {
            Ok(n) => Ok(n > 0),
            // Interrupted by a signal: report no input so the loop checks its shutdown flag.
            Err(zmq::Error::EINTR) => Ok(false),
            Err(source) => Err(BusError::Zmq {
                what: "poll pull".into(),
                source,
            }),
        }
    }

    /// Takes one pushed frame if one is ready, without waiting.
    pub fn try_recv(&self) -> Result<Option<Vec<u8>>, BusError> {
        match self.pull.recv_bytes(zmq::DONTWAIT) {
            Ok(bytes) => Ok(Some(bytes)),
            Err(zmq::Error::EAGAIN | zmq::Error::EINTR) => Ok(None),
            Err(source) => Err(BusError::Zmq {
                what: "receive on pull".into(),
                source,
            }),
        }
    }

    /// Takes one pushed frame with its sender's key name and address, without waiting.
    pub fn try_recv_from(&self) -> Result<Option<Inbound>, BusError> {
        let mut message = match self.pull.recv_msg(zmq::DONTWAIT) {
            Ok(message) => message,
            Err(zmq::Error::EAGAIN | zmq::Error::EINTR) => return Ok(None),
            Err(source) => {
                return Err(BusError::Zmq {
                    what: "receive on pull".into(),
                    source,
                })
            }
        };
        let client = message
            .gets("User-Id")
            .filter(|u| !u.is_empty())
            .map(str::to_owned);
        let peer = message.gets("Peer-Address").map(str::to_owned);
        Ok(Some(Inbound {
            bytes: message.to_vec(),
            client,
            peer,
        }))
    }

    /// Publishes a frame to every subscriber. Never blocks: a subscriber whose queue is full misses it.
    pub fn publish(&self, frame: &[u8]) -> Result<(), BusError> {
        match self.publish.send(frame, zmq::DONTWAIT) {
            Ok(()) | Err(zmq::Error::EAGAIN | zmq::Error::EINTR) => Ok(()),
            Err(source) => Err(BusError::Zmq {
                what: "publish".into(),
                source,
            }),
        }
    }
}
