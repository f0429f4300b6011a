//! `ws-bridge`: the operator dashboard (web page + websocket) over the trajectory's bus.

use std::process::ExitCode;
use std::sync::{mpsc, Arc};
use std::time::Instant;

use anyhow::Context;
use clap::Parser;
use tracing::{error, info, warn};
use transhumus_bus::{config_error, exit, main_with, ExitError, Shutdown};
use transhumus_proto::site::Site;
use transhumus_ws_bridge::alertstore::AlertStore;
use transhumus_ws_bridge::busio::{run_pusher, run_subscriber};
use transhumus_ws_bridge::cli::Cli;
use transhumus_ws_bridge::guard::open_files_limit;
use transhumus_ws_bridge::replay::{run_player, Playhead, Timeline};
use transhumus_ws_bridge::{Assets, Bridge, Server};

fn main() -> ExitCode {
    let cli = Cli::parse();
    main_with(cli.bus.log_format, || run(&cli))
}

fn run(cli: &Cli) -> anyhow::Result<u8> {
    let site = Site::load(&cli.site).map_err(config_error)?;
    if let Some(warning) = cli.token_warning() {
        warn!("{warning}");
    }
    let descriptors = std::fs::read_to_string("/proc/self/limits")
        .ok()
        .and_then(|text| open_files_limit(&text));
    let (options, lowered) = cli.server_options(descriptors);
    if let Some(note) = lowered {
        warn!("{note}");
    }
    let shutdown = Shutdown::install().context("install signal handlers")?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("start the async runtime")?;
    let listener = match runtime.block_on(tokio::net::TcpListener::bind(cli.listen)) {
        Ok(listener) => listener,
        Err(e) => {
            error!(listen = %cli.listen, "cannot listen: {e}");
            return Ok(exit::UNAVAILABLE);
        }
    };
    // The bound address on stdout (with `--listen HOST:0` the system picks the port), like the
    // trajectory's and the other servers' LISTENING lines.
    match listener.local_addr() {
        Ok(addr) => println!("LISTENING {addr}"),
        Err(e) => warn!("cannot read the bound address: {e}"),
    }
    let (outbox, queued) = mpsc::channel();
    let mut config = cli.config(site);
    let mut threads = Vec::new();
    let mut bus = None;
    let bridge = if let Some(path) = &cli.replay {
        // Replay mode: no bus at all, so nothing can reach a live trajectory.
        let timeline = Timeline::load(path, &config.alert_rules()).map_err(|e| {
            anyhow::Error::new(ExitError {
                code: exit::DATA,
                message: e.to_string(),
            })
        })?;
        if timeline.cut_short {
            warn!(file = %path.display(), "the recording was cut short: replaying it up to the cut");
        }
        info!(
            file = %path.display(),
            frames = timeline.frames.len(),
            incidents = timeline.incidents.len(),
            seconds = (timeline.end() - timeline.start()) as f64 / 1e9,
            "replay mode: commands are refused"
        );
        config.replay = Some(timeline.info());
        let head = Playhead::new(
            timeline.start(),
            timeline.end(),
            cli.replay_speed,
            Instant::now(),
        );
        drop(queued);
        let bridge = Arc::new(Bridge::new(config, outbox).with_playhead(head));
        let timeline = Arc::new(timeline);
        threads.push(std::thread::spawn({
            let (bridge, shutdown) = (bridge.clone(), shutdown.clone());
            move || run_player(timeline, bridge, shutdown)
        }));
        bridge
    } else {
        let Some(connected) = cli.bus.connect(&shutdown) else {
            return Ok(exit::OK);
        };
        let (pusher, subscriber) = (connected.pusher()?, connected.subscriber()?);
        bus = Some(connected);
        let mut bridge = Bridge::new(config, outbox);
        if let Some(path) = &cli.alerts_state {
            let store = AlertStore::new(path);
            let (board, warning) = store.open();
            if let Some(warning) = warning {
                warn!("{warning}");
            }
            info!(file = %path.display(), alerts = board.entries().len(), "shared alert board");
            bridge = bridge.with_alert_store(store, board);
        }
        let bridge = Arc::new(bridge);
        threads.push(std::thread::spawn({
            let (bridge, shutdown) = (bridge.clone(), shutdown.clone());
            move || run_subscriber(subscriber, bridge, shutdown)
        }));
        threads.push(std::thread::spawn({
            let (bridge, shutdown) = (bridge.clone(), shutdown.clone());
            move || run_pusher(pusher, queued, bridge, shutdown)
        }));
        bridge
    };
    let assets = cli.web_dir.clone().map_or(Assets::Embedded, Assets::Dir);
    let address = listener.local_addr().context("listening address")?;
    info!(
        site = %bridge.config().site.name,
        view_only = bridge.config().token.is_none(),
        "dashboard on http://{address}/"
    );
    info!(
        max_connections = options.listen.max_connections,
        max_per_ip = options.listen.max_per_ip,
        max_pages = options.max_pages,
        allow_origins = ?options.allow_origins,
        "limits"
    );
    let server = Server::new(bridge, assets, shutdown.clone(), options);
    let served = runtime.block_on(server.serve(listener));
    shutdown.trigger();
    for thread in threads {
        let _ = thread.join();
    }
    drop(bus);
    served.context("serve the dashboard")?;
    info!("stopped");
    Ok(exit::OK)
}
