//! `tap`: prints the state the trajectory publishes (filtered), as a table or as JSON lines.

use std::io::Write;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use tracing::{error, warn};
use transhumus_bus::{exit, main_with, Shutdown};
use transhumus_tools::cli::TapCli;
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
    let subscriber = bus.subscriber()?;
    let url = bus.endpoints.sub_url();
    let (mut printed, mut last_print, mut heard) = (0u64, None::<Instant>, Instant::now());
    let mut stdout = std::io::stdout().lock();
    while !shutdown.requested() && cli.count.is_none_or(|n| printed < n) {
        let snapshot = match subscriber.recv(Duration::from_millis(200)) {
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
