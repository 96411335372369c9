//! The plug-in's command line (its whole-system test is in tests/tests/whole_system/plugins.rs; this file
//! also makes `cargo test --workspace` build the plug-in's executable).

use std::process::Command;

#[test]
fn an_unknown_argument_is_refused_with_the_usage() {
    let out = Command::new(env!("CARGO_BIN_EXE_margbus-minimal-plugin"))
        .args(["--rate", "2000"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("unknown argument --rate") && err.contains("--domain D"),
        "{err}"
    );
}
