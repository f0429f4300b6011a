//! The `sim` service: subscribe to the trajectory, step the simulator every wall period, push what the
//! AGVs and the localisation system would report (and, on an offroad site, the pianos and the
//! cameras).
//!
//! This module owns the sockets and reads the clock; everything it decides with is in the pure
//! [`Inbox`], [`PianoInbox`], [`crate::Simulator`], [`crate::Watchdog`], [`crate::PianoWorld`] and
//! [`crate::VisitorWalk`].

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use transhumus_bus::{config_error, exit, exit_error, Bus, BusError, Shutdown};
use transhumus_proto::{HostId, Snapshot, Timestamp};

use crate::pianos::{PianoEvent, PianoOrders, PianoWorld};
use crate::platform::{AgvCommand, AgvStatus};
use crate::simulator::{Simulator, TimeScale};
use crate::visitors::VisitorWalk;
use crate::watchdog::{Watchdog, ORDER_TIMEOUT};

/// Default wall-clock period of the loop (the trajectory's own period).
pub const DEFAULT_PERIOD: Duration = Duration::from_millis(100);

/// Longest wait on the subscriber before looking at the clock again.
const POLL: Duration = Duration::from_millis(20);

/// A late tick integrates at most this many periods, so a paused process does not jump on resume.
const MAX_LAG_PERIODS: u32 = 5;

/// Minimum time between two warnings of the same kind.
const WARN_EVERY: Duration = Duration::from_secs(10);

/// Wall-clock time between two pushes of the visitors (the cameras' rate), whatever `--period` is.
pub const VISITORS_PERIOD: Duration = Duration::from_millis(100);

/// What one `sim` process simulates.
#[derive(Debug, Clone)]
pub struct Sims {
    /// The trees (AGVs), if the site has any among the hosts asked for.
    pub trees: Option<Simulator>,
    /// The offroad pianos, if the site has an `[offroad]` table and pianos among the hosts asked for.
    pub pianos: Option<PianoWorld>,
    /// The offroad room's visitors, unless `--visitors 0`.
    pub visitors: Option<VisitorWalk>,
}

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

/// The latest orders each simulated piano found in the published state. Pure.
#[derive(Debug, Clone, Default)]
pub struct PianoInbox {
    latest: BTreeMap<HostId, PianoOrders>,
}

impl PianoInbox {
    /// An inbox for the pianos `hosts`, none of which has orders yet.
    pub fn new(hosts: impl IntoIterator<Item = HostId>) -> PianoInbox {
        PianoInbox {
            latest: hosts
                .into_iter()
                .map(|h| (h, PianoOrders::none()))
                .collect(),
        }
    }

    /// Takes the orders of the simulated pianos from a published state; pianos the snapshot does not
    /// mention keep their previous orders (whose `orders_at` then stops changing).
    pub fn receive(&mut self, snapshot: &Snapshot) {
        for (host, orders) in &mut self.latest {
            if let Some(state) = snapshot.agvs.get(host) {
                *orders = PianoOrders::from_state(state);
            }
        }
    }

    /// The latest orders, by piano.
    pub fn orders(&self) -> &BTreeMap<HostId, PianoOrders> {
        &self.latest
    }
}

/// What the `sim` binary runs: sets up the simulated platforms, pianos and visitors from the flags
/// (exit 78 when they do not fit the site), connects to the bus and runs [`run`] until `shutdown`.
pub fn serve(args: &crate::cli::Args, shutdown: &Shutdown) -> anyhow::Result<u8> {
    let seed = args.seed.unwrap_or_else(rand::random);
    let sims = args
        .setup(seed)
        .map_err(|e| config_error(format!("cannot start the simulation: {e}")))?;
    for (host, p) in sims.trees.iter().flat_map(|sim| sim.platforms()) {
        let (x, y, a) = (p.pose.x, p.pose.y, p.pose.heading);
        tracing::info!(host, x, y, a, "simulating AGV from its start pose");
    }
    for reading in sims.pianos.iter().flat_map(|world| world.readings()) {
        let (host, x, y, a) = (
            reading.host,
            reading.pose.x,
            reading.pose.y,
            reading.pose.heading,
        );
        tracing::info!(
            host,
            piano = reading.name,
            x,
            y,
            a,
            "simulating piano from its start pose"
        );
    }
    if let Some(walk) = &sims.visitors {
        tracing::info!(visitors = walk.count(), "simulating visitors");
    }
    let config = args.config();
    tracing::info!(
        site = args.site,
        speed = config.speed.factor(),
        period = ?config.period,
        seed,
        pose_noise = args.pose_noise,
        main = args.bus.main,
        "sim starting"
    );
    let Some(bus) = args.bus.connect(shutdown) else {
        return Ok(exit::OK);
    };
    run(&config, sims, &bus, shutdown)
        .map_err(|e| exit_error(exit::UNAVAILABLE, format!("bus failure: {e}")))?;
    Ok(exit::OK)
}

