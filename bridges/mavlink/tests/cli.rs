//! margbus-mavlink's command line: help, and bad values refused with exit code 2 before it
//! opens anything.

#[macro_use]
#[path = "../../../tests/common/cli.rs"]
mod cli;

command_line! {
    bin: env!("CARGO_BIN_EXE_margbus-mavlink"),
    help: &["udpout:HOST:PORT", "--stale-ms"],
    first: &["--domain", "clitest"],
    refused: &[
        (&["--target", "http://x"], "expected udpout:"),
        (&["--attitude-hz=-1"], "--attitude-hz"),
        (&["--highres-imu-hz", "5000"], "--highres-imu-hz"),
        (&["--stale-ms", "0"], "--stale-ms"),
        (&["--system-id", "300"], "--system-id"),
    ],
}
