//! `lemon`: command-line front end of the LEMON coverage path planner.

mod bench_cmd;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;
use transhumus_lemon::bitmap::{self, ForbiddenZone};
use transhumus_lemon::budget::Fraction;
use transhumus_lemon::check::{check_plan_pixels, CheckGrid, PixelVerdict};
use transhumus_lemon::geom::pose;
use transhumus_lemon::geom::{Point, Pose};
use transhumus_lemon::output::{plan_image, plan_svg, png_bytes, PlanDocument};
use transhumus_lemon::robot::PRESETS;
use transhumus_lemon::robot::{DriveMode, RobotConfig};
use transhumus_lemon::rosmap::{self, MapMode, Thresholds};
use transhumus_lemon::{build_bitmap, input, plan, LemonError, MapSource, PlanRequest};
use transhumus_process::{exit, exit_error, main_with, LogFormat};

/// LEMON coverage path planner for a floor-cleaning robot.
///
/// Reads a map (laser obstacle points or a floor-plan image), finds the walls with Hough
/// transforms, plans side-brush lanes along them and main-brush lanes over the surface,
/// orders and links them with Reeds–Shepp/Dubins curves (hybrid A* around obstacles), and
/// writes the plan as JSON with optional SVG/PNG pictures.
///
/// Example: lemon plan --map corpus/ros/depot.yaml --out plan.json --svg plan.svg; then
/// lemon check plan.json --map corpus/ros/depot.yaml
///
/// Exit codes: 0 success, 2 usage error, 65 bad input data, 66 input file missing or
/// unreadable, 1 other failure (for example writing an output file, or a check that failed).
#[derive(Parser, Debug)]
#[command(name = "lemon", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Plans a coverage path for one map.
    Plan(PlanArgs),
    /// Checks a plan independently of the planner: brush strips painted along the sampled path,
    /// reachable floor recomputed from the robot and the start, body collisions counted.
    Check(CheckArgs),
    /// Plans and checks every map of the corpus (ROS maps, synthetic maps, generated floors) and
    /// prints a Markdown table.
    Bench(bench_cmd::BenchArgs),
    /// Writes a generated floor of the corpus as a ROS map (PGM + YAML).
    Floor(bench_cmd::FloorArgs),
}

/// Where the map comes from (exactly one of --map, --points, --image).
#[derive(Args, Debug)]
struct MapArgs {
    /// ROS map_server map: the YAML (resolution, origin, negate, thresholds, mode) beside its
    /// PGM/PNG image. Unknown (grey) pixels are not floor; coordinates are in the map's frame.
    #[arg(long, conflicts_with_all = ["points", "image"])]
    map: Option<PathBuf>,
    /// Obstacle point file: two numbers (metres) per line.
    #[arg(long, conflicts_with = "image")]
    points: Option<PathBuf>,
    /// Grid resolution (metres per pixel) for --points.
    #[arg(long, default_value_t = 0.05)]
    resolution: f64,
    /// Floor-plan image (PNG or PGM; light = free, dark or grey = not floor); origin at its
    /// bottom-left corner.
    #[arg(long)]
    image: Option<PathBuf>,
    /// Image scale in metres per pixel (required with --image).
    #[arg(long, requires = "image")]
    scale: Option<f64>,
    /// --image: occupancy probability (1 - grey/255) below which a pixel is floor; the default
    /// 0.196 makes ROS's unknown grey (205) and anything darker not floor.
    #[arg(long, requires = "image", default_value_t = 0.196)]
    free_thresh: f64,
    /// --image: occupancy probability above which a pixel is an obstacle (between the two
    /// thresholds it is unknown, which is not floor either).
    #[arg(long, requires = "image", default_value_t = 0.65)]
    occupied_thresh: f64,
    /// --image: white is occupied, black is free.
    #[arg(long, requires = "image")]
    negate: bool,
}

