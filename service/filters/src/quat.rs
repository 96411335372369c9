//! Quaternion conventions of SPEC §2: scalar first, Hamilton algebra, `q` rotates body (FRD)
//! to navigation (NED): `[0, v_g] = q ⊗ [0, v_b] ⊗ q*`.

use crate::math::{self, Real};
use nalgebra::{Matrix3, Matrix4x3, Vector3};
use serde::{Deserialize, Serialize};

/// A 3-vector (f64 unless said).
pub type Vec3<R = f64> = Vector3<R>;

/// Unit quaternion `[w, x, y, z]` (scalar first). Not forced to be unit: the functions that
/// need a unit quaternion say so.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct Quat<R: Real = f64> {
    /// Scalar part.
    pub w: R,
    /// Vector part, x.
    pub x: R,
    /// Vector part, y.
    pub y: R,
    /// Vector part, z.
    pub z: R,
}

impl<R: Real> Default for Quat<R> {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl<R: Real> Quat<R> {
    /// No rotation.
    pub const IDENTITY: Self = Quat::new(R::ONE, R::ZERO, R::ZERO, R::ZERO);

    /// From its components, scalar first.
    #[inline(always)]
    pub const fn new(w: R, x: R, y: R, z: R) -> Self {
        Quat { w, x, y, z }
    }

    /// From `[w, x, y, z]` (the payloads' layout).
    #[inline(always)]
    pub const fn from_array(a: [R; 4]) -> Self {
        Quat::new(a[0], a[1], a[2], a[3])
    }

    /// As `[w, x, y, z]`.
    #[inline(always)]
    pub const fn to_array(self) -> [R; 4] {
        [self.w, self.x, self.y, self.z]
    }

    /// The vector part `(x, y, z)`.
    #[inline(always)]
    pub fn vector(&self) -> Vec3<R> {
        Vec3::new(self.x, self.y, self.z)
    }

    /// Four-component dot product.
    #[inline(always)]
    pub fn dot(&self, o: &Quat<R>) -> R {
        self.w * o.w + self.x * o.x + self.y * o.y + self.z * o.z
    }

    /// `|q|²`.
    #[inline(always)]
    pub fn norm_squared(&self) -> R {
        self.dot(self)
    }

    /// `|q|`.
    #[inline(always)]
    pub fn norm(&self) -> R {
        math::sqrt(self.norm_squared())
    }

    /// Every component times `s`.
    #[inline(always)]
    pub fn scale(&self, s: R) -> Quat<R> {
        Quat::new(self.w * s, self.x * s, self.y * s, self.z * s)
    }

    /// Component-wise sum.
    #[inline(always)]
    pub fn add(&self, o: &Quat<R>) -> Quat<R> {
        Quat::new(self.w + o.w, self.x + o.x, self.y + o.y, self.z + o.z)
    }

    /// `a·self + b·o`, the blend used by (P-11) and (P-15).
    #[inline(always)]
    pub fn blend(&self, a: R, o: &Quat<R>, b: R) -> Quat<R> {
        Quat::new(
            a * self.w + b * o.w,
            a * self.x + b * o.x,
            a * self.y + b * o.y,
            a * self.z + b * o.z,
        )
    }

    /// `−q` (the same rotation).
    #[inline(always)]
    pub fn neg(&self) -> Quat<R> {
        self.scale(-R::ONE)
    }

    /// The conjugate: the inverse rotation of a unit quaternion.
    #[inline(always)]
    pub fn conj(&self) -> Quat<R> {
        Quat::new(self.w, -self.x, -self.y, -self.z)
    }

    /// `self / |self|`. Non-finite (NaN) for a zero or non-finite quaternion: callers that can
    /// meet one check [`Quat::is_finite`] afterwards.
    #[inline(always)]
    pub fn normalize(&self) -> Quat<R> {
        self.scale(R::ONE / self.norm())
    }

    /// Every component is finite.
    #[inline(always)]
    pub fn is_finite(&self) -> bool {
        self.w.is_finite() && self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
    }

    /// Hamilton product `self ⊗ o`.
    #[inline(always)]
    pub fn mul(&self, o: &Quat<R>) -> Quat<R> {
        Quat::new(
            self.w * o.w - self.x * o.x - self.y * o.y - self.z * o.z,
            self.w * o.x + self.x * o.w + self.y * o.z - self.z * o.y,
            self.w * o.y - self.x * o.z + self.y * o.w + self.z * o.x,
            self.w * o.z + self.x * o.y - self.y * o.x + self.z * o.w,
        )
    }

    /// `Omega(w) q` of SPEC §2, equal to `q ⊗ [0, w]`.
    #[inline(always)]
    pub fn omega_mul(&self, w: &Vec3<R>) -> Quat<R> {
        let (wx, wy, wz) = (w.x, w.y, w.z);
        Quat::new(
            -wx * self.x - wy * self.y - wz * self.z,
            wx * self.w + wz * self.y - wy * self.z,
            wy * self.w - wz * self.x + wx * self.z,
            wz * self.w + wy * self.x - wx * self.y,
        )
    }

    /// The 4x3 matrix `Xi(q)` with `Xi(q) w = Omega(w) q`.
    pub fn xi(&self) -> Matrix4x3<R> {
        let (q0, q1, q2, q3) = (self.w, self.x, self.y, self.z);
        Matrix4x3::new(-q1, -q2, -q3, q0, -q3, q2, q3, q0, -q1, -q2, q1, q0)
    }

