//! Faults with real processes: every process survives the others dying, a
//! restarted estimator is valid at its first sample, a dead ingest is flagged, a SIGKILLed
//! logger leaves whole lines, garbage in never gives a bad attitude out, and nothing of a
//! domain is left in shared memory afterwards. Each test runs on its own iceoryx2 domain.

use margbus_filters::quat::Q_NED_TO_ENU;
use margbus_filters::Quat;
use margbus_msg::attitude_flags::{ATTITUDE_VALID, INPUT_STALE, STREAM_RESTART, WARM_START};
use margbus_runtime::summary::{Controller, Demo, Estimator, Ingest, Logger, Summary};
use margbus_tests::*;
use std::collections::HashMap;
use std::path::Path;
use std::time::Duration;

fn sleep_ms(ms: u64) {
    std::thread::sleep(Duration::from_millis(ms));
}

/// `attitude_<name>.csv` rows: (seq, source_seq, t_s, q body→NED, flags).
struct Row {
    seq: u64,
    source_seq: u64,
    t_s: f64,
    q: Quat,
    flags: u32,
}

fn attitudes(p: &Path) -> Vec<Row> {
    read_csv_strict(p)
        .1
        .iter()
        .map(|r| Row {
            seq: r[0] as u64,
            source_seq: r[1] as u64,
            t_s: r[2],
            q: Quat::new(r[3], r[4], r[5], r[6]),
            flags: r[7] as u32,
        })
        .collect()
}

/// Ground truth (sensor → ENU) of `marg.csv` by the bits of its `t_s`.
fn truth(p: &Path) -> HashMap<u64, Quat> {
    read_csv_strict(p)
        .1
        .iter()
        .filter(|r| r[10].is_finite())
        .map(|r| (r[0].to_bits(), Quat::new(r[10], r[11], r[12], r[13])))
        .collect()
}

fn error_deg(row: &Row, truth: &HashMap<u64, Quat>) -> f64 {
    let t = truth
        .get(&row.t_s.to_bits())
        .unwrap_or_else(|| panic!("no truth logged for t = {}", row.t_s));
    Q_NED_TO_ENU.mul(&row.q).angle_to(t).to_degrees()
}

fn estimator_killed_and_restarted(test: &str, ingest_args: &[&str], limit_deg: f64) {
    let (dom, out) = (domain(test), scratch(test));
    let o = out.to_str().unwrap();
    let [ctl, log, est] = start_lines(
        &dom,
        [
            &format!("margbus-controller --engage valid --out {o}"),
            &format!("margbus-logger --csv --out {o}"),
            "margbus-estimator --report-every-s 0",
        ],
    );
    let mut args = vec!["--domain", &dom, "--wait-subscribers", "2"];
    args.push("--out");
    args.push(out.to_str().unwrap());
    args.extend_from_slice(ingest_args);
    let ingest = start("margbus-ingest", &args);
    sleep_ms(700);
    est.kill9();
    sleep_ms(300);
    // the new estimator cleans up the dead one's node and reopens the services
    let est2 = start_line(
        &dom,
        &format!("margbus-estimator --report-every-s 0 --out {o}"),
    );
    sleep_ms(700);
    let ctl_err = ctl.stop();
    ingest.stop();
    sleep_ms(50);
    stop_all([est2, log]);
    assert_domain_clean(&dom);

    // the controller went to failsafe for the gap and came back
    let c: Controller = summary(&out, "");
    assert!(c.failsafe_entries >= 1, "{c:?}\n{ctl_err}");
    assert!(c.failsafe_ms > 250.0, "{c:?}");
    assert_eq!(c.final_state, "active", "{ctl_err}");
    // the ingest and the logger never noticed: every sample published was logged
    let i: Ingest = summary(&out, "");
    let l: Logger = summary(&out, "");
    assert_eq!(i.samples_published, l.marg_rows, "{i:?}\n{l:?}");
    assert_eq!(l.sequence_gaps, 0, "{l:?}");
    // the second estimator's first attitude (seq 0 again) is valid and accurate
    let rows = attitudes(&out.join(format!("attitude_{DEFAULT_FILTER}.csv")));
    let restart = rows
        .iter()
        .skip(1)
        .position(|r| r.seq == 0)
        .map(|k| k + 1)
        .expect("the restarted estimator's first attitude (seq 0) is logged");
    let first = &rows[restart];
    assert!(
        first.flags & ATTITUDE_VALID != 0,
        "flags {:#x}",
        first.flags
    );
    assert!(
        first.flags & WARM_START != 0,
        "no warm start: {:#x}",
        first.flags
    );
    let t = truth(&out.join("marg.csv"));
    let e = error_deg(first, &t);
    assert!(
        e <= limit_deg,
        "first attitude after the restart is {e:.2}° off (limit {limit_deg}°)"
    );
    // and the ones before the kill answered the samples one to one (an ingest stall longer
    // than the 20 ms input deadline adds INPUT_STALE republishes between them: not answers)
    let fresh: Vec<&Row> = rows[..restart]
        .iter()
        .filter(|r| r.flags & INPUT_STALE == 0)
        .collect();
    assert!(fresh
        .windows(2)
        .all(|w| w[1].source_seq == w[0].source_seq + 1));
}

