//! transhumus-offroad-service: the *offroad* planner (`transhumus-offroad`) on the bus.
//!
//! The binary `offroad-service` subscribes to the trajectory's state, and every period turns the latest
//! one into a [`transhumus_offroad::planner::PlannerInput`] (poses, wind, visitors, shocks,
//! operator stops, each judged fresh on this process's own clock), runs the planner and pushes
//! the wheel orders of every piano, plus the room's `offroad` view for the dashboard about once a
//! second. See README.md for the wire fields and the staleness rules.
//!
//! # Layout
//! - [`cli`]: the flags;
//! - [`decode`]: reading a published frame leniently (bad parts skipped and reported);
//! - [`tracker`]: freshness on one clock, shock pairing, the planner's input;
//! - [`orders`]: orders → per-piano patches (per-piano operator stop);
//! - [`view`]: the room view (outline, potentials, heat maps) as JSON;
//! - [`service`]: the pure core tying them together, one tick per planner step.

pub mod cli;
pub mod decode;
pub mod orders;
pub mod service;
pub mod tracker;
pub mod view;

/// Counts events and lets one log line through per `every_s` seconds.
#[derive(Debug, Clone)]
pub struct RateLimit {
    every_s: f64,
    last_s: Option<f64>,
    suppressed: u64,
}

impl RateLimit {
    /// At most one line per `every_s` seconds.
    pub fn new(every_s: f64) -> RateLimit {
        RateLimit {
            every_s,
            last_s: None,
            suppressed: 0,
        }
    }

    /// Whether to log an event at `now_s`; `Some(n)`: yes, `n` similar events were not logged since
    /// the last line.
    pub fn allow(&mut self, now_s: f64) -> Option<u64> {
        if self.last_s.is_none_or(|t| now_s - t >= self.every_s) {
            self.last_s = Some(now_s);
            Some(std::mem::take(&mut self.suppressed))
        } else {
            self.suppressed += 1;
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_limit_counts_what_it_hides() {
        let mut limit = RateLimit::new(5.0);
        assert_eq!(limit.allow(0.0), Some(0));
        assert_eq!(limit.allow(1.0), None);
        assert_eq!(limit.allow(4.9), None);
        assert_eq!(limit.allow(5.0), Some(2));
        assert_eq!(limit.allow(6.0), None);
    }
}
