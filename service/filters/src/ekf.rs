//! The comparison EKF of SPEC §9: additive quaternion + gyro bias (7 states), measurement
//! `[a; m]` (unit vectors), Joseph-form update, optional norm gating, two-vector or cold init.

use crate::afcf::ramp;
use crate::flags::Flags;
use crate::markley::markley;
use crate::math::{self, Real, DEG};
use crate::quat::{gyro_or_hold, skew, vec_is_finite, Quat, Vec3};
use crate::{AttitudeFilter, Estimate, ParamError};
use nalgebra::{Matrix3, Matrix4, SMatrix, SVector};
use serde::{Deserialize, Serialize};

type Mat7<R> = SMatrix<R, 7, 7>;

/// How the EKF starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Init {
    /// Markley two-vector solution of the first valid (a, m) pair, small P0.
    #[default]
    TwoVector,
    /// Identity with a large P0 (q variance 1).
    Cold,
}

/// EKF parameters (SPEC §9). Rate-independent: the per-sample gyro noise is derived from the
/// noise density and `dt`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Gyro white-noise density, rad/s/√Hz (per-sample std = density / √dt).
    pub gyro_noise_density: f64,
    /// Gyro bias random walk, rad/s/√s.
    pub gyro_bias_walk: f64,
    /// Initial gyro bias std, rad/s.
    pub gyro_bias_sigma0: f64,
    /// Accelerometer direction noise (normalised units), absorbs dynamic acceleration too.
    pub sigma_acc: f64,
    /// Magnetometer direction noise (normalised units).
    pub sigma_mag: f64,
    /// Magnetic dip of the reference field `m_ref = (cos dip, 0, sin dip)`, rad; `None` takes it
    /// from the first (a, m) pair, which should then be recorded at rest.
    pub mag_dip_rad: Option<f64>,
    /// How the state starts at the first sample.
    pub init: Init,
    /// Gated variant: skip a block whose norm error is at or beyond `e2`, inflate its R by
    /// `1 / max(f(e), 0.01)` inside the ramp.
    pub gated: bool,
    /// Norm error where the gated variant starts to inflate R.
    pub e1: f64,
    /// Norm error at and beyond which the gated variant skips the block.
    pub e2: f64,
    /// Local gravity in accelerometer units.
    pub g_ref: f64,
    /// Reference field magnitude for gating; `None`: the first sample's.
    pub m0: Option<f64>,
    /// Gaps longer than this (s) re-initialise the filter.
    pub dt_max_s: f64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            gyro_noise_density: 0.01 * DEG,
            gyro_bias_walk: 1e-4,
            gyro_bias_sigma0: 0.5 * DEG,
            sigma_acc: 0.05,
            sigma_mag: 0.05,
            mag_dip_rad: None,
            init: Init::TwoVector,
            gated: true,
            e1: 0.1,
            e2: 0.2,
            g_ref: 9.80665,
            m0: None,
            dt_max_s: 0.2,
        }
    }
}

impl Params {
    /// Checks every value; the error names the first one out of range.
    pub fn validate(&self) -> Result<(), ParamError> {
        let pos = |k, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(ParamError::new(k, "must be finite and > 0"))
            }
        };
        pos("gyro_noise_density", self.gyro_noise_density)?;
        if !(self.gyro_bias_walk >= 0.0 && self.gyro_bias_walk.is_finite()) {
            return Err(ParamError::new("gyro_bias_walk", "must be finite and >= 0"));
        }
        pos("gyro_bias_sigma0", self.gyro_bias_sigma0)?;
        pos("sigma_acc", self.sigma_acc)?;
        pos("sigma_mag", self.sigma_mag)?;
        if let Some(d) = self.mag_dip_rad {
            if !(d.abs() < 0.5 * core::f64::consts::PI) {
                return Err(ParamError::new("mag_dip_rad", "must be in (-pi/2, pi/2)"));
            }
        }
        if !(self.e1 >= 0.0 && self.e2 > self.e1 && self.e2.is_finite()) {
            return Err(ParamError::new("e2", "needs 0 <= e1 < e2, finite"));
        }
        pos("g_ref", self.g_ref)?;
        if let Some(m0) = self.m0 {
            pos("m0", m0)?;
        }
        pos("dt_max_s", self.dt_max_s)?;
        Ok(())
    }
}

/// EKF state: `x = [q; b_g]` and its covariance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State<R: Real = f64> {
    /// Attitude, body → NED.
    pub q: Quat<R>,
    /// Gyro bias estimate, rad/s.
    pub bias: Vec3<R>,
    /// Error covariance of `[q; b_g]`.
    pub p: Mat7<R>,
    /// The first sample has been taken.
    pub initialized: bool,
    /// The heading has been initialised from the field.
    pub heading_valid: bool,
    /// Reference field direction in NED (from the dip, or the first sample).
    pub m_ref: Option<Vec3<R>>,
    /// Reference field magnitude for gating (the first sample's unless given).
    pub m0: Option<R>,
}

