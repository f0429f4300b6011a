//! Command-line flags of the `is-up` binary (clap derive; the doc comments are the help text).

use std::time::Duration;

use clap::Parser;
use transhumus_bus::CommonArgs;
use transhumus_proto::HostId;

/// Watchdog of the mesh: pushes `is_up` for every AGV of the site.
///
/// An AGV is up while the `last_seen_agv` the trajectory publishes for it changed within --timeout,
/// measured on this process's own monotonic clock: the clocks of the machines need not be synchronised.
/// Every AGV is down when no state came from the trajectory for --timeout.
#[derive(Debug, Parser)]
#[command(name = "is-up", version)]
pub struct Cli {
    /// Bus endpoints and log format.
    #[command(flatten)]
    pub bus: CommonArgs,
    /// Site whose AGVs are watched: a built-in name (venice-2015, mona-2017, lemon-demo) or a TOML file.
    #[arg(long, env = "TRANSHUMUS_SITE", default_value = "venice-2015")]
    pub site: String,
    /// Watch these hosts instead of the site's (comma-separated ids).
    #[arg(long, env = "TRANSHUMUS_HOSTS", value_delimiter = ',')]
    pub hosts: Vec<HostId>,
    /// An AGV whose last_seen_agv did not change for this long is down (seconds, or 500ms, 2s).
    /// The default, 1.7 s, leaves 0.3 s for the bus (the state reaching is-up, is_up reaching the
    /// published state), so operators see is_up false within 2 s of the AGV's last report.
    #[arg(long, env = "TRANSHUMUS_IS_UP_TIMEOUT", default_value = "1.7", value_parser = parse_seconds)]
    pub timeout: Duration,
    /// Every host's is_up is pushed this often, and at once when it changes (seconds, or 200ms).
    #[arg(long, env = "TRANSHUMUS_IS_UP_PERIOD", default_value = "0.2", value_parser = parse_seconds)]
    pub period: Duration,
}

pub use transhumus_bus::parse_seconds;

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn flags_are_consistent() {
        Cli::command().debug_assert();
        let cli =
            Cli::try_parse_from(["is-up", "--hosts", "2,4", "--period", "100ms"]).expect("valid");
        assert_eq!(cli.hosts, vec![2, 4]);
        assert_eq!(cli.period, Duration::from_millis(100));
        assert_eq!(cli.timeout, Duration::from_millis(1700));
    }

    #[test]
    fn durations() {
        assert_eq!(parse_seconds("0.2"), Ok(Duration::from_millis(200)));
        assert_eq!(parse_seconds("2s"), Ok(Duration::from_secs(2)));
        assert_eq!(parse_seconds("250ms"), Ok(Duration::from_millis(250)));
        for bad in ["0", "-1", "soon", "", "NaN", "1e400"] {
            assert!(parse_seconds(bad).is_err(), "{bad}");
        }
    }
}
