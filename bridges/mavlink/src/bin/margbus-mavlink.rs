//! `margbus-mavlink --help`
use iceoryx2::prelude::*;
use std::process::ExitCode;

fn main() -> ExitCode {
    set_log_level_from_env_or(LogLevel::Error);
    match margbus_mavlink::run(margbus_runtime::cli_config::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("margbus-mavlink: {e}");
            ExitCode::from(2)
        }
    }
}
