//! A calibration session on the simulator (SPEC §3.4 as a person would play it): each of the
//! six faces held still, then turned once about the vertical, then tipped to the next face,
//! read through a sensor with known errors (accelerometer scale, cross-axis and bias; gyro
//! bias; hard and soft iron). `margbus-ingest sim --calibration-session` publishes it, so
//! `margbus calibrate` can be tested end to end against the injected errors.

use crate::sim::{Rng, G};
use margbus_filters::calib::Face;
use margbus_filters::math::DEG;
use margbus_filters::{Quat, Vec3};
use nalgebra::Matrix3;

/// The sensor's errors: `acc_raw = S f + b`, `gyro_raw = w + gyro_bias`,
/// `mag_raw = A m + c` (A: soft iron, c: hard iron).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorErrors {
    pub accel_s: Matrix3<f64>,
    pub accel_b: Vec3,
    pub gyro_bias: Vec3,
    pub mag_soft: Matrix3<f64>,
    pub mag_hard: Vec3,
}

impl SensorErrors {
    /// None: a perfect sensor.
    pub fn none() -> Self {
        SensorErrors {
            accel_s: Matrix3::identity(),
            accel_b: Vec3::zeros(),
            gyro_bias: Vec3::zeros(),
            mag_soft: Matrix3::identity(),
            mag_hard: Vec3::zeros(),
        }
    }

    /// The error model: accelerometer scale 1.5–3 %, cross-axis up to 1°, bias up to
    /// 50 mg; gyro bias (0.5, −0.3, 0.2) °/s; hard iron 20 µT; soft iron 5 % with a 2° rotation.
    pub fn injected() -> Self {
        let x = 1.0 * DEG;
        let rot = Quat::from_axis_angle(&Vec3::new(0.3, -0.5, 0.8).normalize(), 2.0 * DEG).c_gb();
        SensorErrors {
            accel_s: Matrix3::new(1.02, x, -0.5 * x, 0.3 * x, 0.985, x, -x, 0.6 * x, 1.03),
            accel_b: Vec3::new(0.3, -0.25, 0.49),
            gyro_bias: Vec3::new(0.5, -0.3, 0.2) * DEG,
            mag_soft: rot * Matrix3::from_diagonal(&Vec3::new(1.05, 0.97, 1.02)),
            mag_hard: Vec3::new(20.0, -15.0, 10.0),
        }
    }
}

/// What to play, and what to get wrong on purpose (for the refusal paths).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SessionPlan {
    pub rate_hz: f64,
    pub errors: SensorErrors,
    /// Hold each face still this long, s.
    pub hold_s: f64,
    /// Turn about the vertical through this many degrees on each face.
    pub turn_deg: f64,
    /// Leave this face out.
    pub skip: Option<Face>,
    /// Wobble while "holding" this face (5 °/s, a hand that is not still).
    pub shake: Option<Face>,
    pub noise: bool,
    pub seed: u64,
    /// Field, µT, and dip.
    pub field_ut: f64,
    pub dip_rad: f64,
}

impl Default for SessionPlan {
    fn default() -> Self {
        SessionPlan {
            rate_hz: 200.0,
            errors: SensorErrors::injected(),
            hold_s: 3.0,
            turn_deg: 370.0,
            skip: None,
            shake: None,
            noise: true,
            seed: 3,
            field_ut: 50.0,
            dip_rad: 55.0 * DEG,
        }
    }
}

/// Attitude (body → NED) with body axis `face` pointing up.
pub fn face_attitude(face: Face) -> Quat {
    let v = face.up_body();
    let t = Vec3::new(0.0, 0.0, -1.0);
    let c = v.dot(&t);
    if c > 0.999 {
        Quat::IDENTITY
    } else if c < -0.999 {
        Quat::from_axis_angle(&Vec3::x(), std::f64::consts::PI)
    } else {
        Quat::from_axis_angle(&v.cross(&t).normalize(), c.acos())
    }
}

/// One raw sample of the session.
#[derive(Clone, Copy, Debug)]
pub struct Raw {
    pub t_s: f64,
    pub gyro_rad_s: Vec3,
    pub accel_m_s2: Vec3,
    pub mag_ut: Vec3,
    pub q_true: Quat,
}

/// The session, sample by sample, then it ends (`None`).
pub struct CalibrationSession {
    plan: SessionPlan,
    /// (attitude at the start, yaw rate rad/s about the vertical, tilt rate vector nav, duration s)
    segments: Vec<(Quat, f64, Vec3, f64)>,
    seg: usize,
    t_seg: f64,
    k: u64,
    rng: Rng,
}

