//! margbus-mavlink's command line: help, and bad values refused with exit code 2 before it
//! opens anything. (Also makes `cargo test` build the binary, which tests/ runs.)

use std::process::Command;

const MAVLINK: &str = env!("CARGO_BIN_EXE_margbus-mavlink");

#[test]
fn prints_help_with_its_targets() {
    let out = Command::new(MAVLINK).arg("--help").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("udpout:HOST:PORT") && text.contains("--stale-ms"),
        "{text}"
    );
}

#[test]
fn bad_values_are_refused_with_exit_code_2() {
    for (args, says) in [
        (&["--target", "http://x"][..], "expected udpout:"),
        (&["--attitude-hz=-1"], "--attitude-hz"),
        (&["--highres-imu-hz", "5000"], "--highres-imu-hz"),
        (&["--stale-ms", "0"], "--stale-ms"),
        (&["--system-id", "300"], "--system-id"),
    ] {
        let out = Command::new(MAVLINK)
            .args(["--domain", "clitest"])
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}
