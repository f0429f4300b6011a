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
use crate::guard::{
    connection_cap, ThrottleConfig, DEFAULT_DISCONNECT_AFTER, DEFAULT_MAX_CONNECTIONS,
    DEFAULT_MAX_PAGES, DEFAULT_MAX_PER_IP,
};
use crate::history::Decimation;
use crate::listen::ListenConfig;
use crate::server::ServerOptions;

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
    /// States per second sent to each page at most, Hz (a new state from the trajectory goes out at once).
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
    /// Origin whose pages may open the websocket besides the dashboard's own (e.g.
    /// `https://dashboard.example.org` behind a TLS proxy); repeatable. `null` and other origins are
    /// refused; clients that send no Origin (scripts, not browsers) are accepted.
    #[arg(long = "allow-origin", env = "TRANSHUMUS_DASHBOARD_ALLOW_ORIGIN", value_delimiter = ',', value_parser = parse_origin)]
    pub allow_origins: Vec<String>,
    /// Open TCP connections at most (lowered to fit the open-files limit).
    #[arg(long, env = "TRANSHUMUS_DASHBOARD_MAX_CONNECTIONS", default_value_t = DEFAULT_MAX_CONNECTIONS, value_parser = parse_count)]
    pub max_connections: usize,
    /// Open TCP connections from one address at most (behind a reverse proxy every page comes from
    /// the proxy's address: raise it there).
    #[arg(long, env = "TRANSHUMUS_DASHBOARD_MAX_PER_IP", default_value_t = DEFAULT_MAX_PER_IP, value_parser = parse_count)]
    pub max_connections_per_ip: usize,
    /// Open websocket pages at most (kept below --max-connections so /healthz always finds a slot).
    #[arg(long, env = "TRANSHUMUS_DASHBOARD_MAX_PAGES", default_value_t = DEFAULT_MAX_PAGES, value_parser = parse_count)]
    pub max_pages: usize,
    /// A connection that has not sent its request headers after this is closed, seconds.
    #[arg(long, env = "TRANSHUMUS_DASHBOARD_HEADER_TIMEOUT", default_value = "10", value_parser = parse_seconds)]
    pub header_timeout: Duration,
    /// Pages are pinged this often; one silent for two intervals is dropped, seconds.
    #[arg(long, env = "TRANSHUMUS_DASHBOARD_PING_INTERVAL", default_value = "10", value_parser = parse_seconds)]
    pub ping_interval: Duration,
    /// A page that does not take a message within this is dropped, seconds.
    #[arg(long, env = "TRANSHUMUS_DASHBOARD_SEND_TIMEOUT", default_value = "10", value_parser = parse_seconds)]
    pub send_timeout: Duration,
    /// Back-off after the first wrong tokens from one address (3 are free), doubling at each further
    /// one up to 60 s, seconds.
    #[arg(long, env = "TRANSHUMUS_DASHBOARD_TOKEN_BACKOFF", default_value = "1", value_parser = parse_seconds)]
    pub token_backoff: Duration,
    /// Keep the shared alert board (who acknowledged which alert, when) in this file, so it
    /// survives a restart; written atomically. A file that cannot be read is reported and the
    /// board starts empty.
    #[arg(long, env = "TRANSHUMUS_DASHBOARD_ALERTS_STATE")]
    pub alerts_state: Option<PathBuf>,
    /// Replay mode: serve this recording (`record`'s MCAP) instead of the bus, with a timeline; no
    /// bus connection is opened and every command is refused.
    #[arg(long, env = "TRANSHUMUS_DASHBOARD_REPLAY")]
    pub replay: Option<PathBuf>,
    /// Replay mode: the speed it starts at (1, 10, 60 or 600 recorded seconds per second).
    #[arg(long, default_value_t = 1.0, requires = "replay", value_parser = parse_speed)]
    pub replay_speed: f64,
    /// The recorder's incident folder (`record --dump-on-alert DIR`), listed on /api/incidents and
    /// on the page.
    #[arg(long, env = "TRANSHUMUS_DASHBOARD_INCIDENTS")]
    pub incidents: Option<PathBuf>,
    /// Wrong tokens from one address after which its pages are closed.
    #[arg(long, env = "TRANSHUMUS_DASHBOARD_TOKEN_DISCONNECT", default_value_t = DEFAULT_DISCONNECT_AFTER, value_parser = clap::value_parser!(u32).range(1..))]
    pub token_disconnect_after: u32,
}

/// Operator tokens shorter than this draw a warning at start (the launcher draws 26 characters).
pub const MIN_TOKEN_CHARS: usize = 16;

