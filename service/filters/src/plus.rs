//! `afcf-plus`: AFCF's first-sample switching, then corrections that do not starve on real
//! data and that recover from a start in motion. `docs/accuracy.md` has its cross-validated
//! accuracy on BROAD (from rest and in flight), the held-out ablation and the tuning record.
//!
//! - **Start:** the first valid sample goes through AFCF's switching step (the two-vector
//!   solution), so the attitude is valid at the first sample exactly as with `afcf`. Taken
//!   in motion, that sample can be anything up to 165° off (BROAD, 2–10 s into the motion).
//! - **Gyro:** strapdown with the bias estimate removed.
//! - **Tilt:** the specific force is carried into the navigation frame with the current
//!   attitude, averaged over each slow interval (20 ms), and low-pass filtered there by two
//!   first-order stages (time constant `tau_acc_s` in all: once settled, τ/2 each, the same
//!   mean delay as one stage and, at τ 5 s, 3.9 times its rejection at 0.5 Hz; at the start
//!   one stage, the second growing in as the tilt settles). Translational acceleration
//!   averages out in that frame, so the correction never has to be gated off; the attitude is
//!   turned at each slow step so that the filtered vector points up, and the first stage turns
//!   with it.
//!   While the rest detector says still, the time constant is `tau_acc_rest_s` (1 s): the
//!   specific force is then gravity alone.
//! - **Heading:** the field, in the navigation frame, turns the attitude about the vertical
//!   only (never roll/pitch) toward magnetic north with time constant `tau_mag_s`. Within the
//!   norm limit the gain falls linearly from full at half the limit to zero at the limit.
//! - **Start-up schedule:** a start is *unsettled*: the tilt and heading time constants are
//!   `tau_start_s` and `tau_start_mag_s` and grow linearly, with the time since the start, to
//!   their nominal values over `ramp_s` and `ramp_mag_s`. While unsettled the heading turns by
//!   its whole angle rather than its saturated sine (a heading 180° off is as quick as one
//!   10° off), every field is used, and the field's reference (norm and dip) follows the
//!   present field: a start can be taken in a disturbance or with a wrong tilt, and a
//!   reference taken then would reject every right sample after it.
//! - **Magnetic disturbances** (once settled; VQF's rules): a field whose norm or dip is off
//!   the tracked reference is rejected, and one that passes is trusted only after it has
//!   passed for 0.5 s without a break. A rejected field is a candidate for a new reference,
//!   taken once it has stayed consistent for `mag_recover_s` while the unit turned (≥ 20°/s):
//!   a magnet carried with the sensor is never consistent while turning, so it is never taken.
//!   While the present field is rejected, the field averaged in the navigation frame (over
//!   `tau_mag_s`, turned with the heading's corrections) steers the heading instead when it
//!   passes the same test: a magnet carried with the sensor turns with it, so as the unit
//!   turns its part of that average falls away, as translational acceleration does from the
//!   tilt's.
//! - **Gyro bias:** at rest (gyro and specific force steady for `rest_s`) the bias follows the
//!   mean gyro reading with time constant `tau_bias_rest_s`. In motion, once the tilt has
//!   settled, it follows the bias error seen in the tilt's corrections (VQF's measurement:
//!   the correction rate of the tilt loop is the bias error low-passed, by the tilt's own
//!   stages, through the attitude's rotation, so that rotation is low-passed beside it) with
//!   time constant `tau_bias_motion_s`. Started in motion there is no rest to learn the bias
//!   from, and without this the tilt carries the bias times `tau_acc_s` (0.2–0.5°/s on
//!   BROAD: 1–2.5°). So it starts before the tilt's ramp ends (80 % along), and each body
//!   axis's time constant grows with the time that axis has been learnt (at rest, or in
//!   motion weighted by how much of it the tilt sees), from `tau_acc_s` until one axis
//!   reaches `tau_bias_motion_s`, as a running mean's (and VQF's Kalman gain, per axis)
//!   does; meanwhile only calm stretches teach it (the tilt's evidence within 5°).
//! - **Settled flags** (`TILT_SETTLED`, `HEADING_SETTLED`), from the filter's own evidence:
//!   the tilt of the specific force against the attitude's vertical and the heading's
//!   correction angle, each averaged over 2 s, stay within half the promise (1°, 2.5°) for
//!   0.5 s. Each average turns with its own corrections, so it tests the attitude now against
//!   the last 2 s of specific force (or field) however closely a start's short time
//!   constants follow them, from the first sample, in motion too; the heading's needs the
//!   tilt settled and a trusted field within 10 s.
//!   `docs/accuracy.md` has how often they are right.
//!
//! All gains come from time constants in seconds, so one parameter set serves any rate.
//!
//! **Cost.** Per sample: one quaternion product for the gyro, one vector rotation (the
//! specific force into the navigation frame, summed), and one product for the corrections.
//! No sqrt, division or trigonometry sits on the attitude's chain from one step to the next.
//! Unit quaternions come from series that are exact to 1e-15 at these angles, and `|q|` gets
//! a Newton step only when rounding has moved it by 1e-12. The tilt's low-pass and turn, the
//! magnetometer stage, the rest detector, the start-up schedule and the bias in motion run
//! once per `slow_period_s` (20 ms), because gravity's direction, the field, the bias and the
//! settling change over seconds, not milliseconds (a tilt turn at τ 5 s is 0.4 % of the error
//! per 20 ms); their gains are worked out once per interval length. The heading stage keeps
//! its own clock, so a magnetometer slower than the gyro is used at each fresh reading (a
//! sample without a field leaves the heading alone).
//! `bench/callgrind.sh afcf-plus vqf` gives the instructions per update (docs/accuracy.md).

use crate::afcf::{self, Afcf};
use crate::flags::Flags;
use crate::math::{self, Real};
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
    /// The tilt's time constant while the rest detector says still, s (at rest the specific
    /// force is gravity alone, so it can be trusted quickly).
    pub tau_acc_rest_s: f64,
    /// Rest detection: the gyro's deviation limit, rad/s ...
    pub rest_gyro_rad_s: f64,
    /// ... and the specific force's, m/s².
    pub rest_acc_m_s2: f64,
    /// Time the rest conditions must hold, s.
    pub rest_s: f64,
    /// Bias time constant at rest, s.
    pub tau_bias_rest_s: f64,
    /// Bias time constant in motion, s, once learnt: how fast the estimate follows the bias
    /// error seen in the tilt's corrections. 20 s is four times `tau_acc_s`: a
    /// proportional-integral loop around a first-order one is critically damped there.
    /// Before, each axis's grows from `tau_acc_s` with the time that axis has been learnt.
    pub tau_bias_motion_s: f64,
    /// Largest bias estimate, rad/s per axis.
    pub bias_max_rad_s: f64,
    /// Magnetic disturbance: the field's norm limit, relative to the tracked norm.
    pub mag_norm_tol: f64,
    /// Magnetic disturbance: the limit on the change of sin(dip) (0.15 is a 15° change of a
    /// 55° dip, 23° of a 68° one: BROAD's; `docs/accuracy.md` has the angle tried instead).
    pub mag_dip_tol_rad: f64,
    /// Time constant of the tracked field reference, s.
    pub tau_mag_ref_s: f64,
    /// A new field replaces the reference once it has stayed consistent (norm and dip
    /// within the limits of each other) for this long while the unit turned (the rest
    /// detector's gyro at least 20°/s), s. A field that moves with the attitude (a magnet
    /// carried with the sensor) is never consistent while turning, so it is never taken.
    pub mag_recover_s: f64,
    /// Gap after which the filter restarts as at power-up, s.
    pub dt_max_s: f64,
    /// While unsettled the tilt and heading time constants are `tau_start_s`; as they settle
    /// they grow linearly to their nominal values over `ramp_s`, so the filter converges
    /// within seconds from the first sample's error and then keeps the slow, robust gains.
    pub tau_start_s: f64,
    /// The heading's time constant while unsettled, s.
    pub tau_start_mag_s: f64,
    /// The tilt's ramp, s.
    pub ramp_s: f64,
    /// The heading's ramp, s (the tilt's is `ramp_s`).
    pub ramp_mag_s: f64,
    /// The tilt's low-pass and turn, the magnetometer stage, the rest detector and the bias
    /// in motion run once per this interval, s, on the sample that ends it (with that
    /// interval's gains, the tilt on the interval's mean specific force); the gyro runs on
    /// every sample. 0 runs them on every sample. Gravity's direction, the field and the bias
    /// change over seconds, so 20 ms (50 Hz) loses nothing measurable (`docs/accuracy.md`)
    /// and saves most of their cost at 2 kHz; an update that runs them costs what every
    /// update would.
    pub slow_period_s: f64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            tau_acc_s: 5.0,
            tau_mag_s: 10.0,
            tau_acc_rest_s: 1.0,
            rest_gyro_rad_s: 2.0 * math::DEG,
            rest_acc_m_s2: 0.5,
            rest_s: 1.5,
            tau_bias_rest_s: 6.0,
            tau_bias_motion_s: 20.0,
            bias_max_rad_s: 2.0 * math::DEG,
            mag_norm_tol: 0.1,
            mag_dip_tol_rad: 0.15,
            tau_mag_ref_s: 20.0,
            mag_recover_s: 20.0,
            dt_max_s: 1.0,
            tau_start_s: 0.1,
            tau_start_mag_s: 0.05,
            ramp_s: 10.0,
            ramp_mag_s: 40.0,
            slow_period_s: 0.02,
        }
    }
}