    /// `C_g^b(q) = R(q)^T` (nav → body), for unit `q`.
    pub fn c_gb(&self) -> Matrix3<R> {
        let two = R::c(2.0);
        let (q0, q1, q2, q3) = (self.w, self.x, self.y, self.z);
        Matrix3::new(
            q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3,
            two * (q1 * q2 + q0 * q3),
            two * (q1 * q3 - q0 * q2),
            two * (q1 * q2 - q0 * q3),
            q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3,
            two * (q2 * q3 + q0 * q1),
            two * (q1 * q3 + q0 * q2),
            two * (q2 * q3 - q0 * q1),
            q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3,
        )
    }

    /// Predicted gravity direction in body axes, `g_b(q) = C_g^b(q) e3` (unit `q`).
    #[inline(always)]
    pub fn gravity_body(&self) -> Vec3<R> {
        let two = R::c(2.0);
        let (q0, q1, q2, q3) = (self.w, self.x, self.y, self.z);
        Vec3::new(
            two * (q1 * q3 - q0 * q2),
            two * (q2 * q3 + q0 * q1),
            q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3,
        )
    }

    /// Rotate a body vector into the navigation frame: `R(q) v`, for unit `q`. 15
    /// multiplications (`t = 2 r × v`, `v + w t + r × t`) rather than building the matrix.
    #[inline(always)]
    pub fn rotate(&self, v: &Vec3<R>) -> Vec3<R> {
        let two = R::c(2.0);
        let (w, x, y, z) = (self.w, self.x, self.y, self.z);
        let tx = two * (y * v.z - z * v.y);
        let ty = two * (z * v.x - x * v.z);
        let tz = two * (x * v.y - y * v.x);
        Vec3::new(
            v.x + w * tx + (y * tz - z * ty),
            v.y + w * ty + (z * tx - x * tz),
            v.z + w * tz + (x * ty - y * tx),
        )
    }

    /// Rotate a navigation vector into the body frame: `C_g^b(q) v`, for unit `q`.
    #[inline(always)]
    pub fn rotate_inv(&self, v: &Vec3<R>) -> Vec3<R> {
        self.conj().rotate(v)
    }

    /// Rotation by `angle` (rad) about the unit `axis`.
    pub fn from_axis_angle(axis: &Vec3<R>, angle: R) -> Quat<R> {
        let (s, c) = (math::sin(R::c(0.5) * angle), math::cos(R::c(0.5) * angle));
        Quat::new(c, s * axis.x, s * axis.y, s * axis.z)
    }

    /// ZYX Euler angles (roll, pitch, yaw) in rad: `R(q) = Rz(yaw) Ry(pitch) Rx(roll)`.
    pub fn from_euler(roll: R, pitch: R, yaw: R) -> Quat<R> {
        let (sr, cr) = (math::sin(R::c(0.5) * roll), math::cos(R::c(0.5) * roll));
        let (sp, cp) = (math::sin(R::c(0.5) * pitch), math::cos(R::c(0.5) * pitch));
        let (sy, cy) = (math::sin(R::c(0.5) * yaw), math::cos(R::c(0.5) * yaw));
        Quat::new(
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        )
    }

    /// ZYX Euler angles `[roll, pitch, yaw]` in rad (unit `q`).
    pub fn to_euler(&self) -> [R; 3] {
        let (one, two) = (R::ONE, R::c(2.0));
        let (q0, q1, q2, q3) = (self.w, self.x, self.y, self.z);
        let roll = math::atan2(two * (q0 * q1 + q2 * q3), one - two * (q1 * q1 + q2 * q2));
        let sp = (two * (q0 * q2 - q1 * q3)).clamp(-one, one);
        let pitch = math::asin(sp);
        let yaw = math::atan2(two * (q0 * q3 + q1 * q2), one - two * (q2 * q2 + q3 * q3));
        [roll, pitch, yaw]
    }

    /// Total rotation angle between two attitudes, `2 acos(min(1, |a·b|))` (rad), sign-blind.
    pub fn angle_to(&self, o: &Quat<R>) -> R {
        let d = (self.dot(o) / (self.norm() * o.norm())).abs();
        R::c(2.0) * math::acos(d.min(R::ONE))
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
pub fn skew<R: Real>(v: &Vec3<R>) -> Matrix3<R> {
    let o = R::ZERO;
    Matrix3::new(o, -v.z, v.y, v.z, o, -v.x, -v.y, v.x, o)
}

/// Wrap an angle (rad) into (-π, π].
pub fn wrap_pi<R: Real>(a: R) -> R {
    let (pi, tau) = (R::pi(), R::two_pi());
    let mut r = a % tau;
    if r <= -pi {
        r += tau;
    } else if r > pi {
        r -= tau;
    }
    r
}

#[inline(always)]
pub(crate) fn vec_is_finite<R: Real>(v: &Vec3<R>) -> bool {
    v.x.is_finite() && v.y.is_finite() && v.z.is_finite()
}

/// The gyro reading if it is finite; else no rotation, and `GYRO_INVALID` in `fl` (the
/// attitude is held through a bad sample).
#[inline(always)]
pub(crate) fn gyro_or_hold<R: Real>(w: &Vec3<R>, fl: &mut crate::flags::Flags) -> Vec3<R> {
    if vec_is_finite(w) {
        *w
    } else {
        fl.insert(crate::flags::Flags::GYRO_INVALID);
        Vec3::zeros()
    }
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
pub fn propagate<R: Real>(q: &Quat<R>, w: &Vec3<R>, dt: R, mode: GyroMode) -> Quat<R> {
    let half_dt = R::c(0.5) * dt;
    let oq = q.omega_mul(w);
    match mode {
        GyroMode::FirstOrder => q.add(&oq.scale(half_dt)),
        GyroMode::Exact => {
            let n = w.norm();
            let half = R::c(0.5) * n * dt;
            if half < R::c(1e-9) {
                q.add(&oq.scale(half_dt))
            } else {
                q.blend(math::cos(half), &oq, math::sin(half) / n)
            }
        }
    }
}
