//! `cost FILTER PRECISION UPDATES`: `UPDATES` updates of `afcf-plus`, `afcf` or `ekf` in
//! `f32` or `f64` over a synthetic 2 kHz motion (made beforehand, replayed in a loop), for an instruction counter (callgrind on
//! x86-64, qemu's execution log for aarch64: `bench/precision-cost.sh`). Two runs, N and 2N
//! updates, cancel the start-up. Prints a checksum so that nothing is optimised away.

use margbus_filters::{afcf, ekf, plus, Afcf, AfcfPlus, AttitudeFilter, Ekf, Real, Vec3};

fn run<R: Real>(mut f: impl AttitudeFilter<R>, n: usize) -> f64 {
    let dt = 0.0005;
    // 2 s of a slow tumble with a gyro bias, gravity and a 50 µT field, in body axes, made
    // before the count starts and replayed in a loop
    let rows: Vec<[Vec3<R>; 3]> = (0..4000)
        .map(|k| {
            let t = k as f64 * dt;
            let (s, c) = ((0.7 * t).sin(), (0.7 * t).cos());
            [
                Vec3::new(0.3 * s + 0.004, 0.2 * c - 0.003, 0.1).cast(),
                Vec3::new(1.2 * s, -1.2 * c, -9.7).cast(),
                Vec3::new(28.0 * c, 28.0 * s, 41.0).cast(),
            ]
        })
        .collect();
    let mut sum = 0.0;
    for k in 0..n {
        let [w, a, m] = &rows[k % rows.len()];
        let e = f.update(w, a, m, R::c(dt));
        sum += std::hint::black_box(e.q.w.to_f64());
    }
    sum
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [filter, precision, n] = args.as_slice() else {
        eprintln!("usage: cost afcf-plus|afcf|ekf f32|f64 UPDATES");
        std::process::exit(2);
    };
    let n: usize = n.parse().expect("UPDATES is a count");
    let ok = "the defaults are valid";
    let sum = match (filter.as_str(), precision.as_str()) {
        ("afcf-plus", "f64") => run(AfcfPlus::new(plus::Params::default()).expect(ok), n),
        ("afcf-plus", "f32") => run(
            AfcfPlus::<f32>::in_precision(plus::Params::default()).expect(ok),
            n,
        ),
        ("afcf", "f64") => run(Afcf::new(afcf::Params::default()).expect(ok), n),
        ("afcf", "f32") => run(
            Afcf::<f32>::in_precision(afcf::Params::default()).expect(ok),
            n,
        ),
        ("ekf", "f64") => run(Ekf::new(ekf::Params::default()).expect(ok), n),
        ("ekf", "f32") => run(
            Ekf::<f32>::in_precision(ekf::Params::default()).expect(ok),
            n,
        ),
        _ => {
            eprintln!("cost: unknown filter {filter} or precision {precision}");
            std::process::exit(2);
        }
    };
    println!("{filter}/{precision}: {n} updates, checksum {sum:.6}");
}
