//! `lemon-service`: answers coverage plan requests pushed on the mesh. See the crate docs and README.md.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use serde_json::Value;
use transhumus_bus::{exit, main_with, CommonArgs, Shutdown};
use transhumus_lemon::output::PlanDocument;
use transhumus_lemon::{build_bitmap, plan};
use transhumus_lemon_service::{answer, request};
use transhumus_proto::{HostId, Patch};

/// LEMON coverage planner on the bus: watches the published state for a `plan_request` field (pushed
/// by any module into a robot's state), plans the cleaning path, writes the full plan to a JSON file
/// and pushes `plan` (status, metrics, a decimated path, the file) back into the same robot's state.
#[derive(Parser, Debug)]
#[command(version)]
struct Cli {
    /// Answer requests of these hosts only (comma-separated ids; default: every host).
    #[arg(long, env = "TRANSHUMUS_HOSTS", value_delimiter = ',')]
    hosts: Vec<HostId>,
    /// Folder where the full plan documents are written (plan-<host>-<id>.json).
    #[arg(long, env = "TRANSHUMUS_LEMON_OUT", default_value = "lemon-plans")]
    out_dir: PathBuf,
    /// Bus endpoints and logging.
    #[command(flatten)]
    bus: CommonArgs,
}

type Outcome = (HostId, i64, Result<(PlanDocument, f64), String>);

fn main() -> ExitCode {
    let cli = Cli::parse();
    main_with(cli.bus.log_format, || run(&cli))
}

fn run(cli: &Cli) -> anyhow::Result<u8> {
    let shutdown = Shutdown::install().context("install signal handlers")?;
    std::fs::create_dir_all(&cli.out_dir)
        .with_context(|| format!("create {}", cli.out_dir.display()))?;
    let Some(bus) = cli.bus.connect(&shutdown) else {
        return Ok(exit::OK);
    };
    let (pusher, subscriber) = (bus.pusher()?, bus.subscriber()?);
    let (done_tx, done_rx) = mpsc::channel::<Outcome>();
    // The id last seen or answered per host, so each request is planned once (also across restarts:
    // the trajectory keeps the previous answer in the robot's state).
    let mut handled: BTreeMap<HostId, i64> = BTreeMap::new();
    let mut busy = false;
    tracing::info!(hosts = ?cli.hosts, out = %cli.out_dir.display(), "lemon-service waiting for plan requests");
    while !shutdown.requested() {
        while let Ok((host, id, outcome)) = done_rx.try_recv() {
            busy = false;
            let message = match outcome {
                Ok((document, seconds)) => {
                    let file = cli.out_dir.join(format!("plan-{host}-{id}.json"));
                    let written = serde_json::to_vec(&document)
                        .map_err(anyhow::Error::from)
                        .and_then(|bytes| {
                            std::fs::write(&file, bytes).map_err(anyhow::Error::from)
                        });
                    let file_text = file.display().to_string();
                    if let Err(e) = &written {
                        tracing::error!(host, id, "cannot write {file_text}: {e}");
                    }
                    tracing::info!(
                        host,
                        id,
                        seconds,
                        coverage = document.metrics.coverage,
                        "plan done"
                    );
                    answer::done(id, &document, written.is_ok().then_some(file_text.as_str()))
                }
                Err(e) => {
                    tracing::warn!(host, id, "plan request refused: {e}");
                    answer::failed(id, &e)
                }
            };
            if let Err(e) = pusher.send(host, &Patch::new().with_json("plan", message)) {
                tracing::error!(host, id, "cannot push the plan: {e}");
            }
        }
        let Some(snapshot) = subscriber.recv(Duration::from_millis(100))? else {
            continue;
        };
        if busy {
            continue;
        }
        for (host, state) in &snapshot.agvs {
            if !cli.hosts.is_empty() && !cli.hosts.contains(host) {
                continue;
            }
            let Some(raw) = state.extra.get("plan_request") else {
                continue;
            };
            let Some(id) = request::request_id(raw) else {
                // Without an id there is nothing to answer to; say so once per distinct content.
                continue;
            };
            let answered = state.extra.get("plan").and_then(request::request_id);
            if handled.get(host) == Some(&id) || answered == Some(id) {
                handled.insert(*host, id);
                continue;
            }
            handled.insert(*host, id);
            busy = true;
            let _ = pusher.send(*host, &Patch::new().with_json("plan", answer::planning(id)));
            tracing::info!(host, id, "planning");
            let (raw, host, tx) = (raw.clone(), *host, done_tx.clone());
            std::thread::spawn(move || {
                let _ = tx.send((host, id, plan_one(&raw)));
            });
            break;
        }
    }
    Ok(exit::OK)
}

/// Parses one request and runs the planner on it (in a worker thread: maps can take seconds).
fn plan_one(raw: &Value) -> Result<(PlanDocument, f64), String> {
    let req = request::parse(raw).map_err(|e| e.to_string())?;
    let started = Instant::now();
    let bitmap = build_bitmap(&req.map, &req.plan.forbidden).map_err(|e| e.to_string())?;
    let result = plan(bitmap, &req.plan, &mut |_, _| {}).map_err(|e| e.to_string())?;
    let seconds = started.elapsed().as_secs_f64();
    Ok((PlanDocument::new(&result, Some(seconds)), seconds))
}
