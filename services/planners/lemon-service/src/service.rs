//! The `lemon-service` loop on the bus: watches the published state for plan requests, plans them
//! one at a time in a worker thread and pushes each answer back into the robot's state. The binary
//! only parses its flags and calls [`run`].

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use anyhow::Context;
use serde_json::Value;
use transhumus_bus::{exit, RefusalLog, Shutdown};
use transhumus_lemon::budget::Fraction;
use transhumus_lemon::output::PlanDocument;
use transhumus_lemon::{build_bitmap, plan};
use transhumus_proto::{HostId, Patch};

use crate::answer;
use crate::cli::Cli;
use crate::maps::MapsDir;
use crate::request::{self, Limits, RequestError};

/// One request for the worker.
struct Job {
    host: HostId,
    id: i64,
    raw: Value,
}

/// What the worker sends back.
enum Outcome {
    Started(HostId, i64),
    Done(HostId, i64, Result<Box<(PlanDocument, f64)>, RequestError>),
}

/// Runs the service with `cli`'s configuration until `shutdown` is requested; the exit code.
pub fn run(cli: &Cli, shutdown: &Shutdown) -> anyhow::Result<u8> {
    std::fs::create_dir_all(&cli.out_dir)
        .with_context(|| format!("create {}", cli.out_dir.display()))?;
    if let Some(dir) = &cli.maps_dir {
        anyhow::ensure!(dir.is_dir(), "--maps-dir {} is not a folder", dir.display());
    }
    let Some(bus) = cli.bus.connect(shutdown) else {
        return Ok(exit::OK);
    };
    let (pusher, subscriber) = (bus.pusher()?, bus.subscriber()?);
    let limits = Limits {
        maps: cli
            .maps_dir
            .as_ref()
            .map(|d| MapsDir::new(d, cli.max_file_bytes)),
        max_pixels: cli.max_pixels,
    };
    let cancel = Arc::new(AtomicBool::new(false));
    let (job_tx, job_rx) = mpsc::sync_channel::<Job>(cli.queue);
    let (done_tx, done_rx) = mpsc::channel::<Outcome>();
    let worker = {
        let (cancel, time_limit) = (cancel.clone(), cli.time_limit);
        std::thread::spawn(move || {
            while let Ok(job) = job_rx.recv() {
                let _ = done_tx.send(Outcome::Started(job.host, job.id));
                let outcome = plan_one(&job.raw, &limits, time_limit, &cancel);
                if done_tx
                    .send(Outcome::Done(job.host, job.id, outcome))
                    .is_err()
                {
                    break;
                }
            }
        })
    };
    let mut refusals = RefusalLog::default();
    // The id last seen or answered per host, so each request is planned once (also across restarts:
    // the trajectory keeps the previous answer in the robot's state).
    let mut handled: BTreeMap<HostId, i64> = BTreeMap::new();
    let mut waiting = 0usize;
    tracing::info!(hosts = ?cli.hosts, out = %cli.out_dir.display(), maps = ?cli.maps_dir, "lemon-service waiting for plan requests");
    let push = |host: HostId, message: Value| {
        if let Err(e) = pusher.send(host, &Patch::new().with_json("plan", message)) {
            tracing::error!(host, "cannot push the plan answer: {e}");
        }
    };
    while !shutdown.requested() {
        refusals.flush();
        while let Ok(outcome) = done_rx.try_recv() {
            match outcome {
                Outcome::Started(host, id) => {
                    waiting = waiting.saturating_sub(1);
                    tracing::info!(host, id, "planning");
                    push(host, answer::planning(id));
                }
                Outcome::Done(host, id, Ok(planned)) => {
                    let (document, seconds) = *planned;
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
                        cut = ?document.metrics.cut,
                        "plan done"
                    );
                    push(
                        host,
                        answer::done(id, &document, written.is_ok().then_some(file_text.as_str())),
                    );
                }
                Outcome::Done(host, id, Err(e)) => {
                    refusals.refuse(e.kind(), format_args!("host {host} request {id}: {e}"));
                    push(host, answer::failed(id, &e.to_string()));
                }
            }
        }
        let Some(snapshot) = subscriber.recv(Duration::from_millis(100))? else {
            continue;
        };
        for (host, state) in &snapshot.agvs {
            if !cli.hosts.is_empty() && !cli.hosts.contains(host) {
                continue;
            }
            let Some(raw) = state.extra.get("plan_request") else {
                continue;
            };
            let Some(id) = request::request_id(raw) else {
                refusals.refuse(
                    "plan_request without an integer id",
                    format_args!("host {host}"),
                );
                continue;
            };
            let answered = state.extra.get("plan").and_then(request::request_id);
            if handled.get(host) == Some(&id) || answered == Some(id) {
                handled.insert(*host, id);
                continue;
            }
            handled.insert(*host, id);
            let job = Job {
                host: *host,
                id,
                raw: raw.clone(),
            };
            match job_tx.try_send(job) {
                Ok(()) => {
                    push(*host, answer::queued(id, waiting));
                    waiting += 1;
                }
                Err(_) => {
                    let reason = format!(
                        "the planner is busy ({} requests waiting): send the request again later with a new id",
                        cli.queue
                    );
                    refusals.refuse(
                        "plan_request refused: queue full",
                        format_args!("host {host} request {id}"),
                    );
                    push(*host, answer::failed(id, &reason));
                }
            }
        }
    }
    // The plan in progress stops at its next question to the budget.
    cancel.store(true, Ordering::Relaxed);
    drop(job_tx);
    let _ = worker.join();
    Ok(exit::OK)
}

/// Parses one request and runs the planner on it within its time budget (in the worker thread).
fn plan_one(
    raw: &Value,
    limits: &Limits,
    time_limit: f64,
    cancel: &AtomicBool,
) -> Result<Box<(PlanDocument, f64)>, RequestError> {
    let started = Instant::now();
    let req = request::parse(raw, limits)?;
    let seconds = req.time_limit_s.map_or(time_limit, |t| t.min(time_limit));
    let budget = Fraction(|| {
        if cancel.load(Ordering::Relaxed) {
            1.0
        } else {
            started.elapsed().as_secs_f64() / seconds
        }
    });
    let content = |source| RequestError::Content {
        name: "map".into(),
        source,
    };
    let bitmap = build_bitmap(&req.map, &req.plan.forbidden).map_err(content)?;
    let result = plan(bitmap, &req.plan, &mut |_, _| {}, &budget).map_err(content)?;
    let seconds = started.elapsed().as_secs_f64();
    Ok(Box::new((
        PlanDocument::new(&result, Some(seconds)),
        seconds,
    )))
}
