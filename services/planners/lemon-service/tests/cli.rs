//! The command line of this crate's binary: `--help` explains it, a wrong flag is a usage error.
//! (This test also makes `cargo test --workspace` build the binary that `tests/` starts.)

#[test]
fn help_version_and_usage_errors() {
    transhumus_tests::check_cli(
        env!("CARGO_BIN_EXE_lemon-service"),
        &["plan_request", "--out-dir"],
    );
}
