//! The Docker deployment for real: `tests/docker/stack-test.sh` builds the image from the workspace's
//! binaries, brings the compose stack up, waits for the dashboard, reads the websocket until every tree
//! moved, crashes the trajectory container's process and checks Docker restarts it, that every module
//! reconnects and that the maps were kept, then brings everything down and removes what it made. Then
//! the same for the offroad room (`docker/offroad.yml`: the pianos roll, the room carries the wind and
//! the planner's view, and everything comes back after a crash of the trajectory).
//!
//! And the LEMON hall (`docker/lemon.yml`): a plan request pushed with `send` is answered by
//! `lemon-service` and its plan file lands in the `lemon-plans` volume.
//!
//! The Biennale runs with Compose v2 (`docker compose`, when installed) and with Debian's Compose 1.29
//! (`docker-compose`), the offroad room with 1.29, the LEMON hall with v2. Needs a running Docker engine, both
//! Compose versions and the base image (`docker/make-base-image.sh`); `tests/setup-machine.sh` provides them. Without
//! them this test fails and says so.

use std::path::PathBuf;
use std::process::Command;

use transhumus_tests::bin_dir;

#[test]
fn the_compose_stack_runs_and_survives_a_trajectory_crash() {
    let engine = Command::new("docker").arg("info").output();
    assert!(
        engine.as_ref().is_ok_and(|o| o.status.success()),
        "no Docker engine: install docker.io and docker-compose and start dockerd (tests/setup-machine.sh does), \
         then make the base image with docker/make-base-image.sh"
    );
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    // One after the other: both stage the binaries into docker/prebuilt/bin/.
    for (stack, compose) in [
        ("biennale", None),
        ("biennale", Some("docker-compose")),
        ("offroad", Some("docker-compose")),
        ("lemon", None),
    ] {
        let mut command = Command::new("bash");
        command
            .arg(root.join("tests/docker/stack-test.sh"))
            .current_dir(&root)
            // The binaries this very `cargo test` built, so the image holds the code under test.
            .env("PREBUILT_DIR", bin_dir())
            .env("TRANSHUMUS_TARGET", "runtime-prebuilt")
            .env("STACK", stack);
        if let Some(compose) = compose {
            command.env("COMPOSE", compose);
        }
        let status = command.status().expect("run tests/docker/stack-test.sh");
        assert_eq!(
            status.code(),
            Some(0),
            "the Docker stack test of the {stack} stack ({}) failed (its log is above)",
            compose.unwrap_or("docker compose")
        );
    }
}

#[test]
fn every_override_file_is_valid_for_both_compose_versions() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let setups: &[&[&str]] = &[
        &[],
        &["docker/replay.yml"],
        &["docker/site.yml"],
        &["docker/lemon.yml"],
        &["docker/offroad.yml"],
        &["docker/offroad.yml", "docker/offroad-site.yml"],
    ];
    let composes: &[&[&str]] = &[&["docker", "compose"], &["docker-compose"]];
    for compose in composes {
        for files in setups {
            let mut command = Command::new(compose[0]);
            command.args(&compose[1..]).current_dir(&root);
            command.args(["-f", "docker-compose.yml"]);
            for file in *files {
                command.args(["-f", file]);
            }
            // site.yml refuses to start without the AGVs' addresses: give it some.
            for host in [2, 3, 4] {
                command.env(format!("TRANSHUMUS_AGV_{host}"), "127.0.0.1:9000");
            }
            let output = command.arg("config").output().unwrap_or_else(|e| {
                panic!("{compose:?} not runnable ({e}): install docker.io, docker-compose and Compose v2 (tests/setup-machine.sh does)")
            });
            assert!(
                output.status.success(),
                "{compose:?} -f docker-compose.yml {files:?} config: {}",
                String::from_utf8_lossy(&output.stderr)
            );
            let text = String::from_utf8_lossy(&output.stdout);
            if files.contains(&"docker/offroad.yml") {
                assert!(
                    text.contains("abattoirs-2014") && text.contains("offroad"),
                    "{text}"
                );
            }
            if files.contains(&"docker/lemon.yml") {
                assert!(
                    text.contains("lemon-service") && text.contains("lemon-demo"),
                    "{text}"
                );
            }
        }
    }
}
