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

/// The elementary functions: the platform's (the inherent method of the float type) with
/// `std`, `libm`'s without (`libm::Libm<T>` names them alike for both widths).
macro_rules! elementary {
    ($t:ty) => {
        elementary!($t:
            r_sqrt(x) = sqrt | sqrt;
            r_sin(x) = sin | sin;
            r_cos(x) = cos | cos;
            r_atan2(y, x) = atan2 | atan2;
            r_atan(x) = atan | atan;
            r_asin(x) = asin | asin;
            r_acos(x) = acos | acos;
            r_ln(x) = ln | log;
            r_exp_m1(x) = exp_m1 | expm1;
            r_powf(x, y) = powf | pow;
        );
    };
    ($t:ty: $($name:ident($($a:ident),+) = $std:ident | $libm:ident;)*) => {$(
        #[inline(always)]
        fn $name($($a: Self),+) -> Self {
            #[cfg(feature = "std")]
            {
                <$t>::$std($($a),+)
            }
            #[cfg(not(feature = "std"))]
            {
                libm::Libm::<$t>::$libm($($a),+)
            }
        }
    )*};
}

macro_rules! real {
    ($t:ty, $unit:expr, $renorm:expr, $same:expr) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const NAN: Self = <$t>::NAN;
            const INFINITY: Self = <$t>::INFINITY;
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
            elementary!($t);
        }
    };
}

real!(f64, 1e-9, 1e-12, 1e-9);
real!(f32, 2e-5, 1e-6, 1e-6);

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