#[derive(Args, Debug)]
struct PlanArgs {
    #[command(flatten)]
    map: MapArgs,
    /// Start pose "x,y,theta" (metres, radians); default: the most open reachable place.
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
    start: Option<Pose>,
    /// Robot description file (TOML, or JSON when the name ends in .json).
    #[arg(long, conflicts_with = "preset")]
    robot: Option<PathBuf>,
    /// Built-in robot: scrubber (default: a robot replacing a ride-on scrubber) or home (0.35 m,
    /// differential drive).
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(PRESETS))]
    preset: Option<String>,
    /// Forbidden zone, repeatable: "circle:x,y,r" or "polygon:x1,y1,x2,y2,x3,y3,...".
    #[arg(long, value_parser = parse_zone, allow_hyphen_values = true)]
    forbid: Vec<ForbiddenZone>,
    /// Radius (m) of round pillars to detect with the circular Hough transform, repeatable.
    #[arg(long = "pillar-radius")]
    pillar_radius: Vec<f64>,
    /// Sweep the whole surface along the dominant wall (the thesis' behaviour) instead of
    /// choosing a direction per cell.
    #[arg(long)]
    single_direction: bool,
    /// Differential-drive robot: reversing costs no stop at cusps.
    #[arg(long)]
    differential: bool,
    /// Order the whole floor at once, every wall lane before the surface lanes (the thesis'
    /// order), instead of room by room (rooms are split at doors).
    #[arg(long)]
    whole_floor: bool,
    /// Link wall lanes at corners with any curve instead of the C.6 corner shortcut (both lanes
    /// cut short and joined by a brushing Dubins curve), for comparison.
    #[arg(long)]
    no_corner_shortcut: bool,
    /// Turn at inner corners between wall lanes without driving into the corner twice with the
    /// body turned (the side brush reaching the corner's floor that no lane sweeps), for
    /// comparison.
    #[arg(long)]
    no_corner_poke: bool,
    /// Links clean nothing (but the corner turns driven with the side brush out), for comparison:
    /// by default the main brush runs on their forward motions (the robot file's `link_brush`).
    #[arg(long)]
    no_link_brush: bool,
    /// Seconds of planning after which every stage stops searching and the best complete plan
    /// found so far is written (its metrics' `cut` says what was cut short).
    #[arg(long, default_value_t = 10.0)]
    time_limit: f64,
    /// Output plan (JSON).
    #[arg(long)]
    out: PathBuf,
    /// Output picture (SVG) of labels, lanes and links.
    #[arg(long)]
    svg: Option<PathBuf>,
    /// Output picture (PNG, grid frame) of labels and path.
    #[arg(long)]
    png: Option<PathBuf>,
    /// Hide the progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(Args, Debug)]
struct CheckArgs {
    /// The plan document written by `lemon plan --out`.
    plan: PathBuf,
    #[command(flatten)]
    map: MapArgs,
    /// Exit with status 1 when the coverage is below this share (collisions always fail).
    #[arg(long, default_value_t = 0.0)]
    min_coverage: f64,
    /// A PNG of the checker's verdicts: missed reachable floor red, swept floor green,
    /// unreachable floor grey, not floor black.
    #[arg(long)]
    png: Option<PathBuf>,
}

fn parse_numbers(s: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .map(|t| {
            let v: f64 = t
                .trim()
                .parse()
                .map_err(|_| format!("{t:?} is not a number"))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format!("{t} is not finite"))
            }
        })
        .collect()
}

fn parse_pose(s: &str) -> Result<Pose, String> {
    let v = parse_numbers(s)?;
    if v.len() != 3 {
        return Err(format!("expected x,y,theta, got {} numbers", v.len()));
    }
    Ok(pose(v[0], v[1], v[2]))
}

fn parse_zone(s: &str) -> Result<ForbiddenZone, String> {
    let (kind, rest) = s
        .split_once(':')
        .ok_or("expected circle:x,y,r or polygon:x1,y1,...")?;
    let v = parse_numbers(rest)?;
    match kind {
        "circle" if v.len() == 3 && v[2] > 0.0 => Ok(ForbiddenZone::Circle {
            center: Point::new(v[0], v[1]),
            radius: v[2],
        }),
        "circle" => Err("circle needs x,y,r with r > 0".into()),
        "polygon" if v.len() >= 6 && v.len() % 2 == 0 => Ok(ForbiddenZone::Polygon {
            vertices: v.chunks(2).map(|c| Point::new(c[0], c[1])).collect(),
        }),
        "polygon" => Err("polygon needs at least three x,y vertices".into()),
        other => Err(format!("unknown zone kind {other:?} (circle or polygon)")),
    }
}

/// Failure classes mapped to exit codes.
enum Failure {
    Usage(anyhow::Error),
    Data(anyhow::Error),
    NoInput(anyhow::Error),
    Other(anyhow::Error),
}

impl Failure {
    /// The error [`main_with`] logs (with its context chain) and turns into the class's exit code:
    /// 2 usage, 65 bad input data, 66 an input that cannot be read, 1 anything else.
    fn into_exit_error(self) -> anyhow::Error {
        let (code, what, e) = match self {
            Failure::Usage(e) => (exit::USAGE, "usage error: ", e),
            Failure::Data(e) => (exit::DATA, "bad input data: ", e),
            Failure::NoInput(e) => (exit::NO_INPUT, "", e),
            Failure::Other(e) => (exit::FAILURE, "", e),
        };
        exit_error(code, format!("lemon: {what}{e:#}"))
    }
}

fn read_input(path: &Path) -> Result<Vec<u8>, Failure> {
    std::fs::read(path)
        .map_err(|e| Failure::NoInput(anyhow::anyhow!("cannot read {}: {e}", path.display())))
}

