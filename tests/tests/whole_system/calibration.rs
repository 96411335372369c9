//! `margbus calibrate` end to end: a simulated calibration session with known sensor
//! errors (`margbus-ingest sim --calibration-session`) → `margbus-calibrate
//! --non-interactive` as real processes. The file it writes recovers the injected errors; a
//! second session with the file applied by the ingest shows what is left; a bad session is
//! refused with its reason and nothing is written; and the calibration makes the AFCF's
//! attitude visibly better on the simulator with the same sensor errors.

use margbus_filters::math::DEG;
use margbus_filters::{afcf, Afcf, AttitudeFilter, Quat, Vec3};
use margbus_publisher::calsim::SensorErrors;
use margbus_publisher::sim::{Rng, SimConfig, Simulator, G};
use margbus_runtime::calfile::CalibrationFile;
use margbus_tests::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

const B0: f64 = 50.0;

/// Runs one session: ingest (extra args after `sim`) → calibrate; returns (success, stdout,
/// stderr) of the calibrate process.
fn session(
    test: &str,
    out: &Path,
    ingest_extra: &[&str],
    timeout_s: &str,
) -> (bool, String, String) {
    let dom = domain(test);
    let mut cal = Command::new(bin("margbus-calibrate"));
    cal.args([
        "--domain",
        &dom,
        "--non-interactive",
        "--timeout-s",
        timeout_s,
        "--sensor-id",
        "sim-imu",
        "--output",
        out.to_str().unwrap(),
    ]);
    // its stdout is the guidance a person reads: keep every line
    // (held as a Proc, so a failing test does not leave it running)
    let mut cal = Proc {
        name: "margbus-calibrate".into(),
        child: margbus_runtime::child::Child::spawn(
            "margbus-calibrate",
            cal.stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped()),
        )
        .unwrap(),
    };
    let stdout = cal.child.process().stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        use std::io::BufRead;
        let mut lines = Vec::new();
        for l in std::io::BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
        {
            if l.trim() == "READY" {
                let _ = tx.send(());
            }
            lines.push(l);
        }
        lines.join("\n")
    });
    rx.recv_timeout(Duration::from_secs(15))
        .expect("margbus-calibrate became ready");
    let mut args = vec!["--domain", dom.as_str(), "--wait-subscribers", "1"];
    let mut tail = vec![
        "sim",
        "--rate-hz",
        "200",
        "--calibration-session",
        "--speed",
        "10",
    ];
    // options before `sim` are the ingest's own (--calibration), the rest the source's
    let mut it = ingest_extra.iter();
    while let Some(a) = it.next() {
        if *a == "--calibration" {
            args.push(a);
            args.push(it.next().unwrap());
        } else {
            tail.push(a);
        }
    }
    args.extend(tail);
    let ingest = start("margbus-ingest", &args);
    ingest.wait_clean(Duration::from_secs(60));
    let t = std::time::Instant::now();
    let status = loop {
        if let Some(st) = cal.child.try_wait().unwrap() {
            break st;
        }
        assert!(t.elapsed() < Duration::from_secs(60), "calibrate hangs");
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut stderr = String::new();
    if let Some(mut e) = cal.child.process().stderr.take() {
        use std::io::Read;
        e.read_to_string(&mut stderr).unwrap();
    }
    let stdout = reader.join().unwrap();
    assert_domain_clean(&dom);
    (status.success(), stdout, stderr)
}

/// The injected sensor read at attitude q (no noise).
fn raw(e: &SensorErrors, q: &Quat) -> (Vec3, Vec3) {
    let f = q.rotate_inv(&Vec3::new(0.0, 0.0, -G));
    let m = q.rotate_inv(&Vec3::new(
        B0 * (55.0 * DEG).cos(),
        0.0,
        B0 * (55.0 * DEG).sin(),
    ));
    (e.accel_s * f + e.accel_b, e.mag_soft * m + e.mag_hard)
}

/// (worst accelerometer error mg, worst |h|/m0 − 1) of `file` over random attitudes.
fn residuals(file: &CalibrationFile, e: &SensorErrors) -> (f64, f64) {
    let mut rng = Rng::new(9);
    let (mut acc_mg, mut mag_rel): (f64, f64) = (0.0, 0.0);
    for _ in 0..500 {
        let q = Quat::new(rng.normal(), rng.normal(), rng.normal(), rng.normal()).normalize();
        let (a, m) = raw(e, &q);
        let [_, ac, mc] = file.apply([0.0; 3], a.into(), m.into());
        let truth = q.rotate_inv(&Vec3::new(0.0, 0.0, -G));
        acc_mg = acc_mg.max((Vec3::from(ac) - truth).norm() / G * 1000.0);
        mag_rel = mag_rel.max((Vec3::from(mc).norm() / file.mag.m0 - 1.0).abs());
    }
    (acc_mg, mag_rel)
}

/// A session of test `test` with the simulator's sensor as it comes, which must succeed:
/// its scratch directory, the calibration file written there and the session's stdout.
fn a_whole_session(test: &str) -> (Scratch, PathBuf, String) {
    let dir = scratch(test);
    let file = dir.join(format!("{test}.toml"));
    let (ok, stdout, err) = session(test, &file, &[], "60");
    assert!(ok, "{stdout}\n{err}");
    (dir, file, stdout)
}