impl Params {
    /// Checks every value; the error names the first one out of range.
    pub fn validate(&self) -> Result<(), ParamError> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        for (v, key) in [
            (self.tau_acc_s, "tau_acc_s"),
            (self.tau_mag_s, "tau_mag_s"),
            (self.tau_acc_rest_s, "tau_acc_rest_s"),
            (self.rest_gyro_rad_s, "rest_gyro_rad_s"),
            (self.rest_acc_m_s2, "rest_acc_m_s2"),
            (self.rest_s, "rest_s"),
            (self.tau_bias_rest_s, "tau_bias_rest_s"),
            (self.tau_bias_motion_s, "tau_bias_motion_s"),
            (self.bias_max_rad_s, "bias_max_rad_s"),
            (self.mag_norm_tol, "mag_norm_tol"),
            (self.mag_dip_tol_rad, "mag_dip_tol_rad"),
            (self.tau_mag_ref_s, "tau_mag_ref_s"),
            (self.mag_recover_s, "mag_recover_s"),
            (self.dt_max_s, "dt_max_s"),
            (self.tau_start_s, "tau_start_s"),
            (self.tau_start_mag_s, "tau_start_mag_s"),
            (self.ramp_s, "ramp_s"),
            (self.ramp_mag_s, "ramp_mag_s"),
        ] {
            if !pos(v) {
                return Err(ParamError::new(key, "must be finite and > 0"));
            }
        }
        if !(self.slow_period_s >= 0.0 && self.slow_period_s <= 0.1) {
            return Err(ParamError::new(
                "slow_period_s",
                "must be within [0, 0.1] s",
            ));
        }
        Ok(())
    }
}

/// [`Params`] in the filter's precision (converted once, when it is built).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Knobs<R> {
    tau_acc_s: R,
    tau_mag_s: R,
    tau_acc_rest_s: R,
    rest_gyro_rad_s: R,
    rest_acc_m_s2: R,
    rest_s: R,
    tau_bias_rest_s: R,
    tau_bias_motion_s: R,
    bias_max_rad_s: R,
    mag_norm_tol: R,
    mag_dip_tol_rad: R,
    tau_mag_ref_s: R,
    mag_recover_s: R,
    dt_max_s: R,
    tau_start_s: R,
    tau_start_mag_s: R,
    ramp_s: R,
    ramp_mag_s: R,
    slow_period_s: R,
}

impl<R: Real> Knobs<R> {
    fn new(p: &Params) -> Self {
        Knobs {
            tau_acc_s: R::c(p.tau_acc_s),
            tau_mag_s: R::c(p.tau_mag_s),
            tau_acc_rest_s: R::c(p.tau_acc_rest_s),
            rest_gyro_rad_s: R::c(p.rest_gyro_rad_s),
            rest_acc_m_s2: R::c(p.rest_acc_m_s2),
            rest_s: R::c(p.rest_s),
            tau_bias_rest_s: R::c(p.tau_bias_rest_s),
            tau_bias_motion_s: R::c(p.tau_bias_motion_s),
            bias_max_rad_s: R::c(p.bias_max_rad_s),
            mag_norm_tol: R::c(p.mag_norm_tol),
            mag_dip_tol_rad: R::c(p.mag_dip_tol_rad),
            tau_mag_ref_s: R::c(p.tau_mag_ref_s),
            mag_recover_s: R::c(p.mag_recover_s),
            dt_max_s: R::c(p.dt_max_s),
            tau_start_s: R::c(p.tau_start_s),
            tau_start_mag_s: R::c(p.tau_start_mag_s),
            ramp_s: R::c(p.ramp_s),
            ramp_mag_s: R::c(p.ramp_mag_s),
            slow_period_s: R::c(p.slow_period_s),
        }
    }
}

/// The state: `Copy`, resettable.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State<R: Real = f64> {
    /// Attitude, body → NED.
    pub q: Quat<R>,
    /// Gyro bias estimate, rad/s (at rest and in motion).
    pub bias: Vec3<R>,
    /// Magnitude of the low-passed navigation-frame specific force, m/s². After every
    /// step the filtered vector points straight up (the attitude was turned to make it so),
    /// so its magnitude is all that is left to carry.
    pub acc_lp: R,
    /// `1 / acc_lp` (0 when it is below 1e-3 m/s²).
    inv_acc_lp: R,
    /// The first of the tilt's two low-pass stages (navigation frame, m/s²).
    lp1: Vec3<R>,
    /// The navigation-frame specific force summed over the samples since the tilt stage last
    /// ran, each times its interval (m/s), and the sum of those intervals (s).
    f_sum: Vec3<R>,
    f_t: R,
    /// The first sample has been taken: the attitude is valid.
    pub init: bool,
    /// The heading has been set from the field.
    pub heading_init: bool,
    /// Rest detection: low-passed gyro and specific force (body), time at rest.
    rest_w: Vec3<R>,
    rest_f: Vec3<R>,
    rest_t: R,
    /// Tracked field norm (µT) and sine of its dip: the reference.
    mag_norm: R,
    mag_dip: R,
    /// The present field's norm and sine of dip, low-passed over [`TAU_MAG_TEST_S`]: what is
    /// tested against the reference.
    test_norm: R,
    test_dip: R,
    /// How settled the tilt is, 0 (just started) to 1 (nominal gains).
    pub settle_acc: R,
    /// How settled the heading is, 0 (just started) to 1.
    pub settle_mag: R,
    /// Time the field has passed the reference's test without a break, s (it is trusted
    /// from [`MAG_MIN_UNDISTURBED_S`] on).
    mag_ok_t: R,
    /// The candidate for a new field reference: norm, sine of dip, time consistent while
    /// turning.
    cand_norm: R,
    cand_dip: R,
    cand_t: R,
    /// Time since the slow stage (rest, settling, bias) last ran, s.
    slow_t: R,
    /// The tilt's last turn (navigation frame, rad), for the bias in motion.
    tilt_turn: Vec3<R>,
    /// The bias in motion: the first two rows of the attitude's rotation matrix (body →
    /// navigation) and the same rows times the bias estimate, low-passed by the tilt's two
    /// stages (`_lp1` the first, `_lp` the second).
    r_lp: [R; 6],
    rb_lp: [R; 2],
    r_lp1: [R; 6],
    rb_lp1: [R; 2],
    /// The settled flags' evidence: the tilt of the specific force against the attitude's
    /// vertical (navigation x and y, rad) and the heading's correction angle (rad), each
    /// averaged over [`TAU_SETTLED_TEST_S`] and turned with its corrections; how long each
    /// has been within its limit (s); the time since the field was last trusted (s); the
    /// flags.
    tilt_err: [R; 2],
    heading_err: R,
    tilt_ok_t: R,
    heading_ok_t: R,
    mag_untrusted_t: R,
    tilt_settled: bool,
    heading_settled: bool,
    /// `ATTITUDE_VALID`, `HEADING_VALID` and the settled flags as the four booleans say,
    /// refreshed on the steps that can change them.
    status: Flags,
    /// Time since the heading stage last ran, s, and its last field verdict. The heading
    /// stage runs on the first fresh field at least `slow_period_s` after the last one: at a
    /// full-rate field that is the slow stage's sample; at a magnetometer's own rate, each
    /// reading (a sample without a field leaves the heading alone).
    mag_t: R,
    mag_disturbed: bool,
    /// The field in the navigation frame, low-passed with the heading's time constant and
    /// turned with the heading's corrections (µT): a magnet carried with the sensor turns
    /// with it, so while the unit turns its part of this average falls away and what is
    /// left is the earth's field.
    h_avg: Vec3<R>,
    /// How long each body axis's bias has been learnt, s, up to `tau_bias_motion_s −
    /// tau_acc_s` (where its time constant is full): at rest every axis counts in
    /// full, in motion an axis counts by how much of it the tilt's corrections see (its
    /// weight in `LP(R)`, 0 to 1). The evidence behind the estimate, which sets how fast the
    /// bias in motion may still move it.
    bias_t: [R; 3],
}

impl<R: Real> State<R> {
    /// Before the first sample: identity, not initialised, no bias estimate.
    pub const POWER_ON: Self = State {
        q: Quat::IDENTITY,
        bias: Vec3::new(R::ZERO, R::ZERO, R::ZERO),
        acc_lp: R::ZERO,
        inv_acc_lp: R::ZERO,
        lp1: Vec3::new(R::ZERO, R::ZERO, R::ZERO),
        f_sum: Vec3::new(R::ZERO, R::ZERO, R::ZERO),
        f_t: R::ZERO,
        init: false,
        heading_init: false,
        rest_w: Vec3::new(R::ZERO, R::ZERO, R::ZERO),
        rest_f: Vec3::new(R::ZERO, R::ZERO, R::ZERO),
        rest_t: R::ZERO,
        mag_norm: R::ZERO,
        mag_dip: R::ZERO,
        test_norm: R::ZERO,
        test_dip: R::ZERO,
        settle_acc: R::ZERO,
        settle_mag: R::ZERO,
        mag_ok_t: R::ZERO,
        cand_norm: R::ZERO,
        cand_dip: R::ZERO,
        cand_t: R::ZERO,
        slow_t: R::ZERO,
        tilt_turn: Vec3::new(R::ZERO, R::ZERO, R::ZERO),
        r_lp: [R::ZERO; 6],
        rb_lp: [R::ZERO; 2],
        r_lp1: [R::ZERO; 6],
        rb_lp1: [R::ZERO; 2],
        tilt_err: [R::ZERO; 2],
        heading_err: R::ZERO,
        tilt_ok_t: R::ZERO,
        heading_ok_t: R::ZERO,
        mag_untrusted_t: R::ZERO,
        tilt_settled: false,
        heading_settled: false,
        status: Flags::EMPTY,
        mag_t: R::ZERO,
        mag_disturbed: false,
        h_avg: Vec3::new(R::ZERO, R::ZERO, R::ZERO),
        bias_t: [R::ZERO; 3],
    };
}