impl CalibrationSession {
    pub fn new(plan: SessionPlan) -> Self {
        let turn_rate = 90.0 * DEG;
        let mut segments = Vec::new();
        let faces: Vec<Face> = Face::ALL
            .into_iter()
            .filter(|f| Some(*f) != plan.skip)
            .collect();
        let mut q = face_attitude(faces[0]);
        for (i, &f) in faces.iter().enumerate() {
            let q0 = face_attitude(f);
            // tip over to this face in 1 s (a motion: not still)
            if i > 0 {
                let d = q0.mul(&q.conj());
                let (w, a) = (d.w.clamp(-1.0, 1.0), d.vector());
                let angle = 2.0 * w.acos();
                let axis = if a.norm() > 1e-9 {
                    a.normalize()
                } else {
                    Vec3::x()
                };
                segments.push((q, 0.0, axis * angle, 1.0));
            }
            segments.push((q0, 0.0, Vec3::zeros(), plan.hold_s));
            segments.push((q0, turn_rate, Vec3::zeros(), plan.turn_deg / 90.0));
            // end of the turn: back where the face started (a whole number of turns or not)
            q = Quat::from_axis_angle(&Vec3::z(), plan.turn_deg * DEG).mul(&q0);
        }
        CalibrationSession {
            rng: Rng::new(plan.seed),
            plan,
            segments,
            seg: 0,
            t_seg: 0.0,
            k: 0,
        }
    }
}

impl Iterator for CalibrationSession {
    type Item = Raw;
    fn next(&mut self) -> Option<Raw> {
        let dt = 1.0 / self.plan.rate_hz;
        while self.seg < self.segments.len() && self.t_seg >= self.segments[self.seg].3 {
            self.t_seg -= self.segments[self.seg].3;
            self.seg += 1;
        }
        let &(q0, yaw_rate, tilt, dur) = self.segments.get(self.seg)?;
        let t = self.t_seg;
        // nav-frame rotation: a yaw about the vertical, or a tip at constant rate
        let (q, w_nav) = if tilt.norm() > 0.0 {
            let rate = tilt / dur;
            (
                Quat::from_axis_angle(&tilt.normalize(), tilt.norm() * t / dur).mul(&q0),
                rate,
            )
        } else {
            let mut w_nav = Vec3::new(0.0, 0.0, yaw_rate);
            let mut q = Quat::from_axis_angle(&Vec3::z(), yaw_rate * t).mul(&q0);
            if yaw_rate == 0.0 {
                let face = Face::ALL
                    .into_iter()
                    .find(|f| face_attitude(*f).angle_to(&q0) < 1e-6);
                if face.is_some() && face == self.plan.shake {
                    // a hand that is not still: ±5 °/s about north at 1.5 Hz
                    let a = 5.0 * DEG / (1.5 * std::f64::consts::TAU);
                    let ph = 1.5 * std::f64::consts::TAU * t;
                    q = Quat::from_axis_angle(&Vec3::x(), a * ph.sin()).mul(&q0);
                    w_nav = Vec3::new(5.0 * DEG * ph.cos(), 0.0, 0.0);
                }
            }
            (q, w_nav)
        };
        let p = &self.plan;
        let e = &p.errors;
        let f = q.rotate_inv(&Vec3::new(0.0, 0.0, -G));
        let m_ned = Vec3::new(
            p.field_ut * p.dip_rad.cos(),
            0.0,
            p.field_ut * p.dip_rad.sin(),
        );
        let m = q.rotate_inv(&m_ned);
        let w = q.rotate_inv(&w_nav);
        let (na, ng, nm) = if p.noise {
            (
                self.rng.normal3(0.04),
                self.rng.normal3(0.1 * DEG),
                self.rng.normal3(0.2),
            )
        } else {
            (Vec3::zeros(), Vec3::zeros(), Vec3::zeros())
        };
        let raw = Raw {
            t_s: self.k as f64 * dt,
            gyro_rad_s: w + e.gyro_bias + ng,
            accel_m_s2: e.accel_s * f + e.accel_b + na,
            mag_ut: e.mag_soft * m + e.mag_hard + nm,
            q_true: q,
        };
        self.k += 1;
        self.t_seg += dt;
        Some(raw)
    }
}
