//! Command-line flags of the `ws-bridge` binary (clap derive; the doc comments are the help text).

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use clap::Parser;
use transhumus_bus::{parse_positive, CommonArgs};

use crate::bridge::{
    BridgeConfig, DEFAULT_DEADLOCK_WAIT, DEFAULT_HISTORY_HOURS, DEFAULT_RATE, DEFAULT_STALE_AFTER,
};
use crate::command::Token;
use crate::history::Decimation;

/// Default address of the dashboard.
pub const DEFAULT_LISTEN: &str = "0.0.0.0:8080";

/// Operator dashboard: serves the web page and bridges the trajectory's bus to it over a websocket.
///
/// Viewing is open to anybody who reaches the address; commands need the operator token. Without a
/// token the dashboard is view-only.
#[derive(Debug, Parser)]
#[command(name = "ws-bridge", version)]
pub struct Cli {
    /// Bus endpoints and log format.
    #[command(flatten)]
    pub bus: CommonArgs,
    /// Site shown and used to check destinations: a built-in name (venice-2015, mona-2017, lemon-demo, abattoirs-2014) or a TOML file.
    #[arg(long, env = "TRANSHUMUS_SITE", default_value = "venice-2015")]
    pub site: String,
    /// Address the dashboard listens on (HTTP and websocket).
    #[arg(long, env = "TRANSHUMUS_LISTEN", default_value = DEFAULT_LISTEN)]
    pub listen: SocketAddr,
    /// Operator token that commands must carry; without one the dashboard is view-only.
    #[arg(long, env = "TRANSHUMUS_OPERATOR_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// States per second sent to each page, Hz.
    #[arg(long, env = "TRANSHUMUS_DASHBOARD_RATE", default_value_t = DEFAULT_RATE, value_parser = parse_rate)]
    pub rate: f64,
    /// Hours of traces and probe values kept and sent to a newly opened page.
    #[arg(long, env = "TRANSHUMUS_DASHBOARD_HISTORY", default_value_t = DEFAULT_HISTORY_HOURS, value_parser = parse_hours)]
    pub history: f64,
    /// Held stops are pushed again this often, seconds.
    #[arg(long, env = "TRANSHUMUS_DASHBOARD_HOLD_PERIOD", default_value = "1", value_parser = parse_seconds)]
    pub hold_period: Duration,
    /// A tree waiting longer than this raises a deadlock alert, seconds.
    #[arg(long, env = "TRANSHUMUS_DASHBOARD_DEADLOCK_WAIT", default_value_t = DEFAULT_DEADLOCK_WAIT, value_parser = parse_positive)]
    pub deadlock_wait: f64,
    /// Data older than this is greyed out, seconds (a pose frozen for 3× this, at least 10 s, while the
    /// wheels turn raises "localisation lost").
    #[arg(long, env = "TRANSHUMUS_DASHBOARD_STALE", default_value_t = DEFAULT_STALE_AFTER, value_parser = parse_positive)]
    pub stale: f64,
    /// Serve the page from this folder instead of the copy compiled in (for editing web/ live).
    #[arg(long, env = "TRANSHUMUS_WEB_DIR")]
    pub web_dir: Option<PathBuf>,
}

impl Cli {
    /// The bridge configuration these flags describe, for `site`.
    pub fn config(&self, site: transhumus_proto::site::Site) -> BridgeConfig {
        BridgeConfig {
            rate: self.rate,
            decimation: Decimation::for_hours(self.history),
            hold_period: self.hold_period,
            deadlock_wait: self.deadlock_wait,
            stale_after: self.stale,
            ..BridgeConfig::new(site, self.token.as_deref().and_then(Token::new))
        }
    }
}

fn parse_rate(text: &str) -> Result<f64, String> {
    match parse_positive(text)? {
        x if (0.1..=100.0).contains(&x) => Ok(x),
        x => Err(format!("a rate of {x} Hz is outside [0.1, 100]")),
    }
}

fn parse_hours(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(x) if (0.0..=48.0).contains(&x) => Ok(x),
        _ => Err(format!("`{text}` is not a number of hours in [0, 48]")),
    }
}

use transhumus_bus::parse_seconds;

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn flags_parse_with_defaults_and_checks() {
        Cli::command().debug_assert();
        let cli = Cli::try_parse_from(["ws-bridge"]).expect("defaults");
        assert_eq!(cli.listen, DEFAULT_LISTEN.parse().expect("addr"));
        assert_eq!(cli.site, "venice-2015");
        assert_eq!(cli.rate, 10.0);
        let cli = Cli::try_parse_from([
            "ws-bridge",
            "--site",
            "mona-2017",
            "--listen",
            "127.0.0.1:0",
            "--token",
            "abc",
            "--rate",
            "2",
            "--history",
            "0.5",
            "--pull-port",
            "5000",
            "--pub-port",
            "5001",
        ])
        .expect("flags");
        let site = transhumus_proto::site::Site::load(&cli.site).expect("site");
        let config = cli.config(site);
        assert_eq!(config.period(), Duration::from_millis(500));
        assert_eq!(config.decimation.horizon, 1800.0);
        assert!(config.token.is_some_and(|t| t.matches("abc")));
        for bad in [
            ["--rate", "0"],
            ["--rate", "1000"],
            ["--history", "-1"],
            ["--listen", "nowhere"],
            ["--stale", "x"],
        ] {
            assert!(
                Cli::try_parse_from(["ws-bridge", bad[0], bad[1]]).is_err(),
                "{bad:?}"
            );
        }
    }
}
