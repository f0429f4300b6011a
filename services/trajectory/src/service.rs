//! The trajectory's loop on real sockets and the wall clock: drain, tick, publish, save.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use transhumus_bus::{BusError, Hub, RefusalLog, Shutdown};
use transhumus_proto::auth::{Allowlist, ClientPolicy};
use transhumus_proto::wire::Target;
use transhumus_proto::HostId;

use crate::audit::Audit;
use crate::persist;
use crate::trajectory::{Rejection, Trajectory};

/// How the loop runs.
#[derive(Debug, Clone)]
pub struct LoopConfig {
    /// Publish period (wall clock).
    pub period: Duration,
    /// Simulated seconds per wall second (1 on site; the simulator's `--speed` in simulation).
    pub speed: f64,
    /// Where the maps and state are kept; `None` keeps nothing.
    pub state_file: Option<PathBuf>,
    /// How often the state file is rewritten (wall clock).
    pub save_every: Duration,
    /// The client keys of an authenticated bus and what each may push; `None` on a plaintext bus
    /// (every sender has every right).
    pub clients: Option<Allowlist>,
    /// Logged once a minute while set: why this bus is exposed (a non-loopback bind without keys).
    pub insecure_warning: Option<String>,
}

/// Counters of one run, for logs and benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LoopStats {
    /// Frames merged.
    pub accepted: u64,
    /// Frames refused.
    pub rejected: u64,
    /// Periodic publications.
    pub ticks: u64,
    /// Extra publications for safety commands.
    pub urgent: u64,
    /// Frames refused because their sender's key may not change what they name.
    pub unauthorised: u64,
}

/// Logs a refused frame through the rate-limited refusal log: the first of each kind at once, then one
/// line per kind per interval with the count, so a flood of bad patches cannot flood the log.
fn log_rejection(log: &mut RefusalLog, rejection: &Rejection, sender: &str) {
    log.refuse(
        &format!("{} from {sender}", rejection.kind()),
        format_args!("{rejection}"),
    );
}

/// Saves the state file, logging (not failing) on error: the loop must go on.
pub fn save_state(trajectory: &Trajectory, config: &LoopConfig) {
    if let Some(path) = &config.state_file {
        if let Err(e) = persist::save(path, &trajectory.saved()) {
            tracing::error!("cannot save state: {e}");
        }
    }
}

/// Runs the central loop until `shutdown`, then saves the state one last time.
///
/// Every period: the frames that arrived are merged (all of them, however many), the strategy runs, and
/// the state is published. A `stop` or a change of `is_up` is published as soon as it is merged, not at
/// the next period. With an `audit` socket, every frame handled is republished there with its verdict
/// and sender.
pub fn run(
    trajectory: &mut Trajectory,
    hub: &Hub,
    audit: Option<&Audit>,
    config: &LoopConfig,
    shutdown: &Shutdown,
) -> Result<LoopStats, BusError> {
    let mut stats = LoopStats::default();
    let mut rejects = RefusalLog::default();
    let policies: Option<HashMap<String, ClientPolicy>> = config.clients.as_ref().map(|list| {
        list.clients()
            .map(|(_, policy)| (policy.name.clone(), policy.clone()))
            .collect()
    });
    let mut last_insecure_warning: Option<Instant> = None;
    let mut last_tick = Instant::now();
    let mut next_tick = last_tick + config.period;
    let mut last_save = last_tick;
    let started = last_tick;
    let clock = move || started.elapsed().as_secs_f64();
    hub.publish(&trajectory.publication(clock()).encode())?;
    while !shutdown.requested() {
        let now = Instant::now();
        if let Some(warning) = &config.insecure_warning {
            if last_insecure_warning
                .is_none_or(|t| now.duration_since(t) >= Duration::from_secs(60))
            {
                tracing::warn!("{warning}");
                last_insecure_warning = Some(now);
            }
        }
        if now >= next_tick {
            let elapsed = now.duration_since(last_tick).min(config.period * 5);
            last_tick = now;
            trajectory.tick(elapsed.as_secs_f64() * config.speed);
            hub.publish(&trajectory.publication(clock()).encode())?;
            stats.ticks += 1;
            next_tick += config.period;
            if next_tick <= now {
                next_tick = now + config.period;
            }
            if now.duration_since(last_save) >= config.save_every {
                save_state(trajectory, config);
                last_save = now;
            }
            continue;
        }
        if !hub.wait_input((next_tick - now).min(Duration::from_millis(50)))? {
            continue;
        }
        rejects.flush();
        // The publish deadline is checked before every frame: however large or many the frames, the
        // next state goes out on time and a stop request is seen within one frame.
        while Instant::now() < next_tick && !shutdown.requested() {
            let Some(inbound) = hub.try_recv_from()? else {
                break;
            };
            let sender = match (&policies, &inbound.client) {
                (None, _) => Ok(None),
                (Some(policies), Some(name)) => policies.get(name).map(Some).ok_or(name),
                // libzmq only delivers authenticated messages on a CURVE bus; refuse anything else.
                (Some(_), None) => Err(&String::new()),
            };
            let who = inbound
                .client
                .as_deref()
                .or(inbound.peer.as_deref())
                .unwrap_or("an unknown peer");
            let results = match sender {
                Ok(policy) => trajectory
                    .handle_frames_as(&inbound.bytes, policy)
                    .unwrap_or_else(|unreadable| vec![Err(unreadable)]),
                Err(name) => vec![Err(Rejection::Unauthorised(
                    transhumus_proto::auth::AuthError::Unknown {
                        client: name.clone(),
                    },
                ))],
            };
            if let Some(audit) = audit {
                audit.record_all(&inbound, &results)?;
            }
            // Safety news is published once per frame, after all of a batch is merged.
            let mut urgent: Vec<HostId> = Vec::new();
            for result in results {
                match result {
                    Ok(accepted) => {
                        stats.accepted += 1;
                        if let (true, Target::Host(host)) = (accepted.urgent, accepted.target) {
                            if !urgent.contains(&host) {
                                urgent.push(host);
                            }
                        }
                    }
                    Err(rejection) => {
                        stats.rejected += 1;
                        if matches!(rejection, Rejection::Unauthorised(_)) {
                            stats.unauthorised += 1;
                        }
                        log_rejection(&mut rejects, &rejection, who);
                    }
                }
            }
            if !urgent.is_empty() {
                hub.publish(&trajectory.publication(clock()).encode())?;
                stats.urgent += 1;
                for host in urgent {
                    let state = trajectory.state(host);
                    tracing::info!(
                        host,
                        stop = state.is_some_and(|s| s.stop),
                        is_up = state.is_some_and(|s| s.is_up),
                        "safety change published at once"
                    );
                }
            }
        }
    }
    save_state(trajectory, config);
    Ok(stats)
}
