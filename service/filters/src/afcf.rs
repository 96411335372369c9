//! FCF (Wu et al. 2016) and AFCF (Li et al. 2017) as one implementation with switches
//! (SPEC §4–§7). `Params` → `Coefficients` (derived once) → `State` (`Copy`, resettable).

use crate::flags::Flags;
use crate::markley::{markley_dynamic_ref, Branch};
use crate::math::{self, Real};
use crate::quat::{gyro_or_hold, vec_is_finite, Quat, Vec3};
use crate::{AttitudeFilter, Estimate, ParamError};
use serde::{Deserialize, Serialize};
// the gyro step lives with the quaternion algebra; AFCF names it as its own (SPEC §4.1)
pub use crate::quat::{propagate, GyroMode};

/// Which quaternion the accelerometer projector acts on (SPEC §5).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AccOn {
    /// The previous estimate `q_{k-1}`, as in the paper and Wu's C++.
    #[default]
    Prev,
    /// The gyro-predicted `q_g` (removes a one-sample lag; not in the paper).
    Pred,
}

/// Adaptive weight shape (SPEC §4.6).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Adapt {
    /// AFCF: `f(e)` ramps the gains from 1 at `e1` to 0 at `e2`.
    #[default]
    Ramp,
    /// FCF: `f(e) = 1`, the norm of the measurement is ignored.
    None,
}

/// AFCF/FCF parameters. Gains are per-sample values at `dt_ref_s`; with `scale_with_dt` they are
/// rescaled to the actual `dt` so the time constant `tau = −dt_ref / ln(1 − mu0)` holds at any
/// rate (SPEC §7, C16).
///
/// `Default` is the profile chosen on real data (BROAD, 285.7 Hz; see `docs/accuracy.md`);
/// [`Params::paper`] is the paper's literal setting and [`Params::spec`] the spec's defaults.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Accelerometer gain per sample at `dt_ref_s` (0 < mu ≤ 1).
    pub mu_a0: f64,
    /// Magnetometer gain per sample at `dt_ref_s` (0 < mu ≤ 1).
    pub mu_m0: f64,
    /// Sample interval at which `mu_a0`/`mu_m0` are given, s.
    pub dt_ref_s: f64,
    /// Rescale the gains with `dt` (rate-independent time constants).
    pub scale_with_dt: bool,
    /// AFCF switching: trust the first valid sample fully (`mu = 1`), re-arm on `reset()` and
    /// on gaps longer than `dt_max_s`. `false` is the plain FCF.
    pub switching: bool,
    /// Adaptive weights (`Ramp`, AFCF) or none (FCF).
    pub adapt: Adapt,
    /// Ramp start: relative norm error below which a measurement has full weight.
    pub e1: f64,
    /// Ramp end: relative norm error at and above which a measurement is ignored.
    pub e2: f64,
    /// Local gravity in accelerometer units (9.80665 for m/s², 1 for g).
    pub g_ref: f64,
    /// Reference field magnitude in magnetometer units (from calibration); `None` takes the
    /// magnitude of the first magnetometer sample used (the paper's choice).
    pub m0: Option<f64>,
    /// Markley weight of the gravity pair (no effect with the dynamic reference).
    pub w1: f64,
    /// Markley weight of the magnetic pair.
    pub w2: f64,
    /// What the accelerometer projector acts on.
    pub acc_on: AccOn,
    /// Gyro propagation.
    pub gyro_mode: GyroMode,
    /// Gaps longer than this (s) re-initialise the AFCF as at power-on.
    pub dt_max_s: f64,
    /// Zero-norm threshold of the accelerometer, relative to `g_ref`.
    pub eps_f_rel: f64,
    /// Zero-norm threshold of the magnetometer, relative to `m0` (absolute 1e-9 before `m0`).
    pub eps_h_rel: f64,
    /// `1 − m_D²` below which the field is taken as parallel to gravity.
    pub eps_par: f64,
}

