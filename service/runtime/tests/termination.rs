//! A process catches SIGTERM from the moment it has parsed its arguments: a supervisor (the
//! demo, systemd) may stop it during its set-up, before its loop first asks.
//! (Its own test binary: the handlers it installs are process-wide.)

use clap::Parser;
use std::ffi::OsString;

#[derive(Parser)]
#[command(name = "proc")]
struct Cli {
    #[arg(long, default_value = "margbus")]
    domain: String,
}

/// The signals this process catches, from /proc/self/status's SigCgt mask.
fn caught(sig: libc::c_int) -> bool {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let mask = status
        .lines()
        .find_map(|l| l.strip_prefix("SigCgt:"))
        .map(|m| u64::from_str_radix(m.trim(), 16).unwrap())
        .unwrap();
    mask & (1 << (sig - 1)) != 0
}

#[test]
fn sigterm_during_set_up_is_seen_by_the_loop_instead_of_killing_the_process() {
    assert!(
        !caught(libc::SIGTERM),
        "the test harness already catches SIGTERM"
    );
    let cli: Cli = margbus_runtime::cli_config::parse_from(vec![
        OsString::from("proc"),
        OsString::from("--domain"),
        OsString::from("t"),
    ]);
    assert_eq!(cli.domain, "t");
    // caught as soon as the arguments are parsed, before any node or loop exists
    assert!(caught(libc::SIGTERM) && caught(libc::SIGINT));
    // SAFETY: raising a signal this process now handles.
    unsafe { libc::raise(libc::SIGTERM) };
    assert!(margbus_runtime::termination_requested());
}
