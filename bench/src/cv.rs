//! Cross-validation by trial: the only way a parameter or a figure of afcf-plus is accepted.
//!
//! The BROAD trials are split into K folds by a fixed, written-down order ([`ORDER`]: the
//! motion classes interleaved, trial `i` of it in fold `i % K`), so every fold mixes
//! rotation, translation, accelerometer and magnetic disturbances. For each fold a candidate
//! is chosen from a grid on the other folds only, by [`score`]; the figures reported are
//! those of the held-out fold. Every figure is taken at every start of [`STARTS`]: from
//! rest, 2, 5 and 10 s into the motion, and reset every 4 s. VQF (`vqf-rs`, defaults) runs
//! on the same crops and is the yardstick.

use crate::Error;
use crate::{accuracy, eval};
use margbus_filters::plus::{AfcfPlus, Params};
use margbus_filters::AttitudeFilter;
use margbus_publisher::Recording;
use std::sync::Mutex;

/// The fold order, by trial number: rotation, then translation and accelerometer
/// disturbances, then magnetic disturbances, interleaved so that `i % 5` puts one of each
/// group in every fold (five folds of three trials).
pub const ORDER: [&str; 15] = [
    "01", "02", "05", "07", "09", "11", "15", "12", "16", "27", "29", "33", "24", "35", "30",
];

/// Where a filter starts on a trial.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StartKind {
    /// The whole recording, from its initial rest.
    Rest,
    /// Cropped to start this many seconds after the first moving sample with truth.
    AfterMotion(f64),
    /// The whole recording, the filter reset every this many seconds.
    RestartEvery(f64),
}

impl StartKind {
    /// The crop or restarts of this start.
    pub fn start(&self) -> eval::Start {
        match *self {
            StartKind::Rest => eval::Start::default(),
            StartKind::AfterMotion(s) => eval::Start {
                after_motion_s: Some(s),
                ..Default::default()
            },
            StartKind::RestartEvery(s) => eval::Start {
                restart_every_s: Some(s),
                ..Default::default()
            },
        }
    }

    /// A short label: `rest`, `+2 s`, `reset 4 s`.
    pub fn label(&self) -> String {
        match *self {
            StartKind::Rest => "rest".into(),
            StartKind::AfterMotion(s) => format!("+{s} s"),
            StartKind::RestartEvery(s) => format!("reset {s} s"),
        }
    }
}

/// Every start a figure is taken at.
pub const STARTS: [StartKind; 5] = [
    StartKind::Rest,
    StartKind::AfterMotion(2.0),
    StartKind::AfterMotion(5.0),
    StartKind::AfterMotion(10.0),
    StartKind::RestartEvery(4.0),
];

/// One run: total RMSE (deg) and the convergence times (s, `None` if never).
#[derive(Clone, Copy, Debug)]
pub struct Run {
    pub total: f64,
    pub heading_conv: Option<f64>,
    pub incl_conv: Option<f64>,
    /// The recording's length after the crop, s (a run that never converges counts as this).
    pub length_s: f64,
    /// The settled flags: `[tilt, heading]`, each (samples flagged, of those within the
    /// convergence limit, first time flagged).
    pub settled: [(u64, u64, Option<f64>); 2],
}

/// Runs per trial and start: `table[trial][start]`, in the order of the trials and [`STARTS`].
pub type Table = Vec<Vec<Run>>;

/// The 15 trials in `dir`, in [`ORDER`]'s order.
pub fn load_trials(dir: &std::path::Path) -> Result<Vec<Recording>, Error> {
    let paths = accuracy::recordings(dir, &[])?;
    ORDER
        .iter()
        .map(|n| {
            let p = paths
                .iter()
                .find(|p| {
                    p.file_name()
                        .is_some_and(|f| f.to_string_lossy().starts_with(&format!("{n}_")))
                })
                .ok_or_else(|| Error::content(dir, format!("trial {n}_ is not there")))?;
            margbus_publisher::read_recording(p).map_err(Error::source)
        })
        .collect()
}

