//! The filters a user would pick instead of margbus's, behind margbus's [`AttitudeFilter`]
//! interface so the same harnesses (criterion, `margbus-bench accuracy`) run them side by side.
//!
//! Each adapter converts margbus's inputs (gyro rad/s, specific force m/s², field µT, body
//! axes of the recording) to the crate's units and converts its output to margbus's
//! convention: body → NED, scalar first. The frames, checked by `tests/peers.rs` on static
//! tilted and headed orientations:
//! - `ahrs` (Madgwick, Mahony): earth frame NWU; its quaternion rotates earth → sensor-ish
//!   as stored by nalgebra, i.e. `quat` is body → NWU.
//! - `imu-fusion` (x-io Fusion): run in its NED convention, gyro in °/s, acceleration in g;
//!   its quaternion is body → NED.
//! - `vqf-rs` (VQF): earth frame ENU; `quat_9d()` is body → ENU.
//!
//! Parameters are each crate's documented defaults (Fusion: x-io's example settings), with
//! the sample period of the recording: what a user gets without tuning.

use margbus_filters::quat::Q_NED_TO_ENU;
use margbus_filters::{AttitudeFilter, Estimate, Flags, Quat, Vec3};

/// Every peer, by command-line name.
pub const PEERS: [&str; 4] = ["madgwick", "mahony", "fusion", "vqf"];

/// Builds the peer named `name` for a sample period `dt` (s).
pub fn build(name: &str, dt: f64) -> Option<Box<dyn AttitudeFilter + Send>> {
    Some(match name {
        "madgwick" => Box::new(Madgwick::new(dt)),
        "mahony" => Box::new(Mahony::new(dt)),
        "fusion" => Box::new(Fusion::new(dt)),
        "vqf" => Box::new(Vqf::new(dt)),
        _ => return None,
    })
}

fn estimate(q: Quat) -> Estimate {
    Estimate {
        q,
        flags: Flags::ATTITUDE_VALID | Flags::HEADING_VALID,
        mu_a: f64::NAN,
        mu_m: f64::NAN,
        e_a: f64::NAN,
        e_m: f64::NAN,
    }
}

/// body → NWU to body → NED: NED = Rx(180°) NWU, i.e. `q_NED = (0,1,0,0) ⊗ q_NWU`.
fn nwu_to_ned(q: &Quat) -> Quat {
    Quat::new(0.0, 1.0, 0.0, 0.0).mul(q)
}

/// body → ENU to body → NED.
fn enu_to_ned(q: &Quat) -> Quat {
    Q_NED_TO_ENU.conj().mul(q)
}

type V34 = nalgebra034::Vector3<f64>;

fn v34(v: &Vec3) -> V34 {
    V34::new(v.x, v.y, v.z)
}

fn from_unit(q: &nalgebra034::UnitQuaternion<f64>) -> Quat {
    Quat::new(q.w, q.i, q.j, q.k)
}

macro_rules! ahrs_adapter {
    ($name:ident, $inner:ty, $new:expr, $doc:literal) => {
        #[doc = $doc]
        pub struct $name {
            f: $inner,
            dt: f64,
        }

        impl $name {
            pub fn new(dt: f64) -> Self {
                let new: fn(f64) -> $inner = $new;
                $name { f: new(dt), dt }
            }
        }

        impl AttitudeFilter for $name {
            fn update(&mut self, w: &Vec3, f: &Vec3, h: &Vec3, dt: f64) -> Estimate {
                use ahrs::Ahrs;
                if dt.is_finite() && dt > 0.0 {
                    *self.f.sample_period_mut() = dt;
                }
                // no field (a magnetometer at its own rate): the 6-axis update; a zero
                // accelerometer or field is an error in ahrs: keep the gyro step then
                let fresh = h.x.is_finite() && h.y.is_finite() && h.z.is_finite();
                let r = if fresh {
                    self.f.update(&v34(w), &v34(f), &v34(h)).map(|_| ())
                } else {
                    self.f.update_imu(&v34(w), &v34(f)).map(|_| ())
                };
                if r.is_err() {
                    self.f.update_gyro(&v34(w));
                }
                estimate(nwu_to_ned(&from_unit(&self.f.quat())))
            }
            fn reset(&mut self) {
                *self = $name::new(self.dt);
            }
            fn attitude(&self) -> Quat {
                nwu_to_ned(&from_unit(&self.f.quat()))
            }
        }
    };
}

