//! `margbus-tune`: how the defaults were chosen. Runs a grid of rate-independent parameters
//! over the BROAD trials in `../shared/data/broad`, prints the best sets by mean total RMSE,
//! and a leave-one-out check (choose on four trials, score on the fifth) so the choice is seen
//! to generalise rather than fit one file.
//!
//! - `cargo run --release -p margbus-bench --bin margbus-tune [-- --top 15]`: AFCF's gains and
//!   ramp.
//! - `… -- --filter afcf-plus`: afcf-plus's time constants and limits, then an ablation (each
//!   mechanism removed from the default, and each alone on a bare filter).
//! - `… -- --filter afcf-plus --in-flight`: the start-up schedule and the bias in motion
//!   (issue 13), scored against VQF on the same runs: from rest, started in motion at seven
//!   offsets after the first moving sample, and reset every 4 s; leave-one-out held-out
//!   figures and an ablation of the in-flight mechanisms.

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
    /// afcf-plus: the in-flight grid (starts in motion and restarts) instead.
    #[arg(long)]
    in_flight: bool,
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
        "afcf-plus" if cli.in_flight => in_flight::grid(&trials, cli.top),
        "afcf-plus" => plus_grid(&trials, cli.top),
        other => {
            eprintln!("margbus-tune: --filter must be afcf or afcf-plus, not {other:?}");
            std::process::exit(2);
        }
    }
}

/// `f` of every item of `grid`, on all cores, in grid order.
fn par_map<P: Sync, R: Send>(grid: &[P], f: impl Fn(&P) -> R + Sync) -> Vec<R> {
    let results = Mutex::new(Vec::new());
    let next = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..std::thread::available_parallelism().map_or(2, |n| n.get()) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let Some(p) = grid.get(i) else { break };
                let r = f(p);
                results.lock().unwrap().push((i, r));
            });
        }
    });
    let mut r = results.into_inner().unwrap();
    r.sort_by_key(|x| x.0);
    r.into_iter().map(|x| x.1).collect()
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

/// The in-flight grid (issue 13).
mod in_flight {
    use super::{join, mean};
    use margbus_bench::{accuracy, eval, simeval, BROAD_TRIALS};
    use margbus_filters::afcf::{self, Afcf};
    use margbus_filters::plus::{self, AfcfPlus};
    use margbus_filters::{AttitudeFilter, Ekf};
    use margbus_publisher::sim::{SimConfig, EPISODES};
    use margbus_publisher::Recording;

    /// Starts in motion, s after the first moving sample with ground truth: the scores
    /// average several, because one crop in fast motion is chaotic (a change confined to
    /// the first 20 ms moved one trial's +2 s figure by 0.6°).
    pub const OFFSETS: [f64; 7] = [1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 15.0];

    /// One filter on one trial: from rest, each offset, reset every 4 s (total RMSE, deg).
    #[derive(Clone, Debug)]
    pub struct Figures {
        pub rest: f64,
        pub offsets: Vec<f64>,
        pub restart4: f64,
    }

    impl Figures {
        fn at(&self, s: f64) -> f64 {
            self.offsets[OFFSETS.iter().position(|&o| o == s).expect("an offset")]
        }
        /// The score against VQF's figures on the same trial: the three ratios, summed.
        fn score(&self, vqf: &Figures) -> f64 {
            self.rest / vqf.rest
                + mean(&self.offsets) / mean(&vqf.offsets)
                + self.restart4 / vqf.restart4
        }
    }

    fn figures(f: &mut dyn FnMut() -> Box<dyn AttitudeFilter>, rec: &Recording) -> Figures {
        let mut run = |start: eval::Start| {
            let mut filter = f();
            eval::evaluate_from(filter.as_mut(), rec, &start)
                .expect("a crop of a BROAD trial")
                .0
                .total_rmse_deg
        };
        Figures {
            rest: run(eval::Start::default()),
            offsets: OFFSETS
                .iter()
                .map(|&o| {
                    run(eval::Start {
                        after_motion_s: Some(o),
                        ..Default::default()
                    })
                })
                .collect(),
            restart4: run(eval::Start {
                restart_every_s: Some(4.0),
                ..Default::default()
            }),
        }
    }

    fn vqf(trials: &[Recording]) -> Vec<Figures> {
        trials
            .iter()
            .map(|r| {
                let dt = accuracy::period(r);
                figures(&mut || accuracy::build("vqf", dt).expect("vqf"), r)
            })
            .collect()
    }

    /// Every set's figures per trial, on all cores, in grid order.
    fn run_grid(grid: &[plus::Params], trials: &[Recording]) -> Vec<Vec<Figures>> {
        super::par_map(grid, |p| {
            trials
                .iter()
                .map(|r| figures(&mut || Box::new(AfcfPlus::new(*p).unwrap()), r))
                .collect()
        })
    }

