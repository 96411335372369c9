//! What each process's command-line test checks: `--help` names its options, and a bad value
//! is refused with exit code 2 and a message naming it, never a panic. Each crate's
//! `tests/cli.rs` includes this file by path (`#[path]`): a binary is visible only to its own
//! crate's tests (`CARGO_BIN_EXE_*`), and those tests are also what makes `cargo test` build
//! the binaries that the whole-system tests run. `command_line!` writes the two tests most
//! binaries need from their table.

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

/// The two tests of one binary's command line, from its table: `help_names_its_options`
/// (`help_names(bin, help)`) and `bad_values_are_refused_with_exit_code_2`
/// (`refused(bin, first, refused)`). Include this file with `#[macro_use]` to use it.
#[allow(unused_macros)]
macro_rules! command_line {
    (bin: $bin:expr, help: $help:expr, first: $first:expr, refused: $cases:expr $(,)?) => {
        #[test]
        fn help_names_its_options() {
            $crate::cli::help_names($bin, $help);
        }

        #[test]
        fn bad_values_are_refused_with_exit_code_2() {
            $crate::cli::refused($bin, $first, $cases);
        }
    };
}