impl Default for Params {
    fn default() -> Self {
        // Chosen on the five BROAD trials by `margbus-tune` (`docs/accuracy.md`): the best
        // mean total RMSE among the sets that keep the adaptive ramp. Time constants: tilt
        // 2.0 s, heading 10.0 s, at any rate. The narrower ramp (0.05-0.1) rejects
        // accelerations that the paper's 0.1-0.2 lets through at full weight.
        Params {
            mu_a0: 0.005,
            mu_m0: 0.001,
            e1: 0.05,
            e2: 0.1,
            ..Params::spec()
        }
    }
}

impl Params {
    /// SPEC §7 defaults: `mu_a0 = mu_m0 = 0.01` at 100 Hz (tau ≈ 1 s), scaled with `dt`.
    pub const fn spec() -> Self {
        Params {
            mu_a0: 0.01,
            mu_m0: 0.01,
            dt_ref_s: 0.01,
            scale_with_dt: true,
            switching: true,
            adapt: Adapt::Ramp,
            e1: 0.1,
            e2: 0.2,
            g_ref: 9.80665,
            m0: None,
            w1: 0.5,
            w2: 0.5,
            acc_on: AccOn::Prev,
            gyro_mode: GyroMode::FirstOrder,
            dt_max_s: 0.2,
            eps_f_rel: 1e-6,
            eps_h_rel: 1e-6,
            eps_par: 1e-6,
        }
    }

    /// The paper, literally: per-sample gains 0.01/0.01 whatever the rate (no dt scaling).
    pub const fn paper() -> Self {
        Params {
            scale_with_dt: false,
            ..Params::spec()
        }
    }

    /// The plain FCF with these gains: no switching, no adaptation.
    pub const fn fcf(self) -> Self {
        Params {
            switching: false,
            adapt: Adapt::None,
            ..self
        }
    }

    /// Time constant (s) of a per-sample gain `mu0` given at `dt_ref_s`.
    pub fn time_constant_s(&self, mu0: f64) -> f64 {
        -self.dt_ref_s / math::ln(1.0 - mu0)
    }

    /// Check every value; the error names the key and the accepted range.
    pub fn validate(&self) -> Result<(), ParamError> {
        let unit = |k, v: f64| {
            if v > 0.0 && v <= 1.0 {
                Ok(())
            } else {
                Err(ParamError::new(k, "must be in (0, 1]"))
            }
        };
        let pos = |k, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(ParamError::new(k, "must be finite and > 0"))
            }
        };
        let nonneg = |k, v: f64| {
            if v >= 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(ParamError::new(k, "must be finite and >= 0"))
            }
        };
        unit("mu_a0", self.mu_a0)?;
        unit("mu_m0", self.mu_m0)?;
        pos("dt_ref_s", self.dt_ref_s)?;
        nonneg("e1", self.e1)?;
        if !(self.e2 > self.e1 && self.e2.is_finite()) {
            return Err(ParamError::new("e2", "must be finite and > e1"));
        }
        pos("g_ref", self.g_ref)?;
        if let Some(m0) = self.m0 {
            pos("m0", m0)?;
        }
        nonneg("w1", self.w1)?;
        nonneg("w2", self.w2)?;
        if self.w1 + self.w2 <= 0.0 {
            return Err(ParamError::new("w2", "w1 + w2 must be > 0"));
        }
        pos("dt_max_s", self.dt_max_s)?;
        nonneg("eps_f_rel", self.eps_f_rel)?;
        nonneg("eps_h_rel", self.eps_h_rel)?;
        nonneg("eps_par", self.eps_par)?;
        Ok(())
    }
}

/// Quantities derived once from [`Params`], in the filter's precision: the parameters the
/// update reads, and what is worked out from them.
#[derive(Clone, Copy, Debug)]
struct Coefficients<R> {
    /// `ln(1 − mu0) / dt_ref` per channel: `gain(dt) = −expm1(dt · k)`.
    k_a: R,
    k_m: R,
    inv_ramp_span: R,
    eps_f: R,
    inv_g_ref: R,
    mu_a0: R,
    mu_m0: R,
    e1: R,
    e2: R,
    g_ref: R,
    w1: R,
    w2: R,
    dt_max: R,
    eps_h_rel: R,
    eps_par: R,
}

