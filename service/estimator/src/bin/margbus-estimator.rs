//! `margbus-estimator [--filter afcf|fcf|ekf] [--name N] [--mode event|timer|poll] [--out DIR]`
use iceoryx2::prelude::*;
use std::process::ExitCode;

fn main() -> ExitCode {
    set_log_level_from_env_or(LogLevel::Error);
    match margbus_estimator::run(margbus_runtime::cli_config::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("margbus-estimator: {e}");
            ExitCode::from(2)
        }
    }
}
