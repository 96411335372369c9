//! The `hybrid` wait mode in real processes: it locks onto the ingest's stream, falls back to
//! the event (and stops costing CPU) when the ingest stops, and locks again onto a new ingest.
//! What it costs and gains in latency is `margbus-bench latency`'s job, not a test's.

use margbus_runtime::summary::{Controller, Estimator};
use margbus_tests::*;
use std::time::Duration;

/// CPU time of process `pid` so far, s (utime + stime from /proc, which the kernel scales to
/// the scheduler's exact run time).
fn cpu_s(pid: i32) -> f64 {
    let t = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    // the fields after the command name, which is in parentheses
    let rest = &t[t.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap();
    // SAFETY: sysconf has no preconditions.
    ticks / unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64
}

#[test]
fn hybrid_mode_locks_on_falls_back_when_the_source_stops_and_relocks_after_a_restart() {
    let (dom, out, o, _clean) = case("hybrid");
    let [est, ctl, ingest] = start_lines(
        &dom,
        [
            &format!("margbus-estimator --mode hybrid --report-every-s 0 --out {o}"),
            &format!("margbus-controller --mode hybrid --out {o}"),
            "margbus-ingest --wait-subscribers 1 sim",
        ],
    );
    std::thread::sleep(Duration::from_millis(1500));
    ingest.stop();
    // the source has stopped: a hybrid reader must not poll for it
    let before = cpu_s(est.pid());
    std::thread::sleep(Duration::from_millis(1000));
    let idle = cpu_s(est.pid()) - before;
    let ingest2 = start_line(&dom, "margbus-ingest sim --seed 3");
    std::thread::sleep(Duration::from_millis(1500));
    ingest2.stop();
    std::thread::sleep(Duration::from_millis(50));
    stop_all([ctl, est]);
    assert_domain_clean(&dom);

    // a spinning reader would have used the whole second
    assert!(idle < 0.3, "{idle} s of CPU in 1 s without a source");
    let e: Estimator = summary(&out, DEFAULT_FILTER);
    let w = e.wait.as_ref().expect("the hybrid wait's summary");
    assert_eq!(e.mode, "hybrid", "{e:?}");
    // it locked onto both streams (STREAM_START of the second makes it re-acquire)
    assert!(w.acquisitions >= 2, "{w:?}");
    // the period it settled on (an emulated ingest publishes in bursts: within 10 %)
    assert!((w.period_ns - 500_000.0).abs() < 50_000.0, "{w:?}");
    // it woke on its own timer and polled (how often that beats the event depends on the
    // machine: the bench's business), and the event took over while the source was gone
    assert!(e.samples_received > 4000, "{e:?}");
    assert!(w.timed_wakes > 0, "{w:?}");
    assert!(w.on_time + w.late > 0, "{w:?}");
    assert!(w.event_waits >= 20, "{w:?}");
    assert_eq!(e.sequence_gaps, 0, "{e:?}");
    assert_eq!(e.samples_received, e.attitudes_published, "{e:?}");
    // the controller followed the attitudes the same way
    let c: Controller = summary(&out, "");
    assert_eq!(c.mode, "hybrid", "{c:?}");
    assert!(c.wait.as_ref().is_some_and(|w| w.timed_wakes > 0), "{c:?}");
    assert_eq!(c.sequence_gaps, 0, "{c:?}");
}
