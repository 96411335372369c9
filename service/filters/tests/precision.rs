//! f32 against f64: the same filters, one source, in both precisions. The golden AFCF
//! vectors in f32 within a tolerance derived from f32's epsilon; afcf-plus and the EKF in f32
//! within 0.02° of themselves in f64 on the golden inputs.

mod common;

use common::Table;
use margbus_filters::afcf::Params;
use margbus_filters::{afcf, ekf, plus, Afcf, AfcfPlus, AttitudeFilter, Ekf, Quat, Real, Vec3};

const COLS: [[&str; 3]; 3] = [["gx", "gy", "gz"], ["fx", "fy", "fz"], ["hx", "hy", "hz"]];

/// The golden rows' inputs in `R`.
fn inputs<R: Real>(t: &Table, r: usize) -> [Vec3<R>; 3] {
    COLS.map(|c| {
        Vec3::new(
            R::c(t.get(r, c[0])),
            R::c(t.get(r, c[1])),
            R::c(t.get(r, c[2])),
        )
    })
}

fn widen<R: Real>(q: Quat<R>) -> Quat {
    Quat::from_array(q.to_array().map(|x| x.to_f64()))
}

/// The golden AFCF tolerance in f32: the filter's memory (1/μ = 100 samples at the golden
/// gain 0.01) times 16 ulp of a component below 1 (2⁻²⁴) per update. Rounding carried over
/// decays by 1 − μ per sample, so up to 16 ulp per update add up to at most 16 ulp / μ.
const GOLDEN_TOL_F32: f64 = 100.0 * 16.0 / 16_777_216.0;

#[test]
fn afcf_in_f32_reproduces_golden_100hz_within_its_rounding() {
    let t = Table::read("golden/golden_100hz.csv");
    let p = Params {
        mu_a0: 0.01,
        mu_m0: 0.01,
        scale_with_dt: false,
        ..Params::spec()
    };
    for p in [p, p.fcf()] {
        let column = if p.switching { "afcf" } else { "fcf" };
        let mut f = Afcf::<f32>::in_precision(p).unwrap();
        let mut worst: f64 = 0.0;
        for r in 0..t.rows.len() {
            let [w, a, m] = inputs::<f32>(&t, r);
            let q = widen(f.update(&w, &a, &m, 0.01).q).to_array();
            let g = t.quat(r, &format!("{column}_q")).to_array();
            for i in 0..4 {
                worst = worst.max((q[i] - g[i]).abs());
            }
        }
        eprintln!("{column} in f32: worst component difference {worst:e}");
        assert!(
            worst <= GOLDEN_TOL_F32,
            "{column}: {worst:e} > {GOLDEN_TOL_F32:e}"
        );
    }
}

/// The largest angle (degrees) between the f32 and the f64 run of the same filter over the
/// golden inputs at 100 Hz.
fn f32_against_f64(
    mut f64_: Box<dyn AttitudeFilter>,
    mut f32_: Box<dyn AttitudeFilter<f32>>,
) -> f64 {
    let t = Table::read("golden/golden_100hz.csv");
    let mut worst: f64 = 0.0;
    for r in 0..t.rows.len() {
        let [w, a, m] = inputs::<f64>(&t, r);
        let e64 = f64_.update(&w, &a, &m, 0.01);
        let [w, a, m] = inputs::<f32>(&t, r);
        let e32 = f32_.update(&w, &a, &m, 0.01);
        let d = e64.q.angle_to(&widen(e32.q)).to_degrees();
        worst = worst.max(d);
        assert_eq!(e64.flags, e32.flags, "row {r}: the flags differ");
    }
    eprintln!("f32 within {worst:.6}° of f64");
    worst
}

#[test]
fn afcf_plus_in_f32_stays_within_a_fiftieth_of_a_degree_of_f64() {
    let d = f32_against_f64(
        Box::new(AfcfPlus::new(plus::Params::default()).unwrap()),
        Box::new(AfcfPlus::<f32>::in_precision(plus::Params::default()).unwrap()),
    );
    assert!(d < 0.02, "{d}°");
}

#[test]
fn the_ekf_in_f32_stays_within_a_fiftieth_of_a_degree_of_f64() {
    let d = f32_against_f64(
        Box::new(Ekf::new(ekf::Params::default()).unwrap()),
        Box::new(Ekf::<f32>::in_precision(ekf::Params::default()).unwrap()),
    );
    assert!(d < 0.02, "{d}°");
}

#[test]
fn afcf_in_f32_stays_within_a_fiftieth_of_a_degree_of_f64() {
    let d = f32_against_f64(
        Box::new(Afcf::new(afcf::Params::default()).unwrap()),
        Box::new(Afcf::<f32>::in_precision(afcf::Params::default()).unwrap()),
    );
    assert!(d < 0.02, "{d}°");
}
