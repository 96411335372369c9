//! The float type the filters run in ([`Real`]: `f64` on Linux, `f32` on an FPU that has only
//! single precision), and its elementary functions: the platform's with `std`, `libm`'s
//! without.
//!
//! Every filter is generic over `R: Real` and written once; a literal is `R::c(0.5)` (folded
//! at compile time), a tolerance that depends on the precision is a constant of the trait.
//! The parameters stay `f64` (they are data, read from TOML): a filter converts them once,
//! when it is built, never on an update. `sqrt` rounds correctly (IEEE 754) in both builds,
//! so they agree bit for bit on it; the transcendental functions may differ in the last ulp.

use nalgebra::RealField;
use serde::{de::DeserializeOwned, Serialize};

/// A float the filters run in: `f64` or `f32`. The arithmetic and comparisons come from
/// nalgebra's `RealField` (so that vectors and matrices of it work); the functions below are
/// the ones the filters call, under their own names so that they are this crate's choice
/// (std or libm), not simba's.
pub trait Real: RealField + Copy + Default + Serialize + DeserializeOwned {
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// Not a number.
    const NAN: Self;
    /// +∞.
    const INFINITY: Self;
    /// Machine epsilon.
    const EPSILON: Self;
    /// `| |q|² − 1 |` below which a quaternion that came out of an update counts as unit (the
    /// filters' numeric guard): 1e-9 in f64; in f32, 2e-5, about 170 ulp (an update's dozen
    /// roundings, each up to ½ ulp in every component, leave `|q|²` within ~20 ulp of 1).
    const UNIT_TOL: Self;
    /// `| |q|² − 1 |` beyond which afcf-plus spends a Newton step on `|q|`: 1e-12 in f64, 1e-6
    /// (8 ulp) in f32, so that rounding alone triggers it rarely in either.
    const RENORM_TOL: Self;
    /// Two intervals this close, relative, are the same one (a gain worked out for one serves
    /// the other): 1e-9 in f64, 1e-6 in f32 (a sum of forty 0.5 ms intervals rounds to within
    /// a few ulp).
    const SAME_REL: Self;

    /// The value nearest `x` (a literal or a parameter; identity for f64).
    fn c(x: f64) -> Self;
    /// As f64 (exact).
    fn to_f64(self) -> f64;
    /// The bits, widened (a cache key: equal bits, equal value).
    fn bits(self) -> u64;
    /// Square root.
    fn r_sqrt(x: Self) -> Self;
    /// Sine, rad.
    fn r_sin(x: Self) -> Self;
    /// Cosine, rad.
    fn r_cos(x: Self) -> Self;
    /// Four-quadrant arctangent of `y / x`, rad.
    fn r_atan2(y: Self, x: Self) -> Self;
    /// Arctangent, rad.
    fn r_atan(x: Self) -> Self;
    /// Arcsine, rad.
    fn r_asin(x: Self) -> Self;
    /// Arccosine, rad.
    fn r_acos(x: Self) -> Self;
    /// Natural logarithm.
    fn r_ln(x: Self) -> Self;
    /// `e^x − 1`, exact for small `x`.
    fn r_exp_m1(x: Self) -> Self;
    /// `x^y`.
    fn r_powf(x: Self, y: Self) -> Self;
}

