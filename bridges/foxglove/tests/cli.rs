//! margbus-viz's command line: help, and bad values refused with exit code 2 before it
//! opens anything.

#[macro_use]
#[path = "../../../tests/common/cli.rs"]
mod cli;

command_line! {
    bin: env!("CARGO_BIN_EXE_margbus-viz"),
    help: &["--port", "--rate-hz"],
    first: &["--domain", "clitest"],
    refused: &[
        (&["--rate-hz", "500"], "--rate-hz"),
        (&["--rate-hz", "0"], "--rate-hz"),
        (&["--attitude", "a-name-longer-than-16"], "--attitude"),
        (&["--port", "70000"], "--port"),
    ],
}