/// Coefficients derived once from the parameters: inverse time constants, 1/s.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Coefficients<R> {
    /// (acc, mag, bias at rest, rest low-pass, field reference, tilt ramp, heading ramp)
    inv_tau: [R; 7],
    inv_tau_bias_motion: R,
}

/// A field that passes the reference's test is trusted only after it has passed for this
/// long without a break, s (VQF's value): a field that moves with the attitude passes now and
/// then, for a moment, and must not steer the heading when it does.
const MAG_MIN_UNDISTURBED_S: f64 = 0.5;

/// The field is tested against the reference low-passed with this time constant, s (VQF's
/// value): the verdict then does not depend on how often the heading stage runs, and one
/// noisy reading does not restart the undisturbed time.
const TAU_MAG_TEST_S: f64 = 0.05;

/// A candidate field counts time toward replacing the reference only while the unit turns at
/// least this fast (the rest detector's gyro), rad/s (VQF's 20°/s): at rest any field is
/// consistent with itself.
const MAG_NEW_MIN_RATE_RAD_S: f64 = 20.0 * math::DEG;

/// The bias in motion learns once the tilt's start-up ramp is this far along: at the
/// default 5 s its time constant is then 4 s, twice the settled evidence's averaging.
/// Earlier (half way, 2.5 s) the tilt still follows translational acceleration closely
/// enough to teach the bias a false 0.2–0.3°/s (BROAD trial 16, fast translation).
const BIAS_MOTION_SETTLE: f64 = 0.8;

/// While the bias in motion is still learning fast (its time constant below
/// `tau_bias_motion_s`), it learns only while the tilt's evidence is within this (rad, 5°):
/// a sustained acceleration tilts the filtered specific force, and the heavily weighted early
/// steps must not take that for a bias (the simulator's 0.4 g for 3 s).
const BIAS_GATE_RAD: f64 = 5.0 * math::DEG;

/// The settled flags' evidence is averaged with this time constant, s: long enough that a
/// vibration or a push averages out, short against the tilt's own time constant.
const TAU_SETTLED_TEST_S: f64 = 2.0;

/// The tilt is settled once its evidence (the specific force's tilt) has stayed within this for
/// [`SETTLED_HOLD_S`] (rad, 1°: half the 2° a controller is promised), and unsettled when it
/// leaves twice this.
const TILT_SETTLED_RAD: f64 = 1.0 * math::DEG;

/// The heading is settled once its averaged correction angle has stayed within this for
/// [`SETTLED_HOLD_S`] (rad, 2.5°: half the 5° promised), and unsettled beyond twice this.
const HEADING_SETTLED_RAD: f64 = 2.5 * math::DEG;

/// How long the evidence must hold before a flag is set, s (0.5 s against 1 s, fold by
/// fold: `docs/accuracy.md`).
const SETTLED_HOLD_S: f64 = 0.5;

/// The heading stays settled without a trusted field for this long, s: the gyro alone holds
/// it, and a bias error of 0.25°/s (BROAD's) turns it by 2.5° in 10 s.
const HEADING_UNTRUSTED_MAX_S: f64 = 10.0;

/// How far a field that passed the test is trusted, from how far its norm is off the
/// reference in units of the limit: fully up to half the limit, falling linearly to zero at
/// the limit, so there is no cliff there (measured in the first version of this filter: a
/// hard 10 % gate 1.73° mean on BROAD, this ramp 1.70°).
#[inline(always)]
fn trust<R: Real>(dn: R) -> R {
    if dn <= R::c(0.5) {
        R::ONE
    } else {
        R::c(2.0) * (R::ONE - dn)
    }
}

/// `v` turned by the angle `a` about the navigation vertical: to first order for the small
/// turns of a settled heading, exactly for the large ones of a start.
#[inline(always)]
fn turn_z<R: Real>(v: &mut Vec3<R>, a: R) {
    let x = v.x;
    if a.abs() < R::c(1e-3) {
        v.x = v.x - a * v.y;
        v.y += a * x;
    } else {
        let (c, s) = cos_sin(a);
        v.x = c * v.x - s * v.y;
        v.y = s * x + c * v.y;
    }
}

/// `(cos a, sin a)` for a heading turn (|a| ≤ π), within 1e-13 of the exact values: the
/// series of a/4 to its 13th power, then two doublings. libm's `sinf` and `cosf` work in
/// f64, which a Cortex-M4F does in software: about a thousand instructions each there.
/// Not [`half_angle`]: it halves down to 0.1 rad and doubles six times back from π, which
/// in f32 leaves 2e-5 of error there (this: within 1e-6).
#[inline(always)]
fn cos_sin<R: Real>(a: R) -> (R, R) {
    let h = a * R::c(0.25);
    let h2 = h * h;
    let t = |d: f64, rest: R| R::ONE - h2 * R::c(1.0 / d) * rest;
    let s = h * t(6.0, t(20.0, t(42.0, t(72.0, t(110.0, t(156.0, R::ONE))))));
    let c = t(
        2.0,
        t(12.0, t(30.0, t(56.0, t(90.0, t(132.0, t(182.0, R::ONE)))))),
    );
    let (c, s) = (c * c - s * s, R::c(2.0) * c * s);
    (c * c - s * s, R::c(2.0) * c * s)
}

/// Time constant of the rest detector's low-pass, s.
const TAU_REST_LP_S: f64 = 0.5;

/// The slow stage's gains for an interval `dts` (worked out again only when the interval
/// changes by more than rounding: at a fixed rate, once).
#[derive(Clone, Copy, Debug, PartialEq)]
struct SlowGains<R> {
    dts: R,
    /// heading at its nominal time constant, field reference, bias at rest, rest low-pass,
    /// the tested field's low-pass, the navigation-frame field's average
    mag: R,
    field_ref: R,
    bias_rest: R,
    rest: R,
    test: R,
    avg: R,
}

impl<R: Real> SlowGains<R> {
    const NONE: Self = SlowGains {
        dts: R::NAN,
        mag: R::ZERO,
        field_ref: R::ZERO,
        bias_rest: R::ZERO,
        rest: R::ZERO,
        test: R::ZERO,
        avg: R::ZERO,
    };

    #[cold]
    fn new(dts: R, c: &Coefficients<R>) -> Self {
        let [_, im, ib, ir, iref, _, _] = c.inv_tau;
        SlowGains {
            dts,
            mag: gain(dts * im),
            field_ref: gain(dts * iref),
            bias_rest: gain(dts * ib),
            rest: gain(dts * ir),
            test: gain(dts / R::c(TAU_MAG_TEST_S)),
            avg: gain(dts * im),
        }
    }
}

/// The tilt's gains for one slow interval: its two low-pass stages' and its evidence's,
/// worked out for the interval, the time constant and how far the tilt has settled (at a
/// fixed rate, once settled: once, and once more for each change of the rest state).
#[derive(Clone, Copy, Debug, PartialEq)]
struct TiltGains<R> {
    dts: R,
    tau: R,
    settle: R,
    k1: R,
    k2: R,
    kt: R,
    inv_dts: R,
}

impl<R: Real> TiltGains<R> {
    const NONE: Self = TiltGains {
        dts: R::NAN,
        tau: R::NAN,
        settle: R::NAN,
        k1: R::ZERO,
        k2: R::ZERO,
        kt: R::ZERO,
        inv_dts: R::ZERO,
    };

    /// The stages split the time constant `tau` as `settle`·τ/2 and the rest: one stage at
    /// the start (so that the first seconds follow as fast as a single low-pass would), two
    /// equal ones once settled (the same mean delay, and at 0.5 Hz 3.9 times the rejection of
    /// one stage at τ 5 s).
    #[cold]
    fn new(dts: R, tau: R, settle: R) -> Self {
        let t1 = R::c(0.5) * settle * tau;
        TiltGains {
            dts,
            tau,
            settle,
            k1: if t1 > R::ZERO { gain(dts / t1) } else { R::ONE },
            k2: gain(dts / (tau - t1)),
            kt: gain(dts / R::c(TAU_SETTLED_TEST_S)),
            inv_dts: R::ONE / dts,
        }
    }
}

/// What one step turns the attitude by: the attitude so far (the gyro's, or after an exact
/// tilt turn or the first heading), and the small navigation-frame rotation vector still to
/// apply (tilt about x and y, heading about z).
struct Turn<R: Real> {
    q: Quat<R>,
    corr: Vec3<R>,
    exact: bool,
}

/// The filter.
#[derive(Clone, Debug)]
pub struct AfcfPlus<R: Real = f64> {
    p: Knobs<R>,
    c: Coefficients<R>,
    s: State<R>,
    /// AFCF with its defaults, for the switching step of the first sample (built once, so
    /// that a start neither allocates nor can fail).
    first: Afcf<R>,
    tilt: TiltGains<R>,
    slow_gains: SlowGains<R>,
    /// The same gains for the heading stage's own interval (equal to `slow_gains` at a
    /// full-rate field, so then never worked out).
    mag_gains: SlowGains<R>,
}

