//! `margbus-tune`: how the defaults were chosen.
//!
//! - `cargo run --release -p margbus-bench --bin margbus-tune [-- --top 15]`: AFCF's gains and
//!   ramp over the five original BROAD trials, with a leave-one-out check (AFCF's defaults
//!   predate the 15 trials and are the spec filter's, not tuned further).
//! - `… -- --filter afcf-plus [--cv K] [--ablate]`: afcf-plus cross-validated by trial over
//!   the 15 trials (`margbus_bench::cv`): the candidate each fold chooses on the others, the
//!   held-out figures beside VQF's at every start, the set chosen on all 15 (the shipped
//!   default), and with `--ablate` each mechanism switched off in the whole grid and
//!   cross-validated again.

use clap::Parser;
use margbus_bench::cv::{self, mean, par_map};
use margbus_bench::{data_dir, eval, BROAD_TRIALS};
use margbus_filters::afcf::{AccOn, Adapt, Params};
use margbus_filters::{Afcf, AttitudeFilter};
use margbus_publisher::Recording;

#[derive(Parser)]
struct Cli {
    /// How many of the best parameter sets to print.
    #[arg(long, default_value_t = 15)]
    top: usize,
    /// Which filter's grid: `afcf` or `afcf-plus`.
    #[arg(long, default_value = "afcf")]
    filter: String,
    /// afcf-plus: the number of folds of the cross-validation by trial (2 to 15).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u8).range(2..=15))]
    cv: u8,
    /// afcf-plus: also the held-out ablation (each mechanism off, cross-validated again).
    #[arg(long)]
    ablate: bool,
}

fn main() {
    let cli = Cli::parse();
    match cli.filter.as_str() {
        "afcf" => {
            let trials: Vec<_> = BROAD_TRIALS
                .iter()
                .map(|t| {
                    margbus_publisher::read_recording(&data_dir().join(format!("broad/{t}.csv")))
                        .unwrap_or_else(|e| panic!("{e}"))
                })
                .collect();
            afcf_grid(&trials, cli.top)
        }
        "afcf-plus" => {
            let all = cv::load_trials(&data_dir().join("broad")).unwrap_or_else(|e| panic!("{e}"));
            plus_cv::run(&all, usize::from(cli.cv), cli.ablate)
        }
        other => {
            eprintln!("margbus-tune: --filter must be afcf or afcf-plus, not {other:?}");
            std::process::exit(2);
        }
    }
}

/// Total RMSE per trial (degrees) of every parameter set, on all cores, best mean first.
fn score<P: Copy + Send + Sync, F: AttitudeFilter>(
    grid: &[P],
    trials: &[Recording],
    build: impl Fn(&P) -> F + Sync,
) -> Vec<(P, Vec<f64>)> {
    let per = par_map(grid, |p| -> Vec<f64> {
        trials
            .iter()
            .map(|rec| eval::evaluate(&mut build(p), rec).0.total_rmse_deg)
            .collect()
    });
    // grid order first, so that ties in the mean sort the same way on every run
    let mut r: Vec<_> = grid.iter().copied().zip(per).collect();
    r.sort_by(|a, b| mean(&a.1).total_cmp(&mean(&b.1)));
    r
}

/// Leave-one-out: for each trial, the set that is best on the other four, and its score on
/// the held-out one. Returns the held-out scores.
fn leave_one_out<P>(results: &[(P, Vec<f64>)], name: impl Fn(&P) -> String) -> Vec<f64> {
    println!("\nleave-one-out: chosen on the other four trials, scored on the held-out one");
    let mut held_scores = Vec::new();
    for (held, held_name) in BROAD_TRIALS.iter().enumerate() {
        let others = |v: &[f64]| -> f64 {
            (0..v.len())
                .filter(|&i| i != held)
                .map(|i| v[i])
                .sum::<f64>()
        };
        let best = results
            .iter()
            .min_by(|a, b| others(&a.1).total_cmp(&others(&b.1)))
            .unwrap();
        println!(
            "held out {}: {} -> held-out RMSE {:.2} deg (best possible on it {:.2})",
            held_name,
            name(&best.0),
            best.1[held],
            results
                .iter()
                .map(|r| r.1[held])
                .fold(f64::INFINITY, f64::min)
        );
        held_scores.push(best.1[held]);
    }
    println!(
        "held-out mean {:.2} deg ({})",
        mean(&held_scores),
        join(&held_scores, " / ")
    );
    held_scores
}