/// Runs the simulation until `shutdown` is requested. Never blocks on the bus.
///
/// Each tick steps the simulator by the wall time since the previous tick times `config.speed` (capped
/// at a few periods), then pushes one patch per host (trees and pianos). The visitors are pushed every
/// [`VISITORS_PERIOD`]. Fails only when a socket cannot be created.
pub fn run(config: &Config, sims: Sims, bus: &Bus, shutdown: &Shutdown) -> Result<(), BusError> {
    let Sims {
        trees: mut sim,
        mut pianos,
        visitors,
    } = sims;
    let subscriber = bus.subscriber()?;
    let pusher = bus.pusher()?;
    let mut inbox = Inbox::new(sim.iter().flat_map(|s| s.hosts()), ORDER_TIMEOUT);
    let mut piano_inbox = PianoInbox::new(pianos.iter().flat_map(|w| w.hosts()));
    let mut statuses: BTreeMap<HostId, AgvStatus> = BTreeMap::new();
    let mut piano_statuses: BTreeMap<HostId, String> = BTreeMap::new();
    let mut warned: Option<Instant> = None;
    let max_lag = config.period * MAX_LAG_PERIODS;
    let mut last_tick = Instant::now();
    let mut next_tick = last_tick;
    let mut next_visitors = last_tick;
    // Simulated seconds since start (the visitors walk on it).
    let mut sim_s = 0.0;
    while !shutdown.requested() {
        let now = Instant::now();
        if let Some(walk) = &visitors {
            if now >= next_visitors {
                let since_tick = now.saturating_duration_since(last_tick).min(max_lag);
                let at_s = sim_s + since_tick.as_secs_f64() * config.speed.factor();
                if let Err(e) = pusher.send_room(&walk.patch(at_s, Timestamp::now_local())) {
                    warn_every(&mut warned, || tracing::warn!("visitors not pushed: {e}"));
                }
                next_visitors += VISITORS_PERIOD;
                if next_visitors <= now {
                    next_visitors = now + VISITORS_PERIOD;
                }
            }
        }
        if now < next_tick {
            match subscriber.recv((next_tick - now).min(POLL)) {
                Ok(Some(snapshot)) => {
                    inbox.receive(&snapshot, Instant::now());
                    piano_inbox.receive(&snapshot);
                }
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
        let dt = elapsed.as_secs_f64() * config.speed.factor();
        sim_s += dt;
        if let Some(sim) = &mut sim {
            sim.step(&inbox.commands(now), dt);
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
        if let Some(world) = &mut pianos {
            for event in world.step(dt, piano_inbox.orders(), now) {
                log_event(&event);
            }
            let stamp = Timestamp::now_local();
            for reading in world.readings() {
                let host = reading.host;
                let status = reading.status.text();
                if piano_statuses.get(&host) != Some(&status) {
                    tracing::info!(host, piano = reading.name, status, "piano status changed");
                    piano_statuses.insert(host, status);
                }
                if let Err(e) = pusher.send(host, &reading.to_patch(stamp)) {
                    warn_every(&mut warned, || {
                        tracing::warn!(host, "piano patch not pushed: {e}")
                    });
                }
            }
        }
    }
    tracing::info!(dropped = pusher.dropped(), "stopping");
    Ok(())
}

fn log_event(event: &PianoEvent) {
    match event {
        PianoEvent::WallShock { host } => tracing::info!(host, "shock: piano against a wall"),
        PianoEvent::PianoShock { a, b } => tracing::info!(a, b, "shock: two pianos in contact"),
        PianoEvent::Fell { host, area } => tracing::error!(
            host,
            area,
            "piano fell into a forbidden area: the planner let it in (must never happen); it stays stopped"
        ),
    }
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
            room: Default::default(),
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

    #[test]
    fn piano_inbox_keeps_the_latest_orders_of_its_pianos() {
        let mut inbox = PianoInbox::new([21, 22]);
        assert!(inbox.orders().values().all(|o| *o == PianoOrders::none()));
        let mut state = AgvState::new(21);
        state.wheels = Some([1.0, 2.0]);
        state.stop = true;
        state.orders_at = Timestamp::parse("2014-06-01 10:00:00.1");
        let mut snapshot = Snapshot {
            trajectory: "test".into(),
            agvs: BTreeMap::from([(21, state), (2, AgvState::new(2))]),
            ..Snapshot::default()
        };
        inbox.receive(&snapshot);
        let orders = inbox.orders();
        assert_eq!(orders.len(), 2, "host 2 is not a simulated piano");
        let o = orders[&21];
        assert!(o.stop && o.orders_at.is_some());
        assert_eq!(o.wheels.map(|w| (w.left, w.right)), Some((1.0, 2.0)));
        assert_eq!(orders[&22], PianoOrders::none());
        snapshot.agvs.remove(&21);
        inbox.receive(&snapshot);
        assert_eq!(inbox.orders()[&21], o, "kept while absent");
    }
}
