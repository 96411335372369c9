//! `afcf-plus`: AFCF's first-sample switching, then corrections that do not starve on real
//! data (issue 7). Work in progress: see the README for what it reaches.
//!
//! - **Start:** the first valid sample goes through AFCF's switching step (the two-vector
//!   solution), so the attitude is valid at the first sample exactly as with `afcf`.
//! - **Gyro:** strapdown with the bias estimate removed.
//! - **Tilt:** the specific force is carried into the navigation frame with the current
//!   attitude and low-pass filtered there (time constant `tau_acc_s`). Translational
//!   acceleration averages out in that frame, so the correction never has to be gated off; the
//!   attitude is turned each step so that the filtered vector points up.
//! - **Heading:** the field, in the navigation frame, turns the attitude about the vertical
//!   only (never roll/pitch) toward magnetic north with time constant `tau_mag_s`. The field's
//!   norm and dip are tracked slowly; a sample whose norm or dip is off the tracked reference
//!   is rejected, and after `mag_recover_s` of continuous rejection the reference is reset to
//!   the present field. Within the limit, the heading gain falls linearly from full at
//!   half the norm limit to zero at the limit.
//! - **Gyro bias:** at rest (gyro and specific force steady for `rest_s`) the bias follows the
//!   mean gyro reading with time constant `tau_bias_rest_s`; in motion, the tilt correction's
//!   rate feeds a slow integral term (`k_bias_motion`).
//!
//! All gains come from time constants in seconds, so one parameter set serves any rate.

use crate::afcf::{self, Afcf};
use crate::flags::Flags;
use crate::math;
use crate::quat::{Quat, Vec3};
use crate::{AttitudeFilter, Estimate, ParamError};
use serde::{Deserialize, Serialize};

/// Parameters (SI units, time constants in s).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Low-pass of the navigation-frame specific force, s.
    pub tau_acc_s: f64,
    /// Heading correction time constant, s.
    pub tau_mag_s: f64,
    /// Rest detection: gyro deviation limit, rad/s, and specific-force deviation limit, m/s².
    pub rest_gyro_rad_s: f64,
    pub rest_acc_m_s2: f64,
    /// Time the rest conditions must hold, s.
    pub rest_s: f64,
    /// Bias time constant at rest, s.
    pub tau_bias_rest_s: f64,
    /// Motion bias gain (1/s): bias rate per rad/s of tilt correction; 0 disables.
    pub k_bias_motion: f64,
    /// Largest bias estimate, rad/s per axis.
    pub bias_max_rad_s: f64,
    /// Magnetic disturbance: relative norm limit, and limit on the change of sin(dip)
    /// (0.15 is about 10° of dip at a 55° reference dip).
    pub mag_norm_tol: f64,
    pub mag_dip_tol_rad: f64,
    /// Time constant of the tracked field reference, s.
    pub tau_mag_ref_s: f64,
    /// Continuous rejection after which the reference is reset to the present field, s.
    pub mag_recover_s: f64,
    /// Gap after which the filter restarts as at power-up, s.
    pub dt_max_s: f64,
    /// After a (re)start the tilt and heading time constants grow linearly from
    /// `tau_start_s` to their nominal values over `ramp_s`, so the filter converges within
    /// seconds from the first sample's error and then settles to the slow, robust gains.
    pub tau_start_s: f64,
    pub ramp_s: f64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            tau_acc_s: 6.0,
            tau_mag_s: 12.0,
            rest_gyro_rad_s: 2.0 * math::DEG,
            rest_acc_m_s2: 0.5,
            rest_s: 1.5,
            tau_bias_rest_s: 3.0,
            k_bias_motion: 0.0,
            bias_max_rad_s: 2.0 * math::DEG,
            mag_norm_tol: 0.1,
            mag_dip_tol_rad: 0.15,
            tau_mag_ref_s: 20.0,
            mag_recover_s: 60.0,
            dt_max_s: 1.0,
            tau_start_s: 0.5,
            ramp_s: 10.0,
        }
    }
}

