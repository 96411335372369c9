//! systemd stops a service with SIGTERM followed at once by SIGCONT (KillMode=control-group).
//! iceoryx2's signal handler keeps only the last signal, so a process that looked after the
//! SIGCONT used to miss the SIGTERM and was killed at TimeoutStopSec (seen in the booted
//! install test: the logger, the Zenoh bridge). Every long-running process must stop cleanly
//! on that pair. Started one by one, as systemd starts them (no launcher to clean after
//! them), the last of them out leaves nothing of the domain behind.

use margbus_tests::*;
use std::time::Duration;

fn sigterm_then_sigcont(p: Proc) -> String {
    // SAFETY: signalling our own child, as systemd's kill_and_sigcont does; the two come a
    // moment apart there (two system calls of a busy PID 1; milliseconds in an emulated
    // guest), so that the process may be in the middle of its loop when the second arrives
    unsafe { libc::kill(p.pid(), libc::SIGTERM) };
    std::thread::sleep(Duration::from_millis(1));
    unsafe { libc::kill(p.pid(), libc::SIGCONT) };
    p.wait_clean(Duration::from_secs(10))
}

#[test]
fn every_process_stops_on_sigterm_followed_by_sigcont_and_the_last_one_out_leaves_nothing() {
    let (dom, out, o, _clean) = case("systemd-stop");
    let (logger, estimator) = logger_and_afcf_plus(&dom, &o, &[]);
    let [controller, mavlink, ingest] = start_lines(
        &dom,
        [
            &format!("margbus-controller --attitude afcf-plus --out {o}"),
            &format!("margbus-mavlink --target udpout:127.0.0.1:9 --out {o}"),
            "margbus-ingest --wait-subscribers 2 sim --rate-hz 2000",
        ],
    );
    std::thread::sleep(Duration::from_millis(500));
    // the order systemd happens to use does not matter: each on its own
    for p in [ingest, estimator, controller, mavlink, logger] {
        let name = p.name.clone();
        let err = sigterm_then_sigcont(p);
        eprintln!(
            "{name}: stopped on SIGTERM+SIGCONT ({} bytes of stderr)",
            err.len()
        );
    }
    assert!(
        out.join("logger.json").exists(),
        "the logger wrote no summary"
    );
    // before any clean-up of the test's own: what the processes themselves left
    let left = margbus_runtime::domain_resources(&dom);
    assert!(
        left.is_empty(),
        "left in /dev/shm or /tmp/iceoryx2: {left:#?}"
    );
    assert_domain_clean(&dom);
    let _ = std::fs::remove_dir_all(&out);
}
