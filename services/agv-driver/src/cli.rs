//! The `agv-driver` command line (clap derive; the doc comments are the `--help` text).

use std::net::SocketAddr;
use std::time::Duration;

use clap::Parser;
use transhumus_bus::CommonArgs;
use transhumus_proto::site::{Site, SiteError};
use transhumus_proto::HostId;

use crate::control::Config as ControlConfig;
use crate::link::{Timing, DEFAULT_CONNECT_TIMEOUT};
use crate::service::Config;

/// The controller address of the original installation.
pub const DEFAULT_AGV_ADDRESS: &str = "192.168.1.10:8001";

/// Driver of one real AGV: reads the trajectory's turret targets for --host from the bus, orders the
/// AGV controller over its TCP ASCII protocol (getSpeedAndPosition, setSpeedAndPosition(Calibration),
/// stop, getErrors) every --period, and pushes vm, tm, nt, vc, tc, reversed, errors, status and
/// last_seen_agv. Stops the AGV when the bus is silent for --bus-silence-stop.
#[derive(Debug, Clone, Parser)]
#[command(name = "agv-driver", version)]
pub struct Args {
    /// The AGV this driver runs (its id on the bus; one driver process per AGV).
    #[arg(long, env = "TRANSHUMUS_HOST")]
    pub host: HostId,
    /// Address of the AGV controller (IP:port).
    #[arg(long, env = "TRANSHUMUS_AGV_ADDRESS", default_value = DEFAULT_AGV_ADDRESS)]
    pub agv: SocketAddr,
    /// Site: a built-in name (venice-2015, mona-2017, lemon-demo) or the path of a site file (slew and wheel limits).
    #[arg(long, env = "TRANSHUMUS_SITE", default_value = "venice-2015")]
    pub site: String,
    /// Time between two cycles (seconds, or 200ms).
    #[arg(long, env = "TRANSHUMUS_AGV_PERIOD", default_value = "0.2", value_parser = parse_seconds)]
    pub period: Duration,
    /// Bus silence after which the status says "Disconnected from server".
    #[arg(long, env = "TRANSHUMUS_BUS_SILENCE_WARN", default_value = "3s", value_parser = parse_seconds)]
    pub bus_silence_warn: Duration,
    /// Bus silence after which the driver stops the AGV.
    #[arg(long, env = "TRANSHUMUS_BUS_SILENCE_STOP", default_value = "5s", value_parser = parse_seconds)]
    pub bus_silence_stop: Duration,
    /// Longest wait for a whole reply of the controller; then the connection is made again.
    #[arg(long, env = "TRANSHUMUS_AGV_REPLY_TIMEOUT", default_value = "1s", value_parser = parse_seconds)]
    pub reply_timeout: Duration,
    /// Quiet time that ends a reply (the protocol has no terminator).
    #[arg(long, env = "TRANSHUMUS_AGV_REPLY_GAP", default_value = "30ms", value_parser = parse_seconds)]
    pub reply_gap: Duration,
    /// First delay before reconnecting to the controller; doubles on each failure.
    #[arg(long, env = "TRANSHUMUS_AGV_RECONNECT_MIN", default_value = "0.5s", value_parser = parse_seconds)]
    pub reconnect_min: Duration,
    /// Largest delay before reconnecting.
    #[arg(long, env = "TRANSHUMUS_AGV_RECONNECT_MAX", default_value = "5s", value_parser = parse_seconds)]
    pub reconnect_max: Duration,
    /// Bus endpoints and logging.
    #[command(flatten)]
    pub bus: CommonArgs,
}

/// Why the flags do not describe a runnable driver.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// The site cannot be loaded.
    #[error(transparent)]
    Site(#[from] SiteError),
    /// The host is not an AGV of the site.
    #[error("host {host} is not an AGV of site {site} (its AGVs are {known:?})")]
    UnknownHost {
        /// The host asked for.
        host: HostId,
        /// The site's name.
        site: String,
        /// The site's hosts.
        known: Vec<HostId>,
    },
    /// The bus-silence times contradict each other.
    #[error("--bus-silence-warn ({warn:?}) must not exceed --bus-silence-stop ({stop:?})")]
    Silence {
        /// The warning time.
        warn: Duration,
        /// The stop time.
        stop: Duration,
    },
}

impl Args {
    /// The service configuration these flags describe.
    pub fn config(&self) -> Result<Config, SetupError> {
        let site = Site::load(&self.site)?;
        let agv = site.agv(self.host).ok_or_else(|| SetupError::UnknownHost {
            host: self.host,
            site: site.name.clone(),
            known: site.hosts(),
        })?;
        if self.bus_silence_warn > self.bus_silence_stop {
            return Err(SetupError::Silence {
                warn: self.bus_silence_warn,
                stop: self.bus_silence_stop,
            });
        }
        Ok(Config {
            agv: self.agv,
            control: ControlConfig {
                host: self.host,
                slew: site.motion.slew,
                layout: agv.turrets,
                traction_accel: site.motion.traction_accel,
                wheel_limit: agv.limits.wheel,
                period: self.period,
                silence_warn: self.bus_silence_warn,
                silence_stop: self.bus_silence_stop,
            },
            timing: Timing {
                reply_gap: self.reply_gap,
                reply_timeout: self.reply_timeout,
            },
            connect_timeout: DEFAULT_CONNECT_TIMEOUT,
            reconnect_min: self.reconnect_min,
            reconnect_max: self.reconnect_max,
        })
    }
}

pub use transhumus_bus::parse_seconds;

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &[&str]) -> Result<Args, clap::Error> {
        Args::try_parse_from(std::iter::once("agv-driver").chain(args.iter().copied()))
    }

    #[test]
    fn defaults_are_the_original_installation() {
        let args = parse(&["--host", "2"]).expect("valid");
        let config = args.config().expect("venice has host 2");
        assert_eq!(config.agv.to_string(), DEFAULT_AGV_ADDRESS);
        assert_eq!(config.control.period, Duration::from_millis(200));
        assert_eq!(config.control.silence_warn, Duration::from_secs(3));
        assert_eq!(config.control.silence_stop, Duration::from_secs(5));
        assert_eq!(config.timing.reply_gap, Duration::from_millis(30));
        assert!(config.control.wheel_limit > 0.0);
    }

    #[test]
    fn bad_flags_are_refused() {
        for bad in [
            &["--host", "2", "--agv", "somewhere"][..],
            &["--host", "two"],
            &["--host", "2", "--period", "0"],
            &["--host", "2", "--bus-silence-stop", "-1"],
            &["--host", "2", "--reply-gap", "soon"],
            &[],
        ] {
            assert!(parse(bad).is_err(), "{bad:?}");
        }
        let unknown = parse(&["--host", "9"]).expect("parses");
        assert!(matches!(
            unknown.config(),
            Err(SetupError::UnknownHost { .. })
        ));
        let contradictory = parse(&[
            "--host",
            "2",
            "--bus-silence-warn",
            "6s",
            "--bus-silence-stop",
            "5s",
        ])
        .expect("parses");
        assert!(matches!(
            contradictory.config(),
            Err(SetupError::Silence { .. })
        ));
        assert_eq!(parse_seconds("250ms"), Ok(Duration::from_millis(250)));
        assert_eq!(parse_seconds("2"), Ok(Duration::from_secs(2)));
    }
}
