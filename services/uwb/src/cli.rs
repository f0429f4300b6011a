//! The `uwb` binary's command line (clap derive; the doc comments are the `--help` text).

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use clap::Parser;
use transhumus_bus::{parse_positive, CommonArgs};
use transhumus_proto::site::{Site, SiteError};
use transhumus_proto::HostId;

use crate::config::{ConfigError, UwbConfig};
use crate::localisation::{Localisation, Output};
use crate::service::{Config, DEFAULT_PORT};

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
    /// Address the Ubisense module connects to.
    #[arg(long, env = "TRANSHUMUS_UWB_LISTEN", default_value_t = SocketAddr::from(([0, 0, 0, 0], DEFAULT_PORT)))]
    pub listen: SocketAddr,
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
    /// Seconds of silence after which a connected module is dropped (it is expected to reconnect).
    #[arg(long, default_value = "5", value_parser = parse_seconds)]
    pub feed_timeout: Duration,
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
        let layouts: BTreeMap<HostId, _> = site.agvs.iter().map(|a| (a.host, a.turrets)).collect();
        Ok((Localisation::new(&config, &layouts, self.output), config))
    }

    /// The service loop's configuration.
    pub fn service_config(&self) -> Config {
        Config {
            period: self.period,
            speed: self.speed,
            feed_timeout: self.feed_timeout,
        }
    }
}

pub use transhumus_bus::parse_seconds;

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
        let unknown = parse(&["--hosts", "9"]).expect("parses");
        assert!(matches!(
            unknown.localisation(),
            Err(SetupError::UnknownHost(9))
        ));
    }
}
