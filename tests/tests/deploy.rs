//! The systemd units of `deploy/systemd/`: every one is checked by `systemd-analyze verify` against a
//! throw-away root holding the very binaries this `cargo test` built (`tests/deploy/verify-systemd.sh`):
//! a typo in a key, a unit starting a binary the workspace does not build, or a broken dependency fails
//! here. And the Biennale's units are run for real under systemd booted in a container
//! (`tests/deploy/systemd-run-test.sh`): installed as deploy/OPERATIONS.md says, enabled, trees up,
//! logs in the journal, a SIGKILLed trajectory restarted, `stop transhumus.target` stopping them all.

use std::path::PathBuf;
use std::process::Command;

use transhumus_tests::bin_dir;

#[test]
fn every_systemd_unit_verifies_against_the_built_binaries() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let output = Command::new("bash")
        .arg(root.join("tests/deploy/verify-systemd.sh"))
        .current_dir(&root)
        .env("BIN_DIR", bin_dir())
        .output()
        .expect("run tests/deploy/verify-systemd.sh");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(
        output.status.code(),
        Some(0),
        "systemd units do not verify:\n{stdout}{stderr}"
    );
    for unit in [
        "transhumus-trajectory.service",
        "transhumus-offroad.service",
        "transhumus-agv-driver@2.service",
    ] {
        assert!(stdout.contains(unit), "{unit} was not checked: {stdout}");
    }
}

#[test]
fn the_biennale_units_run_under_systemd() {
    let engine = Command::new("docker").arg("info").output();
    assert!(
        engine.as_ref().is_ok_and(|o| o.status.success()),
        "no Docker engine: install docker.io and start dockerd (tests/setup-machine.sh does)"
    );
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let status = Command::new("bash")
        .arg(root.join("tests/deploy/systemd-run-test.sh"))
        .current_dir(&root)
        .env("BIN_DIR", bin_dir())
        .status()
        .expect("run tests/deploy/systemd-run-test.sh");
    assert_eq!(
        status.code(),
        Some(0),
        "the systemd run test failed (its log is above)"
    );
}
