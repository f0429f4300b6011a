//! The `granier-serial` binary's command line (clap derive; the doc comments are the help text).

use std::path::PathBuf;

use clap::Parser;
use transhumus_bus::CommonArgs;
use transhumus_proto::HostId;

use crate::service::BAUD;

/// Granier probe logger on a serial line: reads `dd-mm-yy HH:MM:SS v1 v2 v3` lines from the tty
/// (stripping NUL/EOT), appends every valid line to the day's log in the replay format, and pushes
/// `granier: [v1, v2, v3]` when the values lie in the probe range. Survives the device being
/// unplugged and plugged back.
#[derive(Debug, Clone, Parser)]
#[command(name = "granier-serial", version)]
pub struct Args {
    /// The serial device of the logger.
    #[arg(
        long,
        env = "TRANSHUMUS_GRANIER_DEVICE",
        default_value = "/dev/ttyUSB0"
    )]
    pub device: PathBuf,
    /// Baud rate of the line.
    #[arg(long, default_value_t = BAUD)]
    pub baud: u32,
    /// Id of the AGV whose tree carries the probes.
    #[arg(long, env = "TRANSHUMUS_HOST")]
    pub host: HostId,
    /// Site (built-in name or file): its probe_range is the default accepted range.
    #[arg(long, env = "TRANSHUMUS_SITE", default_value = "venice-2015")]
    pub site: String,
    /// Lowest accepted value (default: the site's probe_range).
    #[arg(long, allow_negative_numbers = true)]
    pub min: Option<f64>,
    /// Highest accepted value (default: the site's probe_range).
    #[arg(long, allow_negative_numbers = true)]
    pub max: Option<f64>,
    /// Folder of the day's log `granier-<host>.log` (replay format, appended).
    #[arg(long, env = "TRANSHUMUS_GRANIER_LOG_DIR", default_value = ".")]
    pub log_dir: PathBuf,
    /// Bus endpoints and logging.
    #[command(flatten)]
    pub bus: CommonArgs,
}

impl Args {
    /// The path of the day's log.
    pub fn log_path(&self) -> PathBuf {
        self.log_dir.join(format!("granier-{}.log", self.host))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn flags_parse() {
        Args::command().debug_assert();
        let args = Args::try_parse_from([
            "g",
            "--host",
            "3",
            "--device",
            "/tmp/tty",
            "--min",
            "-1",
            "--log-dir",
            "/tmp/x",
        ])
        .expect("valid");
        assert_eq!(args.log_path(), PathBuf::from("/tmp/x/granier-3.log"));
        assert_eq!(args.min, Some(-1.0));
        assert!(Args::try_parse_from(["g"]).is_err(), "--host is required");
    }
}
