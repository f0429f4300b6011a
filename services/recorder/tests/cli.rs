//! The command line of `record` and `replay`: `--help` explains them, a wrong flag is a usage error,
//! and bad input gets a clear error naming what was wrong. (This test also makes `cargo test
//! --workspace` build the binaries that `tests/` starts.)

use std::process::Command;

#[test]
fn help_version_and_usage_errors() {
    transhumus_tests::check_cli(
        env!("CARGO_BIN_EXE_record"),
        &[
            "--out",
            "--split-every",
            "--max-bytes",
            "--audit-port",
            "recover",
        ],
    );
    transhumus_tests::check_cli(
        env!("CARGO_BIN_EXE_replay"),
        &["--rate", "--start-offset", "--loop", "--bind", "--pub-port"],
    );
    transhumus_tests::check_cli(
        env!("CARGO_BIN_EXE_metrics"),
        &["--listen", "--audit-port", "--pub-port"],
    );
}

#[test]
fn bad_input_is_named() {
    let dir = tempfile::tempdir().expect("tempdir");
    let no_out = Command::new(env!("CARGO_BIN_EXE_record"))
        .env_remove("TRANSHUMUS_RECORD_OUT")
        .output()
        .expect("run record");
    assert_eq!(no_out.status.code(), Some(78));
    assert!(String::from_utf8_lossy(&no_out.stderr).contains("--out"));

    let bad_split = Command::new(env!("CARGO_BIN_EXE_record"))
        .args(["--out", "x.mcap", "--split-every", "1w"])
        .output()
        .expect("run record");
    assert_eq!(bad_split.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad_split.stderr).contains("1w"));

    let garbage = dir.path().join("garbage.mcap");
    std::fs::write(&garbage, b"this is not an mcap file").expect("write");
    for args in [
        vec!["replay".to_owned(), garbage.display().to_string()],
        vec![
            "record".to_owned(),
            "recover".to_owned(),
            garbage.display().to_string(),
        ],
    ] {
        let exe = if args[0] == "replay" {
            env!("CARGO_BIN_EXE_replay")
        } else {
            env!("CARGO_BIN_EXE_record")
        };
        let out = Command::new(exe).args(&args[1..]).output().expect("run");
        assert_eq!(out.status.code(), Some(65), "{args:?}");
        let text = String::from_utf8_lossy(&out.stderr).into_owned()
            + &String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("garbage.mcap"), "{args:?}: {text}");
    }
}
