//! margbus-mavlink's command line: help, and bad values refused with exit code 2 before it
//! opens anything.

#[path = "../../../tests/common/cli.rs"]
mod cli;

const MAVLINK: &str = env!("CARGO_BIN_EXE_margbus-mavlink");

#[test]
fn prints_help_with_its_targets() {
    cli::help_names(MAVLINK, &["udpout:HOST:PORT", "--stale-ms"]);
}

#[test]
fn bad_values_are_refused_with_exit_code_2() {
    cli::refused(
        MAVLINK,
        &["--domain", "clitest"],
        &[
            (&["--target", "http://x"], "expected udpout:"),
            (&["--attitude-hz=-1"], "--attitude-hz"),
            (&["--highres-imu-hz", "5000"], "--highres-imu-hz"),
            (&["--stale-ms", "0"], "--stale-ms"),
            (&["--system-id", "300"], "--system-id"),
        ],
    );
}