/// The comparison EKF (SPEC §9): 7 states, quaternion and gyro bias.
#[derive(Clone, Debug)]
pub struct Ekf<R: Real = f64> {
    params: Params,
    k: Coefficients<R>,
    state: State<R>,
}

/// The parameters the update reads, in the filter's precision.
#[derive(Clone, Copy, Debug)]
struct Coefficients<R> {
    g_ref: R,
    e1: R,
    e2: R,
    sigma_acc: R,
    sigma_mag: R,
    gyro_noise_density: R,
    gyro_bias_walk: R,
    bias_var0: R,
    dt_max_s: R,
}

impl Ekf {
    /// A filter in f64 before its first sample; refuses parameters out of range.
    pub fn new(params: Params) -> Result<Self, ParamError> {
        Self::in_precision(params)
    }
}

impl<R: Real> Ekf<R> {
    /// [`Ekf::new`] in the precision `R` (`Ekf::<f32>::in_precision(p)`).
    pub fn in_precision(params: Params) -> Result<Self, ParamError> {
        params.validate()?;
        let k = Coefficients {
            g_ref: R::c(params.g_ref),
            e1: R::c(params.e1),
            e2: R::c(params.e2),
            sigma_acc: R::c(params.sigma_acc),
            sigma_mag: R::c(params.sigma_mag),
            gyro_noise_density: R::c(params.gyro_noise_density),
            gyro_bias_walk: R::c(params.gyro_bias_walk),
            bias_var0: R::c(params.gyro_bias_sigma0 * params.gyro_bias_sigma0),
            dt_max_s: R::c(params.dt_max_s),
        };
        Ok(Ekf {
            params,
            k,
            state: State {
                q: Quat::IDENTITY,
                bias: Vec3::zeros(),
                p: Mat7::identity(),
                initialized: false,
                heading_valid: false,
                m_ref: params
                    .mag_dip_rad
                    .map(|d| Vec3::new(R::c(math::cos(d)), R::ZERO, R::c(math::sin(d)))),
                m0: params.m0.map(R::c),
            },
        })
    }

    /// The parameters it was built with.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The state.
    pub fn state(&self) -> &State<R> {
        &self.state
    }

    /// Estimated gyro bias, rad/s.
    pub fn bias(&self) -> Vec3<R> {
        self.state.bias
    }

    fn p0(&self, q_var: R) -> Mat7<R> {
        let b = self.k.bias_var0;
        Mat7::from_diagonal(&SVector::<R, 7>::from([
            q_var, q_var, q_var, q_var, b, b, b,
        ]))
    }

    fn output(&self, flags: Flags, mu_a: R, mu_m: R, e_a: R, e_m: R) -> Estimate<R> {
        let mut flags = flags;
        flags.set(Flags::ATTITUDE_VALID, self.state.initialized);
        flags.set(
            Flags::HEADING_VALID,
            self.state.initialized && self.state.heading_valid,
        );
        Estimate {
            q: self.state.q,
            flags,
            mu_a,
            mu_m,
            e_a,
            e_m,
        }
    }

    /// Initialise from this sample; false when it cannot be used.
    fn initialize(&mut self, a: Option<Vec3<R>>, m: Option<Vec3<R>>, fl: &mut Flags) -> bool {
        match self.params.init {
            Init::Cold => {
                self.state.q = Quat::IDENTITY;
                self.state.p = self.p0(R::ONE);
            }
            Init::TwoVector => {
                let (Some(a), Some(m)) = (a, m) else {
                    return false;
                };
                let m_ref = match self.state.m_ref {
                    Some(r) => r,
                    None => {
                        let m_d = a.dot(&m).clamp(-R::ONE, R::ONE);
                        Vec3::new(math::sqrt(R::ONE - m_d * m_d), R::ZERO, m_d)
                    }
                };
                let Some(sol) =
                    markley([&a, &m], [&Vec3::<R>::z(), &m_ref], [R::c(0.5), R::c(0.5)])
                else {
                    fl.insert(Flags::MARKLEY_FAILED);
                    return false;
                };
                self.state.m_ref = Some(m_ref);
                self.state.q = sol.q;
                self.state.p = self.p0(R::c(1e-3));
                fl.insert(Flags::ACC_INIT | Flags::MAG_INIT);
            }
        }
        self.state.bias = Vec3::zeros();
        self.state.initialized = true;
        self.state.heading_valid = self.params.init == Init::TwoVector;
        true
    }