/// The trial's number and name, from its path (`33_disturbed_attached_magnet_2cm`).
pub fn stem(rec: &Recording) -> String {
    rec.path
        .file_stem()
        .unwrap_or_default()
        .to_string_lossy()
        .into_owned()
}

/// The trials (indices into [`ORDER`]) of fold `f` of `k`.
pub fn fold(f: usize, k: usize) -> Vec<usize> {
    (0..ORDER.len()).filter(|i| i % k == f).collect()
}

/// One filter on one trial at every start.
pub fn runs(make: &dyn Fn() -> Box<dyn AttitudeFilter>, rec: &Recording) -> Vec<Run> {
    STARTS
        .iter()
        .map(|s| {
            let mut f = make();
            let (r, _, cropped) =
                eval::evaluate_from(f.as_mut(), rec, &s.start()).expect("a crop of a BROAD trial");
            let length_s = cropped.rows.last().map_or(0.0, |r| r.t_s);
            Run {
                total: r.total_rmse_deg,
                heading_conv: r.heading_converged_s,
                incl_conv: r.inclination_converged_s,
                length_s,
                settled: [
                    (
                        r.tilt_settled_samples,
                        r.tilt_settled_within,
                        r.tilt_settled_s,
                    ),
                    (
                        r.heading_settled_samples,
                        r.heading_settled_within,
                        r.heading_settled_s,
                    ),
                ],
            }
        })
        .collect()
}

/// `f` of every item of `items`, on all cores, in order.
pub fn par_map<P: Sync, R: Send>(items: &[P], f: impl Fn(&P) -> R + Sync) -> Vec<R> {
    let results = Mutex::new(Vec::new());
    let next = std::sync::atomic::AtomicUsize::new(0);
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if i >= items.len() {
                    break;
                }
                let r = f(&items[i]);
                results.lock().expect("results").push((i, r));
            });
        }
    });
    let mut v = results.into_inner().expect("results");
    v.sort_by_key(|(i, _)| *i);
    v.into_iter().map(|(_, r)| r).collect()
}

/// A table for `make` over every trial (trials in parallel).
pub fn table(make: &(dyn Fn() -> Box<dyn AttitudeFilter> + Sync), trials: &[Recording]) -> Table {
    par_map(trials, |r| runs(make, r))
}

/// VQF (defaults) on every trial at every start.
pub fn vqf_table(trials: &[Recording]) -> Table {
    par_map(trials, |r| {
        let dt = accuracy::period(r);
        runs(&|| accuracy::build("vqf", dt).expect("vqf"), r)
    })
}

/// The score a candidate is chosen by (lower is better), over `trials`: for each start the
/// mean ratio of its RMSE to VQF's plus half the worst ratio, summed over the starts. The
/// worst ratio is in it because one trial far off is a failure a mean can hide.
pub fn score(t: &Table, vqf: &Table, trials: &[usize]) -> f64 {
    (0..STARTS.len())
        .map(|s| {
            let r: Vec<f64> = trials
                .iter()
                .map(|&i| t[i][s].total / vqf[i][s].total)
                .collect();
            mean(&r) + 0.5 * r.iter().copied().fold(0.0, f64::max)
        })
        .sum()
}

/// The arithmetic mean (NaN of none).
pub fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// The median of convergence times, a run that never converges counted as its whole length.
fn median_conv(v: &[(Option<f64>, f64)]) -> f64 {
    accuracy::median(v.iter().map(|(c, len)| c.unwrap_or(*len)).collect())
}

/// What cross-validation chose and measured.
pub struct HeldOut {
    /// Per fold: the index of the chosen candidate.
    pub chosen: Vec<usize>,
    /// The held-out runs, per trial (each trial's from the candidate its fold chose).
    pub table: Table,
}

