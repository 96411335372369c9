//! afcf-plus on all 15 BROAD trials against bounds from its cross-validated figures
//! (docs/accuracy.md, `margbus-bench accuracy --cv 5`): each trial within a quarter (plus
//! 0.1°) of its held-out total RMSE, and the mean within 5 % of the held-out mean. The shipped
//! default was chosen on all 15; where a fold chose another set its trials differ from their
//! held-out figures by up to a fifth (trial 01: τ_mag 16 s held out, 10 s shipped).

use margbus_bench::{cv, data_dir};
use margbus_filters::plus::{AfcfPlus, Params};

/// Held-out total RMSE (deg) from rest, per trial, in `cv::ORDER` (measured figures; one of
/// them happens to read like π).
#[allow(clippy::approx_constant)]
const HELD_OUT_REST: [(&str, f64); 15] = [
    ("01", 1.65),
    ("02", 1.45),
    ("05", 1.01),
    ("07", 1.86),
    ("09", 1.42),
    ("11", 1.28),
    ("15", 3.14),
    ("12", 1.35),
    ("16", 1.33),
    ("27", 6.56),
    ("29", 2.37),
    ("33", 1.74),
    ("24", 1.47),
    ("35", 3.04),
    ("30", 2.49),
];

/// Held-out total RMSE (deg) started 2 s after the first moving sample, in `cv::ORDER`.
const HELD_OUT_PLUS_2: [(&str, f64); 15] = [
    ("01", 2.37),
    ("02", 2.39),
    ("05", 2.08),
    ("07", 6.41),
    ("09", 1.66),
    ("11", 5.40),
    ("15", 3.88),
    ("12", 2.91),
    ("16", 9.78),
    ("27", 6.65),
    ("29", 3.88),
    ("33", 14.26),
    ("24", 2.89),
    ("35", 7.50),
    ("30", 10.93),
];

fn default_table() -> (Vec<String>, cv::Table, cv::Table) {
    let trials = cv::load_trials(&data_dir().join("broad")).expect("the 15 BROAD trials");
    let names = trials.iter().map(cv::stem).collect();
    let t = cv::table(
        &|| Box::new(AfcfPlus::new(Params::default()).unwrap()),
        &trials,
    );
    (names, t, cv::vqf_table(&trials))
}

fn within_held_out(start: usize, bounds: &[(&str, f64); 15]) {
    let (names, t, _) = default_table();
    let mut sum = 0.0;
    for (i, (n, b)) in bounds.iter().enumerate() {
        assert!(names[i].starts_with(n), "{} is not trial {n}", names[i]);
        let e = t[i][start].total;
        assert!(
            e <= 1.25 * b + 0.1,
            "{}: {e:.2}° against {b:.2}° held out",
            names[i]
        );
        sum += e;
    }
    let held: f64 = bounds.iter().map(|b| b.1).sum();
    assert!(
        sum <= 1.05 * held,
        "mean {:.2}° against {:.2}° held out",
        sum / 15.0,
        held / 15.0
    );
}

#[test]
fn from_rest_every_trial_stays_within_its_cross_validated_figure() {
    within_held_out(0, &HELD_OUT_REST);
}

#[test]
fn started_2_s_into_the_motion_every_trial_stays_within_its_cross_validated_figure() {
    within_held_out(1, &HELD_OUT_PLUS_2);
}

#[test]
fn started_in_motion_the_heading_converges_no_later_than_vqfs() {
    let (names, t, vqf) = default_table();
    for m in cv::summarise(&t, &vqf, &names) {
        if m.start.starts_with('+') {
            assert!(
                m.median_heading_conv_s <= m.vqf_median_heading_conv_s + 0.1,
                "{}: {:.1} s against VQF's {:.1} s",
                m.start,
                m.median_heading_conv_s,
                m.vqf_median_heading_conv_s
            );
        }
    }
}