impl<R: Real> Coefficients<R> {
    fn new(p: &Params) -> Self {
        Coefficients {
            k_a: R::c(math::ln(1.0 - p.mu_a0) / p.dt_ref_s),
            k_m: R::c(math::ln(1.0 - p.mu_m0) / p.dt_ref_s),
            inv_ramp_span: R::c(1.0 / (p.e2 - p.e1)),
            eps_f: R::c(p.eps_f_rel * p.g_ref),
            inv_g_ref: R::c(1.0 / p.g_ref),
            mu_a0: R::c(p.mu_a0),
            mu_m0: R::c(p.mu_m0),
            e1: R::c(p.e1),
            e2: R::c(p.e2),
            g_ref: R::c(p.g_ref),
            w1: R::c(p.w1),
            w2: R::c(p.w2),
            dt_max: R::c(p.dt_max_s),
            eps_h_rel: R::c(p.eps_h_rel),
            eps_par: R::c(p.eps_par),
        }
    }
}

/// The filter state: `Copy`, so a caller can snapshot and restore it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct State<R: Real = f64> {
    /// Attitude, body (FRD) → nav (NED), unit.
    pub q: Quat<R>,
    /// The accelerometer has been used since (re)start: the tilt is valid.
    pub acc_init: bool,
    /// The magnetometer stage has run since (re)start: the heading is valid.
    pub mag_init: bool,
    /// Reference field magnitude in use (from `Params::m0` or the first sample).
    pub m0: Option<R>,
}

/// AFCF (or FCF, by its params), in f64 unless said (`Afcf::<f32>::in_precision`).
#[derive(Clone, Debug)]
pub struct Afcf<R: Real = f64> {
    params: Params,
    coef: Coefficients<R>,
    state: State<R>,
    /// Gains for the last `dt` seen (its bits), so `expm1` runs only when `dt` changes.
    gain_dt_bits: u64,
    gain_a: R,
    gain_m: R,
}

impl Afcf {
    /// A filter in f64 with validated params, at identity, not initialised.
    pub fn new(params: Params) -> Result<Self, ParamError> {
        Self::in_precision(params)
    }
}

impl<R: Real> Afcf<R> {
    /// [`Afcf::new`] in the precision `R` (`Afcf::<f32>::in_precision(p)`).
    pub fn in_precision(params: Params) -> Result<Self, ParamError> {
        params.validate()?;
        let mut f = Afcf {
            params,
            coef: Coefficients::new(&params),
            state: State {
                q: Quat::IDENTITY,
                acc_init: !params.switching,
                mag_init: !params.switching,
                m0: params.m0.map(R::c),
            },
            gain_dt_bits: 0,
            gain_a: R::ZERO,
            gain_m: R::ZERO,
        };
        f.set_gains(R::NAN);
        Ok(f)
    }

    /// The parameters it was built with.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The state (attitude, gains, the last `e_a`, `e_m`).
    pub fn state(&self) -> &State<R> {
        &self.state
    }

    /// Replaces the state (a warm start, or a test that needs a given one).
    pub fn set_state(&mut self, s: State<R>) {
        self.state = s;
    }

    /// Restart from `q_init`; the AFCF re-arms its switching (the FCF does not). `m0` is kept.
    pub fn reset_to(&mut self, q_init: Quat<R>) {
        self.state.q = q_init;
        if self.params.switching {
            self.state.acc_init = false;
            self.state.mag_init = false;
        }
    }

    #[inline(always)]
    fn set_gains(&mut self, dt: R) {
        self.gain_dt_bits = dt.bits();
        if self.params.scale_with_dt {
            self.gain_a = -math::exp_m1(dt * self.coef.k_a);
            self.gain_m = -math::exp_m1(dt * self.coef.k_m);
        } else {
            self.gain_a = self.coef.mu_a0;
            self.gain_m = self.coef.mu_m0;
        }
    }

