//! The `uwb` binary's command line (clap derive; the doc comments are the `--help` text).

use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::time::Duration;

use clap::Parser;
use transhumus_bus::{parse_positive, CommonArgs};
use transhumus_proto::site::{Site, SiteError};
use transhumus_proto::HostId;

use crate::admission::FeedRules;
use crate::localisation::{Localisation, Output};
use crate::service::{Config, DEFAULT_PORT, DEFAULT_READ_BUDGET};
use transhumus_ubisense_protocol::config::{ConfigError, UwbConfig};

/// Ubisense localisation driver: a TCP server for the Ubisense module's UTF-16LE feed; fits each tree's
/// pose from its tags, fuses it with the wheel odometry (vm, tm) in an EKF that refuses impossible
/// jumps, and pushes x, y, a with loc_quality, loc_lost and loc_status.
#[derive(Debug, Clone, Parser)]
#[command(name = "uwb", version)]
pub struct Args {
    /// Site (built-in name or file): the turret layout of each AGV, for odometry.
    #[arg(long, env = "TRANSHUMUS_SITE", default_value = "venice-2015")]
    pub site: String,
    /// Tag layout and filter tuning (TOML, see the README); default: 3 tags per tree of the site.
    #[arg(long, env = "TRANSHUMUS_UWB_CONFIG")]
    pub config: Option<PathBuf>,
    /// Hosts to localise, comma-separated (default: every AGV of the config, or of the site).
    #[arg(long, value_delimiter = ',')]
    pub hosts: Vec<HostId>,
    /// Address the Ubisense module connects to. Listening on anything but loopback needs --allow-from.
    #[arg(long, env = "TRANSHUMUS_UWB_LISTEN", default_value_t = SocketAddr::from(([127, 0, 0, 1], DEFAULT_PORT)))]
    pub listen: SocketAddr,
    /// Address the Ubisense module connects from (repeatable, or comma-separated); connections from
    /// any other address are refused. Default: any peer, but only when --listen is a loopback
    /// address; an explicit list is required to listen on any other address.
    #[arg(long, env = "TRANSHUMUS_UWB_ALLOW_FROM", value_delimiter = ',', value_parser = parse_peer)]
    pub allow_from: Vec<IpAddr>,
    /// Where the fused pose goes: `pose` (x, y, a) or `shadow` (loc_x, loc_y, loc_a, beside `sim`).
    #[arg(
        long,
        env = "TRANSHUMUS_UWB_OUTPUT",
        value_enum,
        default_value = "pose"
    )]
    pub output: Output,
    /// Wall-clock seconds between two pushes.
    #[arg(long, default_value = "0.1", value_parser = parse_seconds)]
    pub period: Duration,
    /// Site seconds per wall second: 1 on site; the simulator's --speed when its odometry is used.
    #[arg(long, env = "TRANSHUMUS_SPEED", default_value = "1", value_parser = parse_positive)]
    pub speed: f64,
    /// Seconds of silence after which a connected module is dropped (it is expected to reconnect);
    /// until then a new connection does not replace it.
    #[arg(long, default_value = "5", value_parser = parse_seconds)]
    pub feed_timeout: Duration,
    /// Seconds of bytes without a single record that reads after which a connection is closed.
    #[arg(long, default_value = "3", value_parser = parse_seconds)]
    pub garbage_timeout: Duration,
    /// Most bytes read from the feed per loop iteration, so a flood cannot stall the pushes.
    #[arg(long, default_value_t = DEFAULT_READ_BUDGET)]
    pub read_budget: usize,
    /// Bus endpoints and logging.
    #[command(flatten)]
    pub bus: CommonArgs,
}

/// Why the flags do not describe a runnable service.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// The site cannot be loaded.
    #[error(transparent)]
    Site(#[from] SiteError),
    /// The uwb config cannot be used.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// A host is not where it must be.
    #[error("host {0} is not an AGV of the site")]
    UnknownHost(HostId),
    /// Listening beyond loopback without saying who may connect.
    #[error("--listen {0} is not a loopback address: give the Ubisense module's address with --allow-from")]
    AllowFromRequired(SocketAddr),
}

