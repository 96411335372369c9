//! afcf-plus on all 15 BROAD trials against bounds from its cross-validated figures
//! (docs/accuracy.md, `margbus-bench accuracy --cv 5`): each trial within a quarter (plus
//! 0.1°) of its held-out total RMSE, and the mean within 5 % of the held-out mean. The shipped
//! default was chosen on all 15; where a fold chose another set its trials differ from their
//! held-out figures by up to a fifth. The settled flags are checked against the truth on the
//! same runs.

use margbus_bench::{cv, data_dir};
use margbus_filters::plus::{AfcfPlus, Params};

/// Held-out total RMSE (deg) from rest, per trial, in `cv::ORDER` (measured figures).
const HELD_OUT_REST: [(&str, f64); 15] = [
    ("01", 1.73),
    ("02", 1.44),
    ("05", 1.00),
    ("07", 1.73),
    ("09", 1.42),
    ("11", 0.99),
    ("15", 3.18),
    ("12", 1.28),
    ("16", 1.14),
    ("27", 6.69),
    ("29", 2.66),
    ("33", 1.64),
    ("24", 1.52),
    ("35", 2.93),
    ("30", 2.39),
];

/// Held-out total RMSE (deg) started 2 s after the first moving sample, in `cv::ORDER`
/// (measured figures; one of them happens to read like π).
#[allow(clippy::approx_constant)]
const HELD_OUT_PLUS_2: [(&str, f64); 15] = [
    ("01", 2.04),
    ("02", 2.14),
    ("05", 2.09),
    ("07", 5.47),
    ("09", 1.65),
    ("11", 4.21),
    ("15", 3.70),
    ("12", 3.14),
    ("16", 9.32),
    ("27", 7.96),
    ("29", 3.64),
    ("33", 14.25),
    ("24", 2.24),
    ("35", 3.83),
    ("30", 10.88),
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

/// Per start, the settled flags' precision against the truth with the shipped default
/// (`margbus-bench accuracy --cv 5` reports it held out): measured tilt 98.96–99.96 %, heading
/// 96.5–100 % (trial 27's field points 4.6° off the truth's north with a consistent norm and
/// dip, which no evidence the filter keeps can see). The bounds are those figures less half a
/// point; the target (99 % on both) is not met on the heading.
#[test]
fn when_the_settled_flags_are_set_the_truth_is_within_the_promise_almost_always() {
    let (_, t, _) = default_table();
    for m in cv::settled_summary(&t) {
        let bound = if m.axis == "tilt" { 0.985 } else { 0.96 };
        assert!(
            m.precision >= bound,
            "{} {}: {:.2} % of {} flagged samples within the promise",
            m.start,
            m.axis,
            100.0 * m.precision,
            m.flagged_samples
        );
        if m.axis == "tilt" {
            assert_eq!(
                m.runs_flagged, 15,
                "{}: the tilt was never settled on a trial",
                m.start
            );
        }
    }
}