    /// Weight of a block: `None` to skip it, else the factor dividing its R.
    fn gate(&self, e: R) -> Option<R> {
        if !self.params.gated {
            return Some(R::ONE);
        }
        let fe = ramp(e, self.k.e1, self.k.e2, R::ONE / (self.k.e2 - self.k.e1));
        if fe > R::ZERO {
            Some(fe.max(R::c(0.01)))
        } else {
            None
        }
    }

    /// One filter step (predict, then update with the blocks that pass).
    pub fn step(&mut self, w: &Vec3<R>, f: &Vec3<R>, h: &Vec3<R>, dt: R) -> Estimate<R> {
        let mut fl = Flags::EMPTY;
        let (mut e_a, mut e_m) = (R::NAN, R::NAN);
        let zero = R::ZERO;
        if !(dt.is_finite() && dt > zero) {
            return self.output(Flags::REJECTED_DT, zero, zero, e_a, e_m);
        }
        let saved = self.state;
        if self.state.initialized && dt > self.k.dt_max_s {
            self.state.initialized = false;
            fl.insert(Flags::REINIT);
        }
        let w = gyro_or_hold(w, &mut fl);
        let nf = f.norm();
        let a = if vec_is_finite(f) && nf.is_finite() && nf > R::c(1e-6) * self.k.g_ref {
            e_a = (nf - self.k.g_ref).abs() / self.k.g_ref;
            Some(-f / nf)
        } else {
            fl.insert(Flags::ACC_INVALID);
            None
        };
        let nh = h.norm();
        let eps_h = self.state.m0.map_or(R::c(1e-9), |m0| R::c(1e-6) * m0);
        let m = if vec_is_finite(h) && nh.is_finite() && nh > eps_h {
            Some(h / nh)
        } else {
            fl.insert(Flags::MAG_INVALID);
            None
        };
        if !self.state.initialized && !self.initialize(a, m, &mut fl) {
            return self.output(fl, zero, zero, e_a, e_m);
        }
        if m.is_some() {
            let m0 = *self.state.m0.get_or_insert(nh);
            e_m = (nh - m0).abs() / m0;
        }

        self.predict(&w, dt);

        let wa = a.and_then(|_| self.gate(e_a));
        let wm = match (m, self.state.m_ref) {
            (Some(_), Some(_)) => self.gate(e_m),
            _ => None,
        };
        fl.set(Flags::ACC_REJECTED, a.is_some() && wa.is_none());
        fl.set(
            Flags::MAG_REJECTED,
            m.is_some() && self.state.m_ref.is_some() && wm.is_none(),
        );
        let ra = wa.map(|k| self.k.sigma_acc * self.k.sigma_acc / k);
        let rm = wm.map(|k| self.k.sigma_mag * self.k.sigma_mag / k);
        match (a, ra, m, rm, self.state.m_ref) {
            (Some(a), Some(ra), Some(m), Some(rm), Some(mr)) => {
                let (ha, ja) = measure(&self.state.q, &Vec3::<R>::z());
                let (hm, jm) = measure(&self.state.q, &mr);
                let mut z = SVector::<R, 6>::zeros();
                let mut hx = SVector::<R, 6>::zeros();
                let mut jac = SMatrix::<R, 6, 4>::zeros();
                z.fixed_rows_mut::<3>(0).copy_from(&a);
                z.fixed_rows_mut::<3>(3).copy_from(&m);
                hx.fixed_rows_mut::<3>(0).copy_from(&ha);
                hx.fixed_rows_mut::<3>(3).copy_from(&hm);
                jac.fixed_rows_mut::<3>(0).copy_from(&ja);
                jac.fixed_rows_mut::<3>(3).copy_from(&jm);
                let r = SVector::<R, 6>::from([ra, ra, ra, rm, rm, rm]);
                self.correct(&z, &hx, &jac, &r);
            }
            (Some(a), Some(ra), _, _, _) => {
                let (ha, ja) = measure(&self.state.q, &Vec3::<R>::z());
                self.correct(&a, &ha, &ja, &Vec3::<R>::repeat(ra));
            }
            (_, _, Some(m), Some(rm), Some(mr)) => {
                let (hm, jm) = measure(&self.state.q, &mr);
                self.correct(&m, &hm, &jm, &Vec3::<R>::repeat(rm));
            }
            _ => {}
        }
        if rm.is_some() {
            self.state.heading_valid = true;
        }
        let s = &self.state;
        if !(s.q.is_finite()
            && (s.q.norm_squared() - R::ONE).abs() < R::UNIT_TOL
            && vec_is_finite(&s.bias)
            && s.p.iter().all(|v| v.is_finite()))
        {
            self.state = saved;
            fl.insert(Flags::NUMERIC_GUARD);
            return self.output(fl, zero, zero, e_a, e_m);
        }
        self.output(fl, wa.unwrap_or(zero), wm.unwrap_or(zero), e_a, e_m)
    }

