//! The `lemon` binary: outputs and exit codes.

use std::path::PathBuf;
use std::process::Command;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lemon-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn box_room(path: &PathBuf) {
    let mut s = String::new();
    for k in 0..=400 {
        let x = k as f64 * 0.02;
        s += &format!("{x:.3} 0.0\n{x:.3} 6.0\n");
    }
    for k in 0..=300 {
        let y = k as f64 * 0.02;
        s += &format!("0.0 {y:.3}\n8.0 {y:.3}\n");
    }
    std::fs::write(path, s).unwrap();
}

fn lemon() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lemon"))
}

#[test]
fn plans_a_room_and_writes_outputs() {
    let pts = tmp("room.txt");
    box_room(&pts);
    let (out, svg, png) = (tmp("plan.json"), tmp("plan.svg"), tmp("plan.png"));
    let robot = tmp("robot.toml");
    std::fs::write(&robot, "width = 0.6\nmain_brush_width = 0.5\n").unwrap();
    let st = lemon()
        .args(["plan", "--points"])
        .arg(&pts)
        .args(["--start", "4,3,0", "--forbid", "circle:2,2,0.4", "--robot"])
        .arg(&robot)
        .arg("--out")
        .arg(&out)
        .arg("--svg")
        .arg(&svg)
        .arg("--png")
        .arg(&png)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert!(doc["path"].as_array().unwrap().len() > 100);
    assert_eq!(doc["robot"]["config"]["width"], 0.6);
    let first = &doc["path"][0];
    assert!(first[3].is_string(), "brush state in the path: {first}");
    assert!(doc["metrics"]["coverage"].as_f64().unwrap() > 0.9);
    let svg_text = std::fs::read_to_string(&svg).unwrap();
    assert!(svg_text.starts_with("<svg") && svg_text.contains("<path"));
    assert_eq!(&std::fs::read(&png).unwrap()[..4], b"\x89PNG");
}

#[test]
fn exit_codes() {
    let help = lemon().args(["plan", "--help"]).output().unwrap();
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--points"));
    // Usage error: no map given.
    let st = lemon().args(["plan", "--out", "x.json"]).output().unwrap();
    assert_eq!(st.status.code(), Some(2));
    // Bad data: a malformed line, reported with its number.
    let bad = tmp("bad.txt");
    std::fs::write(&bad, "1 2\n3 4\nfive 6\n").unwrap();
    let st = lemon()
        .args(["plan", "--points"])
        .arg(&bad)
        .args(["--out"])
        .arg(tmp("o.json"))
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(65));
    assert!(String::from_utf8_lossy(&st.stderr).contains("line 3"));
    // Start pose inside a wall.
    let pts = tmp("room2.txt");
    box_room(&pts);
    let st = lemon()
        .args(["plan", "--points"])
        .arg(&pts)
        .args(["--start", "0,3,0", "--out"])
        .arg(tmp("o2.json"))
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(65));
    assert!(String::from_utf8_lossy(&st.stderr).contains("start pose"));
    // Unknown robot field.
    let robot = tmp("bad_robot.toml");
    std::fs::write(&robot, "wheelbase = 1.0\n").unwrap();
    let st = lemon()
        .args(["plan", "--points"])
        .arg(&pts)
        .arg("--robot")
        .arg(&robot)
        .args(["--out"])
        .arg(tmp("o3.json"))
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(65));
    assert!(String::from_utf8_lossy(&st.stderr).contains("wheelbase"));
    // Missing input file.
    let st = lemon()
        .args([
            "plan",
            "--points",
            "/nonexistent/lemon.txt",
            "--out",
            "o.json",
        ])
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(66));
}

#[test]
fn a_reader_that_goes_away_is_not_a_crash() {
    // `lemon plan ... | head -0`: stdout closed before the metrics are printed. The plan is
    // written and the exit code is that of the plan, not a panic's.
    let pts = tmp("room_pipe.txt");
    box_room(&pts);
    let out = tmp("pipe.json");
    let _ = std::fs::remove_file(&out);
    let mut child = lemon()
        .args(["plan", "--quiet", "--points"])
        .arg(&pts)
        .arg("--out")
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let done = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&done.stderr);
    assert_eq!(done.status.code(), Some(0), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(std::fs::metadata(&out).unwrap().len() > 0);
}

