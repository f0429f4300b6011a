//! The command line of this crate's binaries: `--help` explains them, a wrong flag is a usage error.
//! (This test also makes `cargo test --workspace` build the binaries that `tests/` starts.)

#[test]
fn help_version_and_usage_errors() {
    transhumus_tests::check_cli(
        env!("CARGO_BIN_EXE_ws-bridge"),
        &[
            "--listen",
            "--token",
            "--allow-origin",
            "--max-connections",
            "--header-timeout",
        ],
    );
}
