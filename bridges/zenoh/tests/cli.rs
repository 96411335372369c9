//! margbus-bridge's command line: help, and bad values refused with exit code 2 before it
//! opens anything. (Also makes `cargo test` build the binary, which tests/ runs.)

use std::process::Command;

const BRIDGE: &str = env!("CARGO_BIN_EXE_margbus-bridge");

#[test]
fn prints_help_with_its_topic_forms() {
    let out = Command::new(BRIDGE).arg("--help").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("HOST/TOPIC[=LOCAL]") && text.contains("TOPIC[@HZ]"),
        "{text}"
    );
}

#[test]
fn bad_values_are_refused_with_exit_code_2() {
    for (args, says) in [
        (&[][..], "nothing to bridge"),
        (
            &["--export", "gps"],
            "expected `marg`, `actuator` or `attitude/<name>`",
        ),
        (&["--export", "marg@fast"], "not a rate"),
        (&["--import", "marg"], "expected HOST/TOPIC"),
        (&["--import", "b/marg=attitude/x"], "different payloads"),
        (&["--export", "marg", "--host", "a/b"], "--host"),
        (
            &["--export", "marg", "--mode", "router"],
            "expected peer or client",
        ),
        (&["--export", "marg", "--poll-hz", "0"], "--poll-hz"),
        (
            &["--export", "marg", "--zenoh-config", "/nonexistent.json5"],
            "--zenoh-config",
        ),
    ] {
        let out = Command::new(BRIDGE)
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
