//! `margbus-compare`: subscribes to several estimators' attitude services at once (and to the
//! samples, for ground truth) and reports, per estimator: how many samples it answered (by
//! `source_seq`), the angle between it and a reference estimator on the same samples
//! (p50/p99/max), its latency from ingest publish to attitude publish, and, where the samples
//! carry truth (simulator, replayed recording), its error against it with BROAD's metrics
//! (total / heading / inclination RMSE over every sample with truth, sensor → ENU).

use clap::Parser;
use margbus_filters::metrics::{broad_errors, Rms};
use margbus_filters::quat::Q_NED_TO_ENU;
use margbus_filters::Quat;
use margbus_msg::{attitude_flags, validity, Attitude};
use margbus_runtime::node::{Common, Input, Node, Wake};
use margbus_runtime::stats::Stage;
use margbus_runtime::{summary, Error};
use std::collections::HashMap;
use std::ops::ControlFlow;
use std::time::Duration;

/// Compare several estimators live, on the same samples
#[derive(Parser, Debug)]
#[command(name = "margbus-compare")]
pub struct Cli {
    #[command(flatten)]
    pub common: Common,
    /// Estimators to compare (their attitude service names).
    #[arg(long, value_delimiter = ',', default_value = "afcf,ekf")]
    pub estimators: Vec<String>,
    /// The estimator the others are compared with (default: the first).
    #[arg(long)]
    pub reference: Option<String>,
}

#[derive(Default)]
struct Answers {
    /// source_seq → (q body→NED, ingest publish → attitude publish, ns)
    by_seq: HashMap<u64, (Quat, u64)>,
    duplicates: u64,
    stale: u64,
}

impl Answers {
    /// Files one valid attitude: stale, a duplicate, or an answer.
    fn add(&mut self, a: &margbus_msg::Attitude) {
        if a.flags & attitude_flags::INPUT_STALE != 0 {
            self.stale += 1;
        } else {
            let lat = a.t_publish_ns.saturating_sub(a.t_sample_publish_ns);
            let q = Quat::from_array(a.q_body_to_ned);
            if self.by_seq.insert(a.source_seq, (q, lat)).is_some() {
                self.duplicates += 1;
            }
        }
    }
}

/// Takes every attitude waiting for each estimator.
fn drain(subs: &mut [(String, Input<Attitude>, Answers)]) {
    for (_, input, ans) in subs.iter_mut() {
        input.drain(|r| ans.add(&r.sample));
    }
}

fn pct(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn num(x: f64) -> Option<f64> {
    x.is_finite().then(|| (x * 1e4).round() / 1e4)
}

/// Runs until SIGINT/SIGTERM or `--seconds`; prints the table and writes compare.json.
pub fn run(cli: Cli) -> Result<(), Error> {
    if cli.estimators.is_empty() {
        return Err(Error::value("--estimators", "", "name at least one"));
    }
    let reference = cli
        .reference
        .clone()
        .unwrap_or_else(|| cli.estimators[0].clone());
    if !cli.estimators.contains(&reference) {
        let why = format!("not one of --estimators {:?}", cli.estimators);
        return Err(Error::value("--reference", &reference, why));
    }
    let node = Node::open("margbus-compare", &cli.common)?;
    let mut marg = node.input(node.marg()?, Wake::Event(Duration::from_millis(5)), 0)?;
    let mut subs = Vec::new();
    for e in &cli.estimators {
        let input = node.input(node.attitude(e)?, Wake::Never, 0)?;
        subs.push((e.clone(), input, Answers::default()));
    }
    // truth (sensor → ENU) by sample seq, and every seq seen
    let mut truth: HashMap<u64, Quat> = HashMap::new();
    let mut samples = 0u64;
    node.run(&mut marg, |marg, tick| {
        marg.drain(|r| {
            samples += 1;
            let s = r.sample;
            if s.validity & validity::TRUTH != 0 {
                let q = Q_NED_TO_ENU.mul(&Quat::from_array(s.truth_q_body_to_ned));
                truth.insert(s.seq, q);
            }
        });
        drain(&mut subs);
        if tick.last {
            // the last answers are at most one estimator hop behind the last sample
            std::thread::sleep(Duration::from_millis(100));
            drain(&mut subs);
        }
        Ok::<_, Error>(ControlFlow::Continue(()))
    })?;

    let ref_answers: HashMap<u64, Quat> = subs
        .iter()
        .find(|s| s.0 == reference)
        .map(|s| s.2.by_seq.iter().map(|(k, v)| (*k, v.0)).collect())
        .unwrap_or_default();
    let mut per = std::collections::BTreeMap::new();
    println!(
        "\n{:<12} {:>8} {:>8} | {:>8} {:>8} {:>8} (° vs {reference}) | {:>8} {:>8} {:>8} (latency µs) | {:>7} {:>7} {:>7} (RMSE ° vs truth)",
        "estimator", "answers", "missing", "p50", "p99", "max", "p50", "p99", "max", "total", "head", "incl"
    );
    for (name, input, ans) in &subs {
        let mut lat = Stage::new("ingest publish -> attitude publish");
        let mut angles = Vec::new();
        let (mut tot, mut head, mut incl) = (Rms::default(), Rms::default(), Rms::default());
        for (seq, (q, l)) in &ans.by_seq {
            lat.record(*l);
            if let Some(r) = ref_answers.get(seq) {
                angles.push(q.angle_to(r).to_degrees());
            }
            if let Some(t) = truth.get(seq) {
                let (a, b, c) = broad_errors(&Q_NED_TO_ENU.mul(q), t);
                tot.push(a.to_degrees());
                head.push(b.to_degrees());
                incl.push(c.to_degrees());
            }
        }
        let missing = samples.saturating_sub(ans.by_seq.len() as u64);
        let (p50, p99, mx) = (
            pct(&mut angles, 0.5),
            pct(&mut angles, 0.99),
            pct(&mut angles, 1.0),
        );
        let us = |q: f64| lat.quantile(q) as f64 / 1000.0;
        println!(
            "{:<12} {:>8} {:>8} | {:>8.3} {:>8.3} {:>8.3}           | {:>8.1} {:>8.1} {:>8.1}              | {:>7.3} {:>7.3} {:>7.3}",
            name,
            ans.by_seq.len(),
            missing,
            p50,
            p99,
            mx,
            us(0.5),
            us(0.99),
            us(1.0),
            tot.value(),
            head.value(),
            incl.value()
        );
        per.insert(
            name.clone(),
            summary::Compared {
                answers: ans.by_seq.len() as u64,
                missing,
                duplicates: ans.duplicates,
                stale: ans.stale,
                rejected: input.validator.rejected(),
                angle_to_reference_deg: summary::Angles {
                    p50: num(p50),
                    p99: num(p99),
                    max: num(mx),
                    count: angles.len() as u64,
                },
                latency_ns: lat.summary(),
                truth: summary::TruthErrors {
                    samples: tot.count(),
                    total_rmse_deg: num(tot.value()),
                    heading_rmse_deg: num(head.value()),
                    inclination_rmse_deg: num(incl.value()),
                },
            },
        );
    }
    let report = summary::Compare {
        reference,
        samples,
        samples_with_truth: truth.len() as u64,
        estimators: per,
    };
    node.summary(&report, "")
}
