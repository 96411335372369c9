//! `margbus-tune`: how the defaults were chosen. Runs a grid of rate-independent parameters
//! over the BROAD trials in `../shared/data/broad`, prints the best sets by mean total RMSE,
//! and a leave-one-out check (choose on four trials, score on the fifth) so the choice is seen
//! to generalise rather than fit one file.
//!
//! - `cargo run --release -p margbus-bench --bin margbus-tune [-- --top 15]`: AFCF's gains and
//!   ramp.
//! - `… -- --filter afcf-plus`: afcf-plus's time constants and limits, then an ablation (each
//!   mechanism removed from the default, and each alone on a bare filter).

use clap::Parser;
use margbus_bench::{data_dir, eval, BROAD_TRIALS};
use margbus_filters::afcf::{AccOn, Adapt, Params};
use margbus_filters::plus::{self, AfcfPlus};
use margbus_filters::{math, Afcf, AttitudeFilter};
use margbus_publisher::Recording;
use std::sync::Mutex;

#[derive(Parser)]
struct Cli {
    /// How many of the best parameter sets to print.
    #[arg(long, default_value_t = 15)]
    top: usize,
    /// Which filter's grid: `afcf` or `afcf-plus`.
    #[arg(long, default_value = "afcf")]
    filter: String,
}

fn main() {
    let cli = Cli::parse();
    let trials: Vec<_> = BROAD_TRIALS
        .iter()
        .map(|t| {
            margbus_publisher::read_recording(&data_dir().join(format!("broad/{t}.csv")))
                .unwrap_or_else(|e| panic!("{e}"))
        })
        .collect();
    match cli.filter.as_str() {
        "afcf" => afcf_grid(&trials, cli.top),
        "afcf-plus" => plus_grid(&trials, cli.top),
        other => {
            eprintln!("margbus-tune: --filter must be afcf or afcf-plus, not {other:?}");
            std::process::exit(2);
        }
    }
}

/// Total RMSE per trial (degrees) of every parameter set, on all cores.
fn score<P: Copy + Send + Sync, F: AttitudeFilter>(
    grid: &[P],
    trials: &[Recording],
    build: impl Fn(&P) -> F + Sync,
) -> Vec<(P, Vec<f64>)> {
    let results = Mutex::new(Vec::new());
    let next = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..std::thread::available_parallelism().map_or(2, |n| n.get()) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(p) = grid.get(i) else { break };
                let per: Vec<f64> = trials
                    .iter()
                    .map(|rec| eval::evaluate(&mut build(p), rec).0.total_rmse_deg)
                    .collect();
                results.lock().unwrap().push((i, *p, per));
            });
        }
    });
    let mut r = results.into_inner().unwrap();
    // grid order first, so that ties in the mean sort the same way on every run
    r.sort_by_key(|x| x.0);
    let mut r: Vec<_> = r.into_iter().map(|(_, p, per)| (p, per)).collect();
    r.sort_by(|a, b| mean(&a.1).total_cmp(&mean(&b.1)));
    r
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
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

fn plus_name(p: &plus::Params) -> String {
    format!(
        "tau_acc {} tau_mag {} tau_bias {} rest_gyro {:.1} deg/s",
        p.tau_acc_s,
        p.tau_mag_s,
        p.tau_bias_rest_s,
        p.rest_gyro_rad_s / math::DEG
    )
}

