//! The command line: help names both steps, and a bad value is refused with exit code 2 and
//! no panic (also makes `cargo test` build the feeder that the real-kernel test runs).

#[macro_use]
#[path = "../../common/cli.rs"]
mod cli;

command_line! {
    bin: env!("CARGO_BIN_EXE_margbus-i2c-feeder"),
    help: &["preset", "feed"],
    first: &[],
    refused: &[
        (&["--bus", "x", "preset"], "--bus"),
        (&["feed", "--rows", "many"], "--rows"),
    ],
}
