//! `margbus-logger --help`
use std::process::ExitCode;

fn main() -> ExitCode {
    margbus_runtime::process::main(
        std::env::args_os().collect(),
        margbus_consumers::logger::run,
    )
}