fn afcf_grid(trials: &[Recording], top: usize) {
    let gains = [0.0005, 0.001, 0.002, 0.003, 0.005, 0.01, 0.02];
    // (e1, e2); an e1 of infinity stands for `adapt = none`
    let ramps = [
        (0.03, 0.06),
        (0.05, 0.1),
        (0.1, 0.2),
        (0.2, 0.4),
        (0.3, 0.6),
        (0.5, 1.0),
        (f64::INFINITY, f64::INFINITY),
    ];
    let mut grid = Vec::new();
    for &a in &gains {
        for &m in &gains {
            for &(e1, e2) in &ramps {
                for acc_on in [AccOn::Prev, AccOn::Pred] {
                    let mut p = Params {
                        mu_a0: a,
                        mu_m0: m,
                        e1,
                        e2,
                        acc_on,
                        ..Params::spec()
                    };
                    if e1.is_infinite() {
                        (p.e1, p.e2, p.adapt) = (0.1, 0.2, Adapt::None);
                    }
                    grid.push(p);
                }
            }
        }
    }
    let results = score(&grid, trials, |p| Afcf::new(*p).unwrap());
    println!(
        "| mu_a0 | tau_a s | mu_m0 | tau_m s | ramp e1-e2 | acc_on | {} | mean |",
        BROAD_TRIALS.map(|t| &t[..2]).join(" | ")
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (p, per) in results.iter().take(top) {
        println!(
            "| {} | {:.1} | {} | {:.1} | {} | {:?} | {} | {:.2} |",
            p.mu_a0,
            p.time_constant_s(p.mu_a0),
            p.mu_m0,
            p.time_constant_s(p.mu_m0),
            ramp_name(p),
            p.acc_on,
            join(per, " | "),
            mean(per)
        );
    }
    println!("\nbest set per ramp:");
    let mut seen = Vec::new();
    for (p, per) in &results {
        let r = ramp_name(p);
        if !seen.contains(&r) {
            println!(
                "ramp {r:>9}: mu_a0 {} mu_m0 {} {:?} -> {} mean {:.2}",
                p.mu_a0,
                p.mu_m0,
                p.acc_on,
                join(per, " "),
                mean(per)
            );
            seen.push(r);
        }
    }
    leave_one_out(&results, |p| {
        format!(
            "mu_a0 {} mu_m0 {} ramp {} {:?}",
            p.mu_a0,
            p.mu_m0,
            ramp_name(p),
            p.acc_on
        )
    });
}

fn ramp_name(p: &Params) -> String {
    match p.adapt {
        Adapt::None => "none".into(),
        Adapt::Ramp => format!("{}-{}", p.e1, p.e2),
    }
}

/// Figures to two decimals, joined by `sep`.
fn join(v: &[f64], sep: &str) -> String {
    v.iter()
        .map(|x| format!("{x:.2}"))
        .collect::<Vec<_>>()
        .join(sep)
}

/// afcf-plus, cross-validated by trial over the 15 BROAD trials (`margbus_bench::cv`).
mod plus_cv {
    use margbus_bench::cv::{self, grid, tables, Table};
    use margbus_filters::plus::Params;
    use margbus_publisher::Recording;

    fn name(p: &Params) -> String {
        format!(
            "tau_acc {} tau_mag {} norm_tol {}",
            p.tau_acc_s, p.tau_mag_s, p.mag_norm_tol
        )
    }

    /// The mechanisms, each switched off in the whole grid, for the held-out ablation.
    fn ablations(d: Params) -> Vec<(&'static str, Params)> {
        vec![
            (
                "no fast start (the nominal gains from the first sample)",
                Params {
                    tau_start_s: 100.0,
                    tau_start_mag_s: 100.0,
                    ..d
                },
            ),
            (
                "the bias in motion never capped (a running mean throughout)",
                Params {
                    tau_bias_motion_s: 1e9,
                    ..d
                },
            ),
            (
                "the tilt at rest as slow as in motion",
                Params {
                    tau_acc_rest_s: 1e9,
                    ..d
                },
            ),
        ]
    }

    /// Prints the held-out report for `k` folds, then (with `ablate`) each mechanism's
    /// held-out effect.
    pub fn run(trials: &[Recording], k: usize, ablate: bool) {
        let names: Vec<String> = trials.iter().map(cv::stem).collect();
        let vqf = cv::vqf_table(trials);
        let d = Params::default();
        let candidates = grid(d);
        let t = tables(&candidates, trials);
        let held = cv::cross_validate(&t, &vqf, k);
        println!(
            "{k}-fold cross-validation by trial over {} trials, {} candidates",
            trials.len(),
            candidates.len()
        );
        println!("\n| fold | held-out trials | chosen on the other folds |\n|---|---|---|");
        for (f, &c) in held.chosen.iter().enumerate() {
            let ts: Vec<&str> = cv::fold(f, k).iter().map(|&i| &names[i][..2]).collect();
            println!(
                "| {} | {} | {} |",
                f + 1,
                ts.join(", "),
                name(&candidates[c])
            );
        }
        println!(
            "\n{}",
            cv::markdown(&held.table, &vqf, &names, "afcf-plus, held out")
        );
        let all: Vec<usize> = (0..trials.len()).collect();
        let best = (0..candidates.len())
            .min_by(|&a, &b| cv::score(&t[a], &vqf, &all).total_cmp(&cv::score(&t[b], &vqf, &all)))
            .expect("a candidate");
        println!(
            "chosen on all {} trials (the shipped default is this set): {}",
            trials.len(),
            name(&candidates[best])
        );
        match candidates.iter().position(|p| *p == d) {
            Some(i) => println!(
                "the default is candidate {} of {}; held-out score {:.3}, default on all {:.3}",
                i + 1,
                candidates.len(),
                cv::score(&held.table, &vqf, &all),
                cv::score(&t[i], &vqf, &all)
            ),
            None => println!("the default is not in the grid"),
        }
        if ablate {
            println!("\nheld-out ablation: each mechanism off in the whole grid, cross-validated the same way\n");
            print!("| set | score |");
            for s in cv::STARTS {
                print!(" {} mean ° | worst ratio |", s.label());
            }
            println!("\n|---|---:|{}", "---:|---:|".repeat(cv::STARTS.len()));
            let row = |label: &str, tb: &Table| {
                print!("| {label} | {:.3} |", cv::score(tb, &vqf, &all));
                for m in cv::summarise(tb, &vqf, &names) {
                    print!(" {:.2} | {:.2} |", m.mean_deg, m.worst_ratio);
                }
                println!();
            };
            row("all mechanisms", &held.table);
            for (label, base) in ablations(d) {
                let g = grid(base);
                let h = cv::cross_validate(&tables(&g, trials), &vqf, k);
                row(label, &h.table);
            }
            row("VQF", &vqf);
        }
    }
}
