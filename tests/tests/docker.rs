//! The Docker deployment for real: `tests/docker/stack-test.sh` builds the image from the workspace's
//! binaries, brings the compose stack up, waits for the dashboard, reads the websocket until every tree
//! moved, crashes the trajectory container's process and checks Docker restarts it, that every module
//! reconnects and that the maps were kept, then brings everything down and removes what it made.
//!
//! Needs a running Docker engine, Compose (`docker compose` or Debian's `docker-compose`) and the base
//! image (`docker/make-base-image.sh`); `.ci/run` provides them. Without them this test fails and says so.

use std::path::PathBuf;
use std::process::Command;

use transhumus_tests::bin_dir;

#[test]
fn the_compose_stack_runs_and_survives_a_trajectory_crash() {
    let engine = Command::new("docker").arg("info").output();
    assert!(
        engine.as_ref().is_ok_and(|o| o.status.success()),
        "no Docker engine: install docker.io and docker-compose and start dockerd (see .ci/run), \
         then make the base image with docker/make-base-image.sh"
    );
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let status = Command::new("bash")
        .arg(root.join("tests/docker/stack-test.sh"))
        .current_dir(&root)
        // The binaries this very `cargo test` built, so the image holds the code under test.
        .env("PREBUILT_DIR", bin_dir())
        .env("TRANSHUMUS_TARGET", "runtime-prebuilt")
        .status()
        .expect("run tests/docker/stack-test.sh");
    assert_eq!(
        status.code(),
        Some(0),
        "the Docker stack test failed (its log is above)"
    );
}
