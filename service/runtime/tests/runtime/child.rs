//! Child processes: ready at their READY line, stopped with SIGTERM, killed if they ignore it.

use margbus_runtime::child::*;
use std::process::{Command, Stdio};
use std::time::Duration;

/// `sh -c script` started as `name`, READY awaited for 10 s at most.
fn sh(name: &str, script: &str) -> Result<Child, ChildError> {
    let mut c = Command::new("sh");
    c.args(["-c", script]).stderr(Stdio::piped());
    let limit = Duration::from_secs(10);
    Child::start(name, &mut c, AfterReady::Discard, limit, &|| false)
}

#[test]
fn a_child_is_ready_at_its_ready_line_and_stops_on_sigterm() {
    let mut c = sh(
        "sleeper",
        "trap 'exit 0' TERM; echo READY; while :; do sleep 0.01; done",
    )
    .unwrap();
    assert!(c.try_wait().unwrap().is_none());
    c.terminate(Duration::from_secs(10)).unwrap();
}

#[test]
fn a_child_that_dies_before_ready_reports_its_status_and_stderr() {
    let e = sh("broken", "echo 'bad flag --x' >&2; exit 2").unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, ChildError::NotReady { .. }), "{e:?}");
    assert!(
        msg.contains("exit status: 2") && msg.contains("bad flag --x"),
        "{msg}"
    );
}

#[test]
fn a_child_that_ignores_sigterm_is_killed_after_the_limit() {
    let mut c = sh(
        "stubborn",
        "trap '' TERM; echo READY; while :; do sleep 0.01; done",
    )
    .unwrap();
    let pid = c.pid();
    let e = c.terminate(Duration::from_millis(300)).unwrap_err();
    assert!(matches!(e, ChildError::Hung { .. }), "{e:?}");
    // SAFETY: signal 0 only asks whether the pid exists.
    assert_ne!(unsafe { libc::kill(pid, 0) }, 0, "still running");
}

#[test]
fn a_dropped_child_is_killed() {
    let c = sh("orphan", "echo READY; exec sleep 60").unwrap();
    let pid = c.pid();
    drop(c);
    // SAFETY: signal 0 only asks whether the pid exists.
    assert_ne!(unsafe { libc::kill(pid, 0) }, 0, "still running");
}