    /// The simulator's checks a set must pass (`--filters afcf-plus,afcf,ekf` demo and
    /// tests/closed_loop.rs): below the EKF over the demo's 10 s at 2 kHz (seeds 1-3), and
    /// the A1 / M1 episodes within 1/2 and 1/3 of the non-adaptive filter's error (100 Hz).
    fn simulator_ok(p: &plus::Params, ekf_demo: &[f64; 3], plain: &[(f64, f64); 3]) -> bool {
        (1..=3u64).all(|seed| {
            let k = seed as usize - 1;
            let demo = demo_rmse(&mut AfcfPlus::new(*p).unwrap(), seed);
            let (a1, m1) = episodes(&mut AfcfPlus::new(*p).unwrap(), seed);
            demo < ekf_demo[k] && a1 <= 0.5 * plain[k].0 && m1 <= plain[k].1 / 3.0
        })
    }

    fn demo_rmse(f: &mut dyn AttitudeFilter, seed: u64) -> f64 {
        let cfg = SimConfig {
            rate_hz: 2000.0,
            seed,
            ..Default::default()
        };
        let r = simeval::run(f, cfg, 10.0);
        let n = r.t.len();
        ((0..n).map(|k| r.total_error_deg(k).powi(2)).sum::<f64>() / n as f64).sqrt()
    }

    fn episodes(f: &mut dyn AttitudeFilter, seed: u64) -> (f64, f64) {
        let cfg = SimConfig {
            rate_hz: 100.0,
            seed,
            disturbances: true,
            ..Default::default()
        };
        let r = simeval::run(f, cfg, 30.0);
        (
            r.episode_error_deg(&EPISODES[0]).0,
            r.episode_error_deg(&EPISODES[2]).0,
        )
    }

    fn simulator_references() -> ([f64; 3], [(f64, f64); 3]) {
        let ekf = [1u64, 2, 3].map(|s| {
            demo_rmse(
                &mut Ekf::new(margbus_filters::ekf::Params::default()).unwrap(),
                s,
            )
        });
        let plain = [1u64, 2, 3].map(|s| {
            episodes(
                &mut Afcf::new(afcf::Params {
                    adapt: afcf::Adapt::None,
                    ..afcf::Params::spec()
                })
                .unwrap(),
                s,
            )
        });
        (ekf, plain)
    }

    fn name(p: &plus::Params) -> String {
        format!(
            "tau_acc {} tau_mag {} ramp {}/{} k_bias {} tau_start {}",
            p.tau_acc_s, p.tau_mag_s, p.ramp_s, p.ramp_mag_s, p.k_bias_motion, p.tau_start_s
        )
    }

    fn row(label: &str, f: &[Figures]) -> String {
        let m = |g: &dyn Fn(&Figures) -> f64| mean(&f.iter().map(g).collect::<Vec<_>>());
        format!(
            "| {label} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
            m(&|x| x.rest),
            m(&|x| x.at(2.0)),
            m(&|x| x.at(10.0)),
            m(&|x| mean(&x.offsets)),
            m(&|x| x.restart4)
        )
    }

    const HEADER: &str = "| set | rest ° | +2 s ° | +10 s ° | offsets ° | restart 4 s ° |\n|---|---:|---:|---:|---:|---:|";

