//! The gated EKF says which blocks it skipped, whichever combination it is.

use margbus_filters::{ekf, AttitudeFilter, Ekf, Estimate, Flags, Vec3};

fn started() -> Ekf {
    let mut f = Ekf::new(ekf::Params {
        mag_dip_rad: Some(55f64.to_radians()),
        ..ekf::Params::default()
    })
    .unwrap();
    let (g, b) = (9.80665, 50.0);
    let h = Vec3::new(
        b * 55f64.to_radians().cos(),
        0.0,
        b * 55f64.to_radians().sin(),
    );
    f.update(&Vec3::zeros(), &Vec3::new(0.0, 0.0, -g), &h, 0.01);
    f
}

/// The started EKF's next step with specific force `(0, 0, f_z)` and the field at 1.5 B0.
fn with_a_field_of_1_5_b0(f_z: f64) -> Estimate {
    let h = Vec3::new(43.0, 0.0, 61.4);
    started().update(&Vec3::zeros(), &Vec3::new(0.0, 0.0, f_z), &h, 0.01)
}

#[test]
fn both_blocks_beyond_the_gate_are_both_flagged() {
    // |f| = 1.5 g and |h| = 1.5 B0: both norm errors 0.5 >= e2
    let e = with_a_field_of_1_5_b0(-14.7);
    let names = e.flags.names().collect::<Vec<_>>();
    assert!(e.flags.contains(Flags::ACC_REJECTED), "{names:?}");
    assert!(e.flags.contains(Flags::MAG_REJECTED), "{names:?}");
    assert_eq!((e.mu_a, e.mu_m), (0.0, 0.0));
}

#[test]
fn a_rejected_field_alone_is_flagged_and_the_tilt_still_used() {
    let e = with_a_field_of_1_5_b0(-9.80665);
    assert!(!e.flags.contains(Flags::ACC_REJECTED) && e.flags.contains(Flags::MAG_REJECTED));
    assert_eq!((e.mu_a, e.mu_m), (1.0, 0.0));
    assert!(e.flags.contains(Flags::HEADING_VALID));
}