/// A ROS map of a 6 m × 4 m room at 5 cm, unknown (205) around it, origin (x0, y0).
fn ros_room(name: &str, x0: f64, y0: f64) -> PathBuf {
    let (pw, ph) = (140usize, 100usize);
    let mut pgm = format!("P5\n{pw} {ph}\n255\n").into_bytes();
    for j in 0..ph {
        for i in 0..pw {
            let edge = |k: usize, n: usize| k < 10 || k >= n - 10;
            let wall = |k: usize, n: usize| k == 10 || k == n - 11;
            pgm.push(if edge(i, pw) || edge(j, ph) {
                205
            } else if wall(i, pw) || wall(j, ph) {
                0
            } else {
                254
            });
        }
    }
    std::fs::write(tmp(&format!("{name}.pgm")), pgm).unwrap();
    let yaml = tmp(&format!("{name}.yaml"));
    std::fs::write(
        &yaml,
        format!("image: {name}.pgm\nresolution: 0.05\norigin: [{x0}, {y0}, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"),
    )
    .unwrap();
    yaml
}

#[test]
fn ros_maps_are_planned_in_their_frame_and_checked() {
    let yaml = ros_room("ros_room", -3.5, -2.5);
    let out = tmp("ros_plan.json");
    let st = lemon()
        .args(["plan", "--quiet", "--preset", "home", "--map"])
        .arg(&yaml)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    // The room's inside is -3..3 × -2..2 in the map frame; the unknown band is never entered.
    for s in doc["path"].as_array().unwrap() {
        let (x, y) = (s[0].as_f64().unwrap(), s[1].as_f64().unwrap());
        assert!(x.abs() < 3.0 && y.abs() < 2.0, "{s}");
    }
    assert_eq!(doc["robot"]["config"]["width"], 0.35);
    let check = lemon()
        .arg("check")
        .arg(&out)
        .arg("--map")
        .arg(&yaml)
        .output()
        .unwrap();
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&check.stdout).unwrap();
    assert_eq!(report["collision_samples"], 0, "{report}");
    assert!(report["coverage"].as_f64().unwrap() > 0.9, "{report}");
    // A coverage the plan does not reach fails the check.
    let strict = lemon()
        .arg("check")
        .arg(&out)
        .arg("--map")
        .arg(&yaml)
        .args(["--min-coverage", "1.01"])
        .output()
        .unwrap();
    assert_eq!(strict.status.code(), Some(1));
    // A bad field exits 65 and names it; a missing image exits 66.
    let bad = tmp("bad_map.yaml");
    std::fs::write(
        &bad,
        std::fs::read_to_string(&yaml)
            .unwrap()
            .replace("resolution: 0.05", "resolution: fine"),
    )
    .unwrap();
    let st = lemon()
        .args(["plan", "--map"])
        .arg(&bad)
        .arg("--out")
        .arg(tmp("o4.json"))
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(65));
    assert!(String::from_utf8_lossy(&st.stderr).contains("`resolution`"));
    let lost = tmp("lost_map.yaml");
    std::fs::write(
        &lost,
        std::fs::read_to_string(&yaml)
            .unwrap()
            .replace("ros_room.pgm", "nowhere.pgm"),
    )
    .unwrap();
    let st = lemon()
        .args(["plan", "--map"])
        .arg(&lost)
        .arg("--out")
        .arg(tmp("o5.json"))
        .output()
        .unwrap();
    assert_eq!(st.status.code(), Some(66));
}

#[test]
fn grey_is_not_floor_in_images_unless_the_thresholds_say_so() {
    // A white 3 m × 3 m room in a grey (unknown) 6 m × 3 m image, framed by black.
    let mut img = image::GrayImage::from_pixel(120, 60, image::Luma([205]));
    for y in 0..60 {
        for x in 0..120 {
            let border = x == 0 || y == 0 || x == 119 || y == 59 || x == 60;
            if border {
                img.put_pixel(x, y, image::Luma([0]));
            } else if x < 60 {
                img.put_pixel(x, y, image::Luma([255]));
            }
        }
    }
    let png = tmp("grey.png");
    img.save(&png).unwrap();
    let reachable = |extra: &[&str]| {
        let out = tmp("grey.json");
        let st = lemon()
            .args([
                "plan",
                "--quiet",
                "--preset",
                "home",
                "--scale",
                "0.05",
                "--start",
                "1.5,1.5,0",
                "--image",
            ])
            .arg(&png)
            .args(extra)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        let doc: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
        doc["metrics"]["free_area_m2"].as_f64().unwrap()
    };
    let strict = reachable(&[]);
    assert!(strict < 9.0, "grey counted as floor: {strict} m²");
    let lenient = reachable(&["--free-thresh", "0.5"]);
    assert!(
        lenient > 15.0,
        "grey not read as floor with --free-thresh 0.5: {lenient} m²"
    );
}
