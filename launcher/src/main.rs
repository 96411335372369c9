//! `margbus demo [--seconds 10] [--out DIR] [--filters afcf,ekf]`, and the processes
//! themselves: `margbus ingest|estimator|logger|controller [ARGS]` (the same as the
//! `margbus-<process>` executables), and `margbus iio list`.
use clap::Parser;
use margbus::{demo, print_summary, Cli, Cmd, IioCmd};
use std::ffi::OsString;
use std::process::ExitCode;

/// `margbus <process> ARGS`: the process, as its own executable would run it.
fn process(name: &str, argv: Vec<OsString>) -> Option<ExitCode> {
    use margbus_consumers::{calibrate, compare, controller, logger};
    use margbus_runtime::process::main;
    Some(match name {
        "ingest" => main(argv, margbus_publisher::ingest::run),
        "estimator" => main(argv, margbus_estimator::run),
        "logger" => main(argv, logger::run),
        "controller" => main(argv, controller::run),
        "compare" => main(argv, compare::run),
        "calibrate" => main(argv, calibrate::run),
        _ => return None,
    })
}

fn main() -> ExitCode {
    let args: Vec<OsString> = std::env::args_os().collect();
    if let Some(name) = args.get(1).and_then(|a| a.to_str()).map(str::to_string) {
        let argv = std::iter::once(OsString::from(format!("margbus-{name}")))
            .chain(args[2..].iter().cloned())
            .collect();
        if let Some(code) = process(&name, argv) {
            return code;
        }
    }
    if let Some(name) = args.get(1).and_then(|a| a.to_str()) {
        if margbus::OWN_EXECUTABLES.contains(&name) {
            use std::os::unix::process::CommandExt;
            let err = match margbus::own_executable(name) {
                Ok(p) => std::process::Command::new(p)
                    .args(&args[2..])
                    .exec()
                    .to_string(),
                Err(e) => e.to_string(),
            };
            eprintln!("margbus {name}: {err}");
            return ExitCode::from(2);
        }
    }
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
                    ExitCode::from(e.exit_code())
                }
            }
        }
        Cmd::Replay(r) => match r.demo().and_then(|d| demo(d).map(|s| (s, r.out.clone()))) {
            Ok((s, out)) => {
                print_summary(&s, &out);
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("margbus replay: {e}");
                ExitCode::from(e.exit_code())
            }
        },
        Cmd::Iio {
            cmd: IioCmd::List { sysfs },
        } => match margbus_publisher::iio::list(&sysfs) {
            Ok(text) => {
                print!("{text}");
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("margbus iio list: {e}");
                ExitCode::from(2)
            }
        },
        Cmd::GenerateDocs { dir } => match margbus::generate_docs(&dir) {
            Ok(files) => {
                for f in files {
                    println!("{}", f.display());
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("margbus generate-docs: {e}");
                ExitCode::from(1)
            }
        },
        // handled above, before clap; listed so `margbus --help` shows them
        Cmd::Ingest
        | Cmd::Estimator
        | Cmd::Logger
        | Cmd::Controller
        | Cmd::Compare
        | Cmd::Calibrate
        | Cmd::Mavlink
        | Cmd::Bridge
        | Cmd::Viz => ExitCode::from(2),
    }
}
