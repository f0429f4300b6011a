//! `offroad-service`: the offroad planner on the bus. See the crate docs and README.md.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use tracing::{info, warn};
use transhumus_bus::{config_error, exit, main_with, Shutdown};
use transhumus_offroad_service::cli::Cli;
use transhumus_offroad_service::decode::decode_state;
use transhumus_offroad_service::service::{Config, Service};
use transhumus_offroad_service::tracker::Freshness;
use transhumus_offroad_service::RateLimit;
use transhumus_proto::site::OffroadSite;
use transhumus_proto::Timestamp;

/// Longest wait for a state before the schedule is looked at again.
const POLL: Duration = Duration::from_millis(50);
/// At most one warning line of each kind per this many seconds.
const WARN_EVERY_S: f64 = 5.0;

fn main() -> ExitCode {
    let cli = Cli::parse();
    main_with(cli.bus.log_format, || run(&cli))
}

fn run(cli: &Cli) -> anyhow::Result<u8> {
    let shutdown = Shutdown::install().context("install signal handlers")?;
    let site = OffroadSite::load(&cli.site).map_err(config_error)?;
    let config = Config {
        period_s: cli.period.as_secs_f64(),
        view_period_s: cli.view_period.as_secs_f64(),
        field_step_m: cli.field_step,
        freshness: Freshness {
            wind_timeout_s: cli.wind_timeout.as_secs_f64(),
            visitors_timeout_s: cli.visitors_timeout.as_secs_f64(),
            silence_s: cli.silence.as_secs_f64(),
        },
        status: cli.status,
    };
    let name = site.name.clone();
    let mut service = Service::new(site, config).map_err(config_error)?;
    let Some(bus) = cli.bus.connect(&shutdown) else {
        return Ok(exit::OK);
    };
    let (pusher, subscriber) = (bus.pusher()?, bus.subscriber()?);
    info!(site = %name, pianos = ?service.hosts(), period = ?cli.period, "offroad planning");
    let start = Instant::now();
    let clock = || start.elapsed().as_secs_f64();
    let (mut bad_state, mut bad_push) =
        (RateLimit::new(WARN_EVERY_S), RateLimit::new(WARN_EVERY_S));
    let mut next_step = clock();
    while !shutdown.requested() {
        let wait = Duration::from_secs_f64((next_step - clock()).clamp(0.0, POLL.as_secs_f64()));
        match subscriber.recv_raw(wait) {
            Ok(Some(bytes)) => match decode_state(&bytes) {
                Ok(decoded) => {
                    let now = clock();
                    service.observe(&decoded.snapshot, now);
                    if !decoded.problems.is_empty() {
                        if let Some(hidden) = bad_state.allow(now) {
                            warn!(
                                hidden,
                                "parts of the published state ignored: {}",
                                decoded.problems.join("; ")
                            );
                        }
                    }
                }
                Err(e) => {
                    if let Some(hidden) = bad_state.allow(clock()) {
                        warn!(hidden, "unreadable state from the trajectory: {e}");
                    }
                }
            },
            Ok(None) => {}
            // A stop signal interrupts the poll (EINTR): not worth a warning.
            Err(_) if shutdown.requested() => {}
            Err(e) => {
                if let Some(hidden) = bad_state.allow(clock()) {
                    warn!(hidden, "receiving the state failed: {e}");
                }
            }
        }
        let now = clock();
        if now < next_step {
            continue;
        }
        next_step += cli.period.as_secs_f64();
        if next_step < now {
            // Fell behind (the machine was suspended, a debugger): resume the rhythm from now.
            next_step = now + cli.period.as_secs_f64();
        }
        let tick = service.tick(now, Timestamp::now_local());
        for note in &tick.notes {
            if note.is_warning() {
                warn!("{note}");
            } else {
                info!("{note}");
            }
        }
        let sent = tick
            .pianos
            .iter()
            .map(|(host, patch)| pusher.send(*host, patch))
            .chain(tick.view.iter().map(|view| pusher.send_room(view)));
        for result in sent {
            if let Err(e) = result {
                if let Some(hidden) = bad_push.allow(now) {
                    warn!(hidden, "order not pushed: {e}");
                }
            }
        }
    }
    info!("stopping");
    drop((pusher, subscriber));
    drop(bus);
    Ok(exit::OK)
}
