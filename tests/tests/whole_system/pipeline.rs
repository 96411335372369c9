//! The live pipeline as real processes over real iceoryx2 shared memory, each test on its own
//! domain. Latency is recorded by the processes, never asserted here.

use margbus_filters::Quat;
use margbus_runtime::summary::{Controller, Estimator, Ingest, Logger};
use margbus_tests::*;
use std::time::Duration;

const Q_NED_TO_ENU: Quat = margbus_filters::quat::Q_NED_TO_ENU;

/// Attitude CSV rows: (seq, source_seq, q body → NED), fresh estimates only: the
/// `INPUT_STALE` republishes after the ingest ends are tested in faults.rs.
fn attitudes(p: &std::path::Path) -> Vec<(u64, u64, Quat)> {
    let (h, rows) = read_csv(p);
    assert_eq!(
        h,
        ["seq", "source_seq", "t_s", "qw", "qx", "qy", "qz", "flags"]
    );
    rows.iter()
        .filter(|r| (r[7] as u32) & margbus_msg::attitude_flags::INPUT_STALE == 0)
        .map(|r| (r[0] as u64, r[1] as u64, Quat::new(r[3], r[4], r[5], r[6])))
        .collect()
}

#[test]
fn every_sample_is_answered_once_and_the_logs_replay_to_the_same_estimates() {
    let (dom, out, o, _clean) = case("oto");
    let [logger, est, ingest] = start_lines(
        &dom,
        [
            &format!("margbus-logger --csv --attitude {DEFAULT_FILTER} --out {o}"),
            &format!("margbus-estimator --out {o} --report-every-s 0"),
            &format!("margbus-ingest --seconds 2 --wait-subscribers 2 --out {o} sim"),
        ],
    );
    run_to_its_end(&dom, ingest, 20, 200, [est, logger]);

    let n = summary::<Ingest>(&out, "").samples_published;
    assert_eq!(n, 4000, "2 s at 2 kHz");
    let e: Estimator = summary(&out, DEFAULT_FILTER);
    assert_eq!(e.attitudes_published, n);
    assert_eq!(e.sequence_gaps, 0);
    let l: Logger = summary(&out, "");
    assert_eq!(l.marg_rows, n);
    let stale = e.stale_published;
    assert_eq!(l.attitude[DEFAULT_FILTER].rows, n + stale);
    assert_eq!(l.attitude[DEFAULT_FILTER].first_seq, Some(0));
    assert_eq!(l.sequence_gaps, 0);

    // one attitude per sample, in order
    let att = attitudes(&out.join(format!("attitude_{DEFAULT_FILTER}.csv")));
    assert_eq!(att.len() as u64, n);
    for (k, (seq, src, q)) in att.iter().enumerate() {
        assert_eq!((*seq, *src), (k as u64, k as u64));
        assert!((q.norm() - 1.0).abs() < 1e-9);
    }

    // the logged samples, replayed offline, give the logged estimates
    let rec = margbus_publisher::read_recording(&out.join("marg.csv")).unwrap();
    assert_eq!(rec.rows.len() as u64, n);
    // the estimator's default filter
    let mut f = margbus_estimator::FilterKind::default().build();
    let dt0 = rec.rows[1].t_s - rec.rows[0].t_s;
    let mut worst: f64 = 0.0;
    for (k, r) in rec.rows.iter().enumerate() {
        let dt = if k == 0 {
            dt0
        } else {
            r.t_s - rec.rows[k - 1].t_s
        };
        let q = f.update(&r.gyro_rad_s, &r.accel_m_s2, &r.mag_ut, dt).q;
        worst = worst.max(same_rotation(&q, &att[k].2));
    }
    assert!(worst <= 1e-9, "replayed estimate differs by {worst:e}");

    // the flight log: every sample, bit for bit the CSV's; the attitude at its default
    // tenth and the 3D panel's transform at its twentieth; protobuf with Foxglove's
    // FrameTransform schema
    let log = out.join("margbus-0001.mcap");
    let samples = margbus_runtime::flightlog::read_samples(&log).unwrap();
    assert!(!samples.truncated, "finished on SIGTERM, with its footer");
    assert_eq!(samples.samples.len() as u64, n);
    let (_, marg) = read_csv_strict(&out.join("marg.csv"));
    for (k, (s, row)) in samples.samples.iter().zip(&marg).enumerate() {
        assert_eq!(s.seq, k as u64);
        assert_eq!(
            s.gyro_rad_s.map(f64::to_bits),
            [row[1], row[2], row[3]].map(f64::to_bits)
        );
        assert_eq!(
            s.mag_ut.map(f64::to_bits),
            [row[7], row[8], row[9]].map(f64::to_bits)
        );
    }
    let (att_log, _) = margbus_runtime::flightlog::read_attitudes(&log, DEFAULT_FILTER).unwrap();
    // every tenth sample's attitude, and each stale republish
    assert_eq!(att_log.len() as u64, n.div_ceil(10) + stale);
    let bytes = std::fs::read(&log).unwrap();
    let mut tf = 0u64;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(
            (
                m.channel.message_encoding.as_str(),
                schema.encoding.as_str()
            ),
            ("protobuf", "protobuf")
        );
        if m.channel.topic == format!("margbus/tf/{DEFAULT_FILTER}") {
            assert_eq!(schema.name, "foxglove.FrameTransform");
            tf += 1;
        }
    }
    assert_eq!(tf, n.div_ceil(20));
}

