//! `margbus-controller --help`
use iceoryx2::prelude::*;
use std::process::ExitCode;

fn main() -> ExitCode {
    set_log_level_from_env_or(LogLevel::Error);
    match margbus_consumers::controller::run(margbus_runtime::cli_config::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("margbus-controller: {e}");
            ExitCode::from(2)
        }
    }
}
