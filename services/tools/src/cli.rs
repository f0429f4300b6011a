//! Command-line flags of `tap` and `send` (clap derive; the doc comments are the help text).

use clap::Parser;
use transhumus_bus::CommonArgs;
use transhumus_proto::HostId;

/// Prints the state the trajectory publishes, as a compact table or as JSON lines.
///
/// Filter with --host (repeatable) and --fields. Warns when nothing arrives for 5 s, but keeps waiting.
#[derive(Debug, Parser)]
#[command(name = "tap", version)]
pub struct TapCli {
    /// Bus endpoints and log format.
    #[command(flatten)]
    pub bus: CommonArgs,
    /// Show only this host (repeatable: --host 2 --host 3); all hosts by default.
    #[arg(long = "host", env = "TRANSHUMUS_TAP_HOSTS", value_delimiter = ',')]
    pub hosts: Vec<HostId>,
    /// Show only these fields, in this order (x,y,is_up); by default a few in the table, all in JSON.
    #[arg(long, env = "TRANSHUMUS_TAP_FIELDS", value_delimiter = ',')]
    pub fields: Vec<String>,
    /// Print one JSON object per state (the published shape, filtered) instead of a table.
    #[arg(long, env = "TRANSHUMUS_TAP_JSON")]
    pub json: bool,
    /// Exit (status 0) after printing this many states.
    #[arg(long, env = "TRANSHUMUS_TAP_COUNT")]
    pub count: Option<u64>,
    /// Print at most one state per this many seconds (default 1 for the table, 0 for JSON).
    #[arg(long, env = "TRANSHUMUS_TAP_EVERY")]
    pub every: Option<f64>,
    /// Print bus statistics each second instead of the state (like `ros2 topic hz`/`bw`): state
    /// frames per second and their sizes, merged patches per host, per field and sender, refused
    /// ones by reason (from the trajectory's audit socket). With --count, exit after that many
    /// reports.
    #[arg(long, conflicts_with = "json")]
    pub stats: bool,
    /// Port of the trajectory's audit PUB socket (for --stats).
    #[arg(long, env = "TRANSHUMUS_AUDIT_PORT", default_value_t = transhumus_bus::socket::DEFAULT_AUDIT_PORT)]
    pub audit_port: u16,
    /// With --stats: push a probe patch `{"tap_probe": n}` to this host each second and report the
    /// push→publish latency (needs push rights on a keyed bus; the field is removed on exit).
    #[arg(long, requires = "stats")]
    pub probe: Option<HostId>,
}

/// Pushes one patch to an AGV's state, e.g. `send --host 3 stop=true destination=[12,9]`.
///
/// Each value is read as JSON when it parses (`true`, `12.5`, `[12,9]`, `"text"`), else as a plain string.
/// Known fields are checked against the AGV state types first: a wrong type is reported and nothing
/// is sent (exit status 65).
#[derive(Debug, Parser)]
#[command(name = "send", version)]
pub struct SendCli {
    /// Bus endpoints and log format.
    #[command(flatten)]
    pub bus: CommonArgs,
    /// Id of the AGV (or piano) whose state is patched.
    #[arg(
        long,
        env = "TRANSHUMUS_HOST",
        required_unless_present = "room",
        conflicts_with = "room"
    )]
    pub host: Option<HostId>,
    /// Patch the room shared by the site instead of a host (`["room", {patch}]`: `wind`,
    /// `visitors`, ...; `null` clears a field).
    #[arg(long)]
    pub room: bool,
    /// The patch as a JSON object ('{"stop": true}'), instead of or besides field=value arguments.
    #[arg(long)]
    pub json: Option<String>,
    /// Wait up to 5 s until the published state shows the sent values; exit status 1 if it does not.
    #[arg(long)]
    pub wait_echo: bool,
    /// Assignments `field=value`.
    #[arg(value_name = "FIELD=VALUE")]
    pub assignments: Vec<String>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn flags() {
        TapCli::command().debug_assert();
        SendCli::command().debug_assert();
        let tap = TapCli::try_parse_from([
            "tap", "--host", "3", "--host", "2", "--fields", "x,y", "--json",
        ])
        .expect("valid");
        assert_eq!(
            (tap.hosts, tap.fields, tap.json),
            (vec![3, 2], vec!["x".into(), "y".into()], true)
        );
        let send =
            SendCli::try_parse_from(["send", "--host", "3", "stop=true", "destination=[12,9]"])
                .expect("valid");
        assert_eq!(send.assignments, vec!["stop=true", "destination=[12,9]"]);
        assert_eq!(send.host, Some(3));
        let room = SendCli::try_parse_from(["send", "--room", "visitors=null"]).expect("valid");
        assert!(room.room && room.host.is_none());
        assert!(SendCli::try_parse_from(["send", "stop=true"]).is_err());
        assert!(SendCli::try_parse_from(["send", "--room", "--host", "2", "x=1"]).is_err());
    }
}