    /// `f(e)` of SPEC §4.6 (1 with `Adapt::None`); 0 for a non-finite `e`.
    #[inline(always)]
    fn weight(&self, e: R) -> R {
        match self.params.adapt {
            Adapt::None => R::ONE,
            Adapt::Ramp => ramp(e, self.coef.e1, self.coef.e2, self.coef.inv_ramp_span),
        }
    }

    #[inline(always)]
    fn output(&self, flags: Flags, mu_a: R, mu_m: R, e_a: R, e_m: R) -> Estimate<R> {
        let mut flags = flags;
        flags.set(Flags::ATTITUDE_VALID, self.state.acc_init);
        flags.set(Flags::HEADING_VALID, self.state.mag_init);
        Estimate {
            q: self.state.q,
            flags,
            mu_a,
            mu_m,
            e_a,
            e_m,
        }
    }

    /// One step of SPEC §6.3: gyro `w` (rad/s), specific force `f`, field `h`, interval `dt` (s).
    /// Never panics; the returned quaternion is always finite and unit.
    #[inline]
    pub fn step(&mut self, w: &Vec3<R>, f: &Vec3<R>, h: &Vec3<R>, dt: R) -> Estimate<R> {
        let (zero, one) = (R::ZERO, R::ONE);
        let mut fl = Flags::EMPTY;
        let (mut e_a, mut e_m) = (R::NAN, R::NAN);
        // 1. reject dt
        if !(dt.is_finite() && dt > zero) {
            return self.output(Flags::REJECTED_DT, zero, zero, e_a, e_m);
        }
        if dt.bits() != self.gain_dt_bits {
            self.set_gains(dt);
        }
        let p = &self.params;
        let k = &self.coef;
        let mut st = self.state;
        // 2. long gap: power-on semantics
        if p.switching && dt > k.dt_max {
            st.acc_init = false;
            st.mag_init = false;
            fl.insert(Flags::REINIT);
        }
        // 3. gyro
        let w = gyro_or_hold(w, &mut fl);
        // 4. accelerometer
        let nf = f.norm();
        let acc_ok = vec_is_finite(f) && nf.is_finite() && nf > k.eps_f;
        let a = if acc_ok {
            e_a = (nf - k.g_ref).abs() * k.inv_g_ref;
            f * (-one / nf)
        } else {
            fl.insert(Flags::ACC_INVALID);
            Vec3::zeros()
        };
        // 5. gyro propagation
        let q_g = propagate(&st.q, &w, dt, p.gyro_mode);
        // 6. accelerometer gain
        let mu_a = if !acc_ok {
            zero
        } else if !st.acc_init {
            fl.insert(Flags::ACC_INIT);
            one
        } else {
            let fe = self.weight(e_a);
            fl.set(Flags::ACC_REJECTED, fe == zero);
            fl.set(Flags::ACC_DOWNWEIGHTED, fe > zero && fe < one);
            self.gain_a * fe
        };
        // 7. accelerometer correction (P-11). `q_raw` is normalised below; the magnetometer
        // stage takes a_hat = g_b(q_raw) / |q_raw|^2 (g_b is quadratic), so it need not wait
        // for the square root.
        let q_raw = if mu_a > zero {
            let base = match p.acc_on {
                AccOn::Prev => st.q,
                AccOn::Pred => q_g,
            };
            let mut q_acc = project(&a, &base);
            if mu_a == one && q_acc.norm_squared() < R::c(0.01) {
                q_acc = project(&a, &seed(&a));
                fl.insert(Flags::SEED_GUARD);
            }
            q_g.blend(one - mu_a, &q_acc, mu_a)
        } else {
            q_g
        };
        let inv_n2 = one / q_raw.norm_squared();
        let q_awc = q_raw.scale(math::sqrt(inv_n2));
        if acc_ok {
            st.acc_init = true;
        }
        // 8. magnetometer stage (P-12..P-15)
        let mut q_out = q_awc;
        let mut mu_m = zero;
        if st.acc_init {
            let nh = h.norm();
            let eps_h = match st.m0 {
                Some(m0) => k.eps_h_rel * m0,
                None => R::c(1e-9),
            };
            if vec_is_finite(h) && nh.is_finite() && nh > eps_h {
                let m0 = *st.m0.get_or_insert(nh);
                let m = h * (one / nh);
                e_m = (nh - m0).abs() / m0;
                let mu = if !st.mag_init {
                    fl.insert(Flags::MAG_INIT);
                    one
                } else {
                    let fe = self.weight(e_m);
                    fl.set(Flags::MAG_REJECTED, fe == zero);
                    fl.set(Flags::MAG_DOWNWEIGHTED, fe > zero && fe < one);
                    self.gain_m * fe
                };
                if mu > zero {
                    let a_hat = q_raw.gravity_body() * inv_n2;
                    let m_d = a_hat.dot(&m);
                    let s2 = one - m_d * m_d;
                    if s2 > k.eps_par {
                        match markley_dynamic_ref(&a_hat, &m, math::sqrt(s2), m_d, k.w1, k.w2) {
                            Some(sol) => {
                                let mut q_am = sol.q;
                                fl.set(Flags::MARKLEY_ROTATED, sol.rotated);
                                fl.set(
                                    Flags::MARKLEY_ALPHA_NEGATIVE,
                                    sol.branch == Branch::AlphaNegative,
                                );
                                if q_am.dot(&q_awc) < zero {
                                    q_am = q_am.neg();
                                    fl.insert(Flags::SIGN_FLIPPED);
                                }
                                q_out = q_awc.blend(one - mu, &q_am, mu).normalize();
                                st.mag_init = true;
                                mu_m = mu;
                            }
                            None => fl.insert(Flags::MARKLEY_FAILED),
                        }
                    } else {
                        fl.insert(Flags::MAG_PARALLEL);
                    }
                }
            } else {
                fl.insert(Flags::MAG_INVALID);
            }
        }
        // 9. commit, unless arithmetic overflowed on absurd inputs
        if q_out.is_finite() && (q_out.norm_squared() - one).abs() < R::UNIT_TOL {
            st.q = q_out;
            self.state = st;
        } else {
            fl.insert(Flags::NUMERIC_GUARD);
            return self.output(fl, zero, zero, e_a, e_m);
        }
        self.output(fl, mu_a, mu_m, e_a, e_m)
    }
}