impl Args {
    /// The tag configuration, restricted to `--hosts`.
    pub fn uwb_config(&self, site: &Site) -> Result<UwbConfig, SetupError> {
        let mut config = match &self.config {
            Some(path) => UwbConfig::load(path)?,
            None if self.hosts.is_empty() => UwbConfig::default_for(&site.hosts())?,
            None => UwbConfig::default_for(&self.hosts)?,
        };
        if !self.hosts.is_empty() {
            config.agv.retain(|a| self.hosts.contains(&a.host));
            if let Some(missing) = self.hosts.iter().find(|h| config.agv(**h).is_none()) {
                return Err(
                    ConfigError::Invalid(format!("host {missing} has no tags configured")).into(),
                );
            }
        }
        for agv in &config.agv {
            if site.agv(agv.host).is_none() {
                return Err(SetupError::UnknownHost(agv.host));
            }
        }
        Ok(config)
    }

    /// The localisation core these flags describe.
    pub fn localisation(&self) -> Result<(Localisation, UwbConfig), SetupError> {
        let site = Site::load(&self.site)?;
        let config = self.uwb_config(&site)?;
        Ok((Localisation::for_site(&config, &site, self.output), config))
    }

    /// The service loop's configuration; refuses to listen beyond loopback without --allow-from.
    pub fn service_config(&self) -> Result<Config, SetupError> {
        let allow_from = if self.allow_from.is_empty() {
            if !self.listen.ip().is_loopback() {
                return Err(SetupError::AllowFromRequired(self.listen));
            }
            None
        } else {
            Some(self.allow_from.clone())
        };
        Ok(Config {
            period: self.period,
            speed: self.speed,
            rules: FeedRules {
                allow_from,
                feed_timeout: self.feed_timeout,
                garbage_timeout: self.garbage_timeout,
            },
            read_budget: self.read_budget.max(1),
        })
    }
}

pub use transhumus_bus::parse_seconds;

/// One `--allow-from` address; an empty one (an unset `TRANSHUMUS_UWB_ALLOW_FROM=` line) says what
/// is missing.
pub fn parse_peer(text: &str) -> Result<IpAddr, String> {
    let text = text.trim();
    if text.is_empty() {
        return Err("empty: give the Ubisense module's IP address".into());
    }
    text.parse()
        .map_err(|e| format!("`{text}` is not an IP address ({e})"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    fn parse(args: &[&str]) -> Result<Args, clap::Error> {
        Args::try_parse_from(std::iter::once("uwb").chain(args.iter().copied()))
    }

    #[test]
    fn flags_parse_and_build_the_core() {
        Args::command().debug_assert();
        let args = parse(&[
            "--hosts",
            "2,4",
            "--listen",
            "127.0.0.1:0",
            "--output",
            "shadow",
        ])
        .expect("valid");
        let (loc, config) = args.localisation().expect("venice has 2 and 4");
        assert_eq!(loc.hosts().collect::<Vec<_>>(), vec![2, 4]);
        assert_eq!(config.agv.len(), 2);
        for bad in [
            &["--speed", "0"][..],
            &["--period", "-1"],
            &["--output", "both"],
            &["--listen", "nowhere"],
        ] {
            assert!(parse(bad).is_err(), "{bad:?}");
        }
        let open = parse(&["--listen", "0.0.0.0:1336"]).expect("parses");
        assert!(matches!(
            open.service_config(),
            Err(SetupError::AllowFromRequired(_))
        ));
        let listed = parse(&[
            "--listen",
            "0.0.0.0:1336",
            "--allow-from",
            "10.0.0.7,::1",
            "--allow-from",
            "127.0.0.2",
        ])
        .expect("parses");
        let rules = listed.service_config().expect("explicit list").rules;
        assert_eq!(rules.allow_from.as_ref().map(Vec::len), Some(3));
        let local = parse(&[])
            .expect("defaults")
            .service_config()
            .expect("loopback");
        assert_eq!(local.rules.allow_from, None);
        assert!(parse(&["--allow-from", "10.0.0.0/8"]).is_err());
        assert!(parse(&["--allow-from", ""]).is_err());
        let unknown = parse(&["--hosts", "9"]).expect("parses");
        assert!(matches!(
            unknown.localisation(),
            Err(SetupError::UnknownHost(9))
        ));
    }
}
