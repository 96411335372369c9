//! SPEC §3 calibration on a synthetic session with known sensor errors: the session state
//! machine recovers them (accelerometer residual ≤ 2 mg, gyro bias within 0.02 deg/s,
//! magnetometer norm residual ≤ 1 %), and refuses what it should, with the reason.

use margbus_filters::calib::{
    classify_face, fit_ellipsoid, CalibError, Calibration, EllipsoidLimits, Event, Face, Session,
    SessionConfig, Thresholds,
};
use margbus_filters::math::DEG;
use margbus_filters::{Quat, Vec3};
use margbus_publisher::calsim::{face_attitude, SensorErrors};
use margbus_publisher::sim::{Rng, G};

const RATE: f64 = 100.0;
const B0: f64 = 50.0; // µT

/// The injected errors (the simulated calibration session's, `calsim::SensorErrors`), read
/// with or without noise.
struct Sensor {
    e: SensorErrors,
    rng: Rng,
    noise: bool,
}

impl Sensor {
    fn new(noise: bool) -> Self {
        Sensor {
            e: SensorErrors::injected(),
            rng: Rng::new(11),
            noise,
        }
    }

    fn field_ned() -> Vec3 {
        Vec3::new(B0 * (55.0 * DEG).cos(), 0.0, B0 * (55.0 * DEG).sin())
    }

    /// Raw readings at attitude `q` (body → NED) turning at `yaw_rate` about the vertical.
    fn read(&mut self, q: &Quat, yaw_rate: f64) -> (Vec3, Vec3, Vec3) {
        let f = q.rotate_inv(&Vec3::new(0.0, 0.0, -G));
        let m = q.rotate_inv(&Self::field_ned());
        let w = q.rotate_inv(&Vec3::new(0.0, 0.0, yaw_rate));
        let (na, ng, nm) = if self.noise {
            (
                self.rng.normal3(0.04),
                self.rng.normal3(0.1 * DEG),
                self.rng.normal3(0.2),
            )
        } else {
            (Vec3::zeros(), Vec3::zeros(), Vec3::zeros())
        };
        let e = &self.e;
        (
            w + e.gyro_bias + ng,
            e.accel_s * f + e.accel_b + na,
            e.mag_soft * m + e.mag_hard + nm,
        )
    }
}

/// Plays `faces` as an operator would: hold the face still until the session accepts it
/// (or says it has it already; at most 10 s), then turn about the vertical at 90 deg/s
/// through `turn_deg` or until the session reports the turn complete.
fn play(
    session: &mut Session<4096>,
    sensor: &mut Sensor,
    faces: &[Face],
    turn_deg: f64,
) -> Vec<Event> {
    let dt = 1.0 / RATE;
    let mut events = Vec::new();
    let mut push = |q: &Quat, rate: f64, s: &mut Session<4096>, sensor: &mut Sensor| {
        let (w, a, m) = sensor.read(q, rate);
        let e = s.push(&w, &a, &m, dt);
        if !matches!(e, Event::Collecting { .. } | Event::Turning { .. }) {
            events.push(e);
        }
        e
    };
    for &face in faces {
        let q0 = face_attitude(face);
        let mut accepted = false;
        for _ in 0..(10.0 * RATE) as usize {
            match push(&q0, 0.0, session, sensor) {
                Event::FaceAccepted(_) => {
                    accepted = true;
                    break;
                }
                Event::FaceAlreadySeen(_) => break,
                _ => {}
            }
        }
        if !accepted {
            continue;
        }
        let rate = 90.0 * DEG;
        for k in 0..(turn_deg / 90.0 * RATE) as usize {
            let q = Quat::from_axis_angle(&Vec3::z(), rate * (k as f64 + 0.5) * dt).mul(&q0);
            if matches!(
                push(&q, rate, session, sensor),
                Event::TurnComplete { .. } | Event::Complete(_)
            ) {
                break;
            }
        }
    }
    events
}

fn config() -> SessionConfig {
    SessionConfig {
        b_ref: B0,
        ..SessionConfig::default()
    }
}

fn complete(events: &[Event]) -> Option<Result<Calibration, CalibError>> {
    events.iter().find_map(|e| match e {
        Event::Complete(r) => Some(*r),
        _ => None,
    })
}

#[test]
fn six_face_session_recovers_the_injected_errors() {
    let mut sensor = Sensor::new(true);
    let mut s = Session::<4096>::new(config());
    let events = play(&mut s, &mut sensor, &Face::ALL, 370.0);
    for f in Face::ALL {
        assert!(
            events.contains(&Event::FaceAccepted(f)),
            "{} accepted",
            f.name()
        );
    }
    let cal = complete(&events)
        .expect("session completes")
        .expect("calibration accepted");

    // accelerometer: residual over static attitudes well beyond the six faces
    let mut clean = Sensor::new(false);
    let mut worst_mg: f64 = 0.0;
    let mut rng = Rng::new(5);
    for _ in 0..200 {
        let q = Quat::new(rng.normal(), rng.normal(), rng.normal(), rng.normal()).normalize();
        let (_, raw, _) = clean.read(&q, 0.0);
        let truth = q.rotate_inv(&Vec3::new(0.0, 0.0, -G));
        worst_mg = worst_mg.max((cal.accel.apply(&raw) - truth).norm() / G * 1000.0);
    }
    eprintln!(
        "accel residual {worst_mg:.3} mg, face residual {:.3} mg",
        cal.accel_residual / G * 1000.0
    );
    assert!(worst_mg <= 2.0, "accelerometer residual {worst_mg} mg");

    let gyro_err = (cal.gyro_bias - sensor.e.gyro_bias).amax() / DEG;
    eprintln!("gyro bias error {gyro_err:.4} deg/s");
    assert!(gyro_err <= 0.02, "gyro bias off by {gyro_err} deg/s");

    let mut worst_rel: f64 = 0.0;
    for _ in 0..200 {
        let q = Quat::new(rng.normal(), rng.normal(), rng.normal(), rng.normal()).normalize();
        let (_, _, raw) = clean.read(&q, 0.0);
        worst_rel = worst_rel.max((cal.mag.apply(&raw).norm() / B0 - 1.0).abs());
    }
    eprintln!(
        "mag norm residual {:.3} % (fit {:.3} %)",
        worst_rel * 100.0,
        cal.mag.quality.residual * 100.0
    );
    assert!(worst_rel <= 0.01 && cal.mag.quality.residual <= 0.01);
    assert_eq!(cal.mag.m0, B0);
}

