//! `margbus-estimator [--filter afcf|fcf|ekf] [--name N] [--mode event|timer|poll] [--out DIR]`
use std::process::ExitCode;

fn main() -> ExitCode {
    margbus_runtime::process::main(std::env::args_os().collect(), margbus_estimator::run)
}
