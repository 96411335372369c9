//! The gated EKF says which blocks it skipped, whichever combination it is.

use margbus_filters::{ekf, AttitudeFilter, Ekf, Flags, Vec3};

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

#[test]
fn both_blocks_beyond_the_gate_are_both_flagged() {
    let mut f = started();
    // |f| = 1.5 g and |h| = 1.5 B0: both norm errors 0.5 >= e2
    let e = f.update(
        &Vec3::zeros(),
        &Vec3::new(0.0, 0.0, -14.7),
        &Vec3::new(43.0, 0.0, 61.4),
        0.01,
    );
    assert!(
        e.flags.contains(Flags::ACC_REJECTED),
        "{:?}",
        e.flags.names().collect::<Vec<_>>()
    );
    assert!(
        e.flags.contains(Flags::MAG_REJECTED),
        "{:?}",
        e.flags.names().collect::<Vec<_>>()
    );
    assert_eq!((e.mu_a, e.mu_m), (0.0, 0.0));
}

#[test]
fn a_rejected_field_alone_is_flagged_and_the_tilt_still_used() {
    let mut f = started();
    let e = f.update(
        &Vec3::zeros(),
        &Vec3::new(0.0, 0.0, -9.80665),
        &Vec3::new(43.0, 0.0, 61.4),
        0.01,
    );
    assert!(!e.flags.contains(Flags::ACC_REJECTED) && e.flags.contains(Flags::MAG_REJECTED));
    assert_eq!((e.mu_a, e.mu_m), (1.0, 0.0));
    assert!(e.flags.contains(Flags::HEADING_VALID));
}