impl<R: Real> AttitudeFilter<R> for Afcf<R> {
    #[inline]
    fn update(&mut self, w: &Vec3<R>, f: &Vec3<R>, h: &Vec3<R>, dt: R) -> Estimate<R> {
        self.step(w, f, h, dt)
    }

    fn reset(&mut self) {
        self.reset_to(Quat::IDENTITY);
    }

    fn attitude(&self) -> Quat<R> {
        self.state.q
    }
}

/// `P(a) q = (W_a(a) + I) q / 2` (SPEC §4.2), not normalised.
#[inline(always)]
pub fn project<R: Real>(a: &Vec3<R>, q: &Quat<R>) -> Quat<R> {
    let (ax, ay, az) = (a.x, a.y, a.z);
    let (q0, q1, q2, q3) = (q.w, q.x, q.y, q.z);
    let half = R::c(0.5);
    Quat::new(
        half * (q0 + az * q0 + ay * q1 - ax * q2),
        half * (q1 + ay * q0 - az * q1 + ax * q3),
        half * (q2 - ax * q0 - az * q2 + ay * q3),
        half * (q3 + ax * q1 + ay * q2 + az * q3),
    )
}

/// Seed of the SPEC §4.2 guard: `|P(a) seed| ≥ 1/√2` for every unit `a`.
#[inline(always)]
pub fn seed<R: Real>(a: &Vec3<R>) -> Quat<R> {
    if a.z >= R::ZERO {
        Quat::IDENTITY
    } else {
        Quat::new(R::ZERO, R::ONE, R::ZERO, R::ZERO)
    }
}

/// The adaptive weight `f(e)` of SPEC §4.6 with thresholds `e1 < e2`.
#[inline(always)]
pub fn ramp<R: Real>(e: R, e1: R, e2: R, inv_span: R) -> R {
    if e <= e1 {
        R::ONE
    } else if e < e2 {
        (e2 - e) * inv_span
    } else {
        R::ZERO
    }
}
