//! The command line of this crate's binaries: `--help` explains them, a wrong flag is a usage error.
//! (This test also makes `cargo test --workspace` build the binaries that `tests/` starts.)

#[test]
fn help_version_and_usage_errors() {
    transhumus_tests::check_cli(
        env!("CARGO_BIN_EXE_weather-station-emulator"),
        &["--link", "--rate", "--seed", "--garbage-every"],
    );
}

#[test]
fn bad_rates_exit_78() {
    for rate in ["0", "-1", "NaN", "5000"] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_weather-station-emulator"))
            .args(["--rate", rate])
            .output()
            .expect("run the emulator");
        assert_eq!(out.status.code(), Some(78), "--rate {rate}");
    }
}

#[test]
fn prints_its_pty_and_stops_after_the_lines_asked() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_weather-station-emulator"))
        .args(["--rate", "100", "--lines", "5"])
        .output()
        .expect("run the emulator");
    assert!(out.status.success());
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.starts_with("PTY /dev/"), "{stdout}");
}
