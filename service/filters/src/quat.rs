//! Quaternion conventions of SPEC §2: scalar first, Hamilton algebra, `q` rotates body (FRD)
//! to navigation (NED): `[0, v_g] = q ⊗ [0, v_b] ⊗ q*`.

use crate::math;
use nalgebra::{Matrix3, Matrix4x3, Vector3};
use serde::{Deserialize, Serialize};

/// A 3-vector in f64.
pub type Vec3 = Vector3<f64>;

/// Unit quaternion `[w, x, y, z]` (scalar first). Not forced to be unit: the functions that
/// need a unit quaternion say so.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Quat {
    /// Scalar part.
    pub w: f64,
    /// Vector part, x.
    pub x: f64,
    /// Vector part, y.
    pub y: f64,
    /// Vector part, z.
    pub z: f64,
}

impl Default for Quat {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Quat {
    /// No rotation.
    pub const IDENTITY: Quat = Quat::new(1.0, 0.0, 0.0, 0.0);

    /// From its components, scalar first.
    #[inline(always)]
    pub const fn new(w: f64, x: f64, y: f64, z: f64) -> Self {
        Quat { w, x, y, z }
    }

    /// From `[w, x, y, z]` (the payloads' layout).
    #[inline(always)]
    pub const fn from_array(a: [f64; 4]) -> Self {
        Quat::new(a[0], a[1], a[2], a[3])
    }

    /// As `[w, x, y, z]`.
    #[inline(always)]
    pub const fn to_array(self) -> [f64; 4] {
        [self.w, self.x, self.y, self.z]
    }

    /// The vector part `(x, y, z)`.
    #[inline(always)]
    pub fn vector(&self) -> Vec3 {
        Vec3::new(self.x, self.y, self.z)
    }

