//! `margbus-tune`: how the AFCF defaults were chosen. Runs a grid of rate-independent AFCF
//! parameters over the BROAD trials in `../shared/data/broad`, prints the best sets by mean
//! total RMSE, and a leave-one-out check (choose on four trials, score on the fifth) so the
//! choice is seen to generalise rather than fit one file.
//!
//! `cargo run --release -p margbus-bench --bin margbus-tune [-- --top 15]`

use clap::Parser;
use margbus_bench::{data_dir, eval, BROAD_TRIALS};
use margbus_filters::afcf::{AccOn, Adapt, Params};
use margbus_filters::Afcf;
use std::sync::Mutex;

#[derive(Parser)]
struct Cli {
    /// How many of the best parameter sets to print.
    #[arg(long, default_value_t = 15)]
    top: usize,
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
    let results = Mutex::new(Vec::new());
    let next = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..std::thread::available_parallelism().map_or(2, |n| n.get()) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(p) = grid.get(i) else { break };
                let per: Vec<f64> = trials
                    .iter()
                    .map(|rec| {
                        eval::evaluate(&mut Afcf::new(*p).unwrap(), rec)
                            .0
                            .total_rmse_deg
                    })
                    .collect();
                results.lock().unwrap().push((*p, per));
            });
        }
    });
    let mut results = results.into_inner().unwrap();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    results.sort_by(|a, b| mean(&a.1).total_cmp(&mean(&b.1)));
    println!(
        "| mu_a0 | tau_a s | mu_m0 | tau_m s | ramp e1-e2 | acc_on | {} | mean |",
        BROAD_TRIALS.map(|t| &t[..2]).join(" | ")
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for (p, per) in results.iter().take(cli.top) {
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
    println!("\nleave-one-out: chosen on the other four trials, scored on the held-out one");
    for (held, held_name) in BROAD_TRIALS.iter().enumerate() {
        let best = results
            .iter()
            .min_by(|a, b| {
                let m = |v: &[f64]| {
                    (0..v.len())
                        .filter(|&i| i != held)
                        .map(|i| v[i])
                        .sum::<f64>()
                };
                m(&a.1).total_cmp(&m(&b.1))
            })
            .unwrap();
        println!(
            "held out {}: mu_a0 {} mu_m0 {} ramp {} {:?} -> held-out RMSE {:.2} deg (best possible on it {:.2})",
            held_name,
            best.0.mu_a0,
            best.0.mu_m0,
            ramp_name(&best.0),
            best.0.acc_on,
            best.1[held],
            results.iter().map(|r| r.1[held]).fold(f64::INFINITY, f64::min)
        );
    }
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
