//! margbus-viz's command line: help, and bad values refused with exit code 2 before it
//! opens anything.

#[path = "../../../tests/common/cli.rs"]
mod cli;

const VIZ: &str = env!("CARGO_BIN_EXE_margbus-viz");

#[test]
fn prints_help_with_its_port_and_rate() {
    cli::help_names(VIZ, &["--port", "--rate-hz"]);
}

#[test]
fn bad_values_are_refused_with_exit_code_2() {
    cli::refused(
        VIZ,
        &["--domain", "clitest"],
        &[
            (&["--rate-hz", "500"], "--rate-hz"),
            (&["--rate-hz", "0"], "--rate-hz"),
            (&["--attitude", "a-name-longer-than-16"], "--attitude"),
            (&["--port", "70000"], "--port"),
        ],
    );
}