    fn predict(&mut self, w: &Vec3<R>, dt: R) {
        let s = &mut self.state;
        let wc = w - s.bias;
        let q = s.q;
        let hdt = R::c(0.5) * dt;
        s.q = q.add(&q.omega_mul(&wc).scale(hdt)).normalize();
        let xi = q.xi();
        let mut f = Mat7::identity();
        let om = omega_matrix(&wc) * hdt;
        f.fixed_view_mut::<4, 4>(0, 0)
            .copy_from(&(Matrix4::identity() + om));
        f.fixed_view_mut::<4, 3>(0, 4).copy_from(&(xi * -hdt));
        let sw2 = self.k.gyro_noise_density * self.k.gyro_noise_density / dt;
        let mut qn = Mat7::zeros();
        qn.fixed_view_mut::<4, 4>(0, 0)
            .copy_from(&(xi * xi.transpose() * (hdt * hdt * sw2)));
        let bw = self.k.gyro_bias_walk * self.k.gyro_bias_walk * dt;
        for i in 4..7 {
            qn[(i, i)] = bw;
        }
        s.p = f * s.p * f.transpose() + qn;
    }

    /// Kalman update with an `N`-row block (`jac` is d h / d q; bias columns are zero).
    fn correct<const N: usize>(
        &mut self,
        z: &SVector<R, N>,
        hx: &SVector<R, N>,
        jac: &SMatrix<R, N, 4>,
        r: &SVector<R, N>,
    ) {
        let s = &mut self.state;
        let mut hm = SMatrix::<R, N, 7>::zeros();
        hm.fixed_view_mut::<N, 4>(0, 0).copy_from(jac);
        let ph_t = s.p * hm.transpose();
        let mut sm = hm * ph_t;
        for i in 0..N {
            sm[(i, i)] += r[i];
        }
        let Some(chol) = sm.cholesky() else { return };
        // K = P H^T S^-1  →  K^T = S^-1 H P
        let k = chol.solve(&ph_t.transpose()).transpose();
        let dx = k * (z - hx);
        s.q = Quat::new(s.q.w + dx[0], s.q.x + dx[1], s.q.y + dx[2], s.q.z + dx[3]).normalize();
        s.bias += Vec3::new(dx[4], dx[5], dx[6]);
        let ikh = Mat7::identity() - k * hm;
        let mut krk = k;
        for j in 0..N {
            krk.column_mut(j).scale_mut(r[j]);
        }
        let p = ikh * s.p * ikh.transpose() + krk * k.transpose();
        s.p = (p + p.transpose()) * R::c(0.5);
    }
}

impl<R: Real> AttitudeFilter<R> for Ekf<R> {
    fn update(&mut self, w: &Vec3<R>, f: &Vec3<R>, h: &Vec3<R>, dt: R) -> Estimate<R> {
        self.step(w, f, h, dt)
    }

    fn reset(&mut self) {
        let s = &mut self.state;
        s.q = Quat::IDENTITY;
        s.initialized = false;
        s.heading_valid = false;
    }

    fn attitude(&self) -> Quat<R> {
        self.state.q
    }
}

/// `Omega(w)` as a 4x4 matrix (SPEC §2).
pub fn omega_matrix<R: Real>(w: &Vec3<R>) -> Matrix4<R> {
    let (x, y, z, o) = (w.x, w.y, w.z, R::ZERO);
    Matrix4::new(o, -x, -y, -z, x, o, z, -y, y, -z, o, x, z, y, -x, o)
}

/// `C_g^b(q) v` and its Jacobian with respect to q (3x4, SPEC §9).
pub fn measure<R: Real>(q: &Quat<R>, v: &Vec3<R>) -> (Vec3<R>, SMatrix<R, 3, 4>) {
    let two = R::c(2.0);
    let qv = q.vector();
    let c0 = (v * q.w + v.cross(&qv)) * two;
    let rest = (Matrix3::identity() * qv.dot(v) + qv * v.transpose() - v * qv.transpose()
        + skew(v) * q.w)
        * two;
    let mut j = SMatrix::<R, 3, 4>::zeros();
    j.set_column(0, &c0);
    j.fixed_view_mut::<3, 3>(0, 1).copy_from(&rest);
    (q.c_gb() * v, j)
}
