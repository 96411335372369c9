//! `margbus-ingest [--domain D] [--seconds S] sim [--rate-hz 2000] | replay FILE [--speed N]`
use std::process::ExitCode;

fn main() -> ExitCode {
    margbus_runtime::process::main(
        std::env::args_os().collect(),
        margbus_publisher::ingest::run,
    )
}