/// The discrete gain `1 − exp(−x)` of a first-order low-pass, `x = dt/τ`. The hot path
/// meets `x` ≪ 1 (0.5 ms against seconds), where five terms of the series are exact to
/// 3e-10 relative at the 0.05 limit and need no transcendental call.
#[inline(always)]
fn gain<R: Real>(x: R) -> R {
    const C3: f64 = 1.0 / 6.0;
    const C4: f64 = 1.0 / 24.0;
    const C5: f64 = 1.0 / 120.0;
    // for larger x, halve it until it is small: 1 − e^(−x) = 2g − g², g = 1 − e^(−x/2)
    let mut x = x;
    let mut n = 0;
    while x >= R::c(0.05) && n < 64 {
        x *= R::c(0.5);
        n += 1;
    }
    let mut g = x * (R::ONE - x * (R::c(0.5) - x * (R::c(C3) - x * (R::c(C4) - x * R::c(C5)))));
    for _ in 0..n {
        g = g * (R::c(2.0) - g);
    }
    g
}

/// `(cos(a/2), sin(a/2)/a)` from `a²`, with no sqrt or trigonometry: up to `a` = 0.1 rad the
/// series to the sixth power, exact to 1e-15 (|ω| dt is 0.01 at 20 rad/s and 2 kHz); beyond,
/// the angle is halved until it is below and the result doubled back.
#[inline(always)]
fn half_angle<R: Real>(a2: R) -> (R, R) {
    const C2: f64 = 1.0 / 8.0;
    const C4: f64 = 1.0 / 384.0;
    const C6: f64 = 1.0 / 46080.0;
    const S2: f64 = 1.0 / 48.0;
    const S4: f64 = 1.0 / 3840.0;
    const S6: f64 = 1.0 / 645120.0;
    // beyond 0.1 rad, halve the angle until it is below, then double back:
    // cos(a/2) = 2 cos²(a/4) − 1 and sin(a/2)/a = (sin(a/4)/(a/2)) cos(a/4)
    let mut a2 = a2;
    let mut n = 0;
    while a2 > R::c(0.01) && n < 1100 {
        a2 *= R::c(0.25);
        n += 1;
    }
    let mut c = R::ONE - a2 * (R::c(C2) - a2 * (R::c(C4) - a2 * R::c(C6)));
    let mut s = R::c(0.5) - a2 * (R::c(S2) - a2 * (R::c(S4) - a2 * R::c(S6)));
    for _ in 0..n {
        s *= c;
        c = R::c(2.0) * c * c - R::ONE;
    }
    (c, s)
}

/// The unit quaternion `exp(t/2)` of the rotation vector `t` (rad), from [`half_angle`].
#[inline(always)]
fn exp_half<R: Real>(t: &Vec3<R>) -> Quat<R> {
    let (c, s) = half_angle(t.norm_squared());
    Quat::new(c, s * t.x, s * t.y, s * t.z)
}

/// Every component of `a − b` is within `tol` (false if any is NaN). Written with `&` and
/// comparisons: `f64::max` compiles to five instructions on baseline x86-64, for its NaN rule.
#[inline(always)]
fn within<R: Real>(a: &Vec3<R>, b: &Vec3<R>, tol: R) -> bool {
    ((a.x - b.x).abs() < tol) & ((a.y - b.y).abs() < tol) & ((a.z - b.z).abs() < tol)
}

/// `v` limited to `[-m, m]` (NaN passes through; the callers' inputs are finite).
#[inline(always)]
fn limit<R: Real>(v: R, m: R) -> R {
    if v > m {
        m
    } else if v < -m {
        -m
    } else {
        v
    }
}

impl AfcfPlus {
    /// A filter in f64 before its first sample; refuses parameters out of range.
    pub fn new(p: Params) -> Result<Self, ParamError> {
        Self::in_precision(p)
    }
}

impl<R: Real> AfcfPlus<R> {
    /// [`AfcfPlus::new`] in the precision `R` (`AfcfPlus::<f32>::in_precision(p)`).
    pub fn in_precision(p: Params) -> Result<Self, ParamError> {
        p.validate()?;
        let c = Coefficients {
            inv_tau: [
                R::c(1.0 / p.tau_acc_s),
                R::c(1.0 / p.tau_mag_s),
                R::c(1.0 / p.tau_bias_rest_s),
                R::c(1.0 / TAU_REST_LP_S),
                R::c(1.0 / p.tau_mag_ref_s),
                R::c(1.0 / p.ramp_s),
                R::c(1.0 / p.ramp_mag_s),
            ],
            inv_tau_bias_motion: R::c(1.0 / p.tau_bias_motion_s),
        };
        Ok(AfcfPlus {
            p: Knobs::new(&p),
            c,
            s: State::POWER_ON,
            first: Afcf::in_precision(afcf::Params::default())?,
            tilt: TiltGains::NONE,
            slow_gains: SlowGains::NONE,
            mag_gains: SlowGains::NONE,
        })
    }

    /// The time constant `tau` as far as `settle` has come from `tau_start_s`.
    #[inline(always)]
    fn tau_now(tau: R, tau_start: R, settle: R) -> R {
        let t0 = if tau_start < tau { tau_start } else { tau };
        t0 + (tau - t0) * settle
    }

    /// The state.
    pub fn state(&self) -> &State<R> {
        &self.s
    }

    fn estimate(&self, flags: Flags) -> Estimate<R> {
        Estimate {
            q: self.s.q,
            flags: flags | self.s.status,
            mu_a: R::NAN,
            mu_m: R::NAN,
            e_a: R::NAN,
            e_m: R::NAN,
        }
    }

    /// The first sample with a valid accelerometer: AFCF's switching step.
    #[cold]
    fn start(
        a: &mut Afcf<R>,
        s: &mut State<R>,
        w: Option<&Vec3<R>>,
        f: &Vec3<R>,
        h: &Vec3<R>,
        dt: R,
    ) {
        a.reset();
        let e = a.step(&Vec3::<R>::zeros(), f, h, dt);
        s.q = e.q;
        s.init = true;
        s.heading_init = e.flags.contains(Flags::HEADING_VALID);
        s.acc_lp = f.norm();
        s.inv_acc_lp = R::ONE / s.acc_lp;
        s.lp1 = s.q.rotate(f);
        s.rest_w = w.copied().unwrap_or_else(Vec3::zeros);
        s.rest_f = *f;
        if s.heading_init {
            let h_n = s.q.rotate(h);
            s.mag_norm = h_n.norm();
            s.mag_dip = h_n.z / s.mag_norm;
            s.test_norm = s.mag_norm;
            s.test_dip = s.mag_dip;
            s.mag_ok_t = R::c(MAG_MIN_UNDISTURBED_S);
        }
        Self::refresh_status(s);
    }

    /// The tilt correction for a large angle (after a start at a low rate, or a filtered
    /// vector far from up): the exact rotation taking `lp` to up. Returns the new attitude
    /// and the filtered magnitude.
    #[cold]
    fn tilt_exact(q: &Quat<R>, lp: &Vec3<R>) -> (Quat<R>, R) {
        let n = lp.norm();
        if !(n > R::c(1e-6)) {
            return (*q, n);
        }
        let u = lp / n;
        // specific force at rest points up: −z in NED; d is the half-angle quaternion of
        // the rotation taking u to up, from the two unit vectors
        let axis = Vec3::new(-u.y, u.x, R::ZERO); // u × up, |axis| = sin(angle)
        let d = Quat::new(R::ONE - u.z, axis.x, axis.y, R::ZERO);
        let dn = d.norm();
        if !(dn > R::c(1e-9)) {
            return (*q, n);
        }
        (d.scale(R::ONE / dn).mul(q).normalize(), n)
    }

