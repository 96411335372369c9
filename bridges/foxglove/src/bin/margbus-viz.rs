//! `margbus-viz --help`
use iceoryx2::prelude::*;
use std::process::ExitCode;

fn main() -> ExitCode {
    set_log_level_from_env_or(LogLevel::Error);
    match margbus_viz::run(margbus_runtime::cli_config::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("margbus-viz: {e}");
            ExitCode::from(2)
        }
    }
}
