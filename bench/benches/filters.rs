//! Per-update cost of margbus's filters on recorded samples (BROAD trial 07, fast rotation,
//! 20 000 samples looped), concrete types (no dynamic dispatch).
//! `cargo bench -p margbus-bench --bench filters`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use margbus_bench::data_dir;
use margbus_filters::{afcf, ekf, Afcf, AttitudeFilter, Ekf};
use margbus_publisher::Row;
use std::hint::black_box;

fn bench_one<F: AttitudeFilter>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    mut f: F,
    rows: &[Row],
    dt: f64,
) {
    let mut k = 0;
    g.bench_function(name, |b| {
        b.iter(|| {
            let r = &rows[k];
            k = if k + 1 == rows.len() { 0 } else { k + 1 };
            black_box(f.update(
                black_box(&r.gyro_rad_s),
                black_box(&r.accel_m_s2),
                black_box(&r.mag_ut),
                dt,
            ))
        })
    });
}

fn per_update(c: &mut Criterion) {
    let rec = margbus_publisher::read_recording(
        &data_dir().join("broad/07_undisturbed_fast_rotation_B.csv"),
    )
    .expect("BROAD trial 07 in ../shared/data");
    let rows = &rec.rows[..20_000.min(rec.rows.len())];
    let dt = rows[1].t_s - rows[0].t_s;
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
    g.finish();
}

criterion_group!(benches, per_update);
criterion_main!(benches);
