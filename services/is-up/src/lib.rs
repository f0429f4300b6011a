//! transhumus-is-up: decides whether each AGV is up and pushes `is_up` for it.
//!
//! An AGV is up while the `last_seen_agv` value the trajectory publishes for it keeps *changing*: the
//! freshness is the time since that value last changed, measured on this process's own monotonic clock
//! ([`std::time::Instant`], passed in as `now`). The timestamp is compared only with its previous value,
//! never with this machine's wall clock, so the clock that wrote it may be hours off and no NTP
//! synchronisation is needed (the original of code source 2-15 subtracted it from `datetime.now()`).
//! The AGV is also down when no state at all came from the trajectory for the timeout.
//!
//! This crate is not the AGV-side watchdog (stopping the AGV when the bus goes quiet).
//!
//! # Layout
//! - [`Watch`]: the pure core (states and `now` in, `is_up` values to push out).
//! - [`cli`]: the flags of the `is-up` binary, and [`parse_seconds`] for its durations.
//! - [`service`]: the loop on the bus (subscribe, observe, push), called by the binary.

pub mod cli;
pub mod service;

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use transhumus_proto::{HostId, Snapshot, Timestamp};

pub use cli::parse_seconds;

/// How long without a change of `last_seen_agv` (or without any state) before an AGV is down.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(2);
/// How often every host's `is_up` is pushed even when it did not change.
pub const DEFAULT_PERIOD: Duration = Duration::from_millis(200);

/// What is known about one AGV.
#[derive(Debug, Clone, Default)]
struct HostWatch {
    /// The last `last_seen_agv` value read on the bus.
    seen: Option<Timestamp>,
    /// When (our clock) that value last changed to a real time; `None` until a change was observed.
    changed_at: Option<Instant>,
    /// The value last returned by [`Watch::due`].
    pushed: Option<bool>,
}

/// The pure core: feed it published states and the current time, ask it what to push.
#[derive(Debug, Clone)]
pub struct Watch {
    timeout: Duration,
    period: Duration,
    last_state: Option<Instant>,
    last_push: Option<Instant>,
    hosts: BTreeMap<HostId, HostWatch>,
}

impl Watch {
    /// Watches `hosts`; an AGV is down after `timeout` without change, all are pushed every `period`.
    pub fn new(hosts: &[HostId], timeout: Duration, period: Duration) -> Watch {
        Watch {
            timeout,
            period,
            last_state: None,
            last_push: None,
            hosts: hosts.iter().map(|&h| (h, HostWatch::default())).collect(),
        }
    }

    /// Takes in one published state received at `now`.
    ///
    /// The first value read for a host is only remembered: it proves nothing about when it was written.
    /// A change back to the epoch (a restarted trajectory's "never seen") is not a sign of life either.
    pub fn observe(&mut self, snapshot: &Snapshot, now: Instant) {
        self.last_state = Some(now);
        for (host, watch) in &mut self.hosts {
            let Some(state) = snapshot.agvs.get(host) else {
                continue;
            };
            let value = state.last_seen_agv;
            if watch.seen.is_some_and(|old| old != value) && value != Timestamp::EPOCH {
                watch.changed_at = Some(now);
            }
            watch.seen = Some(value);
        }
    }

    /// Whether `host` is up at `now` (false for a host not watched).
    pub fn is_up(&self, host: HostId, now: Instant) -> bool {
        let fresh =
            |t: Option<Instant>| t.is_some_and(|t| now.saturating_duration_since(t) < self.timeout);
        fresh(self.last_state) && self.hosts.get(&host).is_some_and(|w| fresh(w.changed_at))
    }

    /// The `is_up` values to push at `now`: every host when a period has passed since the last full
    /// push, otherwise only the hosts whose value changed since it was last returned.
    pub fn due(&mut self, now: Instant) -> Vec<(HostId, bool)> {
        let full = self
            .last_push
            .is_none_or(|t| now.saturating_duration_since(t) >= self.period);
        if full {
            self.last_push = Some(now);
        }
        let up: Vec<(HostId, bool)> = self
            .hosts
            .keys()
            .map(|&h| (h, self.is_up(h, now)))
            .collect();
        let mut out = Vec::new();
        for (host, value) in up {
            let Some(watch) = self.hosts.get_mut(&host) else {
                continue;
            };
            if full || watch.pushed != Some(value) {
                watch.pushed = Some(value);
                out.push((host, value));
            }
        }
        out
    }

    /// The hosts watched.
    pub fn hosts(&self) -> impl Iterator<Item = HostId> + '_ {
        self.hosts.keys().copied()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::AgvState;

    fn snapshot(stamps: &[(HostId, &str)]) -> Snapshot {
        let mut s = Snapshot::default();
        for &(host, stamp) in stamps {
            let mut state = AgvState::new(host);
            state.last_seen_agv = Timestamp::parse(stamp).expect("test literal");
            s.agvs.insert(host, state);
        }
        s
    }

    fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    #[test]
    fn up_while_the_timestamp_changes_even_from_a_clock_hours_off() {
        let t0 = Instant::now();
        let mut watch = Watch::new(&[3], DEFAULT_TIMEOUT, DEFAULT_PERIOD);
        // The AGV's clock is in 2015, hours and years from ours: only its changes count.
        watch.observe(&snapshot(&[(3, "2015-05-05 03:00:00.000")]), t0);
        assert!(!watch.is_up(3, t0), "a first value proves nothing");
        let mut now = t0;
        for i in 1..=50 {
            now = t0 + ms(100 * i);
            let stamp = format!("2015-05-05 03:00:{:02}.{:03}", i / 10, (i % 10) * 100);
            watch.observe(&snapshot(&[(3, stamp.as_str())]), now);
            assert!(watch.is_up(3, now));
        }
        assert!(watch.is_up(3, now + ms(1_900)));
    }

    #[test]
    fn a_frozen_timestamp_turns_false_after_the_timeout() {
        let t0 = Instant::now();
        let mut watch = Watch::new(&[2], DEFAULT_TIMEOUT, DEFAULT_PERIOD);
        watch.observe(&snapshot(&[(2, "2016-01-01 00:00:00.0")]), t0);
        watch.observe(&snapshot(&[(2, "2016-01-01 00:00:00.1")]), t0 + ms(100));
        // The trajectory keeps publishing, but the AGV stopped reporting.
        for i in 2..40 {
            let now = t0 + ms(100 * i);
            watch.observe(&snapshot(&[(2, "2016-01-01 00:00:00.1")]), now);
            assert_eq!(watch.is_up(2, now), i < 21, "at {} ms", 100 * i);
        }
    }

    #[test]
    fn no_state_from_the_trajectory_is_down() {
        let t0 = Instant::now();
        let mut watch = Watch::new(&[3], DEFAULT_TIMEOUT, DEFAULT_PERIOD);
        watch.observe(&snapshot(&[(3, "2016-01-01 00:00:00.0")]), t0);
        watch.observe(&snapshot(&[(3, "2016-01-01 00:00:01.0")]), t0 + ms(100));
        assert!(watch.is_up(3, t0 + ms(2_000)));
        assert!(!watch.is_up(3, t0 + ms(2_100)));
        assert!(!Watch::new(&[3], DEFAULT_TIMEOUT, DEFAULT_PERIOD).is_up(3, t0));
    }

    #[test]
    fn a_reset_to_the_epoch_is_no_sign_of_life() {
        let t0 = Instant::now();
        let mut watch = Watch::new(&[3], DEFAULT_TIMEOUT, DEFAULT_PERIOD);
        watch.observe(&snapshot(&[(3, "2016-01-01 00:00:00.0")]), t0);
        watch.observe(&snapshot(&[(3, "1970-01-01 00:00:00")]), t0 + ms(100));
        assert!(!watch.is_up(3, t0 + ms(100)));
        // ...but the AGV reporting again after the restart is.
        watch.observe(&snapshot(&[(3, "2016-01-01 00:00:05.0")]), t0 + ms(200));
        assert!(watch.is_up(3, t0 + ms(200)));
    }

    #[test]
    fn hosts_are_independent_and_missing_ones_stay_down() {
        let t0 = Instant::now();
        let mut watch = Watch::new(&[2, 3, 4], DEFAULT_TIMEOUT, DEFAULT_PERIOD);
        watch.observe(
            &snapshot(&[(2, "2016-01-01 00:00:00.0"), (3, "2016-01-01 00:00:00.0")]),
            t0,
        );
        watch.observe(
            &snapshot(&[(2, "2016-01-01 00:00:00.1"), (3, "2016-01-01 00:00:00.0")]),
            t0 + ms(100),
        );
        let now = t0 + ms(100);
        assert!(watch.is_up(2, now));
        assert!(!watch.is_up(3, now));
        assert!(!watch.is_up(4, now));
        assert!(!watch.is_up(9, now));
    }

    #[test]
    fn pushes_every_period_and_at_once_on_change() {
        let t0 = Instant::now();
        let mut watch = Watch::new(&[2, 3], DEFAULT_TIMEOUT, ms(200));
        assert_eq!(watch.due(t0), vec![(2, false), (3, false)]);
        assert_eq!(watch.due(t0 + ms(50)), vec![]);
        watch.observe(&snapshot(&[(2, "2016-01-01 00:00:00.0")]), t0 + ms(60));
        watch.observe(&snapshot(&[(2, "2016-01-01 00:00:00.1")]), t0 + ms(70));
        assert_eq!(
            watch.due(t0 + ms(70)),
            vec![(2, true)],
            "a change goes at once"
        );
        assert_eq!(watch.due(t0 + ms(100)), vec![]);
        assert_eq!(
            watch.due(t0 + ms(200)),
            vec![(2, true), (3, false)],
            "full push each period"
        );
        assert_eq!(watch.due(t0 + ms(2_100)), vec![(2, false), (3, false)]);
    }
}
