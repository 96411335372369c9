//! margbus-filters: the attitude math of margbus.
//!
//! AFCF (Li et al. 2017), FCF (Wu et al. 2016), a comparison EKF, Markley's two-vector
//! quaternion and the quick MARG calibration, to the corrected equations of `SPEC.md`.
//!
//! Conventions (SPEC §2): navigation frame NED (x magnetic north), body frame FRD, quaternions
//! scalar first (Hamilton), `q` rotates body → nav, accelerometer observation `a = −f/|f|`.
//!
//! `no_std`, no allocation; the update paths never panic and never return a non-finite or
//! non-unit quaternion, whatever they are fed (SPEC §8).
#![cfg_attr(not(feature = "std"), no_std)]
#![forbid(unsafe_code)]
// `!(x > eps)` is how this crate rejects NaN along with small values: a NaN fails every
// comparison, so the negated form is the one that is right for non-finite input.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod afcf;
pub mod calib;
pub mod ekf;
pub mod flags;
pub mod markley;
pub mod math;
pub mod metrics;
pub mod plus;
pub mod quat;

pub use afcf::{Afcf, Params as AfcfParams};
pub use ekf::{Ekf, Params as EkfParams};
pub use flags::Flags;
pub use quat::{Quat, Vec3};

/// What one update produced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate {
    /// Attitude, body (FRD) → nav (NED), scalar first, unit.
    pub q: Quat,
    /// Why the update did what it did, plus `ATTITUDE_VALID` / `HEADING_VALID`.
    pub flags: Flags,
    /// Accelerometer weight used this step (0 when not used).
    pub mu_a: f64,
    /// Magnetometer weight used this step (0 when not used).
    pub mu_m: f64,
    /// Relative accelerometer norm error `|‖f‖ − g| / g`; NaN when not computed.
    pub e_a: f64,
    /// Relative magnetometer norm error `|‖h‖ − m0| / m0`; NaN when not computed.
    pub e_m: f64,
}

/// One interface for every estimator, so a process can hold any of them.
pub trait AttitudeFilter {
    /// One sample: gyro `w` (rad/s), specific force `f` (accelerometer units), magnetic field
    /// `h` (magnetometer units), all in body axes, and the interval `dt` (s) since the previous
    /// sample.
    fn update(&mut self, w: &Vec3, f: &Vec3, h: &Vec3, dt: f64) -> Estimate;
    /// Back to power-on: identity attitude, re-initialise from the next valid sample.
    fn reset(&mut self);
    /// The current attitude estimate.
    fn attitude(&self) -> Quat;
}

/// A parameter value out of its accepted range: `key` names it, `reason` says what is accepted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParamError {
    pub key: &'static str,
    pub reason: &'static str,
}

impl ParamError {
    pub const fn new(key: &'static str, reason: &'static str) -> Self {
        ParamError { key, reason }
    }
}

impl core::fmt::Display for ParamError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "parameter `{}` {}", self.key, self.reason)
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ParamError {}
