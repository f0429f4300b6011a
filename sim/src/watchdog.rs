//! The AGV-side watchdog: a platform whose targets stopped coming must not keep driving on old ones.
//!
//! Pure: the caller passes `now` (wall-clock [`Instant`]s, since liveness is about real time even when
//! the simulation runs faster).

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use transhumus_proto::HostId;

/// How long an AGV keeps executing its last targets without fresh ones (wall-clock).
pub const ORDER_TIMEOUT: Duration = Duration::from_secs(1);

/// When each host last received fresh targets.
#[derive(Debug, Clone)]
pub struct Watchdog {
    timeout: Duration,
    fed: BTreeMap<HostId, Instant>,
}

impl Watchdog {
    /// A watchdog tripping `timeout` after the last fresh targets; every host starts tripped.
    pub fn new(timeout: Duration) -> Watchdog {
        Watchdog {
            timeout,
            fed: BTreeMap::new(),
        }
    }

    /// Records that `host` received fresh targets at `now`.
    pub fn feed(&mut self, host: HostId, now: Instant) {
        self.fed.insert(host, now);
    }

    /// Whether `host` has had no fresh targets for longer than the timeout (or never had any).
    pub fn stale(&self, host: HostId, now: Instant) -> bool {
        self.fed
            .get(&host)
            .is_none_or(|fed| now.saturating_duration_since(*fed) > self.timeout)
    }
}

impl Default for Watchdog {
    fn default() -> Self {
        Watchdog::new(ORDER_TIMEOUT)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trips_after_the_timeout_and_resets_on_feed() {
        let t0 = Instant::now();
        let mut dog = Watchdog::default();
        assert!(dog.stale(2, t0), "never fed is stale");
        dog.feed(2, t0);
        assert!(!dog.stale(2, t0 + Duration::from_millis(999)));
        assert!(!dog.stale(2, t0 + ORDER_TIMEOUT));
        assert!(dog.stale(2, t0 + Duration::from_millis(1001)));
        assert!(dog.stale(3, t0), "hosts are independent");
        dog.feed(2, t0 + Duration::from_secs(5));
        assert!(!dog.stale(2, t0 + Duration::from_millis(5500)));
        // A clock read before the feed (threads racing) is not stale.
        assert!(!dog.stale(2, t0));
    }
}