/// K-fold cross-validation over candidate tables (`tables[c]` is candidate `c` on every
/// trial): per fold, the candidate with the lowest [`score`] on the other folds.
pub fn cross_validate(tables: &[Table], vqf: &Table, k: usize) -> HeldOut {
    let n = vqf.len();
    let mut chosen = Vec::new();
    let mut held: Vec<Option<Vec<Run>>> = vec![None; n];
    for f in 0..k {
        let test = fold(f, k);
        let train: Vec<usize> = (0..n).filter(|i| !test.contains(i)).collect();
        let best = (0..tables.len())
            .min_by(|&a, &b| {
                score(&tables[a], vqf, &train).total_cmp(&score(&tables[b], vqf, &train))
            })
            .expect("at least one candidate");
        chosen.push(best);
        for &i in &test {
            held[i] = Some(tables[best][i].clone());
        }
    }
    HeldOut {
        chosen,
        table: held
            .into_iter()
            .map(|r| r.expect("every trial is in a fold"))
            .collect(),
    }
}

/// The per-start summary of a table against VQF's.
#[derive(Clone, Debug, serde::Serialize)]
pub struct StartSummary {
    pub start: String,
    pub mean_deg: f64,
    pub vqf_mean_deg: f64,
    pub mean_ratio_of_means: f64,
    pub worst_ratio: f64,
    pub worst_trial: String,
    pub wins: usize,
    pub median_heading_conv_s: f64,
    pub vqf_median_heading_conv_s: f64,
    pub median_incl_conv_s: f64,
    pub vqf_median_incl_conv_s: f64,
}

/// Per start: means, the worst ratio, wins and the median convergence times.
pub fn summarise(t: &Table, vqf: &Table, names: &[String]) -> Vec<StartSummary> {
    (0..STARTS.len())
        .map(|s| {
            let col = |x: &Table| x.iter().map(|r| r[s]).collect::<Vec<Run>>();
            let (a, v) = (col(t), col(vqf));
            let ratios: Vec<f64> = a.iter().zip(&v).map(|(a, v)| a.total / v.total).collect();
            let (wi, worst) = ratios
                .iter()
                .copied()
                .enumerate()
                .fold((0, 0.0), |m, (i, r)| if r > m.1 { (i, r) } else { m });
            let conv = |x: &[Run], h: bool| {
                median_conv(
                    &x.iter()
                        .map(|r| (if h { r.heading_conv } else { r.incl_conv }, r.length_s))
                        .collect::<Vec<_>>(),
                )
            };
            let m = |x: &[Run]| mean(&x.iter().map(|r| r.total).collect::<Vec<_>>());
            StartSummary {
                start: STARTS[s].label(),
                mean_deg: m(&a),
                vqf_mean_deg: m(&v),
                mean_ratio_of_means: m(&a) / m(&v),
                worst_ratio: worst,
                worst_trial: names[wi].chars().take(2).collect(),
                wins: ratios.iter().filter(|&&r| r < 1.0).count(),
                median_heading_conv_s: conv(&a, true),
                vqf_median_heading_conv_s: conv(&v, true),
                median_incl_conv_s: conv(&a, false),
                vqf_median_incl_conv_s: conv(&v, false),
            }
        })
        .collect()
}

/// The settled flags of a table at one start, for one axis (0 tilt, 1 heading).
#[derive(Clone, Debug, serde::Serialize)]
pub struct SettledSummary {
    pub start: String,
    pub axis: &'static str,
    /// Flagged samples within the limit, of all flagged samples (pooled over the trials).
    pub precision: f64,
    pub flagged_samples: u64,
    /// Median over the runs where both happened: first flagged minus the truth's
    /// convergence time, s (negative: flagged before the truth converged).
    pub median_delay_s: f64,
    /// Runs flagged at some time, of the trials; runs whose truth converged but never flagged.
    pub runs_flagged: usize,
    pub runs_missed: usize,
}

