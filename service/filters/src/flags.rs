//! Per-update flags: why an update did what it did (in the spirit of x-io Fusion's flags).

use serde::{Deserialize, Serialize};

/// A set of [`Flags`] bits. Plain `u32` so it crosses process and language boundaries as is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Flags(pub u32);

macro_rules! flag_bits {
    ($($(#[$doc:meta])* $name:ident = $bit:expr;)*) => {
        impl Flags {
            $($(#[$doc])* pub const $name: Flags = Flags(1 << $bit);)*
            /// Every named flag with its name, in bit order.
            pub const ALL: &'static [(&'static str, Flags)] = &[$((stringify!($name), Flags::$name)),*];
        }
    };
}

flag_bits! {
    /// `dt` was not finite or not positive: the sample was ignored, state unchanged.
    REJECTED_DT = 0;
    /// `dt > dt_max`: the filter re-initialised as at power-on before using this sample.
    REINIT = 1;
    /// The gyro reading was not finite; `w = 0` was used for this step.
    GYRO_INVALID = 2;
    /// The accelerometer reading was zero or not finite; tilt was not corrected.
    ACC_INVALID = 3;
    /// The accelerometer initialised the tilt on this sample (`mu_a = 1`).
    ACC_INIT = 4;
    /// The accelerometer norm was inside the ramp (`0 < f(e_a) < 1`): down-weighted.
    ACC_DOWNWEIGHTED = 5;
    /// The accelerometer norm was beyond the ramp (`f(e_a) = 0`): rejected.
    ACC_REJECTED = 6;
    /// The seed guard of SPEC §4.2 replaced a base quaternion that was orthogonal to `P(a)`.
    SEED_GUARD = 7;
    /// The magnetometer reading was zero or not finite; heading was not corrected.
    MAG_INVALID = 8;
    /// The magnetometer initialised the heading on this sample (`mu_m = 1`).
    MAG_INIT = 9;
    /// The magnetometer norm was inside the ramp: down-weighted.
    MAG_DOWNWEIGHTED = 10;
    /// The magnetometer norm was beyond the ramp: rejected.
    MAG_REJECTED = 11;
    /// The field was parallel to gravity (`1 − m_D² ≤ eps_par`): heading unobservable, skipped.
    MAG_PARALLEL = 12;
    /// Markley's solution was degenerate (`gamma ≈ 0`); the magnetometer stage was skipped.
    MARKLEY_FAILED = 13;
    /// Markley's C17 guard rotated the references (informational).
    MARKLEY_ROTATED = 14;
    /// Markley's `alpha < 0` branch was taken (informational).
    MARKLEY_ALPHA_NEGATIVE = 15;
    /// The hemisphere alignment negated `q_am` before the blend (informational).
    SIGN_FLIPPED = 16;
    /// Arithmetic overflowed (absurd inputs); the previous attitude was kept.
    NUMERIC_GUARD = 17;
    /// The output attitude (tilt) is valid: the accelerometer has been used since (re)start.
    ATTITUDE_VALID = 18;
    /// The output heading is valid: the magnetometer has been used since (re)start.
    HEADING_VALID = 19;
    /// The tilt is settled: the filter's own evidence (the specific force's tilt against its
    /// vertical, averaged) says the tilt agrees with gravity to about a degree, and has for a
    /// while. A filter that keeps no such evidence never sets it.
    TILT_SETTLED = 20;
    /// The heading is settled: the tilt is, the field has been trusted recently, and the
    /// heading's corrections, averaged, say it agrees with the field.
    HEADING_SETTLED = 21;
}

impl Flags {
    /// No flag set.
    pub const EMPTY: Flags = Flags(0);

    /// Every flag of `other` is set.
    #[inline(always)]
    pub fn contains(self, other: Flags) -> bool {
        self.0 & other.0 == other.0
    }

    /// Sets the flags of `other`.
    #[inline(always)]
    pub fn insert(&mut self, other: Flags) {
        self.0 |= other.0;
    }

    /// Sets (`on`) or clears the flags of `other`.
    #[inline(always)]
    pub fn set(&mut self, other: Flags, on: bool) {
        if on {
            self.insert(other);
        }
    }

    /// Names of the flags that are set.
    pub fn names(self) -> impl Iterator<Item = &'static str> {
        Flags::ALL
            .iter()
            .filter(move |(_, f)| self.contains(*f))
            .map(|(n, _)| *n)
    }
}

impl core::ops::BitOr for Flags {
    type Output = Flags;
    fn bitor(self, o: Flags) -> Flags {
        Flags(self.0 | o.0)
    }
}