    /// One step: gyro `w` (rad/s), specific force `f`, field `h`, interval `dt` (s). No
    /// allocation, no panic, no lock; the transcendental functions run only on the rare paths
    /// (first heading, a gap longer than `dt_max_s`, angles beyond the series' range).
    ///
    /// After the checks and the start, as VQF splits its update: `gyro_step` and the sum of
    /// the navigation-frame specific force on every sample, `acc_step`, `rest_step`
    /// and `motion_bias_step` on the slow clock, `mag_step` on the heading's; the tilt and
    /// heading turns are applied together.
    pub fn step(&mut self, w: &Vec3<R>, f: &Vec3<R>, h: &Vec3<R>, dt: R) -> Estimate<R> {
        let mut fl = Flags::EMPTY;
        if !(dt.is_finite() && dt > R::ZERO) {
            return self.estimate(Flags::REJECTED_DT);
        }
        let p = &self.p;
        let c = &self.c;
        let s = &mut self.s;
        if dt > p.dt_max_s && s.init {
            // power-on semantics, but the bias estimate stays: it is the sensor's, not the run's
            *s = State {
                bias: s.bias,
                bias_t: s.bias_t,
                ..State::POWER_ON
            };
            fl.insert(Flags::REINIT);
        }
        let w_ok = w.x.is_finite() && w.y.is_finite() && w.z.is_finite();
        let nf2 = f.x * f.x + f.y * f.y + f.z * f.z;
        let acc_ok = nf2 > R::c(1e-6) && nf2 < R::INFINITY;
        let nh2 = h.x * h.x + h.y * h.y + h.z * h.z;
        let mag_ok = nh2 > R::c(1e-12) && nh2 < R::INFINITY;
        if !(w_ok && acc_ok && mag_ok) {
            fl.insert(Self::invalid_flags(w_ok, acc_ok, mag_ok));
        }
        // start: AFCF's switching step on the first sample with a valid accelerometer
        if !s.init {
            if acc_ok {
                Self::start(&mut self.first, s, w_ok.then_some(w), f, h, dt);
                fl.insert(Flags::ACC_INIT);
            }
            return self.estimate(fl);
        }
        // the slow stage runs on this sample, over the interval `dts` since it last ran
        // (a quarter sample early: at 2 kHz the 40th sample ends 20 ms whichever way the
        // sum of the 40 intervals rounds, so a replay of logged timestamps takes the same
        // samples)
        s.slow_t += dt;
        let slow = s.slow_t + R::c(0.25) * dt >= p.slow_period_s;
        let dts = s.slow_t;
        if slow {
            s.slow_t = R::ZERO;
            if !((dts - self.slow_gains.dts).abs() <= R::SAME_REL * dts) {
                self.slow_gains = SlowGains::new(dts, c);
            }
        }
        let sg = &self.slow_gains;
        // the heading stage, on its own clock: the first fresh field at least a slow period
        // after the last (a magnetometer at its own rate, or one sample without a field,
        // moves it to the next sample that has one)
        s.mag_t += dt;
        let heading_now = mag_ok && s.mag_t + R::c(0.25) * dt >= p.slow_period_s;
        let q1 = Self::gyro_step(s, w, w_ok, dt);
        // the small corrections of this step, as one navigation-frame rotation vector applied
        // to q at the end (tilt about x and y, heading about z; the two are ~1e-4 rad, so
        // applying them together rather than one after the other differs by ~1e-8 rad)
        let mut t = Turn {
            q: q1,
            corr: Vec3::zeros(),
            exact: false,
        };
        if acc_ok {
            let f_n = q1.rotate(f);
            s.f_sum.x += f_n.x * dt;
            s.f_sum.y += f_n.y * dt;
            s.f_sum.z += f_n.z * dt;
            s.f_t += dt;
        }
        if slow && s.f_t > R::ZERO {
            // the tilt's time constant now: settling from the start, shorter at rest
            let tau = Self::tau_now(p.tau_acc_s, p.tau_start_s, s.settle_acc);
            let tau = if s.rest_t >= p.rest_s && p.tau_acc_rest_s < tau {
                p.tau_acc_rest_s
            } else {
                tau
            };
            let g = &self.tilt;
            if !(g.dts == s.f_t && g.tau == tau && g.settle == s.settle_acc) {
                self.tilt = TiltGains::new(s.f_t, tau, s.settle_acc);
            }
            Self::acc_step(s, &self.tilt, &q1, &mut t);
        }
        if slow {
            let v = s.settle_acc + dts * c.inv_tau[5];
            s.settle_acc = if v < R::ONE { v } else { R::ONE };
        }
        if mag_ok && !heading_now && s.mag_disturbed {
            fl.insert(Flags::MAG_REJECTED);
        }
        if heading_now {
            let dtm = s.mag_t;
            s.mag_t = R::ZERO;
            // its gains: the slow stage's when it runs on the same sample over the same
            // interval (a full-rate field), else worked out for this interval once
            let mg = if slow && dtm == dts {
                sg
            } else {
                if !((dtm - self.mag_gains.dts).abs() <= R::SAME_REL * dtm) {
                    self.mag_gains = SlowGains::new(dtm, c);
                }
                &self.mag_gains
            };
            if Self::mag_step(s, p, c, mg, &q1, h, nh2, dtm, &mut t) {
                fl.insert(Flags::MAG_REJECTED);
            }
            Self::refresh_status(s);
        }
        let q = exp_half(&t.corr).mul(&t.q);
        if t.exact {
            Self::unsettle_tilt(s);
        }
        if w_ok && acc_ok && slow {
            Self::rest_step(s, p, sg, w, f, dts);
            Self::motion_bias_step(s, p, c, &q, &self.tilt);
        }
        if slow {
            Self::refresh_status(s);
        }
        let n2 = q.norm_squared();
        if (n2 - R::ONE).abs() < R::RENORM_TOL {
            s.q = q;
            return self.estimate(fl);
        }
        self.finish_renormalised(q, n2, fl)
    }

    /// Gyro stage: the exact rotation of the bias-corrected rate over `dt`,
    /// `q ⊗ exp(θ/2)` (no rotation for an invalid reading).
    #[inline(always)]
    fn gyro_step(s: &State<R>, w: &Vec3<R>, w_ok: bool, dt: R) -> Quat<R> {
        let th = if w_ok {
            Vec3::new(
                (w.x - s.bias.x) * dt,
                (w.y - s.bias.y) * dt,
                (w.z - s.bias.z) * dt,
            )
        } else {
            Vec3::zeros()
        };
        s.q.mul(&exp_half(&th))
    }

    /// Accelerometer stage, once per slow interval: the mean navigation-frame specific force
    /// over it goes through the two low-pass stages, and the attitude is turned so that the
    /// second points up (−z, NED); a small turn goes into `t.corr`, a large one is applied to
    /// `t.q` exactly. The first stage turns with it. Then the tilt's settled evidence.
    #[inline(always)]
    fn acc_step(s: &mut State<R>, g: &TiltGains<R>, q1: &Quat<R>, t: &mut Turn<R>) {
        let u = s.f_sum * g.inv_dts;
        s.f_sum = Vec3::zeros();
        s.f_t = R::ZERO;
        let ia = s.inv_acc_lp;
        s.tilt_err[0] += (u.x * ia - s.tilt_err[0]) * g.kt;
        s.tilt_err[1] += (u.y * ia - s.tilt_err[1]) * g.kt;
        Self::tilt_evidence(s, g.dts);
        let v = &mut s.lp1;
        v.x = v.x + (u.x - v.x) * g.k1;
        v.y = v.y + (u.y - v.y) * g.k1;
        v.z = v.z + (u.z - v.z) * g.k1;
        // the second stage pointed up, (0, 0, −acc_lp), after the last step
        let k = g.k2;
        let lx = k * s.lp1.x;
        let ly = k * s.lp1.y;
        let nz = (R::ONE - k) * s.acc_lp - k * s.lp1.z;
        let xy2 = lx * lx + ly * ly;
        if nz > R::c(1e-3) && xy2 < R::c(1e-4) * nz * nz {
            // small angle (< 0.01 rad): the rotation vector taking the vector up
            let inv = R::ONE / nz;
            let c = Vec3::new(-ly * inv, lx * inv, R::ZERO);
            t.corr = c;
            s.tilt_turn = c;
            // and so does the settled evidence, (x, y, −1) to first order
            s.tilt_err[0] -= c.y;
            s.tilt_err[1] += c.x;
            // the first stage turns with the frame: v + c × v
            let v = s.lp1;
            s.lp1 = Vec3::new(
                v.x + c.y * v.z,
                v.y - c.x * v.z,
                v.z + c.x * v.y - c.y * v.x,
            );
            // |(lx, ly, −nz)| = nz √(1 + (xy/nz)²)
            let r2 = xy2 * inv * inv;
            s.acc_lp = nz * (R::ONE + r2 * (R::c(0.5) - r2 * R::c(0.125)));
        } else {
            let (qe, n) = Self::tilt_exact(q1, &Vec3::<R>::new(lx, ly, -nz));
            let r = qe.mul(&q1.conj());
            s.lp1 = r.rotate(&s.lp1);
            let e = r.rotate(&Vec3::new(s.tilt_err[0], s.tilt_err[1], -R::ONE));
            s.tilt_err = [e.x, e.y];
            s.tilt_turn = Vec3::zeros();
            t.q = qe;
            s.acc_lp = n;
            t.exact = true;
        }
        s.inv_acc_lp = if s.acc_lp > R::c(1e-3) {
            R::ONE / s.acc_lp
        } else {
            R::ZERO
        };
    }

