//! Error metrics of SPEC §10 and of the BROAD benchmark (`../shared/data/README.md`).

use crate::math;
use crate::quat::{Quat, Q_NED_TO_ENU};

/// A body→NED estimate as body→ENU: `q_ENU = q_NED→ENU ⊗ q_NED`.
#[inline]
pub fn ned_to_enu(q: &Quat) -> Quat {
    Q_NED_TO_ENU.mul(q)
}

/// BROAD's error split of `q_err = q_est ⊗ q_ref⁻¹` (both rotating sensor → earth, same
/// earth frame with z vertical): `(total, heading, inclination)` in rad.
pub fn broad_errors(q_est: &Quat, q_ref: &Quat) -> (f64, f64, f64) {
    let e = q_est.mul(&q_ref.conj());
    let n = e.norm();
    let (w, z) = ((e.w / n).abs(), (e.z / n).abs());
    let total = 2.0 * math::acos(w.min(1.0));
    let heading = 2.0 * math::atan2(z, w);
    let inclination = 2.0 * math::acos(math::sqrt(w * w + z * z).min(1.0));
    (total, heading, inclination)
}

/// Root mean square of a stream of values.
#[derive(Clone, Copy, Debug, Default)]
pub struct Rms {
    sum_sq: f64,
    n: u64,
}

impl Rms {
    /// Adds one value.
    pub fn push(&mut self, x: f64) {
        self.sum_sq += x * x;
        self.n += 1;
    }
    /// Values added.
    pub fn count(&self) -> u64 {
        self.n
    }
    /// NaN when empty.
    pub fn value(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            math::sqrt(self.sum_sq / self.n as f64)
        }
    }
}

/// Convergence time of SPEC §10: the earliest `t` such that every error sample in `[t, t_q]`
/// is below `threshold`. Samples are `(t, error)` in time order; those after `t_q` are ignored.
/// `None` ("n/c") when the last sample at or before `t_q` is not below the threshold or there
/// is none.
pub fn convergence_time(
    samples: impl IntoIterator<Item = (f64, f64)>,
    threshold: f64,
    t_q: f64,
) -> Option<f64> {
    let mut start: Option<f64> = None;
    for (t, e) in samples {
        if t > t_q {
            break;
        }
        if e < threshold {
            start.get_or_insert(t);
        } else {
            start = None;
        }
    }
    start
}