#[test]
fn a_restarted_estimator_is_within_3_degrees_at_its_first_sample_at_rest() {
    estimator_killed_and_restarted("krest", &["sim", "--rest"], 3.0);
}

#[test]
fn a_restarted_estimator_is_within_6_degrees_at_its_first_sample_while_swinging() {
    estimator_killed_and_restarted("kswing", &["sim"], 6.0);
}

#[test]
fn a_dead_ingest_is_flagged_stale_and_a_new_ingest_restarts_the_filter() {
    let (dom, out, o, _clean) = case("kingest");
    let [ctl, log, est, ingest] = start_lines(
        &dom,
        [
            &format!("margbus-controller --engage valid --out {o}"),
            &format!("margbus-logger --csv --out {o}"),
            &format!("margbus-estimator --report-every-s 0 --out {o}"),
            "margbus-ingest --wait-subscribers 2 sim",
        ],
    );
    sleep_ms(500);
    ingest.kill9();
    sleep_ms(300);
    let ingest2 = start_line(&dom, "margbus-ingest sim --seed 7");
    sleep_ms(500);
    let ctl_err = ctl.stop();
    ingest2.stop();
    sleep_ms(50);
    stop_all([est, log]);
    assert_domain_clean(&dom);

    let rows = attitudes(&out.join(format!("attitude_{DEFAULT_FILTER}.csv")));
    let stale: Vec<&Row> = rows.iter().filter(|r| r.flags & INPUT_STALE != 0).collect();
    // 300 ms without input at a 20 ms deadline: about 15 stale republishes
    assert!(stale.len() >= 8, "{} stale attitudes", stale.len());
    // never a stale attitude that looks fresh: a repeated source_seq is always flagged
    for w in rows.windows(2) {
        if w[1].source_seq == w[0].source_seq {
            assert!(
                w[1].flags & INPUT_STALE != 0,
                "repeat of {} unflagged",
                w[1].source_seq
            );
        }
    }
    // the new stream: the first fresh attitude after the stale ones restarts the filter
    // (stale ones at the very end are from stopping the second ingest before the estimator)
    let first_stale = rows
        .iter()
        .position(|r| r.flags & INPUT_STALE != 0)
        .unwrap();
    let next = rows[first_stale..]
        .iter()
        .find(|r| r.flags & INPUT_STALE == 0)
        .expect("fresh attitudes after the new ingest started");
    assert_eq!(next.source_seq, 0, "the new ingest's first sample");
    assert!(next.flags & STREAM_RESTART != 0, "flags {:#x}", next.flags);
    assert!(next.flags & ATTITUDE_VALID != 0, "flags {:#x}", next.flags);
    let e: Estimator = summary(&out, DEFAULT_FILTER);
    assert!(e.stream_restarts >= 1, "{e:?}");
    assert_eq!(e.stale_published as usize, stale.len());
    // the controller treated stale as no attitude, and came back with the new stream
    let c: Controller = summary(&out, "");
    assert!(c.failsafe_entries >= 1, "{c:?}\n{ctl_err}");
    assert!(c.failsafe_ms > 200.0, "{c:?}");
    assert_eq!(c.final_state, "active", "{ctl_err}");
}