    /// Magnetometer stage, on the heading's own clock (interval `dtm`): the field's verdict
    /// against the reference, then a turn about the navigation vertical toward north into
    /// `t.corr.z` (or the first heading, applied to `t.q`). Returns whether the field was
    /// rejected.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn mag_step(
        s: &mut State<R>,
        p: &Knobs<R>,
        c: &Coefficients<R>,
        mg: &SlowGains<R>,
        q1: &Quat<R>,
        h: &Vec3<R>,
        nh2: R,
        dtm: R,
        t: &mut Turn<R>,
    ) -> bool {
        let k_mag = if s.settle_mag >= R::ONE {
            mg.mag
        } else {
            gain(dtm / Self::tau_now(p.tau_mag_s, p.tau_start_mag_s, s.settle_mag))
        };
        // the field after this step's tilt turn, to first order in the turn (its second
        // order is below 1e-8 rad)
        let h_n = if t.exact {
            t.q.rotate(h)
        } else {
            let h1 = q1.rotate(h);
            let corr = &t.corr;
            Vec3::new(
                h1.x + corr.y * h1.z,
                h1.y - corr.x * h1.z,
                h1.z + corr.x * h1.y - corr.y * h1.x,
            )
        };
        let n = math::sqrt(nh2);
        let dip = h_n.z / n;
        if !s.heading_init {
            s.mag_norm = n;
            s.mag_dip = dip;
            s.test_norm = n;
            s.test_dip = dip;
            s.mag_ok_t = R::c(MAG_MIN_UNDISTURBED_S);
            s.h_avg = h_n;
        }
        s.h_avg.x = s.h_avg.x + (h_n.x - s.h_avg.x) * mg.avg;
        s.h_avg.y = s.h_avg.y + (h_n.y - s.h_avg.y) * mg.avg;
        s.h_avg.z = s.h_avg.z + (h_n.z - s.h_avg.z) * mg.avg;
        s.test_norm += (n - s.test_norm) * mg.test;
        s.test_dip += (dip - s.test_dip) * mg.test;
        // how far the norm is off the reference, in units of the limit
        let dn = (s.test_norm - s.mag_norm).abs() / (p.mag_norm_tol * s.mag_norm);
        let pass = dn <= R::ONE && (s.test_dip - s.mag_dip).abs() <= p.mag_dip_tol_rad;
        s.mag_ok_t = if pass { s.mag_ok_t + dtm } else { R::ZERO };
        // while the tilt settles every field is used and the reference follows it (a start
        // can be in a disturbance or with a wrong tilt, and so a wrong dip); tested from then
        // on
        let starting = s.settle_acc < R::ONE;
        let disturbed = !starting && s.mag_ok_t < R::c(MAG_MIN_UNDISTURBED_S);
        s.mag_disturbed = disturbed;
        // the heading settles with the time since the start
        let v = s.settle_mag + dtm * c.inv_tau[6];
        s.settle_mag = if v < R::ONE { v } else { R::ONE };
        if disturbed {
            s.mag_untrusted_t += dtm;
            if s.mag_untrusted_t >= R::c(HEADING_UNTRUSTED_MAX_S) {
                s.heading_settled = false;
            }
            Self::field_candidate(s, p, n, dip, dtm, mg.field_ref);
            if s.heading_init {
                // the field averaged in the navigation frame may still be the earth's: it
                // steers the heading as the present field would when it passes the test
                let a = &s.h_avg;
                let na2 = a.x * a.x + a.y * a.y + a.z * a.z;
                if na2 > R::c(1e-18) && a.x > R::ZERO {
                    let na = math::sqrt(na2);
                    let dna = (na - s.mag_norm).abs() / (p.mag_norm_tol * s.mag_norm);
                    let dipa = a.z / na;
                    if dna <= R::ONE && (dipa - s.mag_dip).abs() <= p.mag_dip_tol_rad {
                        let hxy = math::sqrt(a.x * a.x + a.y * a.y);
                        let e = limit(a.y / hxy, R::ONE);
                        Self::turn_heading(s, t, -e * k_mag * trust(dna));
                    }
                }
            }
            return true;
        }
        s.mag_untrusted_t = R::ZERO;
        if s.heading_init {
            // heading error: the field's horizontal part should point north (+x).
            // e = sin(error) = h_n.y / |h_xy|, saturated beyond 90°. 1/|h_xy| starts from the
            // field's norm and the tracked dip (worked out beside the attitude's chain; the
            // two dips differ by the 0.15 limit at most), then one Newton step toward the
            // measured |h_xy|.
            let c2 = R::ONE - s.mag_dip * s.mag_dip;
            let y0 = R::ONE / (n * math::sqrt(if c2 > R::c(1e-6) { c2 } else { R::c(1e-6) }));
            let hxy2 = h_n.x * h_n.x + h_n.y * h_n.y;
            let inv_xy = y0 * (R::c(1.5) - R::c(0.5) * hxy2 * y0 * y0);
            // unsettled: the whole angle, so that a heading far off is turned at once rather
            // than at the saturated rate (50 Hz, off the hot path)
            let e_turn = if s.settle_mag < R::ONE {
                math::atan2(h_n.y, h_n.x)
            } else if h_n.x > R::ZERO {
                limit(h_n.y * inv_xy, R::ONE)
            } else {
                h_n.y.signum()
            };
            let wgt = if starting { R::ONE } else { trust(dn) };
            Self::heading_evidence(s, e_turn, dtm);
            // a turn of −e k about the vertical
            Self::turn_heading(s, t, -e_turn * k_mag * wgt);
        } else if h_n.x * h_n.x + h_n.y * h_n.y > R::c(1e-18) {
            let q = exp_half(&t.corr).mul(&t.q);
            t.corr = Vec3::zeros();
            let half = -R::c(0.5) * math::atan2(h_n.y, h_n.x);
            t.q = Quat::new(math::cos(half), R::ZERO, R::ZERO, math::sin(half)).mul(&q);
            s.heading_init = true;
        }
        s.cand_t = R::ZERO;
        let k_ref = if starting {
            gain(dtm / p.tau_start_s)
        } else {
            mg.field_ref
        };
        s.mag_norm += (n - s.mag_norm) * k_ref;
        s.mag_dip += (dip - s.mag_dip) * k_ref;
        false
    }

    /// Rest stage, once per slow step (interval `dts`): the rest detector, and at rest the
    /// bias estimate following the mean gyro reading.
    #[inline(always)]
    fn rest_step(
        s: &mut State<R>,
        p: &Knobs<R>,
        sg: &SlowGains<R>,
        w: &Vec3<R>,
        f: &Vec3<R>,
        dts: R,
    ) {
        let (k_bias, k_rest) = (sg.bias_rest, sg.rest);
        let lp = |m: &mut Vec3<R>, v: &Vec3<R>| {
            m.x = m.x + (v.x - m.x) * k_rest;
            m.y = m.y + (v.y - m.y) * k_rest;
            m.z = m.z + (v.z - m.z) * k_rest;
        };
        lp(&mut s.rest_w, w);
        lp(&mut s.rest_f, f);
        let still = within(w, &s.rest_w, p.rest_gyro_rad_s)
            & within(f, &s.rest_f, p.rest_acc_m_s2)
            & within(w, &s.bias, p.rest_gyro_rad_s);
        s.rest_t = if still { s.rest_t + dts } else { R::ZERO };
        if s.rest_t >= p.rest_s {
            let full = p.tau_bias_motion_s - p.tau_acc_s;
            s.bias_t = s.bias_t.map(|t| if t < full { t + dts } else { t });
            let m = p.bias_max_rad_s;
            let b = |b: R, w: R| limit(b + (w - b) * k_bias, m);
            s.bias = Vec3::new(b(s.bias.x, w.x), b(s.bias.y, w.y), b(s.bias.z, w.z));
        }
    }

    /// Bias in motion, once per slow step (VQF's measurement): the tilt loop is a low-pass
    /// (its two stages, `LP`), so its correction rate is `−LP(R (b − b̂))` with `R` the
    /// attitude's rotation; with `LP(R)` and `LP(R b̂)` carried beside it,
    /// `−rate + LP(R b̂) − LP(R) b̂` is the bias error seen through `LP(R)`, and b̂ follows it
    /// by gradient steps. Not at rest (the rest estimate holds then) and not before the tilt
    /// is [`BIAS_MOTION_SETTLE`] settled (its corrections are then the start's error, not the
    /// gyro's). Each axis's time constant grows with the time it has been learnt, from
    /// `tau_acc_s` (a running mean's schedule; VQF's Kalman gain does the same per axis):
    /// started in motion the estimate moves within seconds, and an axis the rotation has
    /// kept out of the tilt's view keeps its gain until it is seen. Once one axis has reached
    /// `tau_bias_motion_s`, every axis learns at that time constant. While the time
    /// constants are short, a step whose tilt evidence is beyond [`BIAS_GATE_RAD`] is skipped.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // three arrays indexed alike
    fn motion_bias_step(
        s: &mut State<R>,
        p: &Knobs<R>,
        c: &Coefficients<R>,
        q: &Quat<R>,
        g: &TiltGains<R>,
    ) {
        let (dts, k1, k2) = (g.dts, g.k1, g.k2);
        // this step's tilt turn (`acc_step` ran on this sample: the accelerometer is valid)
        let sum = s.tilt_turn;
        let (w, x, y, z) = (q.w, q.x, q.y, q.z);
        let r = [
            R::ONE - R::c(2.0) * (y * y + z * z),
            R::c(2.0) * (x * y - w * z),
            R::c(2.0) * (x * z + w * y),
            R::c(2.0) * (x * y + w * z),
            R::ONE - R::c(2.0) * (x * x + z * z),
            R::c(2.0) * (y * z - w * x),
        ];
        let b = s.bias;
        let rb = [
            r[0] * b.x + r[1] * b.y + r[2] * b.z,
            r[3] * b.x + r[4] * b.y + r[5] * b.z,
        ];
        // the tilt's two stages, on each of the eight values
        let (r1, r2) = (&mut s.r_lp1, &mut s.r_lp);
        for i in 0..6 {
            r1[i] += (r[i] - r1[i]) * k1;
            r2[i] += (r1[i] - r2[i]) * k2;
        }
        let (b1, b2) = (&mut s.rb_lp1, &mut s.rb_lp);
        for i in 0..2 {
            b1[i] += (rb[i] - b1[i]) * k1;
            b2[i] += (b1[i] - b2[i]) * k2;
        }
        let inv = g.inv_dts;
        if s.rest_t >= p.rest_s || s.settle_acc < R::c(BIAS_MOTION_SETTLE) {
            return;
        }
        // still learning fast: only from a calm stretch
        let bt = s.bias_t;
        // (`tau_acc_s` + the time learnt reaches `tau_bias_motion_s` at `full`)
        let full = p.tau_bias_motion_s - p.tau_acc_s;
        let fast = bt[0] < full && bt[1] < full && bt[2] < full;
        let e2 = s.tilt_err[0] * s.tilt_err[0] + s.tilt_err[1] * s.tilt_err[1];
        if fast && !(e2 < R::c(BIAS_GATE_RAD * BIAS_GATE_RAD)) {
            return;
        }
        let m = &s.r_lp;
        let ex = -sum.x * inv + s.rb_lp[0] - (m[0] * b.x + m[1] * b.y + m[2] * b.z);
        let ey = -sum.y * inv + s.rb_lp[1] - (m[3] * b.x + m[4] * b.y + m[5] * b.z);
        let lim = p.bias_max_rad_s;
        let mut kb = [dts * c.inv_tau_bias_motion; 3];
        if fast {
            // per axis: the evidence so far is the time that axis was seen (its row weight)
            for i in 0..3 {
                kb[i] = dts / (p.tau_acc_s + bt[i]);
                s.bias_t[i] += (m[i] * m[i] + m[i + 3] * m[i + 3]) * dts;
            }
        }
        s.bias = Vec3::new(
            limit(b.x + kb[0] * (m[0] * ex + m[3] * ey), lim),
            limit(b.y + kb[1] * (m[1] * ex + m[4] * ey), lim),
            limit(b.z + kb[2] * (m[2] * ex + m[5] * ey), lim),
        );
    }

    /// The tilt's settled flag, once per slow step, from `tilt_err` (worked out in
    /// `acc_step`): the specific force averaged over [`TAU_SETTLED_TEST_S`] in the
    /// navigation frame, turned with each tilt correction, against the attitude's vertical
    /// now. Set once within [`TILT_SETTLED_RAD`] for [`SETTLED_HOLD_S`]; cleared beyond
    /// twice the limit or on a large (exact) turn. Because the average turns with the
    /// corrections, a tilt that follows the specific force closely (a start's short time
    /// constant) cannot agree with it by construction, so the evidence counts from the start.
    #[inline(always)]
    fn tilt_evidence(s: &mut State<R>, dts: R) {
        let e2 = s.tilt_err[0] * s.tilt_err[0] + s.tilt_err[1] * s.tilt_err[1];
        s.tilt_ok_t = if e2 <= R::c(TILT_SETTLED_RAD) * R::c(TILT_SETTLED_RAD) {
            s.tilt_ok_t + dts
        } else {
            R::ZERO
        };
        if s.tilt_ok_t >= R::c(SETTLED_HOLD_S) {
            s.tilt_settled = true;
        } else if e2 > R::c(4.0) * R::c(TILT_SETTLED_RAD) * R::c(TILT_SETTLED_RAD) {
            s.tilt_settled = false;
            s.heading_settled = false;
        }
    }

    /// The status flags from the state's booleans.
    #[inline(always)]
    fn refresh_status(s: &mut State<R>) {
        let mut f = Flags::EMPTY;
        f.set(Flags::ATTITUDE_VALID, s.init);
        f.set(Flags::HEADING_VALID, s.heading_init);
        f.set(Flags::TILT_SETTLED, s.tilt_settled);
        f.set(Flags::HEADING_SETTLED, s.heading_settled);
        s.status = f;
    }

    /// A large (exact) tilt turn: the tilt is not settled.
    #[cold]
    fn unsettle_tilt(s: &mut State<R>) {
        s.tilt_settled = false;
        s.heading_settled = false;
        s.tilt_ok_t = R::ZERO;
        s.heading_ok_t = R::ZERO;
        Self::refresh_status(s);
    }

    /// A heading correction by `a` about the navigation vertical: into the turn, and what is
    /// kept in the navigation frame turns with it (the field's average, the settled
    /// evidence).
    #[inline(always)]
    fn turn_heading(s: &mut State<R>, t: &mut Turn<R>, a: R) {
        t.corr.z = a;
        turn_z(&mut s.h_avg, a);
        s.heading_err += a;
    }

    /// The heading's settled flag, on each trusted field: its correction angle averaged over
    /// [`TAU_SETTLED_TEST_S`] (turned with each heading correction by `turn_heading`, as
    /// the tilt's is with the tilt's); set once within [`HEADING_SETTLED_RAD`] for [`SETTLED_HOLD_S`]
    /// with the tilt settled; cleared beyond twice the limit, when the tilt is not settled,
    /// or after [`HEADING_UNTRUSTED_MAX_S`] without a trusted field (in `mag_step`).
    #[inline(always)]
    fn heading_evidence(s: &mut State<R>, e: R, dtm: R) {
        s.heading_err += (e - s.heading_err) * (dtm * (R::ONE / R::c(TAU_SETTLED_TEST_S)));
        let a = s.heading_err.abs();
        s.heading_ok_t = if s.tilt_settled && a <= R::c(HEADING_SETTLED_RAD) {
            s.heading_ok_t + dtm
        } else {
            R::ZERO
        };
        if s.heading_ok_t >= R::c(SETTLED_HOLD_S) {
            s.heading_settled = true;
        } else if !s.tilt_settled || a > R::c(2.0) * R::c(HEADING_SETTLED_RAD) {
            s.heading_settled = false;
        }
    }

    /// `|q|` drifted by more than 1e-12 (rounding over many steps, a large correction): one
    /// Newton step back to unit length, and the guard against non-finite arithmetic.
    #[cold]
    fn finish_renormalised(&mut self, q: Quat<R>, n2: R, mut fl: Flags) -> Estimate<R> {
        let q = q.scale(R::c(1.5) - R::c(0.5) * n2);
        if q.is_finite() && (q.norm_squared() - R::ONE).abs() < R::UNIT_TOL {
            self.s.q = q;
        } else {
            fl.insert(Flags::NUMERIC_GUARD);
        }
        self.estimate(fl)
    }

    /// A rejected field, as a candidate for a new reference: one that stays consistent (norm
    /// and dip within the limits of the candidate) for `mag_recover_s` while the unit turns
    /// replaces the reference.
    #[cold]
    fn field_candidate(s: &mut State<R>, p: &Knobs<R>, n: R, dip: R, dtm: R, k_ref: R) {
        let consistent = (n - s.cand_norm).abs() <= p.mag_norm_tol * s.cand_norm
            && (dip - s.cand_dip).abs() <= p.mag_dip_tol_rad;
        if consistent {
            let turning = s.rest_w.norm_squared()
                >= R::c(MAG_NEW_MIN_RATE_RAD_S) * R::c(MAG_NEW_MIN_RATE_RAD_S);
            if turning {
                s.cand_t += dtm;
            }
            s.cand_norm += (n - s.cand_norm) * k_ref;
            s.cand_dip += (dip - s.cand_dip) * k_ref;
        } else {
            s.cand_norm = n;
            s.cand_dip = dip;
            s.cand_t = R::ZERO;
        }
        if s.cand_t >= p.mag_recover_s {
            s.mag_norm = s.cand_norm;
            s.mag_dip = s.cand_dip;
            s.cand_t = R::ZERO;
            s.mag_ok_t = R::c(MAG_MIN_UNDISTURBED_S);
        }
    }

    #[cold]
    fn invalid_flags(w_ok: bool, acc_ok: bool, mag_ok: bool) -> Flags {
        let mut fl = Flags::EMPTY;
        fl.set(Flags::GYRO_INVALID, !w_ok);
        fl.set(Flags::ACC_INVALID, !acc_ok);
        fl.set(Flags::MAG_INVALID, !mag_ok);
        fl
    }
}

