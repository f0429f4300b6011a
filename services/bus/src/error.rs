//! What can go wrong on the bus ([`BusError`]), shared by the sockets and their monitors.

use transhumus_proto::wire::SnapshotError;

/// What can go wrong on the bus.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// A ZeroMQ call failed.
    #[error("{what}: {source}")]
    Zmq {
        /// What was being done ("bind tcp://*:1337").
        what: String,
        /// libzmq's error.
        source: zmq::Error,
    },
    /// The outgoing queue is full (the trajectory is away or slower than us): the message was dropped.
    #[error("outgoing queue full, message dropped (is the trajectory running?)")]
    QueueFull,
    /// A published frame could not be decoded.
    #[error(transparent)]
    Snapshot(#[from] SnapshotError),
}

pub(crate) fn zmq_err(what: impl Into<String>) -> impl FnOnce(zmq::Error) -> BusError {
    let what = what.into();
    move |source| BusError::Zmq { what, source }
}
