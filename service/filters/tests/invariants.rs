//! SPEC §11.1 invariants on random inputs (proptest), and robustness to garbage input.

use margbus_filters::afcf::{self, Params};
use margbus_filters::ekf::{self, measure, omega_matrix};
use margbus_filters::markley::{markley, markley_dynamic_ref, Branch};
use margbus_filters::{Afcf, AttitudeFilter, Ekf, Quat, Vec3};
use nalgebra::{Matrix3, Vector4};
use proptest::prelude::*;

fn unit_q() -> impl Strategy<Value = Quat> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64)
        .prop_filter("non-degenerate", |(a, b, c, d)| {
            a * a + b * b + c * c + d * d > 0.01
        })
        .prop_map(|(a, b, c, d)| Quat::new(a, b, c, d).normalize())
}

fn vec3(r: f64) -> impl Strategy<Value = Vec3> {
    (-r..r, -r..r, -r..r).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn unit_v() -> impl Strategy<Value = Vec3> {
    vec3(1.0)
        .prop_filter("non-degenerate", |v| v.norm() > 0.1)
        .prop_map(|v| v.normalize())
}

fn qv(q: &Quat) -> Vector4<f64> {
    Vector4::new(q.w, q.x, q.y, q.z)
}

/// The SVD solution of Wahba's problem: the C (nav → body) minimising Σ s_i |b_i − C r_i|².
fn wahba(b: [Vec3; 2], r: [Vec3; 2], s: [f64; 2]) -> Matrix3<f64> {
    let m = s[0] * b[0] * r[0].transpose() + s[1] * b[1] * r[1].transpose();
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let d = (u.determinant() * vt.determinant()).signum();
    u * Matrix3::from_diagonal(&Vec3::new(1.0, 1.0, d)) * vt
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn omega_q_equals_q_times_w_equals_xi_w(q in unit_q(), w in vec3(10.0)) {
        let a = q.omega_mul(&w);
        let b = q.mul(&Quat::new(0.0, w.x, w.y, w.z));
        let c = q.xi() * w;
        let d = omega_matrix(&w) * qv(&q);
        for i in 0..4 {
            prop_assert!((qv(&a)[i] - qv(&b)[i]).abs() < 1e-12);
            prop_assert!((qv(&a)[i] - c[i]).abs() < 1e-12);
            prop_assert!((qv(&a)[i] - d[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn c_gb_transpose_rotates_like_the_sandwich_product(q in unit_q(), v in vec3(10.0)) {
        let s = q.mul(&Quat::new(0.0, v.x, v.y, v.z)).mul(&q.conj());
        let r = q.c_gb().transpose() * v;
        prop_assert!((r - s.vector()).norm() < 1e-12);
        prop_assert!(s.w.abs() < 1e-12);
        prop_assert!((q.gravity_body() - q.c_gb() * Vec3::z()).norm() < 1e-12);
    }

    #[test]
    fn euler_round_trip(r in -3.1..3.1f64, p in -1.5..1.5f64, y in -3.1..3.1f64) {
        let e = Quat::from_euler(r, p, y).to_euler();
        prop_assert!((e[0] - r).abs() < 1e-9 && (e[1] - p).abs() < 1e-9 && (e[2] - y).abs() < 1e-9);
    }

    #[test]
    fn projector_is_symmetric_orthogonal_and_keeps_consistent_q(q in unit_q(), p in unit_q()) {
        let a = q.gravity_body();
        // W_a = 2P - I: build its matrix column by column from the projector
        let mut w = nalgebra::Matrix4::<f64>::zeros();
        for j in 0..4 {
            let mut e = [0.0; 4];
            e[j] = 1.0;
            let c = qv(&afcf::project(&a, &Quat::from_array(e))) * 2.0 - Vector4::from(e);
            w.set_column(j, &c);
        }
        prop_assert!((w - w.transpose()).norm() < 1e-12, "symmetric");
        prop_assert!((w * w - nalgebra::Matrix4::identity()).norm() < 1e-12, "W_a^2 = I");
        prop_assert!((w * qv(&q) - qv(&q)).norm() < 1e-12, "W_a q = q for a = g_b(q)");
        let pp = afcf::project(&a, &p);
        prop_assume!(pp.norm() > 1e-3);
        prop_assert!((pp.normalize().gravity_body() - a).norm() < 1e-12, "g_b(P(a) p) = a");
    }

    #[test]
    fn markley_is_exact_on_consistent_pairs(q in unit_q(), r2 in unit_v()) {
        let r1 = Vec3::z();
        prop_assume!(r1.cross(&r2).norm() > 1e-3);
        let c = q.c_gb();
        let sol = markley([&(c * r1), &(c * r2)], [&r1, &r2], [0.5, 0.5]).unwrap();
        prop_assert!(sol.q.angle_to(&q) < 1e-7);
        prop_assert!((sol.q.norm() - 1.0).abs() < 1e-12);
    }

    /// With very unequal weights the optimum is flat along one axis (the attitude profile
    /// matrix's second singular value ~ the small weight), so there both solvers agree on the
    /// loss, not on the DCM to 1e-9: see the next property.
    #[test]
    fn markley_equals_the_svd_wahba_solution_on_noisy_weighted_pairs(
        q in unit_q(), r2 in unit_v(), n1 in vec3(0.2), n2 in vec3(0.2), s1 in 0.05..0.95f64
    ) {
        let r1 = Vec3::z();
        prop_assume!(r1.cross(&r2).norm() > 0.1);
        let c = q.c_gb();
        let (b1, b2) = ((c * r1 + n1).normalize(), (c * r2 + n2).normalize());
        prop_assume!(b1.cross(&b2).norm() > 0.1);
        let sol = markley([&b1, &b2], [&r1, &r2], [s1, 1.0 - s1]).unwrap();
        let w = wahba([b1, b2], [r1, r2], [s1, 1.0 - s1]);
        prop_assert!((sol.q.c_gb() - w).norm() < 1e-9, "DCM differs by {}", (sol.q.c_gb() - w).norm());
    }

    #[test]
    fn markley_loss_is_never_above_the_svd_optimum(
        q in unit_q(), r2 in unit_v(), n1 in vec3(0.3), n2 in vec3(0.3), s1 in 1e-6..(1.0 - 1e-6)
    ) {
        let r1 = Vec3::z();
        prop_assume!(r1.cross(&r2).norm() > 0.1);
        let c = q.c_gb();
        let (b1, b2) = ((c * r1 + n1).normalize(), (c * r2 + n2).normalize());
        prop_assume!(b1.cross(&b2).norm() > 0.1);
        let s2 = 1.0 - s1;
        let sol = markley([&b1, &b2], [&r1, &r2], [s1, s2]).unwrap();
        let loss = |m: &Matrix3<f64>| s1 * (b1 - m * r1).norm_squared() + s2 * (b2 - m * r2).norm_squared();
        let w = wahba([b1, b2], [r1, r2], [s1, s2]);
        prop_assert!(loss(&sol.q.c_gb()) <= loss(&w) + 1e-14);
    }

    #[test]
    fn dynamic_reference_markley_equals_the_general_form(q in unit_q(), m in unit_v()) {
        let a = q.gravity_body();
        let m_d = a.dot(&m);
        let s2 = 1.0 - m_d * m_d;
        prop_assume!(s2 > 1e-4);
        let r2 = Vec3::new(s2.sqrt(), 0.0, m_d);
        let g = markley([&a, &m], [&Vec3::z(), &r2], [0.5, 0.5]).unwrap();
        let f = markley_dynamic_ref(&a, &m, s2.sqrt(), m_d, 0.5, 0.5).unwrap();
        prop_assert_eq!(g.branch, f.branch);
        prop_assert_eq!(g.rotated, f.rotated);
        for i in 0..4 {
            prop_assert!((g.q.to_array()[i] - f.q.to_array()[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn magnetometer_stage_never_changes_the_tilt(
        q in unit_q(), w in vec3(3.0), f in vec3(20.0), h in vec3(60.0)
    ) {
        prop_assume!(f.norm() > 1.0 && h.norm() > 1.0);
        let p = Params { mu_m0: 0.3, scale_with_dt: false, ..Params::spec() };
        for params in [p, p.fcf()] {
            let mut with_mag = Afcf::new(params).unwrap();
            with_mag.set_state(afcf::State { q, acc_init: true, mag_init: true, m0: Some(h.norm()) });
            let mut without = with_mag.clone();
            let a = with_mag.update(&w, &f, &h, 0.01);
            let b = without.update(&w, &f, &Vec3::zeros(), 0.01); // stage skipped: q = q_awc
            // Exact in exact arithmetic (the blend stays in P(a_hat)'s subspace). In f64 the
            // closed form's rounding grows with the rotation angle: measured worst over 2e5
            // random states 7e-16 near identity, 2.6e-12 beyond 120 deg.
            prop_assert!((a.q.gravity_body() - b.q.gravity_body()).norm() < 1e-11);
        }
    }

    #[test]
    fn ekf_jacobian_matches_central_differences(q in unit_q(), v in unit_v()) {
        let (_, j) = measure(&q, &v);
        let h = 1e-6;
        for i in 0..4 {
            let mut qp = q.to_array();
            let mut qm = q.to_array();
            qp[i] += h;
            qm[i] -= h;
            // C_g^b(q) v as a polynomial in q (no normalisation), as the EKF linearises it
            let fp = Quat::from_array(qp).c_gb() * v;
            let fm = Quat::from_array(qm).c_gb() * v;
            let num = (fp - fm) / (2.0 * h);
            prop_assert!((num - j.column(i)).norm() < 1e-8, "column {}", i);
        }
    }
}

#[test]
fn markley_properties_exercise_both_branches_and_the_guard() {
    let mut rng = margbus_rng(7);
    let (mut neg, mut rot, n) = (0, 0, 2000);
    for _ in 0..n {
        let q = Quat::new(rng(), rng(), rng(), rng()).normalize();
        let r2 = Vec3::new(rng(), rng(), rng()).normalize();
        let c = q.c_gb();
        if let Some(s) = markley([&(c * Vec3::z()), &(c * r2)], [&Vec3::z(), &r2], [0.5, 0.5]) {
            neg += (s.branch == Branch::AlphaNegative) as usize;
            rot += s.rotated as usize;
        }
    }
    assert!(
        neg > n / 10 && rot > n / 10,
        "alpha<0 {neg}, guard {rot} of {n}"
    );
}

/// A small deterministic generator in (-1, 1), for tests that count cases.
fn margbus_rng(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

/// 10^5 garbage samples: NaN, ±inf, 0, ±1e30, tiny, huge rates, bad dt. The filters never
/// panic and never output a non-finite or non-unit quaternion.
#[test]
fn garbage_input_never_yields_a_bad_quaternion() {
    let mut rng = margbus_rng(42);
    let mut pick = move || {
        let u = rng();
        let k = ((u + 1.0) * 6.0) as u32;
        match k {
            0 => f64::NAN,
            1 => f64::INFINITY,
            2 => f64::NEG_INFINITY,
            3 => 0.0,
            4 => 1e30 * u.signum(),
            5 => 1e-300 * u,
            6 => 1e200 * u,
            _ => 20.0 * rng(),
        }
    };
    let mut filters: Vec<Box<dyn AttitudeFilter>> = vec![
        Box::new(Afcf::new(Params::default()).unwrap()),
        Box::new(
            margbus_filters::plus::AfcfPlus::new(margbus_filters::plus::Params::default()).unwrap(),
        ),
        Box::new(Afcf::new(Params::spec().fcf()).unwrap()),
        Box::new(
            Afcf::new(Params {
                acc_on: afcf::AccOn::Pred,
                gyro_mode: afcf::GyroMode::Exact,
                ..Params::paper()
            })
            .unwrap(),
        ),
        Box::new(Ekf::new(ekf::Params::default()).unwrap()),
        Box::new(
            Ekf::new(ekf::Params {
                gated: false,
                init: ekf::Init::Cold,
                ..ekf::Params::default()
            })
            .unwrap(),
        ),
    ];
    for k in 0..100_000 {
        let mut v = || Vec3::new(pick(), pick(), pick());
        let (w, f, h) = (v(), v(), v());
        let dt = match k % 7 {
            0 => pick(),
            1 => -0.01,
            2 => 0.0,
            _ => 0.01,
        };
        for flt in filters.iter_mut() {
            let e = flt.update(&w, &f, &h, dt);
            assert!(
                e.q.is_finite() && (e.q.norm() - 1.0).abs() < 1e-9,
                "sample {k}: {:?} from w {w:?} f {f:?} h {h:?} dt {dt}",
                e.q
            );
        }
        if k % 10_000 == 0 {
            filters.iter_mut().for_each(|f| f.reset());
        }
    }
}