fn data(e: LemonError) -> Failure {
    match e {
        LemonError::InvalidParameter { .. } => Failure::Usage(e.into()),
        other => Failure::Data(other.into()),
    }
}

fn load_map(m: &MapArgs) -> Result<MapSource, Failure> {
    let with_path = |p: &Path| {
        let p = p.display().to_string();
        move |e: LemonError| Failure::Data(anyhow::Error::from(e).context(p))
    };
    if let Some(p) = &m.map {
        let text = String::from_utf8(read_input(p)?)
            .map_err(|_| Failure::Data(anyhow::anyhow!("{}: not UTF-8 text", p.display())))?;
        let dir = p.parent().map(Path::to_path_buf).unwrap_or_default();
        let mut missing = None;
        let mut read_image = |name: &str| -> transhumus_lemon::Result<Vec<u8>> {
            let file = dir.join(name);
            std::fs::read(&file).map_err(|e| {
                missing = Some(format!(
                    "cannot read {} (the map's image): {e}",
                    file.display()
                ));
                LemonError::MapFile {
                    field: "image".into(),
                    reason: "names a file that cannot be read".into(),
                }
            })
        };
        let source = input::ros_map(&text, &mut read_image, bitmap::MAX_PIXELS);
        if let Some(why) = missing {
            return Err(Failure::NoInput(anyhow::anyhow!(why)));
        }
        return source.map_err(with_path(p));
    }
    if let Some(p) = &m.points {
        let bytes = read_input(p)?;
        let text = String::from_utf8(bytes)
            .map_err(|_| Failure::Data(anyhow::anyhow!("{}: not UTF-8 text", p.display())))?;
        let points = input::parse_points(&text).map_err(with_path(p))?;
        return Ok(MapSource::Points {
            points,
            resolution: m.resolution,
        });
    }
    if let Some(p) = &m.image {
        let scale = m
            .scale
            .ok_or_else(|| Failure::Usage(anyhow::anyhow!("--image needs --scale M_PER_PX")))?;
        let thresholds = Thresholds {
            mode: MapMode::Trinary,
            negate: m.negate,
            occupied: m.occupied_thresh,
            free: m.free_thresh,
        }
        .checked()
        .map_err(|e| Failure::Usage(e.into()))?;
        let rows = rosmap::decode_occupancy(&read_input(p)?, &thresholds, bitmap::MAX_PIXELS)
            .map_err(with_path(p))?;
        return Ok(MapSource::Occupancy {
            rows,
            scale,
            origin: Point::new(0.0, 0.0),
            yaw: 0.0,
        });
    }
    Err(Failure::Usage(anyhow::anyhow!(
        "give --map FILE.yaml, --points FILE or --image FILE --scale M_PER_PX"
    )))
}

fn check(args: CheckArgs) -> Result<bool, Failure> {
    let doc: serde_json::Value = serde_json::from_slice(&read_input(&args.plan)?).map_err(|e| {
        Failure::Data(anyhow::anyhow!(
            "{}: not a plan document: {e}",
            args.plan.display()
        ))
    })?;
    let source = load_map(&args.map)?;
    let grid = CheckGrid::from_source(&source).map_err(data)?;
    let (report, verdicts) = check_plan_pixels(&doc, &grid).map_err(data)?;
    if let Some(path) = &args.png {
        let (w, h) = (grid.width as u32, grid.height as u32);
        let img = image::RgbImage::from_fn(w, h, |x, y| {
            let k = (grid.height - 1 - y as usize) * grid.width + x as usize;
            image::Rgb(match verdicts[k] {
                PixelVerdict::Blocked => [0, 0, 0],
                PixelVerdict::Unreachable => [150, 150, 150],
                PixelVerdict::Missed => [230, 30, 30],
                PixelVerdict::Cleaned => [120, 210, 120],
            })
        });
        img.save(path)
            .map_err(|e| Failure::Other(anyhow::anyhow!("{}: {e}", path.display())))?;
    }
    print_stdout(&serde_json::to_string_pretty(&report).map_err(|e| Failure::Other(e.into()))?)?;
    Ok(report.collision_samples == 0 && report.coverage >= args.min_coverage)
}

