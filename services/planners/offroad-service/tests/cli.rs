//! The command line of `offroad-service`: `--help` explains it, a wrong flag is a usage error, a site that
//! is not an offroad site is a configuration error. (This test also makes `cargo test --workspace`
//! build the binary that `tests/` starts.)

use std::process::Command;

#[test]
fn help_version_and_usage_errors() {
    transhumus_tests::check_cli(
        env!("CARGO_BIN_EXE_offroad-service"),
        &[
            "--site",
            "--period",
            "--wind-timeout",
            "--view-period",
            "--field-step",
            "stale_pose",
        ],
    );
}

#[test]
fn a_site_without_offroad_is_a_config_error() {
    for (site, word) in [
        ("venice-2015", "[offroad]"),
        ("no-such-site", "no-such-site"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_offroad-service"))
            .args([
                "--site",
                site,
                "--main",
                "127.0.0.1",
                "--pull-port",
                "1",
                "--pub-port",
                "2",
            ])
            .output()
            .expect("run offroad");
        assert_eq!(out.status.code(), Some(78), "{site}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(word), "{site}: {stderr}");
    }
    let out = Command::new(env!("CARGO_BIN_EXE_offroad-service"))
        .args([
            "--field-step",
            "0.001",
            "--pull-port",
            "1",
            "--pub-port",
            "2",
        ])
        .output()
        .expect("run offroad");
    assert_eq!(out.status.code(), Some(78), "a grid too fine");
}
