//! What every service binary shares: the bus flags ([`CommonArgs`]), and, re-exported from
//! `transhumus-process`, logging, signals and exit codes.

use std::net::ToSocketAddrs;
use std::path::PathBuf;
use std::time::{Duration, Instant};

pub use transhumus_process::{
    config_error, exit, exit_error, init_tracing, main_with, parse_positive, parse_seconds,
    ExitError, LogFormat, Shutdown,
};

use crate::keys::{KeyPair, PublicKey};
use crate::socket::{
    Bus, BusOptions, Endpoints, Security, DEFAULT_MAX_MESSAGE_SIZE, DEFAULT_PUB_PORT,
    DEFAULT_PULL_PORT,
};

/// Flags every module of the mesh takes (flattened into each binary's own flags).
///
/// Precedence: defaults < environment (`TRANSHUMUS_*`) < flags.
#[derive(Debug, Clone, clap::Args)]
pub struct CommonArgs {
    /// Host name or address of the machine running `trajectory`.
    #[arg(long, env = "TRANSHUMUS_MAIN", default_value = "127.0.0.1")]
    pub main: String,
    /// Port of the trajectory's PULL socket (where patches are pushed).
    #[arg(long, env = "TRANSHUMUS_PULL_PORT", default_value_t = DEFAULT_PULL_PORT)]
    pub pull_port: u16,
    /// Port of the trajectory's PUB socket (where the state is published).
    #[arg(long, env = "TRANSHUMUS_PUB_PORT", default_value_t = DEFAULT_PUB_PORT)]
    pub pub_port: u16,
    /// Largest bus message accepted from a peer, in bytes; larger ones are refused.
    #[arg(long, env = "TRANSHUMUS_MAX_MESSAGE_SIZE", default_value_t = DEFAULT_MAX_MESSAGE_SIZE)]
    pub max_message_size: i64,
    /// This module's CURVE key pair (from `transhumus keygen`), for an authenticated bus; give
    /// --server-key too. Without both, the bus is plaintext (loopback only, or --insecure-bus).
    #[arg(long = "key", env = "TRANSHUMUS_KEY", requires = "server_key")]
    pub key: Option<PathBuf>,
    /// The trajectory's public key file (`trajectory.pub` from `transhumus keygen`).
    #[arg(long, env = "TRANSHUMUS_SERVER_KEY", requires = "key")]
    pub server_key: Option<PathBuf>,
    /// Log line format.
    #[arg(
        long,
        env = "TRANSHUMUS_LOG_FORMAT",
        value_enum,
        default_value = "text"
    )]
    pub log_format: LogFormat,
}

impl CommonArgs {
    /// The endpoints these flags describe.
    pub fn endpoints(&self) -> Endpoints {
        Endpoints {
            main: self.main.clone(),
            pull_port: self.pull_port,
            pub_port: self.pub_port,
        }
    }

    /// The bus's security from `--key` / `--server-key` (plaintext without them).
    pub fn security(&self) -> Result<Security, crate::keys::KeyError> {
        match (&self.key, &self.server_key) {
            (Some(key), Some(server)) => Ok(Security::Client {
                own: KeyPair::load(key)?,
                server: PublicKey::load(server)?.public,
            }),
            _ => Ok(Security::Plain),
        }
    }

    /// Socket options with the flags applied; a key file that cannot be used is a configuration
    /// error.
    pub fn options(&self) -> Result<BusOptions, crate::keys::KeyError> {
        Ok(BusOptions {
            max_message_size: self.max_message_size,
            security: self.security()?,
            ..BusOptions::default()
        })
    }

    /// Waits until `--main` resolves (logging why not every few seconds), then returns the bus.
    ///
    /// `None` when shutdown was requested first. An unknown host is an operator error worth a clear
    /// message, not a crash: the name may appear later (a container starting, DNS coming up). A key
    /// file that cannot be used ends the process at once with `exit::CONFIG` (nothing is running
    /// yet that a clean return would have to stop).
    pub fn connect(&self, shutdown: &Shutdown) -> Option<Bus> {
        let options = match self.options() {
            Ok(options) => options,
            Err(e) => {
                tracing::error!("{e}");
                std::process::exit(i32::from(exit::CONFIG));
            }
        };
        if options.security.is_authenticated() {
            tracing::info!(main = %self.main, "bus authenticated and encrypted (CURVE)");
        }
        let mut last_warning: Option<Instant> = None;
        loop {
            match (self.main.as_str(), self.pull_port).to_socket_addrs() {
                Ok(addrs) => {
                    if addrs.count() > 0 {
                        return Some(Bus::new(self.endpoints(), options));
                    }
                    warn_every(&mut last_warning, &self.main, "no address")
                }
                Err(e) => warn_every(&mut last_warning, &self.main, &e.to_string()),
            }
            if shutdown.sleep(Duration::from_millis(500)) {
                return None;
            }
        }
    }
}

fn warn_every(last: &mut Option<Instant>, host: &str, reason: &str) {
    if last.is_none_or(|t| t.elapsed() > Duration::from_secs(5)) {
        tracing::warn!(
            main = host,
            "cannot resolve the trajectory host `{host}` ({reason}); retrying"
        );
        *last = Some(Instant::now());
    }
}

/// The ports a trajectory bound, as its `LISTENING pull=P pub=Q audit=R` line on stdout says them
/// once its sockets are bound (where a port was 0 the system chose it). The launcher and the test
/// harness read it; the trajectory and the launcher print it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoundPorts {
    /// The PULL socket's port.
    pub pull: u16,
    /// The PUB socket's port.
    pub publish: u16,
    /// The audit socket's port (0: no audit socket).
    pub audit: u16,
}

impl BoundPorts {
    /// The `LISTENING pull=P pub=Q audit=R` line (without a newline).
    pub fn listening_line(&self) -> String {
        format!(
            "LISTENING pull={} pub={} audit={}",
            self.pull, self.publish, self.audit
        )
    }
}

/// Reads a `LISTENING pull=P pub=Q audit=R` line; `None` unless both bus ports are there.
pub fn parse_listening(line: &str) -> Option<BoundPorts> {
    let rest = line.strip_prefix("LISTENING ")?;
    let mut ports = BoundPorts {
        pull: 0,
        publish: 0,
        audit: 0,
    };
    for field in rest.split_whitespace() {
        let (key, value) = field.split_once('=')?;
        let value: u16 = value.parse().ok()?;
        match key {
            "pull" => ports.pull = value,
            "pub" => ports.publish = value,
            "audit" => ports.audit = value,
            _ => {}
        }
    }
    (ports.pull != 0 && ports.publish != 0).then_some(ports)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_listening_line_gives_the_bound_ports() {
        let ports = BoundPorts {
            pull: 4100,
            publish: 4101,
            audit: 4102,
        };
        assert_eq!(
            ports.listening_line(),
            "LISTENING pull=4100 pub=4101 audit=4102"
        );
        assert_eq!(parse_listening(&ports.listening_line()), Some(ports));
        assert_eq!(
            parse_listening("LISTENING pull=4100 pub=4101 audit=0"),
            Some(BoundPorts {
                pull: 4100,
                publish: 4101,
                audit: 0
            })
        );
        assert_eq!(parse_listening("LISTENING pull=0 pub=4101 audit=0"), None);
        assert_eq!(parse_listening("LISTENING 127.0.0.1:4100"), None);
        assert_eq!(parse_listening("LISTENING pull=x pub=1"), None);
        assert_eq!(parse_listening("listening on 4100"), None);
        assert_eq!(parse_listening("trajectory running"), None);
    }
}