fn plus_grid(trials: &[Recording], top: usize) {
    let d = plus::Params::default();
    let mut grid = Vec::new();
    // The field's norm limit is not in the grid: it is fixed at VQF's 10 %, for the reason
    // the scan below prints (tighter is better on these files until it is much worse)
    for tau_acc_s in [3.0, 4.0, 6.0, 9.0] {
        for tau_mag_s in [6.0, 12.0, 20.0] {
            for tau_bias_rest_s in [1.5, 3.0, 6.0, 12.0] {
                for rest_gyro_deg in [1.0, 2.0, 3.0] {
                    grid.push(plus::Params {
                        tau_acc_s,
                        tau_mag_s,
                        tau_bias_rest_s,
                        rest_gyro_rad_s: rest_gyro_deg * math::DEG,
                        ..d
                    });
                }
            }
        }
    }
    let results = score(&grid, trials, |p| AfcfPlus::new(*p).unwrap());
    println!(
        "| tau_acc s | tau_mag s | tau_bias s | rest gyro °/s | {} | mean |",
        BROAD_TRIALS.map(|t| &t[..2]).join(" | ")
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for (p, per) in results.iter().take(top) {
        println!(
            "| {} | {} | {} | {:.1} | {} | {:.2} |",
            p.tau_acc_s,
            p.tau_mag_s,
            p.tau_bias_rest_s,
            p.rest_gyro_rad_s / math::DEG,
            join(per, " | "),
            mean(per)
        );
    }
    let rank = results
        .iter()
        .position(|r| r.0 == d)
        .map_or("not in the grid".into(), |i| format!("rank {}", i + 1));
    println!("\ndefault ({}): {rank} of {}", plus_name(&d), results.len());
    leave_one_out(&results, plus_name);
    norm_limit_scan(trials);
    plus_ablation(trials);
}

/// The field's norm limit, alone, around the default, with its own leave-one-out.
fn norm_limit_scan(trials: &[Recording]) {
    let d = plus::Params::default();
    let grid: Vec<_> = [0.03, 0.04, 0.05, 0.07, 0.1, 0.15, 0.2]
        .map(|mag_norm_tol| plus::Params { mag_norm_tol, ..d })
        .to_vec();
    let mut results = score(&grid, trials, |p| AfcfPlus::new(*p).unwrap());
    println!(
        "
| norm limit | {} | mean |",
        BROAD_TRIALS.map(|t| &t[..2]).join(" | ")
    );
    println!("|---|---|---|---|---|---|---|");
    results.sort_by(|a, b| a.0.mag_norm_tol.total_cmp(&b.0.mag_norm_tol));
    for (p, per) in &results {
        println!(
            "| {} | {} | {:.2} |",
            p.mag_norm_tol,
            join(per, " | "),
            mean(per)
        );
    }
    leave_one_out(&results, |p| format!("norm limit {}", p.mag_norm_tol));
}

/// Each mechanism removed from the default, and each alone on a bare filter (AFCF's start and
/// the gyro, a fast tilt low-pass, no bias estimate, no magnetic rejection).
fn plus_ablation(trials: &[Recording]) {
    let d = plus::Params::default();
    // bias estimation off: rest never lasts long enough
    let no_bias = |p: plus::Params| plus::Params { rest_s: 1e9, ..p };
    // the navigation-frame low-pass off: a 0.5 s time constant follows the accelerometer
    let no_acc = |p: plus::Params| plus::Params {
        tau_acc_s: 0.5,
        ..p
    };
    // magnetic rejection off: no norm or dip limit
    let no_mag = |p: plus::Params| plus::Params {
        mag_norm_tol: 1e9,
        mag_dip_tol_rad: 1e9,
        ..p
    };
    let bare = no_mag(no_acc(no_bias(d)));
    let sets = [
        ("full (default)", d),
        ("without bias estimation", no_bias(d)),
        ("without the navigation-frame low-pass", no_acc(d)),
        ("without magnetic rejection", no_mag(d)),
        ("bare: none of the three", bare),
        (
            "bare + bias estimation",
            plus::Params {
                rest_s: d.rest_s,
                ..bare
            },
        ),
        (
            "bare + navigation-frame low-pass",
            plus::Params {
                tau_acc_s: d.tau_acc_s,
                ..bare
            },
        ),
        (
            "bare + magnetic rejection",
            plus::Params {
                mag_norm_tol: d.mag_norm_tol,
                mag_dip_tol_rad: d.mag_dip_tol_rad,
                ..bare
            },
        ),
        (
            "default, slow stage on every sample",
            plus::Params {
                slow_period_s: 0.0,
                ..d
            },
        ),
    ];
    let grid: Vec<_> = (0..sets.len()).collect();
    let mut results = score(&grid, trials, |&i| AfcfPlus::new(sets[i].1).unwrap());
    results.sort_by_key(|r| r.0);
    println!(
        "\n| ablation | {} | mean |",
        BROAD_TRIALS.map(|t| &t[..2]).join(" | ")
    );
    println!("|---|---|---|---|---|---|---|");
    for (i, per) in &results {
        println!(
            "| {} | {} | {:.2} |",
            sets[*i].0,
            join(per, " | "),
            mean(per)
        );
    }
}

/// Figures to two decimals, joined by `sep`.
fn join(v: &[f64], sep: &str) -> String {
    v.iter()
        .map(|x| format!("{x:.2}"))
        .collect::<Vec<_>>()
        .join(sep)
}