#[test]
fn killed_logger_and_controller_restart_and_nobody_else_notices() {
    let (dom, out) = (domain("kcons"), scratch("kcons"));
    let (out1, out2) = (out.join("1"), out.join("2"));
    let (o1, o2) = (out1.to_str().unwrap(), out2.to_str().unwrap());
    let ingest_json = out.join("ingest.json");
    let [ctl, log, est, ingest] = start_lines(
        &dom,
        [
            &format!("margbus-controller --engage valid --out {o1}"),
            &format!("margbus-logger --csv --out {o1}"),
            &format!("margbus-estimator --report-every-s 0 --out {o1}"),
            &format!(
                "margbus-ingest --wait-subscribers 2 --out {} sim",
                out.display()
            ),
        ],
    );
    // killed mid-stream, once it has flushed a few hundred rows (by the file, not a fixed
    // time: under qemu-user 600 ms gave 461 rows, natively about 1100)
    let t0 = std::time::Instant::now();
    let flushed =
        || std::fs::read_to_string(out1.join("marg.csv")).map_or(0, |s| s.lines().count());
    while flushed() <= 601 {
        assert!(
            t0.elapsed().as_secs() < 30,
            "the logger wrote {} lines in 30 s",
            flushed()
        );
        sleep_ms(10);
    }
    log.kill9();
    ctl.kill9();
    sleep_ms(200);
    let [ctl2, log2] = start_lines(
        &dom,
        [
            &format!("margbus-controller --engage valid --out {o2}"),
            &format!("margbus-logger --csv --out {o2}"),
        ],
    );
    sleep_ms(600);
    let ctl_err = ctl2.stop();
    ingest.stop();
    sleep_ms(50);
    stop_all([est, log2]);
    assert_domain_clean(&dom);

    // the producers noticed nothing: no send error, every sample answered
    let i = Ingest::read_file(&ingest_json).unwrap();
    let e: Estimator = summary(&out1, DEFAULT_FILTER);
    assert_eq!(i.samples_published, e.samples_received, "{i:?}\n{e:?}");
    assert_eq!(e.samples_received, e.attitudes_published, "{e:?}");
    assert_eq!(e.send_errors, 0, "{e:?}");
    assert_eq!(e.sequence_gaps, 0, "{e:?}");
    // the killed logger's files are whole up to its last flush (100 ms)
    let (_, rows1) = read_csv_strict(&out1.join("marg.csv"));
    assert!(rows1.len() > 600, "{} rows before the kill", rows1.len());
    read_csv_strict(&out1.join(format!("attitude_{DEFAULT_FILTER}.csv")));
    // the restarted ones resumed: a gap-free stream of their own, the controller active
    let l2: Logger = summary(&out2, "");
    assert!(l2.marg_rows > 600, "{l2:?}");
    assert_eq!(l2.sequence_gaps, 0, "{l2:?}");
    let c2: Controller = summary(&out2, "");
    assert_eq!(c2.final_state, "active", "{ctl_err}");
}

#[test]
fn a_logger_killed_at_random_moments_leaves_whole_lines() {
    let (dom, out) = (domain("ktorn"), scratch("ktorn"));
    let [est, ingest] = start_lines(
        &dom,
        ["margbus-estimator --report-every-s 0", "margbus-ingest sim"],
    );
    // five loggers, each SIGKILLed after a different, odd time (not on a flush boundary);
    // a short flush interval makes kills near a write likely
    for (k, ms) in [137u64, 251, 389, 433, 577].iter().enumerate() {
        let d = out.join(k.to_string());
        let log = start_line(
            &dom,
            &format!(
                "margbus-logger --csv --out {} --flush-ms 7 --no-mcap",
                d.display()
            ),
        );
        sleep_ms(*ms);
        log.kill9();
        let (_, rows) = read_csv_after_kill(&d.join("marg.csv"));
        // at most one flush interval (plus scheduling) lost
        assert!(
            rows.len() as u64 > (ms - 60) * 2,
            "{} rows after {ms} ms",
            rows.len()
        );
        read_csv_after_kill(&d.join(format!("attitude_{DEFAULT_FILTER}.csv")));
    }
    stop_all([ingest, est]);
    assert_domain_clean(&dom);
}

#[test]
fn a_demo_with_kills_and_restarts_recovers_and_leaves_no_shared_memory() {
    let (dom, out) = (domain("kdemo"), scratch("kdemo"));
    let st = std::process::Command::new(bin("margbus"))
        .args([
            "demo",
            "--seconds",
            "4",
            "--restart",
            "--kill",
            "estimator@0.8,ingest@1.6,logger@2.4,controller@3",
            "--domain",
            &dom,
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&st.stderr);
    assert!(st.status.success(), "demo failed: {err}");
    let s: Demo = summary(&out, "");
    for p in [
        "margbus-estimator",
        "margbus-ingest",
        "margbus-logger",
        "margbus-controller",
    ] {
        assert_eq!(s.restarts.get(p), Some(&1), "{p}: {:?}\n{err}", s.restarts);
    }
    // the last instance of each ran and shut down cleanly with its counters
    // (how many depends on the machine's speed: under qemu-user on aarch64 the controller
    // restarted at 3 s received 473 attitudes in one run; the bound is that it ran at all)
    assert!(s.samples_published > 1000, "{s:?}");
    assert!(s.controller_attitudes_received > 0, "{s:?}");
    assert!(margbus_runtime::domain_resources(&dom).is_empty());
}