macro_rules! real {
    ($t:ty, $unit:expr, $renorm:expr, $same:expr,
     $sqrt:ident, $sin:ident, $cos:ident, $atan2:ident, $atan:ident, $asin:ident,
     $acos:ident, $log:ident, $expm1:ident, $pow:ident) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const NAN: Self = <$t>::NAN;
            const INFINITY: Self = <$t>::INFINITY;
            const EPSILON: Self = <$t>::EPSILON;
            const UNIT_TOL: Self = $unit;
            const RENORM_TOL: Self = $renorm;
            const SAME_REL: Self = $same;

            #[inline(always)]
            fn c(x: f64) -> Self {
                x as $t
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn bits(self) -> u64 {
                self.to_bits() as u64
            }
            #[cfg(feature = "std")]
            #[inline(always)]
            fn r_sqrt(x: Self) -> Self {
                x.sqrt()
            }
            #[cfg(feature = "std")]
            #[inline(always)]
            fn r_sin(x: Self) -> Self {
                x.sin()
            }
            #[cfg(feature = "std")]
            #[inline(always)]
            fn r_cos(x: Self) -> Self {
                x.cos()
            }
            #[cfg(feature = "std")]
            #[inline(always)]
            fn r_atan2(y: Self, x: Self) -> Self {
                y.atan2(x)
            }
            #[cfg(feature = "std")]
            #[inline(always)]
            fn r_atan(x: Self) -> Self {
                x.atan()
            }
            #[cfg(feature = "std")]
            #[inline(always)]
            fn r_asin(x: Self) -> Self {
                x.asin()
            }
            #[cfg(feature = "std")]
            #[inline(always)]
            fn r_acos(x: Self) -> Self {
                x.acos()
            }
            #[cfg(feature = "std")]
            #[inline(always)]
            fn r_ln(x: Self) -> Self {
                x.ln()
            }
            #[cfg(feature = "std")]
            #[inline(always)]
            fn r_exp_m1(x: Self) -> Self {
                x.exp_m1()
            }
            #[cfg(feature = "std")]
            #[inline(always)]
            fn r_powf(x: Self, y: Self) -> Self {
                x.powf(y)
            }
            #[cfg(not(feature = "std"))]
            #[inline(always)]
            fn r_sqrt(x: Self) -> Self {
                libm::$sqrt(x)
            }
            #[cfg(not(feature = "std"))]
            #[inline(always)]
            fn r_sin(x: Self) -> Self {
                libm::$sin(x)
            }
            #[cfg(not(feature = "std"))]
            #[inline(always)]
            fn r_cos(x: Self) -> Self {
                libm::$cos(x)
            }
            #[cfg(not(feature = "std"))]
            #[inline(always)]
            fn r_atan2(y: Self, x: Self) -> Self {
                libm::$atan2(y, x)
            }
            #[cfg(not(feature = "std"))]
            #[inline(always)]
            fn r_atan(x: Self) -> Self {
                libm::$atan(x)
            }
            #[cfg(not(feature = "std"))]
            #[inline(always)]
            fn r_asin(x: Self) -> Self {
                libm::$asin(x)
            }
            #[cfg(not(feature = "std"))]
            #[inline(always)]
            fn r_acos(x: Self) -> Self {
                libm::$acos(x)
            }
            #[cfg(not(feature = "std"))]
            #[inline(always)]
            fn r_ln(x: Self) -> Self {
                libm::$log(x)
            }
            #[cfg(not(feature = "std"))]
            #[inline(always)]
            fn r_exp_m1(x: Self) -> Self {
                libm::$expm1(x)
            }
            #[cfg(not(feature = "std"))]
            #[inline(always)]
            fn r_powf(x: Self, y: Self) -> Self {
                libm::$pow(x, y)
            }
        }
    };
}

real!(f64, 1e-9, 1e-12, 1e-9, sqrt, sin, cos, atan2, atan, asin, acos, log, expm1, pow);
real!(f32, 2e-5, 1e-6, 1e-6, sqrtf, sinf, cosf, atan2f, atanf, asinf, acosf, logf, expm1f, powf);

/// Square root (`libm` without std).
#[inline(always)]
pub fn sqrt<R: Real>(x: R) -> R {
    R::r_sqrt(x)
}
/// Sine, rad.
#[inline(always)]
pub fn sin<R: Real>(x: R) -> R {
    R::r_sin(x)
}
/// Cosine, rad.
#[inline(always)]
pub fn cos<R: Real>(x: R) -> R {
    R::r_cos(x)
}
/// Four-quadrant arctangent of `y / x`, rad.
#[inline(always)]
pub fn atan2<R: Real>(y: R, x: R) -> R {
    R::r_atan2(y, x)
}
/// Arctangent, rad.
#[inline(always)]
pub fn atan<R: Real>(x: R) -> R {
    R::r_atan(x)
}
/// Arcsine, rad.
#[inline(always)]
pub fn asin<R: Real>(x: R) -> R {
    R::r_asin(x)
}
/// Arccosine, rad.
#[inline(always)]
pub fn acos<R: Real>(x: R) -> R {
    R::r_acos(x)
}
/// Natural logarithm.
#[inline(always)]
pub fn ln<R: Real>(x: R) -> R {
    R::r_ln(x)
}
/// `e^x − 1`, exact for small `x`.
#[inline(always)]
pub fn exp_m1<R: Real>(x: R) -> R {
    R::r_exp_m1(x)
}
/// `x^y`.
#[inline(always)]
pub fn powf<R: Real>(x: R, y: R) -> R {
    R::r_powf(x, y)
}

/// Degrees to radians.
pub const DEG: f64 = core::f64::consts::PI / 180.0;