/// Per start and axis: the settled flags' precision against the truth and their delay.
pub fn settled_summary(t: &Table) -> Vec<SettledSummary> {
    let mut out = Vec::new();
    for (s, st) in STARTS.iter().enumerate() {
        for (axis, name) in ["tilt", "heading"].into_iter().enumerate() {
            let (mut n, mut ok, mut delays, mut flagged, mut missed) = (0, 0, Vec::new(), 0, 0);
            for row in t {
                let r = &row[s];
                let (rn, rok, first) = r.settled[axis];
                n += rn;
                ok += rok;
                let conv = if axis == 0 {
                    r.incl_conv
                } else {
                    r.heading_conv
                };
                flagged += usize::from(rn > 0);
                match (first, conv) {
                    (Some(f), Some(c)) => delays.push(f - c),
                    (None, Some(_)) if !matches!(st, StartKind::RestartEvery(_)) => missed += 1,
                    _ => {}
                }
            }
            out.push(SettledSummary {
                start: st.label(),
                axis: name,
                precision: ok as f64 / n as f64,
                flagged_samples: n,
                median_delay_s: if delays.is_empty() {
                    f64::NAN
                } else {
                    accuracy::median(delays)
                },
                runs_flagged: flagged,
                runs_missed: missed,
            });
        }
    }
    out
}

/// The settled flags' table: per start and axis, precision, flagged samples, median delay.
pub fn settled_markdown(t: &Table) -> String {
    let mut s = format!(
        "\n### The settled flags against the truth\n\nPrecision: of the samples with the flag \
         set, those within {}° (tilt) or {}° (heading) of the truth. Delay: the first flagged \
         sample minus the truth's convergence time (within the limit and staying there for {} s), \
         median over the runs with both.\n\n| start | axis | precision | flagged samples | median delay s | runs flagged | converged, never flagged |\n|---|---|---:|---:|---:|---:|---:|\n",
        eval::INCLINATION_CONVERGED_DEG,
        eval::HEADING_CONVERGED_DEG,
        eval::CONVERGED_HOLD_S
    );
    for m in settled_summary(t) {
        s += &format!(
            "| {} | {} | {:.2} % | {} | {:.1} | {} | {} |\n",
            m.start,
            m.axis,
            100.0 * m.precision,
            m.flagged_samples,
            m.median_delay_s,
            m.runs_flagged,
            m.runs_missed
        );
    }
    s
}

/// The held-out report as Markdown: per trial and start RMSE, VQF's, the ratio; then the
/// per-start summary.
pub fn markdown(t: &Table, vqf: &Table, names: &[String], title: &str) -> String {
    let mut s = format!("### {title}\n\n| trial |");
    for st in STARTS {
        s += &format!(" {} | VQF | ratio |", st.label());
    }
    s += "\n|---|";
    s += &"---:|".repeat(3 * STARTS.len());
    s += "\n";
    for (i, n) in names.iter().enumerate() {
        s += &format!("| {n} |");
        for k in 0..STARTS.len() {
            let (a, v) = (t[i][k].total, vqf[i][k].total);
            s += &format!(" {a:.2} | {v:.2} | {:.2} |", a / v);
        }
        s += "\n";
    }
    s += "\n| start | mean ° | VQF ° | ratio of means | worst ratio (trial) | wins of 15 | median heading conv. s (VQF) | median incl. conv. s (VQF) |\n|---|---:|---:|---:|---:|---:|---:|---:|\n";
    for m in summarise(t, vqf, names) {
        s += &format!(
            "| {} | {:.2} | {:.2} | {:.2} | {:.2} ({}) | {} | {:.1} ({:.1}) | {:.1} ({:.1}) |\n",
            m.start,
            m.mean_deg,
            m.vqf_mean_deg,
            m.mean_ratio_of_means,
            m.worst_ratio,
            m.worst_trial,
            m.wins,
            m.median_heading_conv_s,
            m.vqf_median_heading_conv_s,
            m.median_incl_conv_s,
            m.vqf_median_incl_conv_s
        );
    }
    s
}

/// The grid every fold chooses afcf-plus's parameters from: the heading's time constant and
/// the field's norm limit, around `base` (which keeps every other value, the tilt's 5 s
/// among them). The tilt's is not a knob: below 5 s the simulator's sustained 0.4 g
/// (episode A1, `bench/tests/accuracy/closed_loop.rs`) gets through past the check's 1/2,
/// and 6 or 8 s, when they were in the grid, lost held out (`docs/accuracy.md`).
pub fn grid(base: Params) -> Vec<Params> {
    let mut g = Vec::new();
    for tau_mag_s in [6.0, 10.0, 16.0] {
        for mag_norm_tol in [0.06, 0.1] {
            g.push(Params {
                tau_mag_s,
                mag_norm_tol,
                ..base
            });
        }
    }
    g
}