fn run(args: PlanArgs) -> Result<(), Failure> {
    let t0 = Instant::now();
    if !(args.time_limit.is_finite() && args.time_limit > 0.0) {
        return Err(Failure::Usage(anyhow::anyhow!(
            "--time-limit must be a positive number of seconds"
        )));
    }
    let limit = args.time_limit;
    let budget = Fraction(move || t0.elapsed().as_secs_f64() / limit);
    let mut robot = match (&args.robot, &args.preset) {
        (Some(p), _) => {
            let text = String::from_utf8(read_input(p)?)
                .map_err(|_| Failure::Data(anyhow::anyhow!("{}: not UTF-8 text", p.display())))?;
            let json = p.extension().map(|e| e == "json").unwrap_or(false);
            RobotConfig::from_str_any(&text, json).map_err(|e| {
                Failure::Data(anyhow::Error::from(e).context(format!("{}", p.display())))
            })?
        }
        (None, Some(name)) => RobotConfig::preset(name).unwrap_or_default(),
        (None, None) => RobotConfig::default(),
    };
    if args.differential {
        robot.drive = DriveMode::Differential;
    }
    if args.no_link_brush {
        robot.link_brush = false;
    }
    let source = load_map(&args.map)?;
    let bm = build_bitmap(&source, &args.forbid).map_err(data)?;
    tracing::info!(
        width = bm.width,
        height = bm.height,
        angle_deg = bm.angle.to_degrees(),
        "bitmap built"
    );
    let big = bm.width * bm.height > 400_000;
    let bar = if big && !args.quiet {
        let b = indicatif::ProgressBar::new(1000);
        b.set_style(
            indicatif::ProgressStyle::with_template("{spinner} {elapsed_precise} [{bar:30}] {msg}")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Some(b)
    } else {
        None
    };
    let req = PlanRequest {
        robot,
        start: args.start,
        forbidden: args.forbid.clone(),
        pillar_radii: args.pillar_radius.clone(),
        single_direction: args.single_direction,
        whole_floor: args.whole_floor,
        no_corner_shortcut: args.no_corner_shortcut,
        no_corner_poke: args.no_corner_poke,
    };
    let mut last_stage = String::new();
    let mut progress = |stage: &str, f: f64| {
        if stage != last_stage {
            tracing::debug!(
                stage,
                elapsed_s = t0.elapsed().as_secs_f64(),
                peak_mb = bench_cmd::peak_rss_kb().unwrap_or(0) / 1024,
                "stage started"
            );
            last_stage = stage.to_string();
        }
        if let Some(b) = &bar {
            b.set_message(stage.to_string());
            b.set_position((f.clamp(0.0, 1.0) * 1000.0) as u64);
        }
    };
    let result = plan(bm, &req, &mut progress, &budget).map_err(data)?;
    if let Some(b) = &bar {
        b.finish_and_clear();
    }
    let elapsed = t0.elapsed().as_secs_f64();
    let doc = PlanDocument::new(&result, Some(elapsed));
    let m = &doc.metrics;
    tracing::info!(
        coverage = format!("{:.4}", m.coverage),
        path_m = format!("{:.1}", m.path_length_m),
        cusps = m.cusps,
        time_s = format!("{:.0}", m.estimated_time_s),
        computation_s = format!("{:.2}", elapsed),
        "plan ready"
    );
    for what in &m.cut {
        tracing::warn!("time limit of {} s: {what}", args.time_limit);
    }
    let json = serde_json::to_string(&doc).map_err(|e| Failure::Other(e.into()))?;
    write(&args.out, json.as_bytes())?;
    if let Some(p) = &args.svg {
        write(p, plan_svg(&result).as_bytes())?;
    }
    if let Some(p) = &args.png {
        write(p, &png_bytes(&plan_image(&result)))?;
    }
    print_stdout(
        &serde_json::to_string_pretty(&doc.metrics).map_err(|e| Failure::Other(e.into()))?,
    )?;
    Ok(())
}

/// Prints `text` and a newline on stdout. A reader that has gone away (`lemon check ... | head`)
/// is not an error: the files are written and the exit code still says what it says (`println!`
/// panicked there).
fn print_stdout(text: &str) -> Result<(), Failure> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{text}").and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(Failure::Other(
            anyhow::anyhow!("cannot write to stdout: {e}"),
        )),
        _ => Ok(()),
    }
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), Failure> {
    std::fs::write(path, bytes)
        .with_context(|| format!("cannot write {}", path.display()))
        .map_err(Failure::Other)
}

fn main() -> ExitCode {
    // clap prints help and version on stdout (exit 0) and usage errors on stderr (exit 2).
    let cli = Cli::parse();
    main_with(LogFormat::Text, || {
        let outcome = match cli.command {
            Command::Plan(args) => run(args).map(|()| true),
            Command::Check(args) => check(args),
            Command::Bench(args) => bench_cmd::bench(&args)
                .map(|()| true)
                .map_err(Failure::Other),
            Command::Floor(args) => bench_cmd::floor(&args)
                .map(|()| true)
                .map_err(Failure::Other),
        };
        match outcome {
            Ok(true) => Ok(exit::OK),
            // `lemon check` found the plan wanting (the verdict is on stdout).
            Ok(false) => Ok(exit::FAILURE),
            Err(failure) => Err(failure.into_exit_error()),
        }
    })
}
