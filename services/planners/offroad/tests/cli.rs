//! The command line of this crate's binary: `--help` explains it, a wrong flag is a usage error.
//! (This test also makes `cargo test --workspace` build the binary.)

#[test]
fn help_version_and_usage_errors() {
    transhumus_tests::check_cli(
        env!("CARGO_BIN_EXE_offroad"),
        &["--hours", "--wind", "--replay", "--svg", "--site"],
    );
}