impl Params {
    pub fn validate(&self) -> Result<(), ParamError> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        for (v, key) in [
            (self.tau_acc_s, "tau_acc_s"),
            (self.tau_mag_s, "tau_mag_s"),
            (self.rest_gyro_rad_s, "rest_gyro_rad_s"),
            (self.rest_acc_m_s2, "rest_acc_m_s2"),
            (self.rest_s, "rest_s"),
            (self.tau_bias_rest_s, "tau_bias_rest_s"),
            (self.bias_max_rad_s, "bias_max_rad_s"),
            (self.mag_norm_tol, "mag_norm_tol"),
            (self.mag_dip_tol_rad, "mag_dip_tol_rad"),
            (self.tau_mag_ref_s, "tau_mag_ref_s"),
            (self.mag_recover_s, "mag_recover_s"),
            (self.dt_max_s, "dt_max_s"),
            (self.tau_start_s, "tau_start_s"),
            (self.ramp_s, "ramp_s"),
        ] {
            if !pos(v) {
                return Err(ParamError::new(key, "must be finite and > 0"));
            }
        }
        if !(self.k_bias_motion.is_finite() && self.k_bias_motion >= 0.0) {
            return Err(ParamError::new("k_bias_motion", "must be finite and >= 0"));
        }
        Ok(())
    }
}

/// The state: `Copy`, resettable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State {
    pub q: Quat,
    pub bias: Vec3,
    /// Low-passed specific force, navigation frame.
    pub acc_lp: Vec3,
    pub init: bool,
    pub heading_init: bool,
    /// Rest detection: low-passed gyro and specific force (body), time at rest.
    rest_w: Vec3,
    rest_f: Vec3,
    rest_t: f64,
    /// Tracked field norm and dip (rad); time rejected.
    mag_norm: f64,
    mag_dip: f64,
    mag_rejected_t: f64,
    /// Time since the (re)start, s (saturates at the ramp's end).
    t_init: f64,
}

impl State {
    /// Before the first sample: identity, not initialised, no bias estimate.
    pub const POWER_ON: State = State {
        q: Quat::IDENTITY,
        bias: Vec3::new(0.0, 0.0, 0.0),
        acc_lp: Vec3::new(0.0, 0.0, 0.0),
        init: false,
        heading_init: false,
        rest_w: Vec3::new(0.0, 0.0, 0.0),
        rest_f: Vec3::new(0.0, 0.0, 0.0),
        rest_t: 0.0,
        mag_norm: 0.0,
        mag_dip: 0.0,
        mag_rejected_t: 0.0,
        t_init: 0.0,
    };
}

/// The filter.
#[derive(Clone, Debug)]
pub struct AfcfPlus {
    p: Params,
    s: State,
    /// Gains for the last dt: (acc, mag, bias at rest, rest lp, field reference).
    gain_dt: f64,
    k: [f64; 5],
}

fn gain(dt: f64, tau: f64) -> f64 {
    -math::exp_m1(-dt / tau)
}

impl AfcfPlus {
    pub fn new(p: Params) -> Result<Self, ParamError> {
        p.validate()?;
        Ok(AfcfPlus {
            p,
            s: State::POWER_ON,
            gain_dt: f64::NAN,
            k: [0.0; 5],
        })
    }

    pub fn state(&self) -> &State {
        &self.s
    }

    fn set_gains(&mut self, dt: f64) {
        let p = &self.p;
        self.gain_dt = dt;
        self.k = [
            gain(dt, p.tau_acc_s),
            gain(dt, p.tau_mag_s),
            gain(dt, p.tau_bias_rest_s),
            gain(dt, 0.5),
            gain(dt, p.tau_mag_ref_s),
        ];
    }

    fn estimate(&self, flags: Flags) -> Estimate {
        let mut flags = flags;
        flags.set(Flags::ATTITUDE_VALID, self.s.init);
        flags.set(Flags::HEADING_VALID, self.s.heading_init);
        Estimate {
            q: self.s.q,
            flags,
            mu_a: f64::NAN,
            mu_m: f64::NAN,
            e_a: f64::NAN,
            e_m: f64::NAN,
        }
    }

