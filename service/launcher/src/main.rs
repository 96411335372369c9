//! `margbus demo [--seconds 10] [--out DIR] [--filters afcf,ekf]`
use clap::Parser;
use margbus::{demo, print_summary, Cli, Cmd};
use std::process::ExitCode;

fn main() -> ExitCode {
    match Cli::parse().cmd {
        Cmd::Demo(d) => {
            let out = d.out.clone();
            match demo(d) {
                Ok(s) => {
                    print_summary(&s, &out);
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("margbus demo: {e}");
                    ExitCode::from(1)
                }
            }
        }
    }
}
