//! From the flags to a running trajectory: keys and the allowlist, the bind policy (no plaintext bus
//! beyond loopback without `--insecure-bus`), the state file restored fail-safe, the sockets, then
//! the loop of [`crate::service`]. The binary's `main` only parses the flags and calls [`serve`].

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use transhumus_bus::{
    config_error, exit, exit_error, Bus, BusOptions, Endpoints, KeyPair, Security, Shutdown,
};
use transhumus_proto::auth::Allowlist;
use transhumus_proto::site::Site;

use crate::audit::Audit;
use crate::cli::{AuditPort, Cli};
use crate::service::{run, LoopConfig};
use crate::{persist, Trajectory};

/// Whether `bind` names only this machine.
fn is_loopback(bind: &str) -> bool {
    let host = bind.trim_start_matches('[').trim_end_matches(']');
    host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

fn security(args: &Cli) -> anyhow::Result<Security> {
    let config = |e: anyhow::Error| config_error(format!("{e:#}"));
    let (Some(key), Some(clients)) = (&args.key, &args.clients) else {
        return Ok(Security::Plain);
    };
    let own = KeyPair::load(key).map_err(|e| config(e.into()))?;
    let text = std::fs::read_to_string(clients)
        .with_context(|| format!("read allowlist {}", clients.display()))
        .map_err(config)?;
    let clients_list = Allowlist::parse(&text)
        .with_context(|| clients.display().to_string())
        .map_err(config)?;
    if clients_list.is_empty() {
        return Err(config_error(format!(
            "allowlist {} lists no client: nobody could connect",
            clients.display()
        )));
    }
    Ok(Security::Server {
        own,
        clients: clients_list,
    })
}

/// Runs the trajectory the flags describe until `shutdown`: loads the site and the keys, applies
/// the bind policy, restores the state file, binds the sockets and runs the loop
/// ([`crate::service::run`]). The error of a bad configuration exits 78, of a port in use 69.
pub fn serve(args: &Cli, shutdown: &Shutdown) -> anyhow::Result<u8> {
    let site = Site::load(&args.site).map_err(config_error)?;
    let strategy = args.strategy.strategy();
    let security = security(args)?;
    let bind = args.bind.clone().unwrap_or_else(|| {
        if security.is_authenticated() {
            "*"
        } else {
            "127.0.0.1"
        }
        .to_owned()
    });
    let insecure_warning = if !security.is_authenticated() && !is_loopback(&bind) {
        if !args.insecure_bus {
            return Err(config_error(format!(
                "refusing to bind `{bind}` without keys: anybody on that network could push \
                 anything, operator stops included. Give --key and --clients (see `transhumus \
                 keygen`), bind 127.0.0.1, or pass --insecure-bus to accept the risk"
            )));
        }
        Some(format!(
            "INSECURE BUS: bound on `{bind}` without authentication (--insecure-bus): anybody who \
             reaches ports {} and {} can push any patch, lift any stop and read the whole state",
            args.pull_port, args.pub_port
        ))
    } else {
        None
    };
    let state_file = (!args.no_state).then(|| {
        args.state_file
            .clone()
            .unwrap_or_else(|| PathBuf::from(format!("transhumus-{}.state.json", site.name)))
    });
    let mut trajectory = Trajectory::new(site, strategy, args.seed);
    if let Some(path) = &state_file {
        restore_state(&mut trajectory, path);
    }
    let clients = match &security {
        Security::Server { clients, .. } => Some(clients.clone()),
        _ => None,
    };
    let bus = Bus::new(
        Endpoints {
            main: bind.clone(),
            pull_port: args.pull_port,
            pub_port: args.pub_port,
        },
        BusOptions {
            max_message_size: args.max_patch_size,
            pull_queue: BusOptions::pull_queue_for(args.pull_queue_bytes, args.max_patch_size),
            security,
            ..BusOptions::default()
        },
    );
    let hub = bus
        .hub(&bind)
        .map_err(|e| {
            exit_error(
                exit::UNAVAILABLE,
                format!("open the trajectory's sockets (is another trajectory running on these ports?): {e}"),
            )
        })?;
    let audit = open_audit(&bus, &bind, args.audit_port);
    let (pull_port, pub_port) = hub.ports();
    let audit_port = audit.as_ref().map(Audit::port);
    // The bound ports on stdout, so a test (or a supervisor) that asked for port 0 knows them.
    let bound = transhumus_bus::BoundPorts {
        pull: pull_port,
        publish: pub_port,
        audit: audit_port.unwrap_or(0),
    };
    println!("{}", bound.listening_line());
    let authenticated = clients.is_some();
    let config = LoopConfig {
        period: Duration::from_secs_f64(args.period),
        speed: args.speed,
        state_file,
        save_every: Duration::from_secs_f64(args.save_every),
        clients,
        insecure_warning,
    };
    tracing::info!(
        site = %trajectory.site().name,
        strategy = strategy.name(),
        bind = %bind,
        authenticated,
        pull = pull_port,
        publish = pub_port,
        audit = audit_port,
        period = args.period,
        speed = args.speed,
        hosts = ?trajectory.site().all_hosts(),
        "trajectory running"
    );
    let stats = run(&mut trajectory, &hub, audit.as_ref(), &config, shutdown)?;
    tracing::info!(
        accepted = stats.accepted,
        rejected = stats.rejected,
        unauthorised = stats.unauthorised,
        ticks = stats.ticks,
        "trajectory stopped, state saved"
    );
    Ok(exit::OK)
}

/// The audit socket, or `None` (`off`, or a port that cannot be bound: logged, not fatal).
fn open_audit(bus: &Bus, bind: &str, port: AuditPort) -> Option<Audit> {
    let AuditPort::Port(port) = port else {
        return None;
    };
    match bus.publisher(bind, port, transhumus_bus::socket::RECORDING_QUEUE) {
        Ok(publisher) => Some(Audit::new(publisher)),
        Err(e) => {
            tracing::error!(
                port,
                "cannot open the audit socket, running WITHOUT audit of inputs (recorders will see no \
                 patches): {e}"
            );
            None
        }
    }
}

/// Restores the state file, failing safe: a file that cannot be read or trusted is kept for
/// inspection and every host starts stopped (held until an operator resumes it), never a silent
/// fresh start that would set a stopped tree moving.
fn restore_state(trajectory: &mut Trajectory, path: &std::path::Path) {
    match persist::load(path) {
        Ok(Some(saved)) => {
            for warning in trajectory.restore(saved) {
                tracing::warn!("{warning}");
            }
            tracing::info!(path = %path.display(), mission_time = trajectory.mission_time(), "state restored");
        }
        Ok(None) => tracing::info!(path = %path.display(), "no state file yet: starting fresh"),
        Err(e) => {
            let kept = match persist::quarantine(path) {
                Ok(aside) => format!("kept as {}", aside.display()),
                Err(io) => format!("left in place (moving it aside failed: {io})"),
            };
            let reason = format!("{e}; {kept}");
            trajectory.hold_all(&format!(
                "state file unusable at start ({reason}): every host held stopped until an operator resumes it"
            ));
            tracing::error!(
                path = %path.display(),
                "{reason}: every host starts STOPPED (held); resume each one from the dashboard once checked"
            );
        }
    }
}
