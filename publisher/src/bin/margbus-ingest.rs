//! `margbus-ingest [--domain D] [--seconds S] sim [--rate-hz 2000] | replay FILE [--speed N]`
use iceoryx2::prelude::*;
use std::process::ExitCode;

fn main() -> ExitCode {
    set_log_level_from_env_or(LogLevel::Error);
    let cli: margbus_publisher::ingest::Cli = margbus_runtime::cli_config::parse();
    match margbus_publisher::ingest::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("margbus-ingest: {e}");
            ExitCode::from(2)
        }
    }
}
