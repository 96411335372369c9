//! margbus-viz's command line: help, and bad values refused with exit code 2 before it
//! opens anything. (Also makes `cargo test` build the binary, which tests/ runs.)

use std::process::Command;

const VIZ: &str = env!("CARGO_BIN_EXE_margbus-viz");

#[test]
fn prints_help_with_its_port_and_rate() {
    let out = Command::new(VIZ).arg("--help").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("--port") && text.contains("--rate-hz"),
        "{text}"
    );
}

#[test]
fn bad_values_are_refused_with_exit_code_2() {
    for (args, says) in [
        (&["--rate-hz", "500"][..], "--rate-hz"),
        (&["--rate-hz", "0"], "--rate-hz"),
        (&["--attitude", "a-name-longer-than-16"], "--attitude"),
        (&["--port", "70000"], "--port"),
    ] {
        let out = Command::new(VIZ)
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
