//! What each process's command-line test checks: `--help` names its options, and a bad value
//! is refused with exit code 2 and a message naming it, never a panic. Each crate's
//! `tests/cli.rs` includes this file by path (`#[path]`): a binary is visible only to its own
//! crate's tests (`CARGO_BIN_EXE_*`), and those tests are also what makes `cargo test` build
//! the binaries that the whole-system tests run.

use std::process::Command;

/// `bin --help` succeeds and its text has every one of `words`.
pub fn help_names(bin: &str, words: &[&str]) {
    let out = Command::new(bin).arg("--help").output().unwrap();
    assert!(out.status.success(), "{bin} --help failed");
    let text = String::from_utf8_lossy(&out.stdout);
    for w in words {
        assert!(text.contains(w), "{bin} --help lacks `{w}`:\n{text}");
    }
}

/// For each `(args, says)`: `bin` run with `first` and then `args` exits with code 2, its
/// stderr has `says`, and it did not panic.
pub fn refused(bin: &str, first: &[&str], cases: &[(&[&str], &str)]) {
    for (args, says) in cases {
        let out = Command::new(bin).args(first).args(*args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?} does not say `{says}`: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}
