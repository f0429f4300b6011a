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
