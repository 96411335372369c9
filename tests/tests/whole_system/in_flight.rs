//! A power-up in flight on real data, live: a BROAD recording replayed through the
//! pipeline, the estimator SIGKILLed mid-motion and started again; after the restart its
//! attitude converges as the offline `margbus-eval --start-at` run from the same sample says
//! it should.

use margbus_filters::quat::Q_NED_TO_ENU;
use margbus_filters::Quat;
use margbus_msg::attitude_flags::{ATTITUDE_VALID, INPUT_STALE};
use margbus_tests::*;
use std::collections::HashMap;
use std::process::Command;
use std::time::Duration;

const TRIAL: &str = "07_undisturbed_fast_rotation_B";
/// The replay starts here (the rotations start at 26.5 s) ...
const REPLAY_FROM_S: f64 = 24.0;
/// ... at this speed, for this long (wall-clock seconds).
const SPEED: f64 = 2.0;
const WALL_S: f64 = 12.0;

/// A sample time as a key: whole microseconds (BROAD's period is 3.5 ms).
fn key(t: f64) -> i64 {
    (t * 1e6).round() as i64
}

/// `(t_s, total error deg)` of every attitude (sensor → ENU) against the truth.
fn errors(rows: &[(f64, Quat)], truth: &HashMap<i64, Quat>) -> Vec<(f64, f64)> {
    rows.iter()
        .filter_map(|(t, q)| {
            truth
                .get(&key(*t))
                .map(|r| (*t, q.angle_to(r).to_degrees()))
        })
        .collect()
}

/// RMS of the errors with `from <= t < to`, and how many there were.
fn rms(e: &[(f64, f64)], from: f64, to: f64) -> (f64, usize) {
    let v: Vec<f64> = e
        .iter()
        .filter(|(t, _)| *t >= from && *t < to)
        .map(|x| x.1)
        .collect();
    let s = v.iter().map(|x| x * x).sum::<f64>();
    ((s / v.len().max(1) as f64).sqrt(), v.len())
}

#[test]
fn an_estimator_killed_in_motion_converges_as_the_offline_start_at_run_says() {
    let (dom, out, o, _clean) = case("inflight");
    let file = data_dir().join(format!("broad/{TRIAL}.csv"));
    let [log, est] = start_lines(
        &dom,
        [
            &format!("margbus-logger --csv --out {o}"),
            "margbus-estimator --report-every-s 0",
        ],
    );
    let (from, speed, wall) = (
        REPLAY_FROM_S.to_string(),
        SPEED.to_string(),
        WALL_S.to_string(),
    );
    let timing = format!("--wait-subscribers 2 --seconds {wall}");
    let replay = format!("--speed {speed} --start-at {from}");
    let mut args: Vec<&str> = timing.split(' ').collect();
    args.extend(["replay", file.to_str().unwrap()]);
    args.extend(replay.split(' '));
    let ingest = start_on(&dom, "margbus-ingest", &args);
    // 4 s of wall time: 8 s of the recording, 5.5 s into the rotations
    std::thread::sleep(Duration::from_millis(4000));
    est.kill9();
    std::thread::sleep(Duration::from_millis(300));
    let est2 = start_line(
        &dom,
        &format!("margbus-estimator --report-every-s 0 --out {o}"),
    );
    let ingest_out = run_to_its_end(&dom, ingest, 30, 100, [est2, log]);

    // the logged truth, and the second estimator's attitudes (after seq starts again at 0)
    let truth: HashMap<i64, Quat> = read_csv_strict(&out.join("marg.csv"))
        .1
        .iter()
        .filter(|r| r[10].is_finite())
        .map(|r| (key(r[0]), Quat::new(r[10], r[11], r[12], r[13])))
        .collect();
    let rows = read_csv_strict(&out.join(format!("attitude_{DEFAULT_FILTER}.csv"))).1;
    let restart = rows
        .iter()
        .skip(1)
        .position(|r| r[0] == 0.0)
        .map(|k| k + 1)
        .unwrap_or_else(|| panic!("no restarted estimator in the log\n{ingest_out}"));
    let live: Vec<(f64, Quat)> = rows[restart..]
        .iter()
        .filter(|r| (r[7] as u32) & INPUT_STALE == 0)
        .map(|r| (r[2], Q_NED_TO_ENU.mul(&Quat::new(r[3], r[4], r[5], r[6]))))
        .collect();
    assert!(
        (rows[restart][7] as u32) & ATTITUDE_VALID != 0,
        "the restarted estimator's first attitude is not valid"
    );
    let t_r = live[0].0;
    let t_end = live.last().unwrap().0;
    // the log's time starts at the first replayed row: the recording's time is this later
    let rec = margbus_publisher::read_recording(&file).unwrap();
    let first = rec.rows[rec.rows.partition_point(|r| r.t_s < REPLAY_FROM_S)].t_s;
    assert!(
        first + t_r > 27.0 && t_end - t_r > 10.0,
        "restart at {:.2} s of the recording, log ends {:.2} s later: not in motion or too short",
        first + t_r,
        t_end - t_r
    );

    // the offline run started on the restart's first sample
    let est_csv = out.join("offline.csv");
    run_ok(
        Command::new(bin("margbus-eval"))
            .args(["--filter", DEFAULT_FILTER, "--input"])
            .arg(&file)
            .args([
                "--start-at",
                &(first + t_r - 1e-6).to_string(),
                "--json",
                "--output",
            ])
            .arg(&est_csv),
    );
    // its estimates are sensor → ENU with the time re-zeroed at t_r
    let offline: Vec<(f64, Quat)> = read_csv_strict(&est_csv)
        .1
        .iter()
        .map(|r| (r[0] + t_r, Quat::new(r[1], r[2], r[3], r[4])))
        .filter(|(t, _)| *t <= t_end + 1e-6)
        .collect();
    let offline = errors(&offline, &truth);
    let live_e = errors(&live, &truth);

    // converged as the offline run says: over the last part of the log, the same RMS within
    // 1.5° (the live start is a warm start from the last second's mean, the offline one a
    // single sample; the samples lost while no estimator ran are the only other difference)
    let (a, b) = (t_r + 5.0, t_end + 1e-9);
    let (live_rms, n_live) = rms(&live_e, a, b);
    let (off_rms, n_off) = rms(&offline, a, b);
    assert!(n_live > 1000 && n_off > 1000, "{n_live} / {n_off} samples");
    assert!(
        live_rms <= off_rms + 1.5,
        "live {live_rms:.2}° against offline {off_rms:.2}° over [{a:.1}, {b:.1}] s"
    );
    assert!(
        live_rms < 5.0,
        "live {live_rms:.2}° over [{a:.1}, {b:.1}] s: not converged"
    );
    let (first_live, _) = rms(&live_e, t_r, t_r + 1.0);
    eprintln!(
        "restart at {:.2} s of the recording: live RMS {first_live:.2}° in its first second, {live_rms:.2}° \
         after 5 s; offline {off_rms:.2}° ({n_live} / {n_off} samples)",
        first + t_r
    );
}
