//! `lemon bench` and `lemon floor`: the corpus planned map by map, and generated floors written out.

use std::path::{Path, PathBuf};
use std::time::Instant;
use transhumus_lemon::budget::Fraction;

use clap::Args;
use transhumus_lemon::check::{check_plan_text, CheckGrid};
use transhumus_lemon::output::PlanDocument;
use transhumus_lemon::robot::{RobotConfig, PRESETS};
use transhumus_lemon::{build_bitmap, floors, input, plan, rosmap, MapSource, PlanRequest};

/// Options of `lemon bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// The corpus folder (ros/*.yaml and synthetic/*.png).
    #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/corpus"))]
    corpus: PathBuf,
    /// Generated floors: seeds 1 to N.
    #[arg(long, default_value_t = 30)]
    seeds: u64,
    /// Built-in robot.
    #[arg(long, default_value = "scrubber", value_parser = clap::builder::PossibleValuesParser::new(PRESETS))]
    preset: String,
    /// Planning time limit per map (s).
    #[arg(long, default_value_t = 10.0)]
    time_limit: f64,
    /// Only the maps whose name contains this.
    #[arg(long)]
    only: Option<String>,
    /// Time the planning on the wall clock instead of the planning thread's CPU time (the CPU time
    /// is one core's work, whatever else the machine runs).
    #[arg(long)]
    wall_clock: bool,
    /// Without the C.6 corner shortcut, for comparison.
    #[arg(long)]
    no_corner_shortcut: bool,
    /// Without the corner pokes (inner corners turned without driving into them), for comparison.
    #[arg(long)]
    no_corner_poke: bool,
    /// Links clean nothing (but the corner turns), for comparison.
    #[arg(long)]
    no_link_brush: bool,
    /// Internal: plan only map number K of the corpus, in this process (the parent runs one child
    /// process per map to measure each map's peak memory).
    #[arg(long, hide = true, value_name = "K")]
    child: Option<usize>,
}

/// Options of `lemon floor`.
#[derive(Args, Debug)]
pub struct FloorArgs {
    /// Seed of the floor.
    #[arg(long)]
    seed: u64,
    /// Folder to write `floor-SEED.pgm` and `floor-SEED.yaml` into.
    #[arg(long)]
    out: PathBuf,
}

/// One map of the corpus.
pub struct Entry {
    /// Name in the table.
    pub name: String,
    /// The map.
    pub source: MapSource,
    /// Pillar radii to look for.
    pub pillars: Vec<f64>,
}

/// The corpus: the ROS maps, the synthetic maps, then generated floors 1..=seeds; with `only`, just
/// the map of that index (the others are not loaded).
pub fn corpus(dir: &Path, seeds: u64, only: Option<usize>) -> anyhow::Result<Vec<Entry>> {
    let mut out = Vec::new();
    let mut index = 0usize;
    // True when the next map is to be skipped.
    let mut skip = || {
        index += 1;
        only.is_some_and(|k| k != index - 1)
    };
    let mut names: Vec<PathBuf> = std::fs::read_dir(dir.join("ros"))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .collect();
    names.sort();
    for yaml in names {
        if skip() {
            continue;
        }
        let text = std::fs::read_to_string(&yaml)?;
        let folder = yaml.parent().map(Path::to_path_buf).unwrap_or_default();
        let source = input::ros_map(
            &text,
            &mut |image| {
                std::fs::read(folder.join(image)).map_err(|e| transhumus_lemon::LemonError::Io {
                    path: image.to_string(),
                    source: e,
                })
            },
            transhumus_lemon::bitmap::MAX_PIXELS,
        )?;
        out.push(Entry {
            name: format!("ros/{}", stem(&yaml)),
            source,
            pillars: Vec::new(),
        });
    }
    let mut pngs: Vec<PathBuf> = std::fs::read_dir(dir.join("synthetic"))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    pngs.sort();
    for png in pngs {
        if skip() {
            continue;
        }
        let rows = rosmap::decode_occupancy(
            &std::fs::read(&png)?,
            &rosmap::Thresholds::default(),
            transhumus_lemon::bitmap::MAX_PIXELS,
        )?;
        let name = stem(&png);
        let pillars = match name.as_str() {
            "room_pillars" => vec![0.3],
            "metro_platform" => vec![0.35],
            _ => Vec::new(),
        };
        out.push(Entry {
            name: format!("synthetic/{name}"),
            source: MapSource::Occupancy {
                rows,
                scale: 0.05,
                origin: transhumus_lemon::geom::Point::new(0.0, 0.0),
                yaw: 0.0,
            },
            pillars,
        });
    }
    for seed in 1..=seeds {
        if skip() {
            continue;
        }
        let f = floors::generate(seed);
        out.push(Entry {
            name: format!("floor-{seed} ({})", f.description),
            source: f.source(),
            pillars: Vec::new(),
        });
    }
    Ok(out)
}