    pub fn grid(trials: &[Recording], top: usize) {
        let d = plus::Params::default();
        let mut grid = Vec::new();
        // The tilt's ramp stops at 12 s: beyond, the simulator's sustained 0.4 g (A1, 10 s
        // after the start) is followed to more than half the non-adaptive filter's error
        // (tests/closed_loop.rs), a check the BROAD trials do not make. k_bias_heading 0.02
        // and settle_heading 0.05 are fixed: a wider grid chose them on every split.
        for tau_acc_s in [4.0, 6.0] {
            for tau_mag_s in [12.0, 16.0] {
                for ramp_s in [8.0, 10.0, 12.0] {
                    for ramp_mag_s in [20.0, 30.0, 40.0] {
                        for k_bias_motion in [0.06, 0.1] {
                            for tau_start_s in [0.1, 0.15, 0.2] {
                                grid.push(plus::Params {
                                    tau_acc_s,
                                    tau_mag_s,
                                    ramp_s,
                                    ramp_mag_s,
                                    k_bias_motion,
                                    tau_start_s,
                                    ..d
                                });
                            }
                        }
                    }
                }
            }
        }
        if !grid.contains(&d) {
            grid.push(d);
        }
        let v = vqf(trials);
        let results = run_grid(&grid, trials);
        let (ekf_demo, plain) = simulator_references();
        let feasible = super::par_map(&grid, |p| simulator_ok(p, &ekf_demo, &plain));
        println!(
            "{} of {} sets pass the simulator's checks (demo below the EKF, A1 and M1); only \
             they are ranked and chosen",
            feasible.iter().filter(|&&f| f).count(),
            grid.len()
        );
        let scores: Vec<Vec<f64>> = results
            .iter()
            .map(|per| per.iter().zip(&v).map(|(f, q)| f.score(q)).collect())
            .collect();
        let mut order: Vec<usize> = (0..grid.len()).filter(|&i| feasible[i]).collect();
        order.sort_by(|&a, &b| mean(&scores[a]).total_cmp(&mean(&scores[b])));
        println!(
            "score per trial = rest/VQF + mean over offsets {:?} s/VQF + restart-4/VQF (3 = VQF)",
            OFFSETS
        );
        println!(
            "\n| rank | set | {} | mean score |",
            BROAD_TRIALS.map(|t| &t[..2]).join(" | ")
        );
        println!("|---|---|---|---|---|---|---|---|");
        for (k, &i) in order.iter().take(top).enumerate() {
            println!(
                "| {} | {} | {} | {:.3} |",
                k + 1,
                name(&grid[i]),
                join(&scores[i], " | "),
                mean(&scores[i])
            );
        }
        let di = grid.iter().position(|p| *p == d).unwrap();
        println!(
            "\ndefault ({}): rank {} of {} feasible, mean score {:.3}",
            name(&d),
            order
                .iter()
                .position(|&i| i == di)
                .map_or("none (fails the simulator)".into(), |r| (r + 1).to_string()),
            order.len(),
            mean(&scores[di])
        );
        // leave one out: chosen on four trials' scores, figures on the fifth
        println!("\nleave-one-out: chosen on the other four trials, figures on the held-out one");
        println!("\n| held out | chosen | rest ° | +2 s ° | +10 s ° | offsets ° | restart 4 s ° |");
        println!("|---|---|---:|---:|---:|---:|---:|");
        let mut held = Vec::new();
        for (h, t) in BROAD_TRIALS.iter().enumerate() {
            let best = order
                .iter()
                .copied()
                .min_by(|&a, &b| {
                    let o = |i: usize| -> f64 {
                        (0..trials.len())
                            .filter(|&k| k != h)
                            .map(|k| scores[i][k])
                            .sum()
                    };
                    o(a).total_cmp(&o(b))
                })
                .unwrap();
            let f = &results[best][h];
            println!(
                "| {} | {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
                &t[..2],
                name(&grid[best]),
                f.rest,
                f.at(2.0),
                f.at(10.0),
                mean(&f.offsets),
                f.restart4
            );
            held.push(f.clone());
        }
        println!("\n{HEADER}");
        println!("{}", row("held-out afcf-plus", &held));
        println!("{}", row("default afcf-plus (all five)", &results[di]));
        println!("{}", row("VQF", &v));
        ablation(trials, &v);
    }

    /// Each in-flight mechanism removed from the default, and the issue-7 filter.
    fn ablation(trials: &[Recording], v: &[Figures]) {
        let d = plus::Params::default();
        let sets = [
            ("default", d),
            (
                "dip tested from the first sample",
                plus::Params {
                    provisional_dip: false,
                    ..d
                },
            ),
            (
                "heading settles with time only (no residual)",
                plus::Params {
                    settle_heading: 2.0,
                    unsettle_heading: 2.0,
                    ..d
                },
            ),
            (
                "no bias in motion",
                plus::Params {
                    k_bias_motion: 0.0,
                    k_bias_heading: 0.0,
                    ..d
                },
            ),
            (
                "bias in motion without the translation gate",
                plus::Params {
                    bias_acc_dev_m_s2: 1e9,
                    ..d
                },
            ),
            (
                "the tilt at rest as slow as in motion",
                plus::Params {
                    tau_acc_rest_s: 1e9,
                    ..d
                },
            ),
            (
                "heading starts as slowly as the tilt",
                plus::Params {
                    tau_start_mag_s: d.tau_start_s,
                    ..d
                },
            ),
            (
                "issue-7 afcf-plus (its defaults, dip from the first sample)",
                plus::Params {
                    tau_mag_s: 12.0,
                    ramp_s: 10.0,
                    ramp_mag_s: 10.0,
                    tau_start_s: 0.5,
                    tau_start_mag_s: 0.5,
                    settle_heading: 2.0,
                    unsettle_heading: 2.0,
                    k_bias_motion: 0.0,
                    k_bias_heading: 0.0,
                    provisional_dip: false,
                    mag_recover_start_s: d.mag_recover_s,
                    ..d
                },
            ),
        ];
        let grid: Vec<plus::Params> = sets.iter().map(|s| s.1).collect();
        let results = run_grid(&grid, trials);
        println!("\nablation (all five trials)\n\n{HEADER}");
        for (k, per) in results.iter().enumerate() {
            println!("{}", row(sets[k].0, per));
        }
        println!("{}", row("VQF", v));
    }
}
