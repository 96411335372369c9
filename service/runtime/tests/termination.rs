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

/// Whether `sig` has a handler in this process (sigaction's view, which is also the emulated
/// process's own under qemu-user, where /proc/self/status shows qemu's handlers).
fn caught(sig: libc::c_int) -> bool {
    // SAFETY: querying the current action only (a null new action).
    unsafe {
        let mut old: libc::sigaction = std::mem::zeroed();
        assert_eq!(libc::sigaction(sig, std::ptr::null(), &mut old), 0);
        old.sa_sigaction != libc::SIG_DFL && old.sa_sigaction != libc::SIG_IGN
    }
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
