//! `tap`: prints the state the trajectory publishes (filtered), as a table or as JSON lines.

use std::io::Write;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use tracing::{error, warn};
use transhumus_bus::{exit, main_with, Bus, Shutdown};
use transhumus_proto::views::ViewCache;
use transhumus_proto::Patch;
use transhumus_tools::cli::TapCli;
use transhumus_tools::stats::Stats;
use transhumus_tools::view::Selection;

/// How long without a state before warning that the trajectory may be down.
const SILENCE: Duration = Duration::from_secs(5);

fn main() -> ExitCode {
    let cli = TapCli::parse();
    main_with(cli.bus.log_format, || run(&cli))
}

fn run(cli: &TapCli) -> anyhow::Result<u8> {
    let shutdown = Shutdown::install().context("install signal handlers")?;
    let every = cli.every.unwrap_or(if cli.json { 0.0 } else { 1.0 });
    let Ok(every) = Duration::try_from_secs_f64(every) else {
        error!("--every must be a non-negative number of seconds, got {every}");
        return Ok(exit::USAGE);
    };
    for field in &cli.fields {
        if field != "host" && !transhumus_proto::wire::KNOWN_FIELDS.contains(&field.as_str()) {
            warn!(
                field,
                "not a known state field: shown only if some module publishes it"
            );
        }
    }
    let selection = Selection {
        hosts: cli.hosts.clone(),
        fields: cli.fields.clone(),
    };
    let Some(bus) = cli.bus.connect(&shutdown) else {
        return Ok(exit::OK);
    };
    if cli.stats {
        return run_stats(cli, &bus, &shutdown);
    }
    let subscriber = bus.subscriber()?;
    let url = bus.endpoints.sub_url();
    let (mut printed, mut last_print, mut heard) = (0u64, None::<Instant>, Instant::now());
    // Planner views and plan answers travel only when they change and every 5 s: keep the last ones
    // seen so every printed state shows them (proto's `views`).
    let (mut views, started) = (ViewCache::default(), Instant::now());
    let mut stdout = std::io::stdout().lock();
    while !shutdown.requested() && cli.count.is_none_or(|n| printed < n) {
        let mut snapshot = match subscriber.recv(Duration::from_millis(200)) {
            Ok(Some(snapshot)) => snapshot,
            Ok(None) => {
                if heard.elapsed() >= SILENCE {
                    warn!(
                        "no state from {url} for {} s: is trajectory running?",
                        SILENCE.as_secs()
                    );
                    heard = Instant::now();
                }
                continue;
            }
            Err(e) => {
                // A stop signal interrupts the poll (EINTR): not worth a warning.
                if !shutdown.requested() {
                    warn!("unreadable state: {e}");
                }
                continue;
            }
        };
        heard = Instant::now();
        views.fill(&mut snapshot, started.elapsed().as_secs_f64());
        if last_print.is_some_and(|t| t.elapsed() < every) {
            continue;
        }
        last_print = Some(Instant::now());
        let text = if cli.json {
            selection.json_line(&snapshot) + "\n"
        } else {
            selection.table(&snapshot) + "\n"
        };
        if stdout
            .write_all(text.as_bytes())
            .and_then(|()| stdout.flush())
            .is_err()
        {
            break; // stdout closed (`tap | head`): nothing left to do
        }
        printed += 1;
    }
    drop(subscriber);
    Ok(exit::OK)
}

/// The probe patch `n` is in `frame` (compact JSON: `"tap_probe":n` then `,` or `}`).
fn has_probe(frame: &[u8], n: u64) -> bool {
    let needle = format!("\"tap_probe\":{n}");
    frame
        .windows(needle.len() + 1)
        .any(|w| w.starts_with(needle.as_bytes()) && matches!(w[needle.len()], b',' | b'}'))
}

/// `tap --stats`: a report each second from every state frame and every audit message.
fn run_stats(cli: &TapCli, bus: &Bus, shutdown: &Shutdown) -> anyhow::Result<u8> {
    let states = bus.recording_subscriber(cli.bus.pub_port)?;
    let audit = bus.recording_subscriber(cli.audit_port)?;
    let pusher = match cli.probe {
        Some(_) => Some(bus.pusher()?),
        None => None,
    };
    let mut stats = Stats::default();
    let mut window = Instant::now();
    let mut reports = 0u64;
    let mut probe: Option<(u64, Instant)> = None;
    let mut next_probe = Instant::now() + Duration::from_millis(500);
    let mut probes = 0u64;
    let mut stdout = std::io::stdout().lock();
    while !shutdown.requested() && cli.count.is_none_or(|n| reports < n) {
        if let (Some(host), Some(pusher)) = (cli.probe, &pusher) {
            if Instant::now() >= next_probe {
                probes += 1;
                match pusher.send(host, &Patch::new().with_json("tap_probe", probes.into())) {
                    Ok(()) => probe = Some((probes, Instant::now())),
                    Err(e) => warn!("probe not sent: {e}"),
                }
                next_probe = Instant::now() + Duration::from_secs(1);
            }
        }
        if let Some(frame) = states.recv_raw(Duration::from_millis(20))? {
            if let Some((n, sent)) = probe {
                if has_probe(&frame, n) {
                    stats.on_latency(sent.elapsed());
                    probe = None;
                }
            }
            stats.on_state(&frame);
        }
        while let Some(message) = audit.recv_raw(Duration::ZERO)? {
            stats.on_audit(&message);
        }
        if window.elapsed() >= Duration::from_secs(1) {
            let text = stats.report(window.elapsed()) + "\n";
            if stdout
                .write_all(text.as_bytes())
                .and_then(|()| stdout.flush())
                .is_err()
            {
                break;
            }
            reports += 1;
            stats = Stats::default();
            window = Instant::now();
        }
    }
    if let (Some(host), Some(pusher)) = (cli.probe, &pusher) {
        // A null deletes the probe field from the state.
        let _ = pusher.send(
            host,
            &Patch::new().with_json("tap_probe", serde_json::Value::Null),
        );
    }
    Ok(exit::OK)
}

#[cfg(test)]
mod tests {
    use super::has_probe;

    #[test]
    fn probe_is_matched_exactly() {
        assert!(has_probe(br#"{"3":{"tap_probe":12,"x":1}}"#, 12));
        assert!(has_probe(br#"{"3":{"x":1,"tap_probe":12}}"#, 12));
        assert!(!has_probe(br#"{"3":{"tap_probe":123}}"#, 12));
        assert!(!has_probe(br#"{"3":{"tap_probe":1}}"#, 12));
    }
}