ahrs_adapter!(
    Madgwick,
    ahrs::Madgwick<f64>,
    |dt| ahrs::Madgwick::new(dt, 0.1),
    "`ahrs::Madgwick`, β = 0.1 (the crate's default)."
);
ahrs_adapter!(
    Mahony,
    ahrs::Mahony<f64>,
    |dt| ahrs::Mahony::new(dt, 0.5, 0.0),
    "`ahrs::Mahony`, kp = 0.5, ki = 0 (the crate's defaults)."
);

/// `imu_fusion::Fusion` (gyro offset correction on), NED convention, x-io's example
/// settings: gain 0.5, gyro range 2000 °/s, rejection 10°, recovery after 5 s.
pub struct Fusion {
    f: imu_fusion::Fusion,
    dt: f64,
}

impl Fusion {
    pub fn new(dt: f64) -> Self {
        let rate = (1.0 / dt).round().max(1.0) as u32;
        let mut s = imu_fusion::FusionAhrsSettings::new();
        s.convention = imu_fusion::FusionConvention::NED;
        s.gain = 0.5;
        s.gyr_range = 2000.0;
        s.acc_rejection = 10.0;
        s.mag_rejection = 10.0;
        s.recovery_trigger_period = 5 * rate as i32;
        Fusion {
            f: imu_fusion::Fusion::new(rate, s),
            dt,
        }
    }

    fn q(&self) -> Quat {
        let q = self.f.quaternion();
        Quat::new(q.w as f64, q.x as f64, q.y as f64, q.z as f64).normalize()
    }
}

impl AttitudeFilter for Fusion {
    fn update(&mut self, w: &Vec3, f: &Vec3, h: &Vec3, dt: f64) -> Estimate {
        const G: f64 = 9.80665;
        let v = |v: &Vec3, s: f64| {
            imu_fusion::FusionVector::new((v.x * s) as f32, (v.y * s) as f32, (v.z * s) as f32)
        };
        let dt = if dt.is_finite() && dt > 0.0 {
            dt
        } else {
            self.dt
        };
        self.f.update_by_duration_seconds(
            v(w, 180.0 / core::f64::consts::PI),
            v(f, 1.0 / G),
            // Fusion skips a zero field: no fresh reading
            if h.x.is_finite() && h.y.is_finite() && h.z.is_finite() {
                v(h, 1.0)
            } else {
                v(&Vec3::zeros(), 1.0)
            },
            dt as f32,
        );
        estimate(self.q())
    }
    fn reset(&mut self) {
        *self = Fusion::new(self.dt);
    }
    fn attitude(&self) -> Quat {
        self.q()
    }
}

/// `vqf_rs::VQF`, default parameters (rest and motion bias estimation, magnetic disturbance
/// rejection), 9D output. Its sample period is fixed at construction, as in the C++ original.
pub struct Vqf {
    f: vqf_rs::VQF,
    dt: f64,
}

impl Vqf {
    pub fn new(dt: f64) -> Self {
        Vqf {
            f: vqf_rs::VQF::new(dt, None, None, None),
            dt,
        }
    }

    fn q(&self) -> Quat {
        let q = self.f.quat_9d();
        enu_to_ned(&Quat::new(q.0, q.1, q.2, q.3))
    }
}

impl AttitudeFilter for Vqf {
    fn update(&mut self, w: &Vec3, f: &Vec3, h: &Vec3, _dt: f64) -> Estimate {
        // no fresh field (a magnetometer at its own rate): VQF's 6D update for this sample
        let fresh = h.x.is_finite() && h.y.is_finite() && h.z.is_finite();
        self.f.update(
            [w.x, w.y, w.z],
            [f.x, f.y, f.z],
            fresh.then_some([h.x, h.y, h.z]),
        );
        estimate(self.q())
    }
    fn reset(&mut self) {
        *self = Vqf::new(self.dt);
    }
    fn attitude(&self) -> Quat {
        self.q()
    }
}
