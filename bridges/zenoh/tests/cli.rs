//! margbus-bridge's command line: help, and bad values refused with exit code 2 before it
//! opens anything.

#[macro_use]
#[path = "../../../tests/common/cli.rs"]
mod cli;

command_line! {
    bin: env!("CARGO_BIN_EXE_margbus-bridge"),
    help: &["HOST/TOPIC[=LOCAL]", "TOPIC[@HZ]"],
    first: &["--domain", "clitest"],
    refused: &[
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
}
