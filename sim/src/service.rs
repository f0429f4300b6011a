//! The `sim` service: subscribe to the trajectory, step the simulator every wall period, push what the
//! AGVs and the localisation system would report.
//!
//! This module owns the sockets and reads the clock; everything it decides with is in the pure
//! [`Inbox`], [`crate::Simulator`] and [`crate::Watchdog`].

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use transhumus_bus::{Bus, BusError, Shutdown};
use transhumus_proto::{HostId, Snapshot, Timestamp};

use crate::platform::{AgvCommand, AgvStatus};
use crate::simulator::{Simulator, TimeScale};
use crate::watchdog::{Watchdog, ORDER_TIMEOUT};

/// Default wall-clock period of the loop (the trajectory's own period).
pub const DEFAULT_PERIOD: Duration = Duration::from_millis(100);

/// Longest wait on the subscriber before looking at the clock again.
const POLL: Duration = Duration::from_millis(20);

/// A late tick integrates at most this many periods, so a paused process does not jump on resume.
const MAX_LAG_PERIODS: u32 = 5;

/// Minimum time between two warnings of the same kind.
const WARN_EVERY: Duration = Duration::from_secs(10);

/// How the service runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    /// Wall-clock time between two steps (and two pushes).
    pub period: Duration,
    /// Simulated seconds per wall second.
    pub speed: TimeScale,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            period: DEFAULT_PERIOD,
            speed: TimeScale::REAL_TIME,
        }
    }
}

/// The latest targets each simulated AGV received, and its watchdog. Pure: `now` is passed in.
#[derive(Debug, Clone)]
pub struct Inbox {
    latest: BTreeMap<HostId, AgvCommand>,
    watchdog: Watchdog,
}

impl Inbox {
    /// An inbox for `hosts`, none of which has received anything yet.
    pub fn new(hosts: impl IntoIterator<Item = HostId>, timeout: Duration) -> Inbox {
        Inbox {
            latest: hosts.into_iter().map(|h| (h, AgvCommand::none())).collect(),
            watchdog: Watchdog::new(timeout),
        }
    }

    /// Takes the targets of the simulated hosts from a published state received at `now`; hosts the
    /// snapshot does not mention keep their previous targets (and their watchdog keeps running).
    pub fn receive(&mut self, snapshot: &Snapshot, now: Instant) {
        for (host, command) in &mut self.latest {
            if let Some(state) = snapshot.agvs.get(host) {
                *command = AgvCommand::from_state(state, false);
                self.watchdog.feed(*host, now);
            }
        }
    }

    /// The command each host executes at `now`, marked stale where its watchdog tripped.
    pub fn commands(&self, now: Instant) -> BTreeMap<HostId, AgvCommand> {
        self.latest
            .iter()
            .map(|(host, c)| (*host, c.with_stale(self.watchdog.stale(*host, now))))
            .collect()
    }
}

/// Runs the simulation until `shutdown` is requested. Never blocks on the bus.
///
/// Each tick steps the simulator by the wall time since the previous tick times `config.speed` (capped
/// at a few periods), then pushes one patch per host. Fails only when a socket cannot be created.
pub fn run(
    config: &Config,
    mut sim: Simulator,
    bus: &Bus,
    shutdown: &Shutdown,
) -> Result<(), BusError> {
    let subscriber = bus.subscriber()?;
    let pusher = bus.pusher()?;
    let mut inbox = Inbox::new(sim.hosts(), ORDER_TIMEOUT);
    let mut statuses: BTreeMap<HostId, AgvStatus> = BTreeMap::new();
    let mut warned: Option<Instant> = None;
    let max_lag = config.period * MAX_LAG_PERIODS;
    let mut last_tick = Instant::now();
    let mut next_tick = last_tick;
    while !shutdown.requested() {
        let now = Instant::now();
        if now < next_tick {
            match subscriber.recv((next_tick - now).min(POLL)) {
                Ok(Some(snapshot)) => inbox.receive(&snapshot, Instant::now()),
                Ok(None) => {}
                // A stop signal interrupts the poll (EINTR): not worth a warning.
                Err(_) if shutdown.requested() => {}
                Err(e) => {
                    warn_every(&mut warned, || {
                        tracing::warn!("ignored a published state: {e}")
                    });
                }
            }
            continue;
        }
        let elapsed = now.saturating_duration_since(last_tick).min(max_lag);
        last_tick = now;
        next_tick += config.period;
        if next_tick <= now {
            next_tick = now + config.period;
        }
        sim.step(
            &inbox.commands(now),
            elapsed.as_secs_f64() * config.speed.factor(),
        );
        let stamp = Timestamp::now_local();
        for reading in sim.readings() {
            let host = reading.host;
            if statuses.insert(host, reading.status) != Some(reading.status) {
                tracing::info!(host, status = reading.status.as_str(), "status changed");
            }
            if let Err(e) = pusher.send(host, &reading.to_patch(stamp)) {
                warn_every(&mut warned, || {
                    tracing::warn!(host, "patch not pushed: {e}")
                });
            }
        }
    }
    tracing::info!(dropped = pusher.dropped(), "stopping");
    Ok(())
}

fn warn_every(last: &mut Option<Instant>, log: impl FnOnce()) {
    if last.is_none_or(|t| t.elapsed() >= WARN_EVERY) {
        log();
        *last = Some(Instant::now());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use transhumus_proto::AgvState;

    #[test]
    fn inbox_keeps_latest_targets_and_trips_per_host() {
        let t0 = Instant::now();
        let mut inbox = Inbox::new([2, 3], ORDER_TIMEOUT);
        assert!(inbox.commands(t0).values().all(|c| c.stale));

        let mut state = AgvState::new(2);
        state.vt = [5.0; 3];
        state.stop = true;
        let mut snapshot = Snapshot {
            trajectory: "test".into(),
            agvs: BTreeMap::from([(2, state), (9, AgvState::new(9))]),
        };
        inbox.receive(&snapshot, t0);
        let c = inbox.commands(t0 + Duration::from_millis(500));
        assert_eq!(c.len(), 2, "host 9 is not simulated here");
        assert!(!c[&2].stale && c[&2].flags.stop && c[&2].vt == [5.0; 3]);
        assert!(c[&3].stale);

        // Host 2 disappears from the snapshots: it keeps its targets until the watchdog trips.
        snapshot.agvs.remove(&2);
        inbox.receive(&snapshot, t0 + Duration::from_millis(900));
        let c = inbox.commands(t0 + Duration::from_millis(1500));
        assert!(c[&2].stale && c[&2].vt == [5.0; 3]);
    }
}