    /// Four-component dot product.
    #[inline(always)]
    pub fn dot(&self, o: &Quat) -> f64 {
        self.w * o.w + self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// `|q|²`.
    #[inline(always)]
    pub fn norm_squared(&self) -> f64 {
        self.dot(self)
    }

    /// `|q|`.
    #[inline(always)]
    pub fn norm(&self) -> f64 {
        math::sqrt(self.norm_squared())
    }

    /// Every component times `s`.
    #[inline(always)]
    pub fn scale(&self, s: f64) -> Quat {
        Quat::new(self.w * s, self.x * s, self.y * s, self.z * s)
    }

    /// Component-wise sum.
    #[inline(always)]
    pub fn add(&self, o: &Quat) -> Quat {
        Quat::new(self.w + o.w, self.x + o.x, self.y + o.y, self.z + o.z)
    }

    /// `a·self + b·o`, the blend used by (P-11) and (P-15).
    #[inline(always)]
    pub fn blend(&self, a: f64, o: &Quat, b: f64) -> Quat {
        Quat::new(
            a * self.w + b * o.w,
            a * self.x + b * o.x,
            a * self.y + b * o.y,
            a * self.z + b * o.z,
        )
    }

    /// `−q` (the same rotation).
    #[inline(always)]
    pub fn neg(&self) -> Quat {
        self.scale(-1.0)
    }

    /// The conjugate: the inverse rotation of a unit quaternion.
    #[inline(always)]
    pub fn conj(&self) -> Quat {
        Quat::new(self.w, -self.x, -self.y, -self.z)
    }

    /// `self / |self|`. Non-finite (NaN) for a zero or non-finite quaternion: callers that can
    /// meet one check [`Quat::is_finite`] afterwards.
    #[inline(always)]
    pub fn normalize(&self) -> Quat {
        self.scale(1.0 / self.norm())
    }

    /// Every component is finite.
    #[inline(always)]
    pub fn is_finite(&self) -> bool {
        self.w.is_finite() && self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }

    /// Hamilton product `self ⊗ o`.
    #[inline(always)]
    pub fn mul(&self, o: &Quat) -> Quat {
        Quat::new(
            self.w * o.w - self.x * o.x - self.y * o.y - self.z * o.z,
            self.w * o.x + self.x * o.w + self.y * o.z - self.z * o.y,
            self.w * o.y - self.x * o.z + self.y * o.w + self.z * o.x,
            self.w * o.z + self.x * o.y - self.y * o.x + self.z * o.w,
        )
    }

    /// `Omega(w) q` of SPEC §2, equal to `q ⊗ [0, w]`.
    #[inline(always)]
    pub fn omega_mul(&self, w: &Vec3) -> Quat {
        let (wx, wy, wz) = (w.x, w.y, w.z);
        Quat::new(
            -wx * self.x - wy * self.y - wz * self.z,
            wx * self.w + wz * self.y - wy * self.z,
            wy * self.w - wz * self.x + wx * self.z,
            wz * self.w + wy * self.x - wx * self.y,
        )
    }

    /// The 4x3 matrix `Xi(q)` with `Xi(q) w = Omega(w) q`.
    pub fn xi(&self) -> Matrix4x3<f64> {
        let (q0, q1, q2, q3) = (self.w, self.x, self.y, self.z);
        Matrix4x3::new(-q1, -q2, -q3, q0, -q3, q2, q3, q0, -q1, -q2, q1, q0)
    }

    /// `C_g^b(q) = R(q)^T` (nav → body), for unit `q`.
    pub fn c_gb(&self) -> Matrix3<f64> {
        let (q0, q1, q2, q3) = (self.w, self.x, self.y, self.z);
        Matrix3::new(
            q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3,
            2.0 * (q1 * q2 + q0 * q3),
            2.0 * (q1 * q3 - q0 * q2),
            2.0 * (q1 * q2 - q0 * q3),
            q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3,
            2.0 * (q2 * q3 + q0 * q1),
            2.0 * (q1 * q3 + q0 * q2),
            2.0 * (q2 * q3 - q0 * q1),
            q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3,
        )
    }

    /// Predicted gravity direction in body axes, `g_b(q) = C_g^b(q) e3` (unit `q`).
    #[inline(always)]
    pub fn gravity_body(&self) -> Vec3 {
        let (q0, q1, q2, q3) = (self.w, self.x, self.y, self.z);
        Vec3::new(
            2.0 * (q1 * q3 - q0 * q2),
            2.0 * (q2 * q3 + q0 * q1),
            q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3,
        )
    }

    /// Rotate a body vector into the navigation frame: `R(q) v`, for unit `q`. 15
    /// multiplications (`t = 2 r × v`, `v + w t + r × t`) rather than building the matrix.
    #[inline(always)]
    pub fn rotate(&self, v: &Vec3) -> Vec3 {
        let (w, x, y, z) = (self.w, self.x, self.y, self.z);
        let tx = 2.0 * (y * v.z - z * v.y);
        let ty = 2.0 * (z * v.x - x * v.z);
        let tz = 2.0 * (x * v.y - y * v.x);
        Vec3::new(
            v.x + w * tx + (y * tz - z * ty),
            v.y + w * ty + (z * tx - x * tz),
            v.z + w * tz + (x * ty - y * tx),
        )
    }

    /// Rotate a navigation vector into the body frame: `C_g^b(q) v`, for unit `q`.
    #[inline(always)]
    pub fn rotate_inv(&self, v: &Vec3) -> Vec3 {
        self.conj().rotate(v)
    }

    /// Rotation by `angle` (rad) about the unit `axis`.
    pub fn from_axis_angle(axis: &Vec3, angle: f64) -> Quat {
        let (s, c) = (math::sin(0.5 * angle), math::cos(0.5 * angle));
        Quat::new(c, s * axis.x, s * axis.y, s * axis.z)
    }

    /// ZYX Euler angles (roll, pitch, yaw) in rad: `R(q) = Rz(yaw) Ry(pitch) Rx(roll)`.
    pub fn from_euler(roll: f64, pitch: f64, yaw: f64) -> Quat {
        let (sr, cr) = (math::sin(0.5 * roll), math::cos(0.5 * roll));
        let (sp, cp) = (math::sin(0.5 * pitch), math::cos(0.5 * pitch));
        let (sy, cy) = (math::sin(0.5 * yaw), math::cos(0.5 * yaw));
        Quat::new(
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        )
    }

    /// ZYX Euler angles `[roll, pitch, yaw]` in rad (unit `q`).
    pub fn to_euler(&self) -> [f64; 3] {
        let (q0, q1, q2, q3) = (self.w, self.x, self.y, self.z);
        let roll = math::atan2(2.0 * (q0 * q1 + q2 * q3), 1.0 - 2.0 * (q1 * q1 + q2 * q2));
        let sp = (2.0 * (q0 * q2 - q1 * q3)).clamp(-1.0, 1.0);
        let pitch = math::asin(sp);
        let yaw = math::atan2(2.0 * (q0 * q3 + q1 * q2), 1.0 - 2.0 * (q2 * q2 + q3 * q3));
        [roll, pitch, yaw]
    }

    /// Total rotation angle between two attitudes, `2 acos(min(1, |a·b|))` (rad), sign-blind.
    pub fn angle_to(&self, o: &Quat) -> f64 {
        let d = (self.dot(o) / (self.norm() * o.norm())).abs();
        2.0 * math::acos(d.min(1.0))
    }
}

/// The 180° rotation that takes NED axes to ENU axes: `q_ENU = Q_NED_TO_ENU ⊗ q_NED`.
pub const Q_NED_TO_ENU: Quat = Quat::new(
    0.0,
    core::f64::consts::FRAC_1_SQRT_2,
    core::f64::consts::FRAC_1_SQRT_2,
    0.0,
);

/// Cross-product matrix `[v]x` with `[v]x u = v × u`.
pub fn skew(v: &Vec3) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Wrap an angle (rad) into (-π, π].
pub fn wrap_pi(a: f64) -> f64 {
    use core::f64::consts::{PI, TAU};
    let mut r = a % TAU;
    if r <= -PI {
        r += TAU;
    } else if r > PI {
        r -= TAU;
    }
    r
}

#[inline(always)]
pub(crate) fn vec_is_finite(v: &Vec3) -> bool {
    v.x.is_finite() && v.y.is_finite() && v.z.is_finite()
}

/// Gyro quaternion propagation (SPEC §4.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum GyroMode {
    /// `q + (dt/2) Omega(w) q` (the golden vectors use it).
    #[default]
    FirstOrder,
    /// Exact for a constant rate over `dt`.
    Exact,
}

/// Gyro propagation of SPEC §4.1.
#[inline(always)]
pub fn propagate(q: &Quat, w: &Vec3, dt: f64, mode: GyroMode) -> Quat {
    let oq = q.omega_mul(w);
    match mode {
        GyroMode::FirstOrder => q.add(&oq.scale(0.5 * dt)),
        GyroMode::Exact => {
            let n = w.norm();
            let half = 0.5 * n * dt;
            if half < 1e-9 {
                q.add(&oq.scale(0.5 * dt))
            } else {
                q.blend(math::cos(half), &oq, math::sin(half) / n)
            }
        }
    }
}