#[test]
fn an_accepted_face_is_reported_when_shown_again() {
    let mut sensor = Sensor::new(true);
    let mut s = Session::<4096>::new(config());
    let plus_z = Face { axis: 2, up: true };
    let events = play(&mut s, &mut sensor, &[plus_z, plus_z], 370.0);
    assert!(events.contains(&Event::FaceAccepted(plus_z)));
    assert!(
        events.contains(&Event::FaceAlreadySeen(plus_z)),
        "{events:?}"
    );
    assert_eq!(s.faces_mask().count_ones(), 1);
}

#[test]
fn a_missing_face_is_refused_and_named() {
    let mut sensor = Sensor::new(true);
    let mut s = Session::<4096>::new(config());
    let five: Vec<Face> = Face::ALL.into_iter().filter(|f| f.name() != "-Y").collect();
    let events = play(&mut s, &mut sensor, &five, 370.0);
    assert!(complete(&events).is_none());
    let err = s.solve().unwrap_err();
    assert!(matches!(err, CalibError::MissingFaces { .. }));
    assert_eq!(err.to_string(), "faces missing: -Y");
    assert_eq!(
        s.missing_faces().collect::<Vec<_>>(),
        vec![Face { axis: 1, up: false }]
    );
}

#[test]
fn a_moving_static_face_is_not_accepted() {
    let mut sensor = Sensor::new(true);
    let mut s = Session::<4096>::new(config());
    let q0 = face_attitude(Face { axis: 2, up: false });
    let mut events = Vec::new();
    for k in 0..400 {
        // rocking by ±5 deg at 1 Hz: not still
        let roll = 5.0 * DEG * (std::f64::consts::TAU * k as f64 / RATE).sin();
        let q = q0.mul(&Quat::from_axis_angle(&Vec3::x(), roll));
        let (w, a, m) = sensor.read(&q, 0.0);
        let w = w + Vec3::x()
            * 5.0
            * DEG
            * std::f64::consts::TAU
            * (std::f64::consts::TAU * k as f64 / RATE).cos();
        events.push(s.push(&w, &a, &m, 1.0 / RATE));
    }
    assert!(events.contains(&Event::NotStill));
    assert!(!events.iter().any(|e| matches!(e, Event::FaceAccepted(_))));
}

#[test]
fn a_tilted_still_window_is_not_a_face() {
    let th = Thresholds::default();
    let tilted = Quat::from_axis_angle(&Vec3::x(), 30.0 * DEG).rotate_inv(&Vec3::new(0.0, 0.0, -G));
    assert_eq!(classify_face(&tilted, &th), None);
    assert_eq!(
        classify_face(&Vec3::new(0.0, 0.0, G), &th),
        Some(Face { axis: 2, up: true })
    );
    assert_eq!(
        classify_face(&Vec3::new(-G, 0.0, 0.0), &th),
        Some(Face { axis: 0, up: false })
    );
}

#[test]
fn a_partial_turn_never_completes_and_its_data_does_not_fit() {
    // a 90 deg turn: the session stays in the turn, and a fit of that arc is refused
    let mut sensor = Sensor::new(true);
    let mut s = Session::<4096>::new(config());
    let events = play(&mut s, &mut sensor, &[Face { axis: 2, up: false }], 90.0);
    assert!(
        !events
            .iter()
            .any(|e| matches!(e, Event::TurnComplete { .. })),
        "{events:?}"
    );
    let err = fit_ellipsoid(s.mag_samples(), B0, &EllipsoidLimits::default()).unwrap_err();
    eprintln!("90 deg arc: {err}");
    assert!(
        matches!(
            err,
            CalibError::MagDegenerate
                | CalibError::NotAnEllipsoid { .. }
                | CalibError::IllConditioned { .. }
                | CalibError::RadiiRatioTooHigh { .. }
        ),
        "{err:?}"
    );
}

#[test]
fn a_single_full_turn_is_not_enough_for_the_ellipsoid() {
    let mut sensor = Sensor::new(true);
    let mut s = Session::<4096>::new(config());
    play(&mut s, &mut sensor, &[Face { axis: 2, up: false }], 370.0);
    let err = fit_ellipsoid(s.mag_samples(), B0, &EllipsoidLimits::default()).unwrap_err();
    eprintln!("one turn: {err}");
}

#[test]
fn too_few_samples_is_refused() {
    let err = fit_ellipsoid(&[Vec3::x(); 10], 1.0, &EllipsoidLimits::default()).unwrap_err();
    assert_eq!(err, CalibError::TooFewMagSamples { got: 10, need: 50 });
}
