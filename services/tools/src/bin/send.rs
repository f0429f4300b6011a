//! `send`: pushes one checked patch from the command line, e.g. `send --host 3 stop=true`, or to the
//! room shared by the site, e.g. `send --room visitors=null`.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use tracing::{error, info, warn};
use transhumus_bus::{exit, main_with, Shutdown};
use transhumus_proto::wire::Target;
use transhumus_tools::cli::SendCli;
use transhumus_tools::patch::{build_patch, check, check_room, echoed, room_echoed};

/// How long to wait for the connection to the trajectory before sending anyway.
const CONNECT_WAIT: Duration = Duration::from_secs(2);
/// How long `--wait-echo` waits for the published state to show the values.
const ECHO_WAIT: Duration = Duration::from_secs(5);

fn main() -> ExitCode {
    let cli = SendCli::parse();
    main_with(cli.bus.log_format, || run(&cli))
}

fn run(cli: &SendCli) -> anyhow::Result<u8> {
    let shutdown = Shutdown::install().context("install signal handlers")?;
    let patch = match build_patch(&cli.assignments, cli.json.as_deref()) {
        Ok(patch) => patch,
        Err(e) => return Ok(fail(exit::USAGE, &e.to_string())),
    };
    let target = match cli.host {
        Some(host) => Target::Host(host),
        None => Target::Room,
    };
    let checked = match target {
        Target::Host(host) => check(host, &patch).map(|_| ()),
        Target::Room => check_room(&patch),
    };
    if let Err(e) = checked {
        return Ok(fail(exit::DATA, &format!("nothing sent: {e}")));
    }
    let Some(bus) = cli.bus.connect(&shutdown) else {
        return Ok(exit::OK);
    };
    // Subscribe before sending, so the echo cannot be missed.
    let subscriber = if cli.wait_echo {
        Some(bus.subscriber()?)
    } else {
        None
    };
    let pusher = bus.pusher()?;
    let start = Instant::now();
    while !pusher.connected()
        && start.elapsed() < CONNECT_WAIT
        && !shutdown.sleep(Duration::from_millis(20))
    {}
    let connected = pusher.connected();
    if !connected {
        warn!(
            url = bus.endpoints.push_url(),
            "not connected to the trajectory: the patch may be lost"
        );
    }
    let shown = serde_json::Value::Object(patch.0.clone());
    match target {
        Target::Host(host) => {
            pusher.send(host, &patch).context("push the patch")?;
            info!(host, patch = %shown, "sent");
        }
        Target::Room => {
            pusher.send_room(&patch).context("push the room patch")?;
            info!(patch = %shown, "sent to the room");
        }
    }
    let mut code = if connected {
        exit::OK
    } else {
        exit::UNAVAILABLE
    };
    if let Some(subscriber) = &subscriber {
        code = exit::FAILURE;
        let start = Instant::now();
        while start.elapsed() < ECHO_WAIT && !shutdown.requested() {
            let Ok(Some(snapshot)) = subscriber.recv(Duration::from_millis(100)) else {
                continue;
            };
            let shown = match target {
                Target::Host(host) => snapshot.agvs.get(&host).is_some_and(|s| echoed(s, &patch)),
                Target::Room => room_echoed(&snapshot.room, &patch),
            };
            if shown {
                info!(?target, "echoed by the trajectory");
                code = exit::OK;
                break;
            }
        }
        if code != exit::OK {
            error!(
                ?target,
                "the published state did not show the sent values within 5 s"
            );
        }
    }
    // Dropping the sockets and then the bus waits for the linger, so the patch is delivered.
    drop((pusher, subscriber));
    drop(bus);
    Ok(code)
}

fn fail(code: u8, message: &str) -> u8 {
    error!("{message}");
    code
}
