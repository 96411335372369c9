//! Per-update cost of margbus's filters and the peer crates a user would pick instead
//! (ahrs Madgwick and Mahony, imu-fusion, vqf-rs), on the same recorded samples (BROAD trial
//! 07, fast rotation, 20 000 samples looped) in one run, concrete types (no dynamic dispatch),
//! and margbus's in f32 too.
//! Prints a table of the medians and their ratios to AFCF and to VQF after criterion's own
//! output.
//! `cargo bench -p margbus-cost`

use criterion::{criterion_group, Criterion, Throughput};
use margbus_bench::{data_dir, peers};
use margbus_filters::{afcf, ekf, plus, Afcf, AfcfPlus, AttitudeFilter, Ekf, Real, Vec3};
use margbus_publisher::Row;
use std::hint::black_box;

fn bench_one<R: Real, F: AttitudeFilter<R>>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    mut f: F,
    rows: &[[Vec3<R>; 3]],
    dt: f64,
) {
    let mut k = 0;
    let dt = R::c(dt);
    g.bench_function(name, |b| {
        b.iter(|| {
            let [w, a, m] = &rows[k];
            k = if k + 1 == rows.len() { 0 } else { k + 1 };
            black_box(f.update(black_box(w), black_box(a), black_box(m), dt))
        })
    });
}

/// The rows' gyro, specific force and field in `R` (f32: as an f32 board would read them).
fn inputs<R: Real>(rows: &[Row]) -> Vec<[Vec3<R>; 3]> {
    rows.iter()
        .map(|r| [r.gyro_rad_s.cast(), r.accel_m_s2.cast(), r.mag_ut.cast()])
        .collect()
}

fn per_update(c: &mut Criterion) {
    let rec = margbus_publisher::read_recording(
        &data_dir().join("broad/07_undisturbed_fast_rotation_B.csv"),
    )
    .expect("BROAD trial 07 in ../shared/data");
    let recorded = &rec.rows[..20_000.min(rec.rows.len())];
    let dt = recorded[1].t_s - recorded[0].t_s;
    let rows = &inputs::<f64>(recorded);
    let rows32 = &inputs::<f32>(recorded);
    let mut g = c.benchmark_group("update");
    g.throughput(Throughput::Elements(1));
    bench_one(
        &mut g,
        "afcf",
        Afcf::new(afcf::Params::default()).unwrap(),
        rows,
        dt,
    );
    bench_one(
        &mut g,
        "fcf",
        Afcf::new(afcf::Params::default().fcf()).unwrap(),
        rows,
        dt,
    );
    bench_one(
        &mut g,
        "ekf",
        Ekf::new(ekf::Params::default()).unwrap(),
        rows,
        dt,
    );
    bench_one(
        &mut g,
        "afcf-plus",
        margbus_filters::plus::AfcfPlus::new(margbus_filters::plus::Params::default()).unwrap(),
        rows,
        dt,
    );
    // its worst update: the slow stage (magnetometer, rest detector), which runs every 20 ms,
    // here on every sample
    bench_one(
        &mut g,
        "afcf-plus-every-sample",
        margbus_filters::plus::AfcfPlus::new(margbus_filters::plus::Params {
            slow_period_s: 0.0,
            ..Default::default()
        })
        .unwrap(),
        rows,
        dt,
    );
    // the same sources in single precision (the Cortex-M4F's, bench/cortex-m4)
    bench_one(
        &mut g,
        "afcf-f32",
        Afcf::<f32>::in_precision(afcf::Params::default()).unwrap(),
        rows32,
        dt,
    );
    bench_one(
        &mut g,
        "ekf-f32",
        Ekf::<f32>::in_precision(ekf::Params::default()).unwrap(),
        rows32,
        dt,
    );
    bench_one(
        &mut g,
        "afcf-plus-f32",
        AfcfPlus::<f32>::in_precision(plus::Params::default()).unwrap(),
        rows32,
        dt,
    );
    bench_one(&mut g, "madgwick", peers::Madgwick::new(dt), rows, dt);
    bench_one(&mut g, "mahony", peers::Mahony::new(dt), rows, dt);
    bench_one(&mut g, "fusion", peers::Fusion::new(dt), rows, dt);
    bench_one(&mut g, "vqf", peers::Vqf::new(dt), rows, dt);
    g.finish();
}

/// criterion's latest estimate for `update/<name>` on disk: (median, lower, upper) ns. A
/// filtered run (`-- "update/afcf"`) leaves the others' earlier estimates in the table.
fn median(name: &str) -> Option<(f64, f64, f64)> {
    let dir = std::env::var("CARGO_TARGET_DIR")
        .unwrap_or_else(|_| format!("{}/../../target", env!("CARGO_MANIFEST_DIR")));
    let p = format!("{dir}/criterion/update/{name}/new/estimates.json");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(p).ok()?).ok()?;
    let m = &v["median"];
    Some((
        m["point_estimate"].as_f64()?,
        m["confidence_interval"]["lower_bound"].as_f64()?,
        m["confidence_interval"]["upper_bound"].as_f64()?,
    ))
}

fn table() {
    let names = [
        "afcf",
        "fcf",
        "ekf",
        "afcf-plus",
        "afcf-plus-every-sample",
        "afcf-f32",
        "ekf-f32",
        "afcf-plus-f32",
        "madgwick",
        "mahony",
        "fusion",
        "vqf",
    ];
    let Some((afcf, ..)) = median("afcf") else {
        return;
    };
    let vqf = median("vqf").map_or(f64::NAN, |v| v.0);
    println!("\n| filter | ns/update (median) | 95% interval | ratio to AFCF | ratio to VQF |");
    println!("|---|---:|---:|---:|---:|");
    for n in names {
        if let Some((m, lo, hi)) = median(n) {
            println!(
                "| {n} | {m:.1} | {lo:.1}–{hi:.1} | {:.2} | {:.2} |",
                m / afcf,
                m / vqf
            );
        }
    }
}

criterion_group!(benches, per_update);

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    table();
}
