//! The thin TCP adapter: owns the stream to the controller, sends one command, gathers its reply.
//!
//! Framing (the protocol has no terminator): a reply is complete once bytes stopped arriving for
//! `reply_gap` and [`parse_reply`] accepts them; a prefix it calls incomplete is waited for until
//! `reply_timeout`. Leftover bytes (a late reply) are discarded before each command.

use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::{Duration, Instant};

use transhumus_agv_protocol::{parse_reply, Command, Reply, ReplyError};

/// Default quiet time that ends a reply.
pub const DEFAULT_REPLY_GAP: Duration = Duration::from_millis(30);
/// Default longest wait for a whole reply.
pub const DEFAULT_REPLY_TIMEOUT: Duration = Duration::from_secs(1);
/// Default longest wait for the TCP connection.
pub const DEFAULT_CONNECT_TIMEOUT: Duration = Duration::from_secs(2);
/// A reply longer than this is garbage.
pub const MAX_REPLY_LEN: usize = 1024;

/// Why one exchange with the controller failed.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The socket failed.
    #[error("connection to the AGV controller failed: {0}")]
    Io(#[from] std::io::Error),
    /// The controller closed the connection.
    #[error("the AGV controller closed the connection")]
    Closed,
    /// No byte of the reply came in time.
    #[error("no reply to {command}() within {timeout:?}")]
    Timeout {
        /// The command sent.
        command: &'static str,
        /// How long the driver waited.
        timeout: Duration,
    },
    /// Only part of a reply came in time.
    #[error("partial reply to {command}() after {timeout:?}: {preview:?}")]
    Partial {
        /// The command sent.
        command: &'static str,
        /// How long the driver waited.
        timeout: Duration,
        /// What arrived.
        preview: String,
    },
    /// The reply is not of the expected shape (the connection is kept).
    #[error("{command}(): {source}")]
    Unreadable {
        /// The command sent.
        command: &'static str,
        /// What the parser said.
        source: ReplyError,
    },
}

impl LinkError {
    /// Whether the connection must be dropped and made again (a late or half reply would otherwise be
    /// read as the answer to the next command).
    pub fn needs_reconnect(&self) -> bool {
        !matches!(self, LinkError::Unreadable { .. })
    }
}

/// Reply timing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timing {
    /// Quiet time that ends a reply.
    pub reply_gap: Duration,
    /// Longest wait for a whole reply.
    pub reply_timeout: Duration,
}

impl Default for Timing {
    fn default() -> Self {
        Timing {
            reply_gap: DEFAULT_REPLY_GAP,
            reply_timeout: DEFAULT_REPLY_TIMEOUT,
        }
    }
}

/// An open connection to the controller.
#[derive(Debug)]
pub struct Link {
    stream: TcpStream,
    timing: Timing,
    buffer: Vec<u8>,
}

impl Link {
    /// Connects within `connect_timeout`.
    pub fn connect(
        address: SocketAddr,
        connect_timeout: Duration,
        timing: Timing,
    ) -> std::io::Result<Link> {
        let stream = TcpStream::connect_timeout(&address, connect_timeout)?;
        stream.set_nodelay(true)?;
        stream.set_write_timeout(Some(timing.reply_timeout))?;
        Ok(Link {
            stream,
            timing,
            buffer: Vec::with_capacity(128),
        })
    }

    /// Sends `command` and returns its parsed reply.
    pub fn transact(&mut self, command: &Command) -> Result<Reply, LinkError> {
        self.discard_leftovers()?;
        self.stream.write_all(&command.encode())?;
        let name = command.name();
        let timeout = self.timing.reply_timeout;
        let deadline = Instant::now() + timeout;
        self.buffer.clear();
        let mut chunk = [0u8; 256];
        loop {
            let now = Instant::now();
            let left = deadline.saturating_duration_since(now);
            let wait = if self.buffer.is_empty() {
                left
            } else {
                self.timing.reply_gap.min(left)
            };
            // A zero read timeout means "block forever" to the OS: keep at least a millisecond.
            self.stream
                .set_read_timeout(Some(wait.max(Duration::from_millis(1))))?;
            match self.stream.read(&mut chunk) {
                Ok(0) => return Err(LinkError::Closed),
                Ok(n) => {
                    self.buffer.extend_from_slice(&chunk[..n]);
                    if self.buffer.len() > MAX_REPLY_LEN {
                        return Err(LinkError::Partial {
                            command: name,
                            timeout,
                            preview: preview(&self.buffer),
                        });
                    }
                }
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    if !self.buffer.is_empty() {
                        match parse_reply(command.expects(), &self.buffer) {
                            Ok(reply) => return Ok(reply),
                            Err(ReplyError::Incomplete) => {}
                            Err(source) => {
                                return Err(LinkError::Unreadable {
                                    command: name,
                                    source,
                                })
                            }
                        }
                    }
                    if Instant::now() >= deadline {
                        return Err(if self.buffer.is_empty() {
                            LinkError::Timeout {
                                command: name,
                                timeout,
                            }
                        } else {
                            LinkError::Partial {
                                command: name,
                                timeout,
                                preview: preview(&self.buffer),
                            }
                        });
                    }
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(LinkError::Io(e)),
            }
        }
    }

