//! Plug-ins (issue 6): a Python estimator (the `vqf` package over iceoryx2's Python
//! bindings) runs beside margbus's AFCF and EKF on a replayed BROAD trial, all as separate
//! processes; the comparison consumer gets every estimator's answer to every sample, and the
//! Python plug-in is as accurate live as the `vqf` package run offline on the same file.

use margbus_filters::metrics::{broad_errors, Rms};
use margbus_filters::quat::Q_NED_TO_ENU;
use margbus_filters::Quat;
use margbus_tests::*;
use std::process::Command;
use std::time::Duration;

const TRIAL: &str = "broad/07_undisturbed_fast_rotation_B.csv";

/// BROAD total RMSE (°) over `movement == 1` of per-row estimates (sensor → ENU).
fn total_rmse(rec: &margbus_publisher::Recording, est: &[Option<Quat>]) -> (f64, u64) {
    let mut tot = Rms::default();
    for (r, q) in rec.rows.iter().zip(est) {
        if let (true, Some(t), Some(q)) = (r.movement, r.q_sensor_to_enu, q) {
            tot.push(broad_errors(q, &t).0.to_degrees());
        }
    }
    (tot.value(), tot.count())
}

#[test]
fn a_python_vqf_plugin_answers_every_sample_beside_afcf_and_ekf_as_accurately_as_offline_vqf() {
    let python = plugin_python();
    let (dom, out) = (domain("plug"), scratch("plug"));
    let o = out.to_str().unwrap();
    let trial = data_dir().join(TRIAL);
    let names = "afcf,ekf,vqf-py,vqf-rs";
    let logger = start(
        "margbus-logger",
        &[
            "--domain",
            &dom,
            "--attitude",
            names,
            "--out",
            o,
            "--no-mcap",
        ],
    );
    let compare = start(
        "margbus-compare",
        &["--domain", &dom, "--estimators", names, "--out", o],
    );
    let afcf = start(
        "margbus-estimator",
        &[
            "--domain",
            &dom,
            "--filter",
            "afcf",
            "--report-every-s",
            "0",
        ],
    );
    let ekf = start(
        "margbus-estimator",
        &["--domain", &dom, "--filter", "ekf", "--report-every-s", "0"],
    );
    // the Rust plug-in template: vqf-rs behind AttitudeFilter, run by the estimator runtime
    let example = bin("examples/vqf_estimator");
    let mut c = Command::new(example);
    c.args([
        "--domain",
        &dom,
        "--name",
        "vqf-rs",
        "--report-every-s",
        "0",
    ]);
    let vqf_rs = start_cmd("vqf_estimator", c);
    let mut c = Command::new(&python);
    c.arg(plugin_script("vqf_plugin.py"))
        .args(["--domain", &dom, "--name", "vqf-py", "--out", o]);
    let vqf = start_cmd("vqf_plugin.py", c);
    // 285.7 Hz recorded, replayed 8x faster: a 2.3 kHz stream with the recording's own dt
    let ingest = start(
        "margbus-ingest",
        &[
            "--domain",
            &dom,
            "--wait-subscribers",
            "6",
            "replay",
            trial.to_str().unwrap(),
            "--speed",
            "8",
        ],
    );
    ingest.wait_clean(Duration::from_secs(120));
    std::thread::sleep(Duration::from_millis(500));
    let cmp_out = compare.stop();
    afcf.stop();
    ekf.stop();
    vqf.stop();
    vqf_rs.stop();
    logger.stop();
    assert_domain_clean(&dom);

    let rec = margbus_publisher::read_recording(&trial).unwrap();
    let n = rec.rows.len();
    // every estimator answered every sample, by source_seq
    let c = read_json(&out.join("compare.json"));
    assert_eq!(c["samples"].as_u64(), Some(n as u64), "{c}");
    for e in ["afcf", "ekf", "vqf-py", "vqf-rs"] {
        let r = &c["estimators"][e];
        assert_eq!(r["answers"].as_u64(), Some(n as u64), "{e}: {r}\n{cmp_out}");
        assert_eq!(r["missing"].as_u64(), Some(0), "{e}: {r}");
        assert_eq!(r["duplicates"].as_u64(), Some(0), "{e}: {r}");
    }
    eprintln!("side by side:\n{cmp_out}\n{c:#}");

    // the live plug-in's accuracy, from what the logger recorded (source_seq = row)
    let (_, rows) = read_csv_strict(&out.join("attitude_vqf-py.csv"));
    let mut live = vec![None; n];
    for r in &rows {
        if (r[7] as u32) & margbus_msg::attitude_flags::INPUT_STALE != 0 {
            continue;
        }
        let q = Q_NED_TO_ENU.mul(&Quat::new(r[3], r[4], r[5], r[6]));
        live[r[1] as usize] = Some(q);
    }
    assert!(
        live.iter().all(Option::is_some),
        "a row without a vqf-py answer"
    );
    // the vqf package offline on the same file
    let off_csv = out.join("offline_vqf.csv");
    let st = Command::new(&python)
        .arg(plugin_script("offline_vqf.py"))
        .arg(&trial)
        .arg(&off_csv)
        .status()
        .unwrap();
    assert!(st.success());
    let (_, off_rows) = read_csv_strict(&off_csv);
    assert_eq!(off_rows.len(), n);
    let offline: Vec<Option<Quat>> = off_rows
        .iter()
        .map(|r| Some(Quat::new(r[1], r[2], r[3], r[4])))
        .collect();
    let (rmse_live, k) = total_rmse(&rec, &live);
    let (rmse_off, _) = total_rmse(&rec, &offline);
    eprintln!(
        "vqf-py live {rmse_live:.3}° vs the vqf package offline {rmse_off:.3}° over {k} samples"
    );
    assert!(k > 10_000);
    assert!(
        (rmse_live - rmse_off).abs() <= 0.5,
        "live {rmse_live:.3}° vs offline {rmse_off:.3}°"
    );
}
