//! margbus-bridge's command line: help, and bad values refused with exit code 2 before it
//! opens anything.

#[path = "../../../tests/common/cli.rs"]
mod cli;

const BRIDGE: &str = env!("CARGO_BIN_EXE_margbus-bridge");

#[test]
fn prints_help_with_its_topic_forms() {
    cli::help_names(BRIDGE, &["HOST/TOPIC[=LOCAL]", "TOPIC[@HZ]"]);
}

#[test]
fn bad_values_are_refused_with_exit_code_2() {
    cli::refused(
        BRIDGE,
        &["--domain", "clitest"],
        &[
            (&[], "nothing to bridge"),
            (
                &["--export", "gps"],
                "expected `marg`, `actuator` or `attitude/<name>`",
            ),
            (&["--export", "marg@fast"], "not a rate"),
            (&["--import", "marg"], "expected HOST/TOPIC"),
            (&["--import", "b/marg=attitude/x"], "different payloads"),
            (&["--export", "marg", "--host", "a/b"], "--host"),
            (
                &["--export", "marg", "--listen", "udp/0.0.0.0:7447"],
                "expected a tcp/HOST:PORT endpoint",
            ),
            (
                &["--export", "marg", "--mode", "router"],
                "expected peer or client",
            ),
            (&["--export", "marg", "--poll-hz", "0"], "--poll-hz"),
            (
                &["--export", "marg", "--zenoh-config", "/nonexistent.json5"],
                "--zenoh-config",
            ),
        ],
    );
}
