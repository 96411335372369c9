//! Power-up in flight on real data: the harness's crops and restarts, and afcf-plus
//! started in motion on the BROAD trials against VQF on the same crops. The bounds are the
//! issue's acceptance, with VQF's figures computed here, not copied.

// Not built for aarch64: CI runs the suite under qemu-user, where this computation on the
// recordings takes minutes, and it is the same code as on x86-64, where it runs. aarch64's
// arithmetic is what could differ, and the filter crate's golden vectors check it there.
#![cfg(not(target_arch = "aarch64"))]

use margbus_bench::{accuracy, data_dir, eval, BROAD_TRIALS};
use margbus_filters::plus::{AfcfPlus, Params};
use margbus_filters::{AttitudeFilter, Estimate, Flags, Quat, Vec3};

fn load(t: &str) -> margbus_publisher::Recording {
    margbus_publisher::read_recording(&data_dir().join(format!("broad/{t}.csv")))
        .unwrap_or_else(|e| panic!("{e}"))
}

fn after_motion(s: f64) -> eval::Start {
    eval::Start {
        after_motion_s: Some(s),
        ..Default::default()
    }
}

#[test]
fn a_crop_rezeroes_the_time_and_starts_on_the_first_moving_row_plus_s() {
    let rec = load(BROAD_TRIALS[0]);
    let first_motion = rec
        .rows
        .iter()
        .find(|r| r.movement && r.q_sensor_to_enu.is_some())
        .unwrap()
        .t_s;
    let c = after_motion(2.0).apply(&rec).unwrap();
    assert_eq!(c.rows[0].t_s, 0.0);
    let k = rec.rows.len() - c.rows.len();
    assert!(rec.rows[k].t_s >= first_motion + 2.0 && rec.rows[k - 1].t_s < first_motion + 2.0);
    assert_eq!(c.rows[1].gyro_rad_s, rec.rows[k + 1].gyro_rad_s);
    let at = eval::Start {
        at_s: Some(10.0),
        ..Default::default()
    };
    assert!(
        (at.apply(&rec).unwrap().rows.len() as f64 - (rec.rows.len() as f64 - 10.0 / 0.0035)).abs()
            < 2.0
    );
}

#[test]
fn a_crop_past_the_end_or_two_crops_at_once_are_refused_with_a_reason() {
    let rec = load(BROAD_TRIALS[0]);
    let late = eval::Start {
        at_s: Some(1e4),
        ..Default::default()
    };
    let e = late.apply(&rec).unwrap_err().to_string();
    assert!(
        e.contains("fewer than two rows") && e.contains("ends at"),
        "{e}"
    );
    let both = eval::Start {
        at_s: Some(1.0),
        after_motion_s: Some(1.0),
        restart_every_s: None,
        mag_every: None,
    };
    assert!(both.validate().unwrap_err().to_string().contains("exclude"));
    for bad in [-1.0, f64::NAN] {
        assert!(eval::Start {
            restart_every_s: Some(bad),
            ..Default::default()
        }
        .validate()
        .is_err());
    }
}

/// Counts its resets; answers identity.
struct Counting(usize);

impl AttitudeFilter for Counting {
    fn update(&mut self, _: &Vec3, _: &Vec3, _: &Vec3, _: f64) -> Estimate {
        Estimate {
            q: Quat::IDENTITY,
            flags: Flags::ATTITUDE_VALID,
            mu_a: f64::NAN,
            mu_m: f64::NAN,
            e_a: f64::NAN,
            e_m: f64::NAN,
        }
    }
    fn reset(&mut self) {
        self.0 += 1;
    }
    fn attitude(&self) -> Quat {
        Quat::IDENTITY
    }
}

#[test]
fn restart_every_resets_the_filter_on_schedule_over_the_whole_recording() {
    let rec = load(BROAD_TRIALS[0]);
    let mut f = Counting(0);
    let start = eval::Start {
        restart_every_s: Some(4.0),
        ..Default::default()
    };
    let (r, q, _) = eval::evaluate_from(&mut f, &rec, &start).unwrap();
    let span = rec.rows.last().unwrap().t_s - rec.rows[0].t_s;
    assert_eq!(r.restarts, f.0);
    assert_eq!(f.0, (span / 4.0).floor() as usize);
    assert_eq!(q.len(), rec.rows.len());
}

#[test]
fn converged_means_within_the_limit_from_then_on_for_the_hold_time() {
    let s: Vec<(f64, f64)> = (0..300).map(|k| (k as f64 * 0.1, 0.0)).collect();
    let mut v = s.clone();
    // in at 1 s, out again at 5 s, in for good from 6 s
    for (t, e) in v.iter_mut() {
        *e = if *t < 1.0 || (*t >= 5.0 && *t < 6.0) {
            9.0
        } else {
            1.0
        };
    }
    let c = eval::converged_after(&v, 2.0, 10.0).unwrap();
    assert!((c - 6.0).abs() < 1e-9, "{c}");
    // in for good from 25 s: the recording ends before 10 s have passed
    for (t, e) in v.iter_mut() {
        *e = if *t < 25.0 { 9.0 } else { 1.0 };
    }
    assert_eq!(eval::converged_after(&v, 2.0, 10.0), None);
}