#[test]
fn a_live_session_recovers_the_injected_errors_and_a_second_run_shows_the_residuals() {
    let (dir, file1, stdout) = a_whole_session("cal1");
    for f in ["+X", "-X", "+Y", "-Y", "+Z", "-Z"] {
        assert!(stdout.contains(&format!("face {f} accepted")), "{stdout}");
    }
    eprintln!("session as the operator saw it:\n{stdout}");
    let c = CalibrationFile::load(&file1).unwrap();
    assert_eq!(c.sensor_id, "sim-imu");
    let e = SensorErrors::injected();
    let (acc_mg, mag_rel) = residuals(&c, &e);
    let gyro_err = (Vec3::from(c.gyro.bias_rad_s) - e.gyro_bias).amax() / DEG;
    eprintln!(
        "recovered: accelerometer {acc_mg:.3} mg, gyro bias {gyro_err:.4} °/s, magnetometer norm {:.3} %",
        mag_rel * 100.0
    );
    assert!(acc_mg <= 2.0, "accelerometer residual {acc_mg} mg");
    assert!(gyro_err <= 0.02, "gyro bias off by {gyro_err} °/s");
    assert!(mag_rel <= 0.01, "magnetometer norm residual {mag_rel}");

    // the same session with the file applied by the ingest: what a second calibration finds
    // is what the first left
    let file2 = dir.join("cal2.toml");
    let (ok, stdout, err) = session(
        "cal2",
        &file2,
        // another noise draw: on the very same samples a refit is the identity by construction
        &["--calibration", file1.to_str().unwrap(), "--seed", "8"],
        "60",
    );
    assert!(ok, "{stdout}\n{err}");
    assert!(stdout.contains("already calibrated"), "{stdout}");
    let c2 = CalibrationFile::load(&file2).unwrap();
    let k_off = (0..3)
        .flat_map(|i| (0..3).map(move |j| (i, j)))
        .map(|(i, j)| (c2.accel.k[i][j] - if i == j { 1.0 } else { 0.0 }).abs())
        .fold(0.0, f64::max);
    let b_mg = Vec3::from(c2.accel.b).norm() / G * 1000.0;
    let bias2 = Vec3::from(c2.gyro.bias_rad_s).amax() / DEG;
    let hard2 = Vec3::from(c2.mag.c).norm();
    eprintln!(
        "second run: |K - I| {k_off:.5}, B {b_mg:.3} mg, gyro bias {bias2:.4} °/s, hard iron {hard2:.3} µT, mag residual {:.3} %",
        c2.quality.mag_residual * 100.0
    );
    assert!(k_off < 0.002, "K off identity by {k_off}");
    assert!(b_mg < 2.0, "B = {b_mg} mg");
    assert!(bias2 <= 0.02, "gyro bias {bias2} °/s left");
    assert!(hard2 < 0.5, "hard iron {hard2} µT left");
}

/// A session with `args` (a face skipped, turned too little, shaken) ends refused, with
/// each of `stdout` and `stderr` said, and writes no calibration file.
fn refused(tag: &str, args: &[&str], stdout: &[&str], stderr: &[&str]) {
    let dir = scratch(tag);
    let f = dir.join("c.toml");
    let (ok, out, err) = session(tag, &f, args, "8");
    assert!(!ok, "{out}");
    for s in stdout {
        assert!(out.contains(s), "{s:?} not in {out}");
    }
    for s in stderr {
        assert!(err.contains(s), "{s:?} not in {err}");
    }
    assert!(!f.exists(), "{} written by a refused session", f.display());
}

#[test]
fn a_missing_face_is_refused_and_nothing_is_written() {
    let said = ["faces still missing: +Z", "nothing written"];
    refused("calskip", &["--skip-face", "+Z"], &[], &said);
}

#[test]
fn a_quarter_turn_is_refused_with_the_degrees_covered() {
    refused(
        "calturn",
        &["--turn-deg", "90"],
        &[],
        &["covered only", "of 360°"],
    );
}

#[test]
fn a_moving_static_face_is_refused_with_the_reason() {
    let said = ["not still: hold the unit steady"];
    refused(
        "calshake",
        &["--shake-face", "+Y"],
        &said,
        &["faces still missing: +Y"],
    );
}

/// AFCF total RMSE (°) on the simulator (swing, 60 s, 100 Hz) through the injected sensor,
/// with the samples raw or corrected by `cal`.
fn afcf_rmse(cal: Option<&CalibrationFile>) -> f64 {
    let e = SensorErrors::injected();
    let sim = Simulator::new(SimConfig::default());
    let mut f = Afcf::new(afcf::Params::default()).unwrap();
    let (mut sum, mut n) = (0.0, 0u32);
    for (k, s) in sim.take(6000).enumerate() {
        let (mut w, mut a, mut m) = (
            s.gyro_rad_s + e.gyro_bias,
            e.accel_s * s.accel_m_s2 + e.accel_b,
            e.mag_soft * s.mag_ut + e.mag_hard,
        );
        if let Some(c) = cal {
            let [cw, ca, cm] = c.apply(w.into(), a.into(), m.into());
            (w, a, m) = (cw.into(), ca.into(), cm.into());
        }
        let q = f.update(&w, &a, &m, 0.01).q;
        if k >= 500 {
            let d = q.angle_to(&s.q_true).to_degrees();
            sum += d * d;
            n += 1;
        }
    }
    (sum / f64::from(n)).sqrt()
}

#[test]
fn calibration_makes_the_afcf_visibly_better_on_a_sensor_with_errors() {
    let (_dir, file, _) = a_whole_session("calafcf");
    let c = CalibrationFile::load(&file).unwrap();
    let (raw, calibrated) = (afcf_rmse(None), afcf_rmse(Some(&c)));
    eprintln!(
        "AFCF total RMSE on the simulator: uncalibrated {raw:.2}°, calibrated {calibrated:.2}°"
    );
    assert!(
        calibrated < 0.5 * raw,
        "uncalibrated {raw}°, calibrated {calibrated}°"
    );
}
