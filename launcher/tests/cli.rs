//! `margbus` command line (also makes `cargo test` build the real `margbus` binary).

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_margbus");

#[test]
fn help_lists_demo() {
    let out = Command::new(BIN).arg("--help").output().unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("demo"));
}

#[test]
fn a_bad_duration_is_refused() {
    let out = Command::new(BIN)
        .args(["demo", "--seconds", "-1", "--out", "/tmp/margbus-cli-test"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--seconds"));
}