    /// Field norm and sine of its dip (positive down) of a navigation-frame field.
    fn norm_dip(h_n: &Vec3) -> (f64, f64) {
        let n = h_n.norm();
        (n, h_n.z / n)
    }

    /// One step: gyro `w` (rad/s), specific force `f`, field `h`, interval `dt` (s).
    pub fn step(&mut self, w: &Vec3, f: &Vec3, h: &Vec3, dt: f64) -> Estimate {
        let mut fl = Flags::EMPTY;
        if !(dt.is_finite() && dt > 0.0) {
            return self.estimate(Flags::REJECTED_DT);
        }
        if dt != self.gain_dt {
            self.set_gains(dt);
        }
        let fin = |v: &Vec3| v.x.is_finite() && v.y.is_finite() && v.z.is_finite();
        let p = self.p;
        let mut s = self.s;
        if dt > p.dt_max_s && s.init {
            // power-on semantics, but the bias estimate stays: it is the sensor's, not the run's
            s = State {
                bias: s.bias,
                ..State::POWER_ON
            };
            fl.insert(Flags::REINIT);
        }
        let w_ok = fin(w);
        let nf = f.norm();
        let acc_ok = fin(f) && nf.is_finite() && nf > 1e-3;
        let nh = h.norm();
        let mag_ok = fin(h) && nh.is_finite() && nh > 1e-6;
        if !w_ok {
            fl.insert(Flags::GYRO_INVALID);
        }
        if !acc_ok {
            fl.insert(Flags::ACC_INVALID);
        }
        if !mag_ok {
            fl.insert(Flags::MAG_INVALID);
        }
        // start: AFCF's switching step on the first sample with a valid accelerometer
        if !s.init {
            if !acc_ok {
                self.s = s;
                return self.estimate(fl);
            }
            let mut a = Afcf::new(afcf::Params::default()).expect("default params");
            let e = a.step(&Vec3::zeros(), f, h, dt);
            s.q = e.q;
            s.init = true;
            s.heading_init = e.flags.contains(Flags::HEADING_VALID);
            s.acc_lp = s.q.rotate(f);
            s.rest_w = if w_ok { *w } else { Vec3::zeros() };
            s.rest_f = *f;
            if s.heading_init {
                let (n, d) = Self::norm_dip(&s.q.rotate(h));
                s.mag_norm = n;
                s.mag_dip = d;
            }
            fl.insert(Flags::ACC_INIT);
            self.s = s;
            return self.estimate(fl);
        }
        let [mut k_acc, mut k_mag, k_bias, k_rest, k_ref] = self.k;
        if s.t_init < p.ramp_s {
            // start-up ramp of the time constants
            let r = s.t_init / p.ramp_s;
            k_acc = gain(
                dt,
                p.tau_start_s + (p.tau_acc_s - p.tau_start_s).max(0.0) * r,
            );
            k_mag = gain(
                dt,
                p.tau_start_s + (p.tau_mag_s - p.tau_start_s).max(0.0) * r,
            );
            s.t_init += dt;
        }
        // gyro
        let wc = if w_ok { w - s.bias } else { Vec3::zeros() };
        let mut q = s.q.add(&s.q.omega_mul(&wc).scale(0.5 * dt)).normalize();
        // tilt: low-pass the navigation-frame specific force, turn it up
        let mut tilt_rate = Vec3::zeros();
        if acc_ok {
            let f_n = q.rotate(f);
            s.acc_lp += (f_n - s.acc_lp) * k_acc;
            let n = s.acc_lp.norm();
            if n > 1e-6 {
                // specific force at rest points up: −z in NED
                let u = s.acc_lp / n;
                let up = Vec3::new(0.0, 0.0, -1.0);
                let axis = u.cross(&up); // |axis| = sin(angle)
                let c = u.dot(&up);
                // rotation taking u to up: half-angle quaternion from the two unit vectors
                let d = Quat::new(1.0 + c, axis.x, axis.y, axis.z);
                let dn = d.norm();
                if dn > 1e-9 {
                    let d = d.scale(1.0 / dn);
                    q = d.mul(&q).normalize();
                    s.acc_lp = d.rotate(&s.acc_lp);
                    tilt_rate = axis / dt;
                }
            }
        }
        // heading: about the navigation vertical only
        if mag_ok {
            let h_n = q.rotate(h);
            let (n, dip) = Self::norm_dip(&h_n);
            if !s.heading_init {
                s.mag_norm = n;
                s.mag_dip = dip;
            }
            let disturbed = (n - s.mag_norm).abs() > p.mag_norm_tol * s.mag_norm
                || (dip - s.mag_dip).abs() > p.mag_dip_tol_rad;
            if disturbed {
                fl.insert(Flags::MAG_REJECTED);
                s.mag_rejected_t += dt;
                if s.mag_rejected_t > p.mag_recover_s {
                    s.mag_norm = n;
                    s.mag_dip = dip;
                    s.mag_rejected_t = 0.0;
                }
            } else {
                s.mag_rejected_t = 0.0;
                s.mag_norm += (n - s.mag_norm) * k_ref;
                s.mag_dip += (dip - s.mag_dip) * k_ref;
                let hxy2 = h_n.x * h_n.x + h_n.y * h_n.y;
                if hxy2 > 1e-18 {
                    // heading error: the field's horizontal part should point north (+x)
                    let rz = if s.heading_init {
                        // small correction: sin of the error (saturated beyond 90°)
                        let e = if h_n.x > 0.0 {
                            h_n.y / math::sqrt(hxy2)
                        } else {
                            h_n.y.signum()
                        };
                        // trust falls off linearly from half the norm limit to the limit, so
                        // there is no cliff at the limit (measured: a hard 10 % gate 1.73°
                        // mean on BROAD, this ramp 1.70°)
                        let dn = (n - s.mag_norm).abs() / (p.mag_norm_tol * s.mag_norm);
                        let wgt = if dn <= 0.5 { 1.0 } else { 2.0 * (1.0 - dn) };
                        Quat::new(1.0, 0.0, 0.0, -0.5 * e * k_mag * wgt)
                    } else {
                        let half = -0.5 * math::atan2(h_n.y, h_n.x);
                        Quat::new(math::cos(half), 0.0, 0.0, math::sin(half))
                    };
                    // rz is only approximately unit: the product is normalised
                    q = rz.mul(&q).normalize();
                    s.heading_init = true;
                }
            }
        }
        // gyro bias
        if w_ok && acc_ok {
            s.rest_w += (w - s.rest_w) * k_rest;
            s.rest_f += (f - s.rest_f) * k_rest;
            let still = (w - s.rest_w).amax() < p.rest_gyro_rad_s
                && (f - s.rest_f).amax() < p.rest_acc_m_s2
                && (w - s.bias).amax() < p.rest_gyro_rad_s;
            s.rest_t = if still { s.rest_t + dt } else { 0.0 };
            if s.rest_t >= p.rest_s {
                s.bias += (w - s.bias) * k_bias;
            } else if p.k_bias_motion > 0.0 {
                // the tilt correction's rate, in body axes, is the part of the bias it sees
                let e_b = q.rotate_inv(&tilt_rate);
                s.bias -= e_b * (p.k_bias_motion * dt);
            }
            let m = p.bias_max_rad_s;
            s.bias = Vec3::new(
                s.bias.x.clamp(-m, m),
                s.bias.y.clamp(-m, m),
                s.bias.z.clamp(-m, m),
            );
        }
        if q.is_finite() && (q.norm_squared() - 1.0).abs() < 1e-9 {
            s.q = q;
            self.s = s;
        } else {
            fl.insert(Flags::NUMERIC_GUARD);
        }
        self.estimate(fl)
    }
}

impl AttitudeFilter for AfcfPlus {
    fn update(&mut self, w: &Vec3, f: &Vec3, h: &Vec3, dt: f64) -> Estimate {
        self.step(w, f, h, dt)
    }

    fn reset(&mut self) {
        self.s = State::POWER_ON;
    }

    fn attitude(&self) -> Quat {
        self.s.q
    }
}
