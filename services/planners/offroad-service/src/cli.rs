//! Command-line flags of the `offroad-service` binary (clap derive; the doc comments are the help text).

use std::time::Duration;

use clap::Parser;
use transhumus_bus::{parse_positive, parse_seconds, CommonArgs};

/// The offroad planner on the bus: drives the grand pianos of an offroad site.
///
/// Every --period it reads the latest published state (each piano's pose x, y, a and
/// last_seen_agv, its shocks counter and operator stop; the room's wind and visitors), runs the
/// planner (eq. B-2, B-3, the safety layer, eq. B-1) and pushes per piano `wheels`, `drive`,
/// `orders_at` and `restraint` (and, with --status, `status`); about every --view-period it pushes the room's `offroad`
/// view (outline, potentials, heat-map grids of the field) for the dashboard.
///
/// Freshness is judged on this process's own clock: a value is stale when it has not CHANGED for
/// longer than its limit (a pose: the site's limits.pose_max_age_s, the piano then stops with
/// restraint stale_pose; the wind: --wind-timeout, then calm; the visitors: --visitors-timeout,
/// then nobody). When no state came from the trajectory for --silence, nothing is pushed: the
/// pianos stop on their own once orders_at stops changing.
#[derive(Debug, Parser)]
#[command(name = "offroad-service", version)]
pub struct Cli {
    /// Bus endpoints and log format.
    #[command(flatten)]
    pub bus: CommonArgs,
    /// Offroad site: a built-in name (abattoirs-2014) or a site TOML file with an `[offroad]` table.
    #[arg(long, env = "TRANSHUMUS_SITE", default_value = "abattoirs-2014")]
    pub site: String,
    /// Planner step: orders are computed and pushed this often (seconds, or 500ms); below 1 s, as a
    /// piano stops when orders_at has not changed for 1 s. Also the safety layer's horizon.
    #[arg(long, env = "TRANSHUMUS_OFFROAD_PERIOD", default_value = "0.5", value_parser = parse_seconds)]
    pub period: Duration,
    /// The wind is calm (speed 0) once room.wind.at has not changed for this long (seconds).
    #[arg(long, env = "TRANSHUMUS_WIND_TIMEOUT", default_value = "5", value_parser = parse_seconds)]
    pub wind_timeout: Duration,
    /// The visitors are forgotten once room.visitors.at has not changed for this long (seconds).
    #[arg(long, env = "TRANSHUMUS_VISITORS_TIMEOUT", default_value = "3", value_parser = parse_seconds)]
    pub visitors_timeout: Duration,
    /// The bus is silent when no state came from the trajectory for this long: nothing is pushed.
    #[arg(long, env = "TRANSHUMUS_OFFROAD_SILENCE", default_value = "1", value_parser = parse_seconds)]
    pub silence: Duration,
    /// The room's `offroad` view (potentials, field heat maps) is pushed this often (seconds).
    #[arg(long, env = "TRANSHUMUS_OFFROAD_VIEW_PERIOD", default_value = "1", value_parser = parse_seconds)]
    pub view_period: Duration,
    /// Cell size of the field heat maps in the view, metres (at most 10 000 cells per piano:
    /// 0.25 m on abattoirs-2014).
    #[arg(long, env = "TRANSHUMUS_OFFROAD_FIELD_STEP", default_value_t = 1.0, value_parser = parse_positive)]
    pub field_step: f64,
    /// Also push an operator-readable `status` line with the orders. Off by default: `status`
    /// belongs to the pianos (the simulator or their own software writes it, e.g. "fell into
    /// staircase"), and `restraint` already says why a piano is held back. Only for pianos whose
    /// software writes no status.
    #[arg(long, env = "TRANSHUMUS_OFFROAD_STATUS")]
    pub status: bool,
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn flags_are_consistent_and_defaults_match_the_planner() {
        Cli::command().debug_assert();
        let cli = Cli::try_parse_from(["offroad-service"]).expect("defaults");
        assert_eq!(cli.site, "abattoirs-2014");
        assert_eq!(cli.period, Duration::from_millis(500));
        assert_eq!(cli.wind_timeout, Duration::from_secs(5));
        assert_eq!(cli.visitors_timeout, Duration::from_secs(3));
        assert_eq!(cli.silence, Duration::from_secs(1));
        assert_eq!(cli.view_period, Duration::from_secs(1));
        assert_eq!(cli.field_step, 1.0);
        assert!(!cli.status);
        let cli = Cli::try_parse_from([
            "offroad-service",
            "--period",
            "250ms",
            "--field-step",
            "0.5",
        ])
        .expect("valid");
        assert_eq!(cli.period, Duration::from_millis(250));
        assert_eq!(cli.field_step, 0.5);
        for bad in [
            vec!["offroad-service", "--field-step", "0"],
            vec!["offroad-service", "--field-step", "NaN"],
            vec!["offroad-service", "--period", "-1"],
        ] {
            assert!(Cli::try_parse_from(&bad).is_err(), "{bad:?}");
        }
    }
}