#[test]
fn started_10_s_into_fast_translation_the_heading_is_back_within_5_s() {
    // trial 16 from 10 s into its motion starts nearly upside down (164° off). With the dip
    // tested against the first sample's reference an earlier filter's heading stayed
    // 122-135° off for a minute; the field is not tested until the start has settled, and
    // the heading is within 5° in seconds.
    let rec = load("16_undisturbed_fast_translation_B");
    let run = |p: Params| {
        eval::evaluate_from(&mut AfcfPlus::new(p).unwrap(), &rec, &after_motion(10.0))
            .unwrap()
            .0
    };
    let r = run(Params::default());
    assert!(r.first_error_deg > 150.0, "first {:.1}", r.first_error_deg);
    let h = r.heading_converged_s.expect("the heading converges");
    assert!(h <= 5.0, "heading within 5° after {h:.2} s");
}

#[test]
fn reset_every_4_s_afcf_plus_has_the_lowest_mean_of_the_four() {
    let start = eval::Start {
        restart_every_s: Some(4.0),
        ..Default::default()
    };
    let means: Vec<(String, f64)> = ["afcf-plus", "afcf", "ekf", "vqf"]
        .iter()
        .map(|f| {
            let v: Vec<f64> = BROAD_TRIALS
                .iter()
                .map(|t| {
                    accuracy::run_from(f, &load(t), &start)
                        .unwrap()
                        .total_rmse_deg
                })
                .collect();
            (f.to_string(), v.iter().sum::<f64>() / v.len() as f64)
        })
        .collect();
    let best = means.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap();
    assert_eq!(best.0, "afcf-plus", "{means:.2?}");
}

/// Inclination RMS (deg) over a recording's final rest: the rows after its last moving one,
/// from 5 s after it.
fn final_rest_inclination(
    filter: &mut dyn AttitudeFilter,
    rec: &margbus_publisher::Recording,
) -> f64 {
    let (_, q) = eval::evaluate(filter, rec);
    let last = rec.rows.iter().rposition(|r| r.movement).unwrap();
    let t0 = rec.rows[last].t_s + 5.0;
    let mut rms = margbus_filters::metrics::Rms::default();
    for (r, q) in rec.rows.iter().zip(&q).skip(last) {
        if let (Some(t), true) = (r.q_sensor_to_enu, r.t_s >= t0) {
            rms.push(margbus_filters::metrics::broad_errors(q, &t).2.to_degrees());
        }
    }
    rms.value()
}

#[test]
fn in_the_rest_after_the_motion_the_inclination_is_as_good_as_vqfs() {
    // the other lab's pendulum showed afcf-plus's inclination 0.6-2.5° off in its final rest
    // where VQF's was 0.15°; on BROAD's final rests it was 0.11-1.04° against VQF's
    // 0.07-0.25° before the tilt got its own time constant at rest
    for t in BROAD_TRIALS {
        let rec = load(t);
        let mine = final_rest_inclination(&mut AfcfPlus::new(Params::default()).unwrap(), &rec);
        let vqf = final_rest_inclination(accuracy::build("vqf", 0.0035).unwrap().as_mut(), &rec);
        assert!(mine <= 1.5 * vqf, "{t}: {mine:.2}° against VQF's {vqf:.2}°");
        let slow = Params {
            tau_acc_rest_s: 1e9,
            ..Params::default()
        };
        let without = final_rest_inclination(&mut AfcfPlus::new(slow).unwrap(), &rec);
        eprintln!("{t}: final rest inclination {mine:.2}° (without {without:.2}°), VQF {vqf:.2}°");
    }
}

/// A magnetometer at its own rate. The field on every 10th row (28.6 Hz on BROAD) moves
/// afcf-plus's error by less than 0.1° on the undisturbed trials and 0.15° in a disturbed
/// field; the rows between carry none. Measured: at most 0.034° undisturbed, 0.085° on 24 and
/// 0.055° on 29 (a stationary magnet: the field's verdicts fall on 35 ms readings rather
/// than 20 ms ones; 0.100° with the τ_mag of 16 s shipped before).
#[test]
fn a_field_on_every_tenth_sample_keeps_afcf_plus_within_a_tenth_of_a_degree() {
    for t in BROAD_TRIALS {
        let rec = load(t);
        let tenth = eval::Start {
            mag_every: Some(10),
            ..Default::default()
        };
        let dec = tenth.apply(&rec).unwrap();
        assert_eq!(dec.rows.len(), rec.rows.len());
        assert!(dec.rows[0].mag_ut.x.is_finite() && dec.rows[10].mag_ut.x.is_finite());
        assert!(dec.rows[1..10].iter().all(|r| r.mag_ut.x.is_nan()));
        assert_eq!(
            dec.rows[5].t_s, rec.rows[5].t_s,
            "no crop: the recording's own times"
        );
        let full = eval::evaluate(&mut AfcfPlus::new(Params::default()).unwrap(), &rec).0;
        let part = eval::evaluate(&mut AfcfPlus::new(Params::default()).unwrap(), &dec).0;
        let d = part.total_rmse_deg - full.total_rmse_deg;
        let limit = if t.contains("_disturbed_") { 0.15 } else { 0.1 };
        eprintln!("{t}: the field on every 10th row moves the error by {d:+.3}°");
        assert!(
            d.abs() < limit,
            "{t}: {:.3}° with the field on every 10th row, {:.3}° with every row",
            part.total_rmse_deg,
            full.total_rmse_deg
        );
        assert_eq!(part.bad_outputs, 0);
    }
}
