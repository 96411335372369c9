//! afcf-plus on all 15 BROAD trials, cross-validated as `margbus-bench accuracy --cv 5` does
//! (docs/accuracy.md), against bounds from the held-out figures recorded there: each trial
//! within a quarter (plus 0.1°) of its recorded figure, and the mean within 5 %. The settled
//! flags are checked against the truth with the shipped default.

// Not built for aarch64: CI runs the suite under qemu-user, where this computation on the
// recordings takes minutes, and it is the same code as on x86-64, where it runs. aarch64's
// arithmetic is what could differ, and the filter crate's golden vectors check it there.
#![cfg(not(target_arch = "aarch64"))]

use margbus_bench::{cv, data_dir};
use margbus_filters::plus::{AfcfPlus, Params};

/// Held-out total RMSE (deg) from rest, per trial, in `cv::ORDER` (measured figures).
const HELD_OUT_REST: [(&str, f64); 15] = [
    ("01", 1.86),
    ("02", 1.44),
    ("05", 0.99),
    ("07", 1.84),
    ("09", 1.40),
    ("11", 0.87),
    ("15", 2.58),
    ("12", 1.28),
    ("16", 0.71),
    ("27", 6.73),
    ("29", 1.59),
    ("33", 1.56),
    ("24", 1.52),
    ("35", 1.32),
    ("30", 2.51),
];

/// Held-out total RMSE (deg) started 2 s after the first moving sample, in `cv::ORDER`
/// (measured figures).
const HELD_OUT_PLUS_2: [(&str, f64); 15] = [
    ("01", 2.32),
    ("02", 2.08),
    ("05", 1.94),
    ("07", 4.68),
    ("09", 1.61),
    ("11", 2.90),
    ("15", 3.22),
    ("12", 3.25),
    ("16", 8.93),
    ("27", 8.23),
    ("29", 4.14),
    ("33", 14.35),
    ("24", 2.01),
    ("35", 3.59),
    ("30", 11.03),
];

/// Every run the tests need, computed once (the suite also runs under qemu, where each table
/// takes seconds): the trials' names, VQF's table, the shipped default's table (one of the
/// grid's) and the held-out table (each fold's trials with the set chosen on the others).
struct Runs {
    names: Vec<String>,
    vqf: cv::Table,
    default: cv::Table,
    held_out: cv::Table,
}

fn runs() -> &'static Runs {
    static RUNS: std::sync::OnceLock<Runs> = std::sync::OnceLock::new();
    RUNS.get_or_init(|| {
        let trials = cv::load_trials(&data_dir().join("broad")).expect("the 15 BROAD trials");
        let names = trials.iter().map(cv::stem).collect();
        let vqf = cv::vqf_table(&trials);
        let g = cv::grid(Params::default());
        let mut tables = cv::tables(&g, &trials);
        let held_out = cv::cross_validate(&tables, &vqf, 5).table;
        let default = match g.iter().position(|p| *p == Params::default()) {
            Some(i) => tables.swap_remove(i),
            None => cv::table(
                &|| Box::new(AfcfPlus::new(Params::default()).unwrap()),
                &trials,
            ),
        };
        Runs {
            names,
            vqf,
            default,
            held_out,
        }
    })
}

fn within_held_out(start: usize, bounds: &[(&str, f64); 15]) {
    let r = runs();
    let (names, t) = (&r.names, &r.held_out);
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
    let r = runs();
    for m in cv::summarise(&r.default, &r.vqf, &r.names) {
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

/// Started in motion there is no rest to learn the gyro's bias from, and until it is learnt
/// the tilt carries it times its time constant (BROAD's 0.2–0.5°/s: 1–2.5°, right at the 2°
/// limit). Learnt from 80 % up the start's ramp, fast at first, the median inclination
/// convergence held out is 5.7 / 4.2 / 4.5 s at +2 / +5 / +10 s (VQF 2.9 / 8.0 / 2.9 s).
/// The bounds are those figures with a second to spare.
#[test]
fn started_in_motion_the_inclination_converges_as_fast_as_held_out() {
    let r = runs();
    let bounds = [("+2 s", 6.7), ("+5 s", 5.2), ("+10 s", 5.5)];
    let summary = cv::summarise(&r.default, &r.vqf, &r.names);
    for (start, bound) in bounds {
        let m = summary.iter().find(|m| m.start == start).expect("a start");
        assert!(
            m.median_incl_conv_s <= bound,
            "{start}: {:.1} s (VQF {:.1} s)",
            m.median_incl_conv_s,
            m.vqf_median_incl_conv_s
        );
    }
}

/// Per start, the settled flags' precision against the truth with the shipped default
/// (`margbus-bench accuracy --cv 5` reports it held out): measured tilt 99.04–99.49 % and
/// heading 96.08–97.21 % (98.65 % reset every 4 s). The heading's misses are trial 27's: its
/// field points 5–10° off the truth's north all through, with a norm and dip as steady as an
/// undisturbed one's (VQF is as far off), which no evidence the filter keeps can see. The
/// bounds are the 99 % target for the tilt and for the heading on the other 14 trials, and
/// under the lowest measured figure (96.08 %) for the heading on all 15, which misses it.
#[test]
fn when_the_settled_flags_are_set_the_truth_is_within_the_promise_almost_always() {
    let r = runs();
    let but_27: cv::Table = (r.names.iter().zip(&r.default))
        .filter(|(name, _)| !name.starts_with("27_"))
        .map(|(_, row)| row.clone())
        .collect();
    for m in cv::settled_summary(&but_27) {
        assert!(
            m.axis != "heading" || m.precision >= 0.99,
            "{}: the heading within the promise on {:.2} % of {} flagged samples of the trials but 27",
            m.start,
            100.0 * m.precision,
            m.flagged_samples
        );
    }
    for m in cv::settled_summary(&r.default) {
        let bound = if m.axis == "heading" { 0.955 } else { 0.99 };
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