#[test]
fn a_replayed_broad_trial_gives_the_same_quaternions_as_margbus_eval() {
    let (dom, out, o, _clean) = case("broad");
    // the first 6000 rows (21 s) of the fast-rotation trial: rest, then motion
    let src = std::fs::read_to_string(data_dir().join("broad/07_undisturbed_fast_rotation_B.csv"))
        .unwrap();
    let part: Vec<&str> = src.lines().take(6001).collect();
    let file = out.join("trial07_head.csv");
    std::fs::write(&file, part.join("\n") + "\n").unwrap();
    let f = file.to_str().unwrap();

    let [logger, a, e, ingest] = start_lines(
        &dom,
        [
            &format!("margbus-logger --csv --attitude afcf,ekf --out {o} --no-mcap"),
            &format!("margbus-estimator --filter afcf --out {o} --report-every-s 0"),
            &format!("margbus-estimator --filter ekf --out {o} --report-every-s 0"),
            &format!("margbus-ingest --wait-subscribers 3 --out {o} replay {f} --speed 10"),
        ],
    );
    run_to_its_end(&dom, ingest, 30, 200, [a, e, logger]);

    for filter in ["afcf", "ekf"] {
        let eval_out = out.join(format!("eval_{filter}.csv"));
        run_ok(std::process::Command::new(bin("margbus-eval")).args([
            "--filter",
            filter,
            "--input",
            f,
            "--output",
            eval_out.to_str().unwrap(),
        ]));
        let (_, reference) = read_csv(&eval_out);
        let att = attitudes(&out.join(format!("attitude_{filter}.csv")));
        assert_eq!(att.len(), 6000, "{filter}: one attitude per replayed row");
        let mut worst: f64 = 0.0;
        for (k, (_, src, q)) in att.iter().enumerate() {
            assert_eq!(*src, k as u64);
            let q_enu = Q_NED_TO_ENU.mul(q);
            let r = &reference[k];
            worst = worst.max(same_rotation(&q_enu, &Quat::new(r[1], r[2], r[3], r[4])));
        }
        assert!(
            worst <= 1e-9,
            "{filter}: pipeline vs margbus-eval differ by {worst:e}"
        );
    }
}

#[test]
fn a_payload_version_mismatch_is_refused_with_a_clear_error() {
    let dom = domain("ver");
    let node = margbus_msg::node(&dom, "old-publisher").unwrap();
    let attributes = [(margbus_msg::ATTR_PAYLOAD_VERSION, "999")];
    let _service = foreign_marg_service(&node, &attributes, margbus_msg::MAX_PUBLISHERS);
    let out = std::process::Command::new(bin("margbus-estimator"))
        .args(["--domain", &dom, "--seconds", "1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    eprintln!("refusal as a user sees it: {err}");
    assert!(
        err.contains("payload version") && err.contains("margbus/marg"),
        "{err}"
    );
    drop(_service);
    drop(node);
    assert_domain_clean(&dom);
}

#[test]
fn the_controller_leaves_and_reenters_failsafe_with_the_attitude_stream() {
    // estimator stopped mid-run: the controller goes to failsafe; a new estimator brings it back
    let (dom, out, o, _clean) = case("fs");
    let [ctl, est, ingest] = start_lines(
        &dom,
        [
            &format!("margbus-controller --engage valid --out {o}"),
            "margbus-estimator --report-every-s 0",
            "margbus-ingest --wait-subscribers 1 sim",
        ],
    );
    std::thread::sleep(Duration::from_millis(700));
    est.stop();
    std::thread::sleep(Duration::from_millis(300));
    let est2 = start_line(&dom, "margbus-estimator --report-every-s 0");
    std::thread::sleep(Duration::from_millis(700));
    let err = ctl.stop();
    stop_all([est2, ingest]);
    assert_domain_clean(&dom);
    let c: Controller = summary(&out, "");
    // at least the one entry for the 300 ms without an estimator (a VM stall of > 20 ms while
    // active would rightly add another: ~21 ms scheduling stalls were seen on this machine)
    assert!(c.failsafe_entries >= 1, "{c:?}\n{err}");
    let fs = c.failsafe_ms;
    assert!(
        fs > 250.0,
        "about 300 ms without attitude, measured {fs} ms"
    );
    assert_eq!(c.final_state, "active", "{err}");
}

#[test]
fn the_tests_know_the_estimators_default_filter() {
    assert_eq!(
        DEFAULT_FILTER,
        margbus_estimator::FilterKind::default().name()
    );
}

#[test]
fn the_controller_waits_until_the_filter_says_the_tilt_is_settled() {
    // held still: afcf-plus is valid at the first sample, and says the tilt is settled once
    // its evidence has stayed within 1° for 0.5 s (1000 attitudes at 2 kHz)
    let (dom, out, o, _clean) = case("engage");
    let [ctl, est, ingest] = start_lines(
        &dom,
        [
            &format!("margbus-controller --out {o}"),
            "margbus-estimator --report-every-s 0",
            "margbus-ingest --wait-subscribers 1 sim --rest",
        ],
    );
    std::thread::sleep(Duration::from_millis(5000));
    let err = ctl.stop();
    stop_all([est, ingest]);
    assert_domain_clean(&dom);
    let c: Controller = summary(&out, "");
    assert_eq!(c.engage, "tilt-settled", "{c:?}");
    // it waited through the valid but unsettled attitudes of the first seconds ...
    let waited = c.waited_unsettled;
    assert!(waited > 800, "{c:?}\n{err}");
    // ... and then acted (on the newest attitude of each wake, as it does once active)
    let commands = c.commands_published;
    assert!(commands > 1000, "{c:?}\n{err}");
    assert!(commands + waited <= c.attitudes_received, "{c:?}");
    assert_eq!(c.final_state, "active", "{c:?}\n{err}");
}
