//! The command line of this crate's binaries: `--help` explains them, a wrong flag is a usage error.
//! (This test also makes `cargo test --workspace` build the binaries that `tests/` starts.)

#[test]
fn help_version_and_usage_errors() {
    let exe = env!("CARGO_BIN_EXE_wind");
    transhumus_tests::check_cli(exe, &["serial", "replay", "gusty", "room field `wind`"]);
    for (sub, words) in [
        ("serial", &["--device", "--baud", "--repeat", "--main"][..]),
        (
            "replay",
            &["--file", "--speed", "--loop", "--pull-port"][..],
        ),
        ("gusty", &["--seed", "--mean", "--pub-port"][..]),
    ] {
        let help = std::process::Command::new(exe)
            .args([sub, "--help"])
            .output()
            .expect("run wind");
        assert!(help.status.success(), "wind {sub} --help");
        let text = String::from_utf8_lossy(&help.stdout);
        for word in words {
            assert!(
                text.contains(word),
                "wind {sub} --help lacks {word}:\n{text}"
            );
        }
    }
}

#[test]
fn bad_configuration_exits_78_before_touching_the_bus() {
    let exe = env!("CARGO_BIN_EXE_wind");
    for args in [
        &["gusty", "--mean", "40"][..],
        &["serial", "--baud", "0"][..],
        &["record", "--seconds", "-1"][..],
    ] {
        let out = std::process::Command::new(exe)
            .args(args)
            .output()
            .expect("run wind");
        assert_eq!(out.status.code(), Some(78), "wind {args:?}");
        assert!(!out.stderr.is_empty(), "wind {args:?} says why");
    }
}

#[test]
fn record_prints_a_replayable_record() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_wind"))
        .args(["record", "--seed", "3", "--seconds", "10"])
        .output()
        .expect("run wind");
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(text.lines().filter(|l| !l.starts_with('#')).count(), 11);
}