impl Cli {
    /// The bridge configuration these flags describe, for `site`.
    pub fn config(&self, site: transhumus_proto::site::Site) -> BridgeConfig {
        BridgeConfig {
            rate: self.rate,
            decimation: Decimation::for_hours(self.history),
            hold_period: self.hold_period,
            deadlock_wait: self.deadlock_wait,
            stale_after: self.stale,
            throttle: ThrottleConfig {
                backoff_base: self.token_backoff,
                disconnect_after: self.token_disconnect_after,
                ..ThrottleConfig::default()
            },
            ..BridgeConfig::new(site, self.token.as_deref().and_then(Token::new))
        }
    }

    /// The server options these flags describe, with the connection cap lowered to fit `descriptors`
    /// (the open-files limit, when known) and the page cap kept below it. The second value says what
    /// was lowered, for a warning.
    pub fn server_options(&self, descriptors: Option<usize>) -> (ServerOptions, Option<String>) {
        let (max_connections, lowered) = connection_cap(self.max_connections, descriptors);
        let headroom = (max_connections / 8).clamp(1, 64);
        let max_pages = self
            .max_pages
            .min(max_connections.saturating_sub(headroom).max(1));
        let mut notes = Vec::new();
        if lowered {
            notes.push(format!(
                "--max-connections {} lowered to {max_connections} to fit the open-files limit of {}                  (raise LimitNOFILE / ulimit -n)",
                self.max_connections,
                descriptors.unwrap_or_default()
            ));
        }
        if max_pages < self.max_pages {
            notes.push(format!(
                "--max-pages {} lowered to {max_pages} to keep {headroom} connections for plain requests",
                self.max_pages
            ));
        }
        let options = ServerOptions {
            listen: ListenConfig {
                max_connections,
                max_per_ip: self.max_connections_per_ip,
                header_timeout: self.header_timeout,
            },
            max_pages,
            ping_interval: self.ping_interval,
            send_timeout: self.send_timeout,
            allow_origins: self.allow_origins.clone(),
            incidents: self.incidents.clone(),
        };
        (options, (!notes.is_empty()).then(|| notes.join("; ")))
    }

    /// A warning about the configured token, when it is short enough to be guessed.
    pub fn token_warning(&self) -> Option<String> {
        let length = self.token.as_deref().map(|t| t.trim().chars().count())?;
        (length > 0 && length < MIN_TOKEN_CHARS).then(|| {
            format!(
                "the operator token is {length} characters long: use at least {MIN_TOKEN_CHARS} random                  characters (the launcher draws 26, 130 bits)"
            )
        })
    }
}

fn parse_speed(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(x) if crate::replay::SPEEDS.contains(&x) => Ok(x),
        _ => Err(format!(
            "`{text}` is not a replay speed (one of {:?})",
            crate::replay::SPEEDS
        )),
    }
}

fn parse_count(text: &str) -> Result<usize, String> {
    match text.trim().parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err(format!("`{text}` is not a whole number ≥ 1")),
    }
}

fn parse_origin(text: &str) -> Result<String, String> {
    let origin = text.trim();
    let rest = origin
        .strip_prefix("http://")
        .or_else(|| origin.strip_prefix("https://"));
    match rest {
        Some(host) if !host.is_empty() && !host.trim_end_matches('/').contains('/') => {
            Ok(origin.to_owned())
        }
        _ => Err(format!(
            "`{text}` is not an origin: expected http(s)://host[:port], without a path"
        )),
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
        assert!(cli
            .token_warning()
            .is_some_and(|w| w.contains("3 characters")));
        for bad in [
            ["--rate", "0"],
            ["--rate", "1000"],
            ["--history", "-1"],
            ["--listen", "nowhere"],
            ["--stale", "x"],
            ["--allow-origin", "evil.example.com"],
            ["--allow-origin", "http://host/path"],
            ["--max-connections", "0"],
            ["--token-disconnect-after", "0"],
        ] {
            assert!(
                Cli::try_parse_from(["ws-bridge", bad[0], bad[1]]).is_err(),
                "{bad:?}"
            );
        }
    }

    #[test]
    fn server_options_fit_the_descriptors_and_keep_headroom() {
        let cli = Cli::try_parse_from([
            "ws-bridge",
            "--allow-origin",
            "https://dashboard.example.org",
            "--allow-origin",
            "http://10.0.0.2:8080,http://tablet.local",
            "--max-connections",
            "2000",
            "--max-pages",
            "5000",
            "--token",
            "a-long-enough-operator-token",
        ])
        .expect("flags");
        assert_eq!(cli.allow_origins.len(), 3);
        assert_eq!(cli.token_warning(), None);
        let (options, note) = cli.server_options(Some(1024));
        assert_eq!(options.listen.max_connections, 960);
        assert_eq!(options.max_pages, 960 - 64);
        let note = note.expect("a note");
        assert!(
            note.contains("open-files limit of 1024") && note.contains("--max-pages"),
            "{note}"
        );
        let (options, note) = Cli::try_parse_from(["ws-bridge"])
            .expect("defaults")
            .server_options(Some(65536));
        assert_eq!(
            (options.listen.max_connections, options.max_pages, note),
            (512, 256, None)
        );
    }
}
