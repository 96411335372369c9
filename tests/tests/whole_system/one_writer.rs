//! One writer per topic: a second ingest, or a second estimator of the same name,
//! in a running domain is refused at its start, and the running pipeline does not notice.

use margbus_tests::*;
use std::time::Duration;

fn refused(dom: &str, process: &str, args: &[&str]) -> String {
    let (code, err) = run_to_end(process, dom, args);
    assert_eq!(code, 2, "{process} was not refused: {err}");
    err
}

#[test]
fn a_second_ingest_or_estimator_is_refused_and_the_running_stream_has_no_gap() {
    let (dom, out, o, _clean) = case("onewriter");
    let [logger, est, ingest] = start_lines(
        &dom,
        [
            &format!("margbus-logger --csv --attitude {DEFAULT_FILTER} --out {o} --no-mcap"),
            &format!("margbus-estimator --out {o} --report-every-s 0"),
            "margbus-ingest --wait-subscribers 2 sim",
        ],
    );
    std::thread::sleep(Duration::from_millis(500));
    let err = refused(&dom, "margbus-ingest", &["--seconds", "2", "sim"]);
    eprintln!("second ingest: {err}");
    assert!(
        err.contains("margbus/marg already has its writer")
            && err.contains(&format!("margbus-ingest (pid {})", ingest.pid())),
        "{err}"
    );
    let err = refused(
        &dom,
        "margbus-estimator",
        &["--seconds", "2", "--out", &o, "--report-every-s", "0"],
    );
    eprintln!("second estimator: {err}");
    assert!(
        err.contains(&format!(
            "margbus/attitude/{DEFAULT_FILTER} already has its writer"
        )) && err.contains(&format!("(pid {})", est.pid())),
        "{err}"
    );
    // a crashed estimator's successor is let in: the dead node's publisher is cleaned up
    est.kill9();
    let est2 = start_line(
        &dom,
        &format!("margbus-estimator --out {o} --report-every-s 0"),
    );
    std::thread::sleep(Duration::from_millis(500));
    ingest.stop();
    std::thread::sleep(Duration::from_millis(200));
    stop_all([est2, logger]);
    assert_domain_clean(&dom);
    let l: margbus_runtime::summary::Logger = summary(&out, "");
    assert_eq!(l.marg_sequence_gaps, 0, "{l:?}");
    assert_eq!(l.marg_foreign_writer_samples, 0, "{l:?}");
    assert_eq!(
        l.attitude[DEFAULT_FILTER].foreign_writer_samples, 0,
        "{l:?}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// A plug-in that ignores the rule (opens the service allowing two publishers before the
/// ingest does): the estimator says so once, skips and counts the second stream.
#[test]
fn a_reader_counts_and_skips_a_second_writer_that_slipped_in() {
    use iceoryx2::prelude::*;
    let (dom, out, o, _clean) = case("twowriters");
    // the rogue creates margbus/marg with room for two publishers
    let cfg = margbus_msg::config_for_domain(&dom).unwrap();
    let node = NodeBuilder::new()
        .config(&cfg)
        .create::<ipc::Service>()
        .unwrap();
    let version = margbus_msg::PAYLOAD_VERSION.to_string();
    let attributes = [
        (margbus_msg::ATTR_PAYLOAD_VERSION, version.as_str()),
        (margbus_msg::ATTR_FRAME, margbus_msg::FRAME),
    ];
    let svc = foreign_marg_service(&node, &attributes, 2);
    let rogue = svc.publisher_builder().create().unwrap();
    let est = start_line(
        &dom,
        &format!("margbus-estimator --out {o} --report-every-s 0"),
    );
    let ingest = start_line(&dom, "margbus-ingest --seconds 1 sim");
    // the rogue's stream, interleaved with the ingest's
    let t0 = margbus_runtime::now_ns();
    for k in 0..200u64 {
        let s = margbus_msg::MargSample {
            seq: k,
            t_sample_ns: t0 + k * 500_000,
            t_publish_ns: margbus_runtime::now_ns(),
            period_ns: 500_000,
            gyro_rad_s: [0.0; 3],
            specific_force_m_s2: [0.0, 0.0, -9.81],
            mag_ut: [20.0, 0.0, 40.0],
            truth_q_body_to_ned: [f64::NAN; 4],
            validity: 0b111,
            reserved: 0,
        };
        rogue
            .loan_uninit()
            .unwrap()
            .write_payload(s)
            .send()
            .unwrap();
        std::thread::sleep(Duration::from_micros(500));
    }
    ingest.wait_clean(Duration::from_secs(20));
    let err = est.stop();
    drop(rogue);
    drop(svc);
    drop(node);
    assert_domain_clean(&dom);
    assert_eq!(
        err.matches("two writers on margbus/marg").count(),
        1,
        "said once: {err}"
    );
    let s: margbus_runtime::summary::Estimator = summary(&out, DEFAULT_FILTER);
    let foreign = s.foreign_writer_samples;
    assert!(foreign > 0 && foreign <= 200, "{s:?}");
    let _ = std::fs::remove_dir_all(&out);
}
