//! The trajectory's ZAP handler (ZeroMQ RFC 27): libzmq asks it, for every CURVE handshake on the
//! PULL and PUB sockets, whether the client's public key may connect, and under which name.
//!
//! A key that is not in the allowlist is refused on both sockets; a viewer key is refused on PULL
//! (it may only read). The accepted key's name becomes the connection's `User-Id`, which libzmq
//! attaches to every message, so the trajectory knows who sent each patch.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use transhumus_proto::auth::{Allowlist, Role};

use crate::error::BusError;
use crate::refusals::RefusalLog;

/// ZAP domain set on the trajectory's PULL socket.
pub(crate) const PULL_DOMAIN: &str = "transhumus-pull";
/// ZAP domain set on the trajectory's PUB socket.
pub(crate) const PUB_DOMAIN: &str = "transhumus-pub";

const ZAP_ENDPOINT: &str = "inproc://zeromq.zap.01";

/// What the handler answers to one request.
#[derive(Debug, PartialEq, Eq)]
pub(crate) enum Verdict {
    /// Accepted, under this user id.
    Accept(String),
    /// Refused, with the status text.
    Refuse(String),
}

/// Decides one CURVE handshake: pure, so it is unit-tested without sockets.
pub(crate) fn decide(
    clients: &Allowlist,
    domain: &str,
    mechanism: &[u8],
    client_key_z85: Option<&str>,
) -> Verdict {
    if mechanism != b"CURVE" {
        return Verdict::Refuse(format!(
            "mechanism {} is not allowed: this bus requires CURVE",
            String::from_utf8_lossy(mechanism)
        ));
    }
    let Some(policy) = client_key_z85.and_then(|k| clients.by_key(k)) else {
        return Verdict::Refuse("unknown client key".into());
    };
    if domain == PULL_DOMAIN && policy.role == Role::Viewer {
        return Verdict::Refuse(format!(
            "`{}` is a viewer key: it may not push",
            policy.name
        ));
    }
    Verdict::Accept(policy.name.clone())
}

/// Owner's end of the handler thread; dropping it stops the thread.
pub(crate) struct ZapHandle {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Drop for ZapHandle {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// Binds the ZAP endpoint in `context` and answers requests in a thread until dropped. Must run
/// before the CURVE server sockets bind.
pub(crate) fn spawn(context: &zmq::Context, clients: Allowlist) -> Result<ZapHandle, BusError> {
    let socket = context.socket(zmq::REP).map_err(|source| BusError::Zmq {
        what: "create zap socket".into(),
        source,
    })?;
    socket
        .set_linger(0)
        .and_then(|()| socket.set_rcvtimeo(200))
        .and_then(|()| socket.bind(ZAP_ENDPOINT))
        .map_err(|source| BusError::Zmq {
            what: format!("bind {ZAP_ENDPOINT}"),
            source,
        })?;
    let stop = Arc::new(AtomicBool::new(false));
    let thread_stop = stop.clone();
    let thread = std::thread::Builder::new()
        .name("zap".into())
        .spawn(move || serve(&socket, &clients, &thread_stop))
        .map_err(|_| BusError::Zmq {
            what: "spawn zap thread".into(),
            source: zmq::Error::ENOMEM,
        })?;
    Ok(ZapHandle {
        stop,
        thread: Some(thread),
    })
}

fn serve(socket: &zmq::Socket, clients: &Allowlist, stop: &AtomicBool) {
    let mut refusals = RefusalLog::default();
    while !stop.load(Ordering::Relaxed) {
        let frames = match socket.recv_multipart(0) {
            Ok(frames) => frames,
            Err(zmq::Error::EAGAIN | zmq::Error::EINTR) => {
                refusals.flush();
                continue;
            }
            Err(_) => return,
        };
        // version, request id, domain, address, identity, mechanism, credentials...
        if frames.len() < 6 {
            // A malformed request cannot be answered in the protocol; libzmq never sends one.
            continue;
        }
        let domain = String::from_utf8_lossy(&frames[2]).into_owned();
        let address = String::from_utf8_lossy(&frames[3]).into_owned();
        let key = frames
            .get(6)
            .filter(|k| k.len() == 32)
            .and_then(|k| zmq::z85_encode(k).ok());
        let verdict = decide(clients, &domain, &frames[5], key.as_deref());
        let (code, text, user) = match &verdict {
            Verdict::Accept(name) => {
                tracing::debug!(client = %name, %address, %domain, "client authenticated");
                ("200", "OK".to_owned(), name.clone())
            }
            Verdict::Refuse(reason) => {
                refusals.refuse(
                    &format!("bus connection from {address}"),
                    format_args!("{reason} (socket {domain})"),
                );
                ("400", reason.clone(), String::new())
            }
        };
        let reply: [&[u8]; 6] = [
            b"1.0",
            &frames[1],
            code.as_bytes(),
            text.as_bytes(),
            user.as_bytes(),
            b"",
        ];
        if socket.send_multipart(reply, 0).is_err() {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OPERATOR: &str = "rq:rM>}U?@Lns47E1%kR.o@n%FcmmsL/@{H8]yf7";
    const VIEWER: &str = "JTKVSB%%)wK0E.X)V>+}o?pNmC{O&4W4b!Ni{Lh6";

    fn clients() -> Allowlist {
        Allowlist::parse(&format!(
            "[[client]]\nname = \"ws-bridge\"\npublic = \"{OPERATOR}\"\nrole = \"operator\"\n\
             [[client]]\nname = \"screen\"\npublic = \"{VIEWER}\"\nrole = \"viewer\"\n"
        ))
        .expect("allowlist")
    }

    #[test]
    fn listed_keys_get_their_name_and_viewers_only_read() {
        let c = clients();
        assert_eq!(
            decide(&c, PULL_DOMAIN, b"CURVE", Some(OPERATOR)),
            Verdict::Accept("ws-bridge".into())
        );
        assert_eq!(
            decide(&c, PUB_DOMAIN, b"CURVE", Some(VIEWER)),
            Verdict::Accept("screen".into())
        );
        assert!(matches!(
            decide(&c, PULL_DOMAIN, b"CURVE", Some(VIEWER)),
            Verdict::Refuse(r) if r.contains("viewer")
        ));
    }

    #[test]
    fn unknown_keys_and_other_mechanisms_are_refused() {
        let c = clients();
        let stranger = "Yne@$w-vo<fVvi]a<NY6T1ed:M$fCG*[IaLV{hID";
        assert_eq!(
            decide(&c, PUB_DOMAIN, b"CURVE", Some(stranger)),
            Verdict::Refuse("unknown client key".into())
        );
        assert!(matches!(
            decide(&c, PULL_DOMAIN, b"NULL", None),
            Verdict::Refuse(_)
        ));
        assert!(matches!(
            decide(&c, PULL_DOMAIN, b"PLAIN", None),
            Verdict::Refuse(_)
        ));
    }
}
