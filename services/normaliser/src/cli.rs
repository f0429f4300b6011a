//! Command-line flags of the `normaliser` binary (clap derive; the doc comments are the help text).

use std::time::Duration;

use clap::Parser;
use transhumus_bus::{parse_positive, CommonArgs};
use transhumus_proto::HostId;

/// Granier normaliser: pushes gmi, gma and gm (probe values scaled to [0, 1]) for every AGV.
///
/// Running minimum and maximum per probe; while a probe's range is below --min-range its gm is 0.5
/// (neutral: half speed, no rotation). After a restart it resumes from the gmi/gma on the bus.
#[derive(Debug, Parser)]
#[command(name = "normaliser", version)]
pub struct Cli {
    /// Bus endpoints and log format.
    #[command(flatten)]
    pub bus: CommonArgs,
    /// Site whose AGVs are followed: a built-in name (venice-2015, mona-2017, lemon-demo) or a TOML file.
    #[arg(long, env = "TRANSHUMUS_SITE", default_value = "venice-2015")]
    pub site: String,
    /// Follow these hosts instead of the site's (comma-separated ids).
    #[arg(long, env = "TRANSHUMUS_HOSTS", value_delimiter = ',')]
    pub hosts: Vec<HostId>,
    /// Smallest max − min (probe units) divided by; below it gm is the neutral 0.5.
    #[arg(long, env = "TRANSHUMUS_NORMALISER_MIN_RANGE", default_value_t = crate::DEFAULT_MIN_RANGE, value_parser = parse_positive)]
    pub min_range: f64,
    /// The values are pushed again this often without a new reading (seconds, or 500ms).
    #[arg(long, env = "TRANSHUMUS_NORMALISER_PERIOD", default_value = "1", value_parser = parse_seconds)]
    pub period: Duration,
}

pub use transhumus_bus::parse_seconds;

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn flags() {
        Cli::command().debug_assert();
        let cli = Cli::try_parse_from(["normaliser", "--hosts", "3", "--min-range", "0.5"])
            .expect("valid");
        assert_eq!(
            (cli.hosts, cli.min_range, cli.period),
            (vec![3], 0.5, Duration::from_secs(1))
        );
        assert!(Cli::try_parse_from(["normaliser", "--min-range", "-1"]).is_err());
        assert!(Cli::try_parse_from(["normaliser", "--period", "0"]).is_err());
        assert_eq!(parse_seconds("500ms"), Ok(Duration::from_millis(500)));
    }
}
