//! margbus-filters: the attitude math of margbus.
//!
//! AFCF (Li et al. 2017), FCF (Wu et al. 2016), a comparison EKF, Markley's two-vector
//! quaternion and the quick MARG calibration, to the corrected equations of `SPEC.md`.
//!
//! Conventions (SPEC §2): navigation frame NED (x magnetic north), body frame FRD, quaternions
//! scalar first (Hamilton), `q` rotates body → nav, accelerometer observation `a = −f/|f|`.
//!
//! Generic over the float type ([`Real`]: f64 on Linux, f32 on a single-precision FPU), from
//! one source; the parameters are f64 whatever the filter runs in. `no_std`, no allocation; the update paths never panic and never return a non-finite or
//! non-unit quaternion, whatever they are fed (SPEC §8).
//!
//! Every filter has the same shape: `Params` (physical units, documented defaults, checked
//! by `new`), derived coefficients, a `Copy` state, and an [`Estimate`] per update whose
//! [`Flags`] say why the update did what it did. [`plus::AfcfPlus`] is the estimator's
//! default: AFCF's first-sample start, then corrections that recover from a start in motion
//! (`docs/accuracy.md`).
//!
//! # The smallest filter loop
//!
//! ```
//! use margbus_filters::plus::{AfcfPlus, Params};
//! use margbus_filters::{AttitudeFilter, Flags, Vec3};
//!
//! let mut filter = AfcfPlus::new(Params::default()).expect("the defaults are valid");
//! // a sensor at rest, level, facing magnetic north, at 100 Hz: gyro (rad/s), specific
//! // force (m/s², body FRD: up reads −z) and field (µT), with a small gyro bias
//! let (w, f, h) = (Vec3::new(0.002, 0.0, 0.0), Vec3::new(0.0, 0.0, -9.81), Vec3::new(20.0, 0.0, 40.0));
//! let first = filter.update(&w, &f, &h, 0.01);
//! // valid at the first sample (AFCF's two-vector start)
//! assert!(first.flags.contains(Flags::ATTITUDE_VALID | Flags::HEADING_VALID));
//! let mut e = first;
//! for _ in 0..1000 {
//!     e = filter.update(&w, &f, &h, 0.01);
//! }
//! // body → NED, scalar first: still level and north after 10 s of a biased gyro
//! assert!(e.q.angle_to(&margbus_filters::Quat::IDENTITY) < 0.5_f64.to_radians());
//! ```
//!
//! # The same filter in f32
//!
//! For an FPU with single precision only (a Cortex-M4F): the parameters stay f64, the
//! samples and the estimate are f32.
//!
//! ```
//! use margbus_filters::plus::{AfcfPlus, Params};
//! use margbus_filters::{AttitudeFilter, Flags, Quat, Vec3};
//!
//! let mut filter = AfcfPlus::<f32>::in_precision(Params::default()).expect("valid");
//! let (w, f, h) = (Vec3::new(0.002f32, 0.0, 0.0), Vec3::new(0.0, 0.0, -9.81), Vec3::new(20.0, 0.0, 40.0));
//! let mut e = filter.update(&w, &f, &h, 0.0005);
//! assert!(e.flags.contains(Flags::ATTITUDE_VALID | Flags::HEADING_VALID));
//! for _ in 0..20_000 {
//!     e = filter.update(&w, &f, &h, 0.0005);
//! }
//! assert!(e.q.angle_to(&Quat::IDENTITY) < 0.5_f32.to_radians());
//! ```
#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs)]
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

/// Every filter margbus runs, in one place, the default first: `name, about, table,
/// Params, build;` per filter. `table` is its table in the parameters file (filters may
/// share one), `build` makes it from its `Params`. Adding a filter is its module above and
/// one line here: `with_filters!(m)` hands the whole list to the macro `m`, which is how
/// the estimator's registry (and through it `--filter`, the parameters file, `margbus-eval`,
/// the benchmarks and the tuner) is made.
#[macro_export]
macro_rules! with_filters {
    ($m:ident) => {
        $m! {
            "afcf-plus",
                "the default: AFCF's first-sample start with a non-starving tilt correction, tracked-field heading and online gyro bias (docs/accuracy.md)",
                "afcf-plus", $crate::plus::Params, $crate::AfcfPlus::new;
            "afcf", "AFCF (Li et al. 2017) with margbus's real-data defaults",
                "afcf", $crate::afcf::Params, $crate::Afcf::new;
            "fcf", "plain FCF (Wu et al. 2016): AFCF without switching and adaptation, same gains",
                "afcf", $crate::afcf::Params, |p: $crate::afcf::Params| $crate::Afcf::new(p.fcf());
            "ekf", "the comparison EKF (SPEC §9), gated, two-vector init",
                "ekf", $crate::ekf::Params, $crate::Ekf::new;
        }
    };
}

pub use afcf::{Afcf, Params as AfcfParams};
pub use ekf::{Ekf, Params as EkfParams};
pub use flags::Flags;
pub use math::Real;
pub use plus::AfcfPlus;
pub use quat::{Quat, Vec3};

/// What one update produced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Estimate<R: Real = f64> {
    /// Attitude, body (FRD) → nav (NED), scalar first, unit.
    pub q: Quat<R>,
    /// Why the update did what it did, plus `ATTITUDE_VALID` / `HEADING_VALID`.
    pub flags: Flags,
    /// Accelerometer weight used this step (0 when not used).
    pub mu_a: R,
    /// Magnetometer weight used this step (0 when not used).
    pub mu_m: R,
    /// Relative accelerometer norm error `|‖f‖ − g| / g`; NaN when not computed.
    pub e_a: R,
    /// Relative magnetometer norm error `|‖h‖ − m0| / m0`; NaN when not computed.
    pub e_m: R,
}

/// One interface for every estimator, so a process can hold any of them (in f64 unless
/// said: `dyn AttitudeFilter` is `dyn AttitudeFilter<f64>`).
pub trait AttitudeFilter<R: Real = f64> {
    /// One sample: gyro `w` (rad/s), specific force `f` (accelerometer units), magnetic field
    /// `h` (magnetometer units), all in body axes, and the interval `dt` (s) since the previous
    /// sample.
    fn update(&mut self, w: &Vec3<R>, f: &Vec3<R>, h: &Vec3<R>, dt: R) -> Estimate<R>;
    /// Back to power-on: identity attitude, re-initialise from the next valid sample.
    fn reset(&mut self);
    /// The current attitude estimate.
    fn attitude(&self) -> Quat<R>;
}

/// A parameter value out of its accepted range: `key` names it, `reason` says what is accepted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParamError {
    /// The parameter, as named in `Params` and the TOML file.
    pub key: &'static str,
    /// What is accepted.
    pub reason: &'static str,
}

impl ParamError {
    /// The error for `key`.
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
