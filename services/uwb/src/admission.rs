//! Who may feed uwb, and when a feed's connection ends. Pure: the instants are passed in.
//!
//! The Ubisense port is the localisation of every tree: whoever feeds it moves the trees' believed
//! poses. So a connection is taken only from an allowed address ([`FeedRules::allow_from`]); it does
//! not replace a live feed (a new connection is refused while the current one still sends records,
//! so a forged feed cannot take over); and a connection is closed when it goes silent for the feed
//! timeout, or when it sends bytes but no record that reads for the garbage timeout (a flood).

use std::net::IpAddr;
use std::time::{Duration, Instant};

/// The rules a connection to the Ubisense port is held to.
#[derive(Debug, Clone, PartialEq)]
pub struct FeedRules {
    /// Addresses a connection is taken from; `None` takes any (allowed only when listening on
    /// loopback, see [`crate::cli::Args::allow_from`]).
    pub allow_from: Option<Vec<IpAddr>>,
    /// A feed that sends nothing for this long is dropped, and until then it is not replaced.
    pub feed_timeout: Duration,
    /// A feed that sends bytes but no record that reads for this long is dropped.
    pub garbage_timeout: Duration,
}

/// When a connection last did what.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FeedClock {
    /// When it was accepted.
    pub connected: Instant,
    /// Last byte received (or `connected`).
    pub last_data: Instant,
    /// Last record that read (or `connected`: a new connection gets the garbage timeout to send one).
    pub last_record: Instant,
}

impl FeedClock {
    /// The clock of a connection accepted at `now`.
    pub fn new(now: Instant) -> FeedClock {
        FeedClock {
            connected: now,
            last_data: now,
            last_record: now,
        }
    }
}

/// Why a new connection was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// Its address is not in `--allow-from`.
    #[error("address {0} is not in --allow-from")]
    NotAllowed(IpAddr),
    /// A live feed is connected; it is replaced only once it has been silent for the feed timeout.
    #[error("a live feed is connected; it is replaced only after {0:?} of silence")]
    LiveFeed(Duration),
}

/// Why a connection was closed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Ending {
    /// Nothing received for the feed timeout.
    #[error("silent for {0:?}")]
    Silent(Duration),
    /// Bytes received but no record that reads for the garbage timeout.
    #[error("no record that reads for {0:?}, only garbage")]
    Garbage(Duration),
}

impl FeedRules {
    /// Whether `peer` is in the allow list (any when there is none).
    pub fn allowed(&self, peer: IpAddr) -> bool {
        let peer = peer.to_canonical();
        self.allow_from
            .as_ref()
            .is_none_or(|list| list.iter().any(|a| a.to_canonical() == peer))
    }

    /// Whether a connection from `peer` at `now` is taken, given the current feed's clock.
    pub fn admit(
        &self,
        peer: IpAddr,
        current: Option<&FeedClock>,
        now: Instant,
    ) -> Result<(), Refusal> {
        if !self.allowed(peer) {
            return Err(Refusal::NotAllowed(peer));
        }
        match current {
            Some(clock) if self.ending(clock, now).is_none() => {
                Err(Refusal::LiveFeed(self.feed_timeout))
            }
            _ => Ok(()),
        }
    }

    /// Whether the connection with `clock` is over at `now`.
    pub fn ending(&self, clock: &FeedClock, now: Instant) -> Option<Ending> {
        if now.saturating_duration_since(clock.last_data) > self.feed_timeout {
            return Some(Ending::Silent(self.feed_timeout));
        }
        // Bytes came after the last record, and no record for the garbage timeout.
        if clock.last_data > clock.last_record
            && now.saturating_duration_since(clock.last_record) > self.garbage_timeout
        {
            return Some(Ending::Garbage(self.garbage_timeout));
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rules(allow: Option<Vec<&str>>) -> FeedRules {
        FeedRules {
            allow_from: allow.map(|l| l.iter().map(|a| a.parse().expect("ip")).collect()),
            feed_timeout: Duration::from_secs(5),
            garbage_timeout: Duration::from_secs(2),
        }
    }

    fn ip(text: &str) -> IpAddr {
        text.parse().expect("ip")
    }

    #[test]
    fn only_allowed_addresses_are_taken() {
        let now = Instant::now();
        let r = rules(Some(vec!["127.0.0.2", "::1"]));
        assert_eq!(r.admit(ip("127.0.0.2"), None, now), Ok(()));
        assert_eq!(r.admit(ip("::ffff:127.0.0.2"), None, now), Ok(()));
        assert_eq!(r.admit(ip("::1"), None, now), Ok(()));
        assert_eq!(
            r.admit(ip("127.0.0.1"), None, now),
            Err(Refusal::NotAllowed(ip("127.0.0.1")))
        );
        assert!(rules(None).allowed(ip("10.1.2.3")));
    }

    #[test]
    fn a_live_feed_is_replaced_only_once_silent() {
        let t0 = Instant::now();
        let r = rules(None);
        let mut clock = FeedClock::new(t0);
        let s = Duration::from_secs;
        clock.last_data = t0 + s(3);
        clock.last_record = t0 + s(3);
        assert_eq!(
            r.admit(ip("127.0.0.1"), Some(&clock), t0 + s(4)),
            Err(Refusal::LiveFeed(s(5)))
        );
        assert_eq!(r.ending(&clock, t0 + s(8)), None);
        assert_eq!(r.ending(&clock, t0 + s(9)), Some(Ending::Silent(s(5))));
        assert_eq!(r.admit(ip("127.0.0.1"), Some(&clock), t0 + s(9)), Ok(()));
    }

    #[test]
    fn a_feed_of_garbage_ends_after_the_garbage_timeout() {
        let t0 = Instant::now();
        let r = rules(None);
        let ms = Duration::from_millis;
        let mut clock = FeedClock::new(t0);
        clock.last_data = t0 + ms(2500);
        assert_eq!(r.ending(&clock, t0 + ms(1900)), None);
        assert_eq!(
            r.ending(&clock, t0 + ms(2600)),
            Some(Ending::Garbage(Duration::from_secs(2)))
        );
        // Garbage ends the connection, so a new one may replace it.
        assert_eq!(
            r.admit(ip("127.0.0.1"), Some(&clock), t0 + ms(2600)),
            Ok(())
        );
        // Records among the garbage keep it.
        clock.last_record = t0 + ms(2400);
        assert_eq!(r.ending(&clock, t0 + ms(2600)), None);
        // A connected feed that is quiet (no bytes) is not garbage.
        let quiet = FeedClock::new(t0);
        assert_eq!(r.ending(&quiet, t0 + ms(4000)), None);
    }
}
