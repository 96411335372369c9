//! The command line: help names both steps, and a bad value is refused with exit code 2 and
//! no panic (also makes `cargo test` build the feeder that the real-kernel test runs).

#[path = "../../common/cli.rs"]
mod cli;

const BIN: &str = env!("CARGO_BIN_EXE_margbus-i2c-feeder");

#[test]
fn help_names_both_steps() {
    cli::help_names(BIN, &["preset", "feed"]);
}

#[test]
fn bad_values_are_refused_with_exit_code_2() {
    cli::refused(
        BIN,
        &[],
        &[
            (&["--bus", "x", "preset"], "--bus"),
            (&["feed", "--rows", "many"], "--rows"),
        ],
    );
}
