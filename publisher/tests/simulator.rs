//! The simulator's truth is self-consistent: its rates integrate to its attitude, and a
//! noiseless accelerometer at rest reads gravity as specific force.

use margbus_filters::math::DEG;
use margbus_filters::{Quat, Vec3};
use margbus_publisher::sim::{truth, Scenario, SimConfig, Simulator, G};

#[test]
fn body_rates_integrate_to_the_true_attitude() {
    for scenario in [Scenario::Swing, Scenario::Spin] {
        let (mut q, _) = truth(scenario, 0.0);
        let dt = 1e-4;
        for k in 0..100_000 {
            // midpoint rate, exact rotation step
            let w = truth(scenario, (k as f64 + 0.5) * dt).1;
            let n = w.norm();
            let dq = Quat::from_axis_angle(&(w / n), n * dt);
            q = q.mul(&dq).normalize();
        }
        let (q10, _) = truth(scenario, 10.0);
        let err = q.angle_to(&q10) / DEG;
        assert!(err < 0.01, "{scenario:?}: {err} deg after 10 s");
    }
}

#[test]
fn accelerometer_at_rest_level_reads_minus_g_on_z_down() {
    let cfg = SimConfig {
        scenario: Scenario::Rest,
        noise: false,
        gyro_bias: false,
        lever_arm_m: Vec3::zeros(),
        ..SimConfig::default()
    };
    let s = Simulator::new(cfg).next().unwrap();
    // specific force = C_gb (0 - g e3): along -z in nav, rotated into the body
    let expected = s.q_true.rotate_inv(&Vec3::new(0.0, 0.0, -G));
    assert!((s.accel_m_s2 - expected).norm() < 1e-12);
    assert!(s.gyro_rad_s.norm() < 1e-12);
    assert!((s.mag_ut.norm() - 50.0).abs() < 1e-9);
}

#[test]
fn noise_matches_the_configured_density() {
    let cfg = SimConfig {
        scenario: Scenario::Rest,
        gyro_bias: false,
        rate_hz: 1000.0,
        ..SimConfig::default()
    };
    let clean = Simulator::new(SimConfig {
        noise: false,
        ..cfg
    });
    let n = 20_000;
    let var = Simulator::new(cfg)
        .zip(clean)
        .take(n)
        .map(|(a, b)| (a.mag_ut.x - b.mag_ut.x).powi(2))
        .sum::<f64>()
        / n as f64;
    let want = 0.02 * 1000f64.sqrt();
    assert!(
        (var.sqrt() / want - 1.0).abs() < 0.05,
        "{} vs {want}",
        var.sqrt()
    );
}

#[test]
fn same_seed_same_samples() {
    let a: Vec<_> = Simulator::new(SimConfig::default()).take(100).collect();
    let b: Vec<_> = Simulator::new(SimConfig::default()).take(100).collect();
    assert_eq!(a, b);
}