/// A table for each parameter set of `grid`.
pub fn tables(grid: &[Params], trials: &[Recording]) -> Vec<Table> {
    grid.iter()
        .map(|&p| {
            table(
                &move || Box::new(AfcfPlus::new(p).expect("a grid set")),
                trials,
            )
        })
        .collect()
}

/// `margbus-bench accuracy --cv K`: afcf-plus's held-out figures (parameters chosen from
/// [`grid`] on the other folds) beside VQF's, as Markdown, and the same as JSON.
pub fn report(trials: &[Recording], k: usize) -> (String, serde_json::Value) {
    let names: Vec<String> = trials.iter().map(stem).collect();
    let vqf = vqf_table(trials);
    let g = grid(Params::default());
    let held = cross_validate(&tables(&g, trials), &vqf, k);
    let mut md = format!(
        "{k}-fold cross-validation by trial ({} trials; fold of trial i of cv::ORDER = i mod {k}), \
         afcf-plus's parameters chosen from {} sets on the other folds\n\n",
        trials.len(),
        g.len()
    );
    for (f, &c) in held.chosen.iter().enumerate() {
        let p = &g[c];
        let ts: Vec<&str> = fold(f, k).iter().map(|&i| &names[i][..2]).collect();
        md += &format!(
            "- fold {} ({}): tau_acc {} s, tau_mag {} s, mag_norm_tol {}\n",
            f + 1,
            ts.join(", "),
            p.tau_acc_s,
            p.tau_mag_s,
            p.mag_norm_tol
        );
    }
    md += "\n";
    md += &markdown(
        &held.table,
        &vqf,
        &names,
        "afcf-plus held out, VQF on the same runs",
    );
    md += &settled_markdown(&held.table);
    let per_trial: Vec<serde_json::Value> = names
        .iter()
        .enumerate()
        .map(|(i, n)| {
            let starts: Vec<serde_json::Value> = STARTS
                .iter()
                .enumerate()
                .map(|(s, st)| {
                    serde_json::json!({
                        "start": st.label(),
                        "afcf_plus_deg": held.table[i][s].total,
                        "vqf_deg": vqf[i][s].total,
                        "ratio": held.table[i][s].total / vqf[i][s].total,
                        "heading_conv_s": held.table[i][s].heading_conv,
                        "vqf_heading_conv_s": vqf[i][s].heading_conv,
                        "incl_conv_s": held.table[i][s].incl_conv,
                        "vqf_incl_conv_s": vqf[i][s].incl_conv,
                        // (flagged samples, of those within the limit, first flagged s)
                        "tilt_settled": held.table[i][s].settled[0],
                        "heading_settled": held.table[i][s].settled[1],
                    })
                })
                .collect();
            serde_json::json!({ "trial": n, "starts": starts })
        })
        .collect();
    let json = serde_json::json!({
        "folds": k,
        "order": ORDER,
        "chosen": held.chosen.iter().map(|&c| g[c]).collect::<Vec<_>>(),
        "trials": per_trial,
        "summary": summarise(&held.table, &vqf, &names),
        "settled": settled_summary(&held.table),
    });
    (md, json)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_trial_is_in_exactly_one_fold_and_each_fold_mixes_the_groups() {
        for k in 2..=15 {
            let mut all: Vec<usize> = (0..k).flat_map(|f| fold(f, k)).collect();
            all.sort();
            assert_eq!(all, (0..15).collect::<Vec<_>>(), "k {k}");
        }
        // five folds: one rotation trial (the first five of ORDER) in each
        for f in 0..5 {
            assert_eq!(fold(f, 5).iter().filter(|&&i| i < 5).count(), 1);
        }
    }
}
