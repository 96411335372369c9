//! The command line: help works, bad values are refused with exit code 2 and no panic.
//! (Also makes `cargo test` build the real `margbus-estimator`, which tests/ runs.)

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_margbus-estimator");

#[test]
fn help_names_the_filters_and_modes() {
    let out = Command::new(BIN).arg("--help").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    for w in [
        "afcf",
        "fcf",
        "ekf",
        "event",
        "timer",
        "poll",
        "--rt-priority",
        "--cpu",
    ] {
        assert!(text.contains(w), "--help lacks {w}");
    }
}

#[test]
fn bad_values_are_refused_with_exit_code_2() {
    for args in [
        &["--rate-hz", "-5"][..],
        &["--name", "has space"],
        &["--name", "seventeen-chars-x"],
        &["--filter", "kalman"],
        &["--mode", "fast"],
    ] {
        let out = Command::new(BIN).args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}
