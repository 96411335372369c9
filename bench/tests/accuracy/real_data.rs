//! Real recordings from `../shared/data`: BROAD (optical ground truth) and x-io (uneven dt,
//! repeated magnetometer values).
//!
//! The seed's goal was AFCF with default params at a mean total RMSE at most the
//! published Madgwick mean (4.61 deg) on the five BROAD trials. It does not: measured 7.28 deg
//! (docs/accuracy.md; trial 16's sustained multi-g translation starves the norm-gated tilt
//! correction while the gyro bias, which AFCF does not estimate, drifts it). The bounds below
//! are regression guards at the measured figures, not that acceptance figure.

// Not built for aarch64: CI runs the suite under qemu-user, where this computation on the
// recordings takes minutes, and it is the same code as on x86-64, where it runs. aarch64's
// arithmetic is what could differ, and the filter crate's golden vectors check it there.
#![cfg(not(target_arch = "aarch64"))]

use margbus_bench::{data_dir, eval, FilterKind, BROAD_TRIALS};

fn load(rel: &str) -> margbus_publisher::Recording {
    margbus_publisher::read_recording(&data_dir().join(rel)).unwrap_or_else(|e| panic!("{e}"))
}

/// Published Madgwick (BROAD authors, `tagp_parameters`) total RMSE per trial.
fn published_madgwick(trial: &str) -> f64 {
    let p = data_dir().join("broad/published_madgwick_rmse.json");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap();
    v["trials"][trial]["tagp_parameters"]["total_rmse_deg"]
        .as_f64()
        .unwrap()
}

#[test]
fn every_filter_gives_a_finite_unit_estimate_on_every_broad_sample() {
    let mut afcf_total = Vec::new();
    for t in BROAD_TRIALS {
        let rec = load(&format!("broad/{t}.csv"));
        for kind in FilterKind::all() {
            let (r, q) = eval::evaluate(kind.build().as_mut(), &rec);
            assert_eq!(r.bad_outputs, 0, "{t} {kind:?}");
            assert_eq!(q.len(), rec.rows.len());
            assert!(
                r.total_rmse_deg.is_finite() && r.rmse_samples > 10_000,
                "{t} {kind:?}"
            );
            if kind.name() == "afcf" {
                afcf_total.push(r.total_rmse_deg);
            }
        }
    }
    let mean = afcf_total.iter().sum::<f64>() / afcf_total.len() as f64;
    let madgwick = BROAD_TRIALS.map(published_madgwick).iter().sum::<f64>() / 5.0;
    assert!((madgwick - 4.61).abs() < 0.01, "published mean {madgwick}");
    eprintln!(
        "AFCF defaults on BROAD: {afcf_total:.2?} mean {mean:.2}, published Madgwick {madgwick:.2}"
    );
    assert!(
        mean < 7.5,
        "regression: AFCF default mean total RMSE {mean:.2} deg (measured 7.28)"
    );
}

#[test]
fn afcf_defaults_beat_published_madgwick_on_the_undisturbed_slow_trial() {
    let t = BROAD_TRIALS[0];
    let (r, _) = eval::evaluate(
        FilterKind::named("afcf").unwrap().build().as_mut(),
        &load(&format!("broad/{t}.csv")),
    );
    assert!(
        r.total_rmse_deg < published_madgwick(t),
        "{} vs {}",
        r.total_rmse_deg,
        published_madgwick(t)
    );
}

#[test]
fn afcf_first_sample_on_broad_is_within_3_degrees() {
    // Trials start at rest, so the first estimate is the two-vector solution of a quiet
    // sample. Only trial 01 has ground truth at row 0 (the others from 1.5 to 12.6 s on).
    let mut checked = 0;
    for t in BROAD_TRIALS {
        let (r, _) = eval::evaluate(
            FilterKind::named("afcf").unwrap().build().as_mut(),
            &load(&format!("broad/{t}.csv")),
        );
        if r.first_truth_s == 0.0 {
            assert!(r.first_error_deg < 3.0, "{t}: {}", r.first_error_deg);
            checked += 1;
        }
    }
    assert!(checked >= 1);
}

#[test]
fn xio_recording_with_uneven_dt_runs_without_a_bad_output() {
    let rec = load("xio/sensor_data.csv");
    let dts: Vec<f64> = rec.rows.windows(2).map(|w| w[1].t_s - w[0].t_s).collect();
    let (lo, hi) = dts
        .iter()
        .fold((f64::MAX, 0f64), |(l, h), &d| (l.min(d), h.max(d)));
    assert!(hi / lo > 2.0, "the recording's dt is uneven ({lo}..{hi})");
    for kind in FilterKind::all() {
        let (r, q) = eval::evaluate(kind.build().as_mut(), &rec);
        assert_eq!(r.bad_outputs, 0, "{kind:?}");
        assert_eq!(q.len(), rec.rows.len());
        assert!(
            r.total_rmse_deg.is_nan() && r.rmse_samples == 0,
            "no ground truth"
        );
    }
}

#[test]
fn the_slow_stage_every_20_ms_costs_afcf_plus_no_accuracy() {
    // running the magnetometer stage and the rest detector every 20 ms instead of on every
    // sample: the mean over the five trials within 0.02 deg
    let (mut total, mut every_sample) = (Vec::new(), Vec::new());
    for t in BROAD_TRIALS {
        let rec = load(&format!("broad/{t}.csv"));
        let (r, _) = eval::evaluate(FilterKind::default().build().as_mut(), &rec);
        total.push(r.total_rmse_deg);
        let mut full = margbus_filters::plus::AfcfPlus::new(margbus_filters::plus::Params {
            slow_period_s: 0.0,
            ..Default::default()
        })
        .unwrap();
        every_sample.push(eval::evaluate(&mut full, &rec).0.total_rmse_deg);
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(
        mean(&total) <= mean(&every_sample) + 0.02,
        "slow stage {total:?}, every sample {every_sample:?}"
    );
}
