//! Elementary functions: the platform's with `std`, `libm`'s without.
//!
//! Both round `sqrt` correctly (IEEE 754), so the two builds agree bit for bit on it; the
//! transcendental functions may differ in the last ulp.

#[cfg(feature = "std")]
mod imp {
    /// Square root (`libm` without std).
    #[inline(always)]
    pub fn sqrt(x: f64) -> f64 {
        x.sqrt()
    }
    /// Sine, rad.
    #[inline(always)]
    pub fn sin(x: f64) -> f64 {
        x.sin()
    }
    /// Cosine, rad.
    #[inline(always)]
    pub fn cos(x: f64) -> f64 {
        x.cos()
    }
    /// Four-quadrant arctangent of `y / x`, rad.
    #[inline(always)]
    pub fn atan2(y: f64, x: f64) -> f64 {
        y.atan2(x)
    }
    /// Arctangent, rad.
    #[inline(always)]
    pub fn atan(x: f64) -> f64 {
        x.atan()
    }
    /// Arcsine, rad.
    #[inline(always)]
    pub fn asin(x: f64) -> f64 {
        x.asin()
    }
    /// Arccosine, rad.
    #[inline(always)]
    pub fn acos(x: f64) -> f64 {
        x.acos()
    }
    /// Natural logarithm.
    #[inline(always)]
    pub fn ln(x: f64) -> f64 {
        x.ln()
    }
    /// `e^x − 1`, exact for small `x`.
    #[inline(always)]
    pub fn exp_m1(x: f64) -> f64 {
        x.exp_m1()
    }
    /// `x^y`.
    #[inline(always)]
    pub fn powf(x: f64, y: f64) -> f64 {
        x.powf(y)
    }
}

#[cfg(not(feature = "std"))]
mod imp {
    /// Square root (`libm` without std).
    #[inline(always)]
    pub fn sqrt(x: f64) -> f64 {
        libm::sqrt(x)
    }
    /// Sine, rad.
    #[inline(always)]
    pub fn sin(x: f64) -> f64 {
        libm::sin(x)
    }
    /// Cosine, rad.
    #[inline(always)]
    pub fn cos(x: f64) -> f64 {
        libm::cos(x)
    }
    /// Four-quadrant arctangent of `y / x`, rad.
    #[inline(always)]
    pub fn atan2(y: f64, x: f64) -> f64 {
        libm::atan2(y, x)
    }
    /// Arctangent, rad.
    #[inline(always)]
    pub fn atan(x: f64) -> f64 {
        libm::atan(x)
    }
    /// Arcsine, rad.
    #[inline(always)]
    pub fn asin(x: f64) -> f64 {
        libm::asin(x)
    }
    /// Arccosine, rad.
    #[inline(always)]
    pub fn acos(x: f64) -> f64 {
        libm::acos(x)
    }
    /// Natural logarithm.
    #[inline(always)]
    pub fn ln(x: f64) -> f64 {
        libm::log(x)
    }
    /// `e^x − 1`, exact for small `x`.
    #[inline(always)]
    pub fn exp_m1(x: f64) -> f64 {
        libm::expm1(x)
    }
    /// `x^y`.
    #[inline(always)]
    pub fn powf(x: f64, y: f64) -> f64 {
        libm::pow(x, y)
    }
}

pub use imp::*;

/// Degrees to radians.
pub const DEG: f64 = core::f64::consts::PI / 180.0;