fn stem(p: &Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// What one map gave.
pub struct Row {
    /// Pixels of the grid.
    pub size: (usize, usize),
    /// Seconds from the map to the document.
    pub seconds: f64,
    /// The plan document's metrics.
    pub metrics: transhumus_lemon::output::Metrics,
    /// The checker's report.
    pub check: transhumus_lemon::check::CheckReport,
}

/// CPU time (s) of the calling thread, from `/proc/thread-self/stat` (user + system ticks of
/// 10 ms); `None` where that file cannot be read.
fn thread_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    // Fields after the command name in parentheses: state is field 3, utime 14, stime 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

/// A clock of the planning thread's CPU time: the tick counter is read at most every 10 ms of
/// wall time, and in between the CPU time is bounded by the wall time elapsed since the last
/// read (a thread cannot run faster than the wall clock), so it never lags behind.
struct CpuClock {
    start: f64,
    last: std::cell::Cell<(Instant, f64)>,
}

impl CpuClock {
    fn new() -> Option<CpuClock> {
        let c = thread_cpu_seconds()?;
        Some(CpuClock {
            start: c,
            last: std::cell::Cell::new((Instant::now(), c)),
        })
    }
    fn seconds(&self) -> f64 {
        let (at, c) = self.last.get();
        let dt = at.elapsed().as_secs_f64();
        if dt < 0.01 {
            return c + dt - self.start;
        }
        let now = thread_cpu_seconds().unwrap_or(c + dt);
        self.last.set((Instant::now(), now));
        now - self.start
    }
}

/// Plans and checks one map within `time_limit` seconds (of the thread's CPU time unless
/// `wall_clock`, or where the CPU time cannot be read).
pub fn run_one(
    entry: &Entry,
    robot: &RobotConfig,
    time_limit: f64,
    wall_clock: bool,
    no_corner_shortcut: bool,
    no_corner_poke: bool,
) -> anyhow::Result<Row> {
    let t0 = Instant::now();
    let cpu = if wall_clock { None } else { CpuClock::new() };
    let elapsed = || match &cpu {
        Some(c) => c.seconds(),
        None => t0.elapsed().as_secs_f64(),
    };
    let budget = Fraction(|| elapsed() / time_limit);
    let bm = build_bitmap(&entry.source, &[])?;
    let size = (bm.width, bm.height);
    let req = PlanRequest {
        robot: robot.clone(),
        pillar_radii: entry.pillars.clone(),
        no_corner_shortcut,
        no_corner_poke,
        ..Default::default()
    };
    let p = plan(bm, &req, &mut |_, _| {}, &budget)?;
    let seconds = elapsed();
    // The checker reads the document as `lemon check` does, from its JSON text; the plan and the
    // document are dropped first, so that the peak memory is the planner's or the checker's, not
    // both at once.
    let document = PlanDocument::new(&p, Some(seconds));
    drop(p);
    let text = serde_json::to_string(&document)?;
    let metrics = document.metrics.clone();
    drop(document);
    let check = check_plan_text(text, &CheckGrid::from_source(&entry.source)?)?;
    Ok(Row {
        size,
        seconds,
        metrics,
        check,
    })
}

/// `lemon bench`: a Markdown table, one line per map. Each map is planned and checked in a child
/// process of its own (the same binary, `--child K`), so that its peak resident set is its own.
pub fn bench(args: &BenchArgs) -> anyhow::Result<()> {
    if let Some(k) = args.child {
        return bench_child(args, k);
    }
    println!(
        "robot `{}`, time limit {} s ({})\n",
        args.preset,
        args.time_limit,
        if args.wall_clock {
            "wall clock"
        } else {
            "CPU time of the planning thread"
        }
    );
    println!("| map | grid px | time s | coverage (planner) | coverage (checker) | collisions | path m | cusps | dropped lanes | cut | rooms | room changes | door crossings (≤ 2 × (rooms − 1)) | wall corners | cusps / corner | shortcuts | pokes | peak MB |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let names: Vec<String> = corpus(&args.corpus, args.seeds, None)?
        .into_iter()
        .map(|e| e.name)
        .collect();
    let exe = std::env::current_exe()?;
    for (k, name) in names.iter().enumerate() {
        if args
            .only
            .as_ref()
            .is_some_and(|o| !name.contains(o.as_str()))
        {
            continue;
        }
        let mut cmd = std::process::Command::new(&exe);
        cmd.arg("bench")
            .arg("--corpus")
            .arg(&args.corpus)
            .args(["--seeds", &args.seeds.to_string()])
            .args(["--preset", &args.preset])
            .args(["--time-limit", &args.time_limit.to_string()])
            .args(["--child", &k.to_string()]);
        if args.wall_clock {
            cmd.arg("--wall-clock");
        }
        if args.no_corner_shortcut {
            cmd.arg("--no-corner-shortcut");
        }
        if args.no_corner_poke {
            cmd.arg("--no-corner-poke");
        }
        if args.no_link_brush {
            cmd.arg("--no-link-brush");
        }
        let out = cmd.output()?;
        let line = String::from_utf8_lossy(&out.stdout);
        match line.lines().find(|l| l.starts_with("| ")) {
            Some(l) if out.status.success() => println!("{l}"),
            _ => {
                println!(
                "| {name} | error: the child process failed ({}): {} | | | | | | | | | | | | | | | | |",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim().replace('\n', " ")
            )
            }
        }
    }
    println!(
        "\npeak MB: the peak resident set (`VmHWM`) of the process that loaded, planned and checked \
         that map alone"
    );
    Ok(())
}

/// One map of the corpus (index `k`), in a process of its own: its line of the table.
fn bench_child(args: &BenchArgs, k: usize) -> anyhow::Result<()> {
    let mut robot = RobotConfig::preset(&args.preset).unwrap_or_default();
    robot.link_brush = !args.no_link_brush;
    let entry = corpus(&args.corpus, args.seeds, Some(k))?
        .into_iter()
        .next()
        .ok_or_else(|| anyhow::anyhow!("no map #{k} in the corpus"))?;
    let result = run_one(
        &entry,
        &robot,
        args.time_limit,
        args.wall_clock,
        args.no_corner_shortcut,
        args.no_corner_poke,
    );
    let peak = peak_rss_kb();
    match result {
        Ok(r) => {
            let m = &r.metrics;
            println!(
                "| {} | {}×{} | {:.2} | {:.3} | {:.3} | {} | {:.0} | {} | {} | {} | {} | {} | {} / {} | {} | {:.2} | {} | {} | {} |",
                entry.name,
                r.size.0,
                r.size.1,
                r.seconds,
                m.coverage,
                r.check.coverage,
                r.check.collision_samples,
                m.path_length_m,
                m.cusps,
                m.dropped_lanes,
                if m.cut.is_empty() { "no" } else { "yes" },
                m.rooms,
                m.room_changes,
                m.door_crossings,
                m.door_crossing_bound,
                m.wall_corners,
                m.cusps_per_wall_corner,
                m.corner_shortcuts,
                m.corner_pokes,
                peak.map_or("?".to_string(), |kb| format!("{:.0}", kb as f64 / 1024.0))
            );
        }
        Err(e) => println!(
            "| {} | error: {e:#} | | | | | | | | | | | | | | | | |",
            entry.name
        ),
    }
    Ok(())
}

/// The process's peak resident set (kB, `VmHWM` of `/proc/self/status`); `None` where that file is
/// missing.
pub fn peak_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.trim_start_matches("VmHWM:")
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()
}

/// `lemon floor`: writes a generated floor as a ROS map.
pub fn floor(args: &FloorArgs) -> anyhow::Result<()> {
    let f = floors::generate(args.seed);
    std::fs::create_dir_all(&args.out)?;
    let image = format!("floor-{}.pgm", args.seed);
    std::fs::write(args.out.join(&image), f.pgm())?;
    std::fs::write(
        args.out.join(format!("floor-{}.yaml", args.seed)),
        f.yaml(&image),
    )?;
    println!("{}: {} rooms, {} doors", f.description, f.rooms, f.doors);
    Ok(())
}