    fn discard_leftovers(&mut self) -> Result<(), LinkError> {
        self.stream.set_nonblocking(true)?;
        let mut chunk = [0u8; 256];
        let result = loop {
            match self.stream.read(&mut chunk) {
                Ok(0) => break Err(LinkError::Closed),
                Ok(n) => tracing::debug!(bytes = n, "discarded a late reply"),
                Err(e) if e.kind() == ErrorKind::WouldBlock => break Ok(()),
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => break Err(LinkError::Io(e)),
            }
        };
        self.stream.set_nonblocking(false)?;
        result
    }
}

fn preview(bytes: &[u8]) -> String {
    String::from_utf8_lossy(&bytes[..bytes.len().min(60)]).into_owned()
}

/// Reconnection delays: doubling from `min` up to `max`, back to `min` after a success. Pure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Backoff {
    min: Duration,
    max: Duration,
    next: Duration,
}

impl Backoff {
    /// Delays from `min` to `max` (`max` is raised to `min` if smaller).
    pub fn new(min: Duration, max: Duration) -> Backoff {
        Backoff {
            min,
            max: max.max(min),
            next: min,
        }
    }

    /// The delay before the next attempt (each call doubles the following one).
    pub fn next_delay(&mut self) -> Duration {
        let delay = self.next;
        self.next = (self.next * 2).min(self.max);
        delay
    }

    /// A connection succeeded.
    pub fn reset(&mut self) {
        self.next = self.min;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::TcpListener;

    #[test]
    fn backoff_doubles_and_resets() {
        let mut b = Backoff::new(Duration::from_millis(500), Duration::from_secs(3));
        let delays: Vec<_> = (0..5).map(|_| b.next_delay().as_millis()).collect();
        assert_eq!(delays, vec![500, 1000, 2000, 3000, 3000]);
        b.reset();
        assert_eq!(b.next_delay(), Duration::from_millis(500));
    }

    /// A fake controller answering each command with the next scripted reply, written in pieces.
    fn serve(script: Vec<Vec<&'static [u8]>>) -> SocketAddr {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
        let address = listener.local_addr().expect("address");
        std::thread::spawn(move || {
            let Ok((mut stream, _)) = listener.accept() else {
                return;
            };
            for pieces in script {
                let mut buf = [0u8; 256];
                if stream.read(&mut buf).unwrap_or(0) == 0 {
                    return;
                }
                for piece in pieces {
                    let _ = stream.write_all(piece);
                    std::thread::sleep(Duration::from_millis(10));
                }
            }
            std::thread::sleep(Duration::from_millis(500));
        });
        address
    }

    fn link(address: SocketAddr) -> Link {
        let timing = Timing {
            reply_gap: Duration::from_millis(40),
            reply_timeout: Duration::from_millis(300),
        };
        Link::connect(address, Duration::from_secs(1), timing).expect("connect")
    }

    #[test]
    fn replies_in_pieces_are_gathered_and_garbage_is_reported() {
        let address = serve(vec![
            vec![b"-, 1.0, 0.5, ", b"2.0, 0.5, 3.0, 0.", b"5"],
            vec![b"-"],
            vec![b"+4, kill switch armed"],
            vec![b"\x00\xffgarbage"],
            vec![b"-, 1.0"],
        ]);
        let mut l = link(address);
        let Reply::Measured(m) = l
            .transact(&Command::GetSpeedAndPosition)
            .expect("measurement")
        else {
            panic!("not a measurement")
        };
        assert_eq!(m.speed, [1.0, 2.0, 3.0]);
        assert_eq!(m.cumulative, [0.5; 3]);
        assert_eq!(
            l.transact(&Command::Stop).expect("ack"),
            Reply::Ack(String::new())
        );
        assert!(matches!(
            l.transact(&Command::GetErrors),
            Ok(Reply::Refused(_))
        ));
        let garbled = l
            .transact(&Command::GetSpeedAndPosition)
            .expect_err("garbage");
        assert!(!garbled.needs_reconnect(), "{garbled}");
        let partial = l
            .transact(&Command::GetSpeedAndPosition)
            .expect_err("partial");
        assert!(matches!(partial, LinkError::Partial { .. }), "{partial:?}");
        assert!(partial.needs_reconnect());
    }

    #[test]
    fn silence_is_a_timeout_and_a_close_is_reported() {
        let address = serve(vec![vec![]]);
        let mut l = link(address);
        let e = l.transact(&Command::GetErrors).expect_err("silent");
        assert!(matches!(e, LinkError::Timeout { .. }), "{e:?}");
        std::thread::sleep(Duration::from_millis(600));
        let e = l.transact(&Command::GetErrors).expect_err("closed");
        assert!(e.needs_reconnect(), "{e:?}");
    }
}
