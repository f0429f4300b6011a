//! The flags of the `lemon-service` binary.

use std::path::PathBuf;

use clap::Parser;
use transhumus_bus::CommonArgs;
use transhumus_proto::HostId;

/// LEMON coverage planner on the bus: watches the published state for a `plan_request` field (pushed
/// by any module into a robot's state), plans the cleaning path, writes the full plan to a JSON file
/// and pushes `plan` (status, metrics, a decimated path, the file) back into the same robot's state.
/// Maps are inline obstacle points or named files of --maps-dir; requests over the pixel budget,
/// the queue's length or naming anything else are refused with their reason.
#[derive(Parser, Debug)]
#[command(version)]
pub struct Cli {
    /// Answer requests of these hosts only (comma-separated ids; default: every host).
    #[arg(long, env = "TRANSHUMUS_HOSTS", value_delimiter = ',')]
    pub hosts: Vec<HostId>,
    /// Folder where the full plan documents are written (`plan-HOST-ID.json`).
    #[arg(long, env = "TRANSHUMUS_LEMON_OUT", default_value = "lemon-plans")]
    pub out_dir: PathBuf,
    /// Folder of the maps a request may name (`map`): regular files only, by file name.
    #[arg(long, env = "TRANSHUMUS_LEMON_MAPS")]
    pub maps_dir: Option<PathBuf>,
    /// Largest map file read, in bytes.
    #[arg(long, default_value_t = 32 * 1024 * 1024)]
    pub max_file_bytes: u64,
    /// Most pixels of one request's grid (width × height).
    #[arg(long, default_value_t = 6_000_000)]
    pub max_pixels: usize,
    /// Seconds of planning per request (a request may ask for less with `time_limit_s`); then the
    /// planner stops searching and the best complete plan so far is answered.
    #[arg(long, default_value_t = 10.0, value_parser = transhumus_bus::parse_positive)]
    pub time_limit: f64,
    /// Requests waiting for the worker at most; more are refused.
    #[arg(long, default_value_t = 4)]
    pub queue: usize,
    /// Bus endpoints and logging.
    #[command(flatten)]
    pub bus: CommonArgs,
}