impl<R: Real> AttitudeFilter<R> for AfcfPlus<R> {
    fn update(&mut self, w: &Vec3<R>, f: &Vec3<R>, h: &Vec3<R>, dt: R) -> Estimate<R> {
        self.step(w, f, h, dt)
    }

    fn reset(&mut self) {
        self.s = State::POWER_ON;
    }

    fn attitude(&self) -> Quat<R> {
        self.s.q
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_large_heading_turn_is_exact_without_libm() {
        for k in -64..=64 {
            let a = f64::from(k) * core::f64::consts::PI / 64.0;
            let (c, s) = cos_sin(a);
            assert!(
                (c - a.cos()).abs() < 1e-13 && (s - a.sin()).abs() < 1e-13,
                "{a}"
            );
            let (c, s) = cos_sin(a as f32);
            assert!(
                (c - (a as f32).cos()).abs() < 1e-6 && (s - (a as f32).sin()).abs() < 1e-6,
                "{a} in f32"
            );
        }
    }

    #[test]
    fn gain_series_matches_exp_m1_at_every_step_size() {
        for x in [1e-7_f64, 1e-4, 3e-3, 0.049, 0.05, 0.2, 1.0, 7.0, 40.0] {
            let exact = -math::exp_m1(-x);
            assert!(
                ((gain(x) - exact) / exact).abs() < 1e-9,
                "x {x}: {}",
                gain(x)
            );
        }
        assert!(gain(f64::NAN).is_nan());
    }

    #[test]
    fn half_angle_series_is_unit_and_exact_up_to_large_angles() {
        for a in [0.0_f64, 1e-6, 0.01, 0.1, 0.5, 1.0, 1.5, 3.0, 10.0, 100.0] {
            let (c, s) = half_angle(a * a);
            // each doubling multiplies the error by about 4
            let tol = if a <= 3.0 { 1e-12 } else { 1e-9 };
            assert!((c - math::cos(0.5 * a)).abs() < tol, "a {a}: cos {c}");
            if a > 0.0 {
                assert!((s * a - math::sin(0.5 * a)).abs() < tol, "a {a}: sin");
            }
            assert!((c * c + s * s * a * a - 1.0).abs() < tol, "a {a}: not unit");
        }
    }

    #[test]
    fn the_gyro_step_is_the_exact_rotation() {
        // a constant rate for one second in 2000 steps: the attitude is exp(w t / 2)
        let mut q: Quat = Quat::IDENTITY;
        let w = Vec3::new(0.3, -1.2, 2.0);
        let dt = 5e-4;
        for _ in 0..2000 {
            q = q.mul(&exp_half(&(w * dt)));
        }
        let exact = Quat::from_axis_angle(&w.normalize(), w.norm());
        assert!(q.angle_to(&exact) < 1e-12, "{}", q.angle_to(&exact));
        // rounding only (2000 products); the filter renormalises beyond 1e-12
        assert!(
            (q.norm_squared() - 1.0).abs() < 1e-12,
            "{}",
            q.norm_squared() - 1.0
        );
    }

    #[test]
    fn rotate_agrees_with_the_rotation_matrix() {
        let q = Quat::from_euler(0.3, -0.7, 2.1);
        let v = Vec3::new(1.0, -2.0, 0.5);
        assert!((q.rotate(&v) - q.c_gb().transpose() * v).norm() < 1e-14);
        assert!((q.rotate_inv(&v) - q.c_gb() * v).norm() < 1e-14);
    }

    #[test]
    fn a_bad_slow_period_is_refused() {
        for v in [-0.01, 0.2, f64::NAN] {
            let p = Params {
                slow_period_s: v,
                ..Params::default()
            };
            assert_eq!(AfcfPlus::new(p).unwrap_err().key, "slow_period_s");
        }
    }

    /// Heading error (deg) of a body → NED estimate against level and north.
    fn heading_error_deg(q: &Quat) -> f64 {
        let x = q.rotate(&Vec3::new(1.0, 0.0, 0.0));
        math::atan2(x.y, x.x).abs() / math::DEG
    }

    /// A first sample of specific force `f0` and field `h0`, then level and still, facing
    /// north, at 100 Hz: the first heading error (at least `first_off` deg, or the case is
    /// not the one meant) and the heading error after `secs`.
    fn heading_after_a_bad_first_sample(
        p: Params,
        f0: Vec3,
        h0: Vec3,
        first_off: f64,
        secs: f64,
    ) -> f64 {
        let mut a = AfcfPlus::new(p).unwrap();
        let (f, h) = (Vec3::new(0.0, 0.0, -9.81), Vec3::new(20.0, 0.0, 40.0));
        let dt = 0.01;
        let e = a.step(&Vec3::zeros(), &f0, &h0, dt);
        let first = heading_error_deg(&e.q);
        assert!(first > first_off, "{first}");
        let mut q = e.q;
        for _ in 0..(secs / dt) as usize {
            q = a.step(&Vec3::zeros(), &f, &h, dt).q;
        }
        heading_error_deg(&q)
    }

    /// A first sample taken under a 1 g sideways acceleration (a start in motion: the
    /// two-vector solution is tens of degrees off): the heading error after `secs`.
    fn start_under_acceleration(p: Params, secs: f64) -> f64 {
        let f0 = Vec3::new(0.0, 9.81, -9.81);
        heading_after_a_bad_first_sample(p, f0, Vec3::new(20.0, 0.0, 40.0), 20.0, secs)
    }

    #[test]
    fn a_start_taken_under_acceleration_has_its_heading_back_within_seconds() {
        let e = start_under_acceleration(Params::default(), 5.0);
        assert!(e < 2.0, "heading {e:.2} deg off after 5 s");
    }

    /// Powered up in a disturbed field (a magnet beside the first sample: twice the norm,
    /// turned 90°): the heading error after `secs`.
    fn start_in_a_disturbed_field(p: Params, secs: f64) -> f64 {
        let (f0, h0) = (Vec3::new(0.0, 0.0, -9.81), Vec3::new(0.0, 40.0, 80.0));
        heading_after_a_bad_first_sample(p, f0, h0, 80.0, secs)
    }

    #[test]
    fn powered_up_in_a_disturbed_field_the_heading_recovers_while_it_settles() {
        // while the start settles every field is used and the reference follows it, so a
        // reference taken in a disturbance at power-up gives way to the true field
        let e = start_in_a_disturbed_field(Params::default(), 6.0);
        assert!(e < 5.0, "heading {e:.1} deg off after 6 s");
    }

    /// Settled at rest facing north for 60 s, then turning about the vertical at `rate`
    /// (rad/s, gyro exact) for `secs` with the field `field(yaw)` in body axes. Returns the
    /// heading error (deg) at the end and the fraction of updates flagged `MAG_REJECTED` over
    /// the last 5 s.
    fn turn_in(field: impl Fn(f64) -> Vec3, rate: f64, secs: f64) -> (f64, f64) {
        let mut a = AfcfPlus::new(Params::default()).unwrap();
        let (f, h_n) = (Vec3::new(0.0, 0.0, -9.81), Vec3::new(20.0, 0.0, 40.0));
        let dt = 0.01;
        for _ in 0..6000 {
            a.step(&Vec3::zeros(), &f, &h_n, dt);
        }
        let n = (secs / dt) as usize;
        let (mut q, mut rejected) = (Quat::IDENTITY, 0);
        for k in 0..n {
            let yaw = rate * (k + 1) as f64 * dt;
            let e = a.step(&Vec3::new(0.0, 0.0, rate), &f, &field(yaw), dt);
            q = Quat::from_euler(0.0, 0.0, -yaw).mul(&e.q);
            if k >= n - 500 && e.flags.contains(Flags::MAG_REJECTED) {
                rejected += 1;
            }
        }
        (heading_error_deg(&q), rejected as f64 / 500.0)
    }

    #[test]
    fn a_magnet_carried_with_the_sensor_never_becomes_the_reference() {
        // a body-fixed offset as large as the field: as the unit turns, the measured field
        // swings by 20 % in norm and by its dip; it is never consistent while turning, so it
        // neither steers the heading nor replaces the reference (an offset that leaves the
        // field within the limits for part of each turn does steer it then: those readings
        // cannot be told from the true field)
        let h_n = Vec3::new(20.0, 0.0, 40.0);
        let offset = Vec3::new(30.0, 0.0, 30.0);
        let field = |yaw: f64| Quat::from_euler(0.0, 0.0, yaw).rotate_inv(&h_n) + offset;
        let (e, rejected) = turn_in(field, 30.0 * math::DEG, 60.0);
        assert!(e < 0.5, "heading {e:.2} deg off after 60 s of turning");
        assert!(rejected > 0.9, "only {rejected:.2} rejected");
    }

    #[test]
    fn a_new_field_that_holds_while_turning_becomes_the_reference() {
        // the field changes for good (30 % stronger, as after moving to another place): it is
        // rejected at first, and taken as the new reference once it has held for
        // mag_recover_s (20 s) while the unit turned
        let h_new = Vec3::new(26.0, 0.0, 52.0);
        let field = |yaw: f64| Quat::from_euler(0.0, 0.0, yaw).rotate_inv(&h_new);
        let (_, rejected) = turn_in(field, 30.0 * math::DEG, 10.0);
        assert!(rejected > 0.9, "after 10 s: {rejected:.2} rejected");
        let (e, rejected) = turn_in(field, 30.0 * math::DEG, 40.0);
        assert_eq!(rejected, 0.0, "after 40 s");
        assert!(e < 0.5, "heading {e:.2} deg off");
    }

    #[test]
    fn a_reset_starts_unsettled_and_the_tilt_settles_with_time() {
        let mut a = AfcfPlus::new(Params::default()).unwrap();
        let (f, h) = (Vec3::new(0.0, 0.0, -9.81), Vec3::new(20.0, 0.0, 40.0));
        for _ in 0..4500 {
            a.step(&Vec3::zeros(), &f, &h, 0.01);
        }
        assert_eq!(a.state().settle_acc, 1.0);
        assert_eq!(a.state().settle_mag, 1.0);
        a.reset();
        a.step(&Vec3::zeros(), &f, &h, 0.01);
        assert_eq!(a.state().settle_acc, 0.0);
        for _ in 0..500 {
            a.step(&Vec3::zeros(), &f, &h, 0.01);
        }
        let s = a.state().settle_acc;
        assert!((s - 0.5).abs() < 0.01, "{s} after 5 s of a 10 s ramp");
    }

    #[test]
    fn bad_in_flight_parameters_are_refused() {
        for (p, key) in [
            (
                Params {
                    mag_recover_s: -1.0,
                    ..Params::default()
                },
                "mag_recover_s",
            ),
            (
                Params {
                    ramp_mag_s: 0.0,
                    ..Params::default()
                },
                "ramp_mag_s",
            ),
        ] {
            assert_eq!(AfcfPlus::new(p).unwrap_err().key, key);
        }
    }

    #[test]
    fn the_magnetometer_verdict_holds_between_slow_steps() {
        // at rest, level, north; then the field doubles: every later update says rejected,
        // also those on which the slow stage does not run
        let mut a = AfcfPlus::new(Params::default()).unwrap();
        let f = Vec3::new(0.0, 0.0, -9.81);
        let h = Vec3::new(20.0, 0.0, 40.0);
        let dt = 1.0 / 500.0;
        // settled first: while a start settles every field is used
        for _ in 0..25_000 {
            a.step(&Vec3::zeros(), &f, &h, dt);
        }
        let mut rejected = 0;
        for k in 0..100 {
            let e = a.step(&Vec3::zeros(), &f, &(h * 2.0), dt);
            if k >= 10 {
                assert!(e.flags.contains(Flags::MAG_REJECTED), "update {k}");
            }
            rejected += e.flags.contains(Flags::MAG_REJECTED) as usize;
        }
        assert!(rejected >= 90);
    }
}
