//! margbus's filters in single precision behind the f64 interface the harnesses use: the
//! name `<filter>@f32` (`afcf-plus@f32`, `afcf@f32`, `fcf@f32`, `ekf@f32`) runs the same
//! source in f32, with its parameters at their defaults. Each sample is rounded to f32 on
//! the way in (as an f32 board would read it) and the estimate widened on the way out.

use margbus_filters::{afcf, ekf, plus, Afcf, AfcfPlus, AttitudeFilter, Ekf, Estimate, Quat, Vec3};

/// The suffix that asks for single precision.
pub const SUFFIX: &str = "@f32";

/// An f32 filter seen as an f64 one.
pub struct Single<F>(pub F);

impl<F: AttitudeFilter<f32>> AttitudeFilter for Single<F> {
    fn update(&mut self, w: &Vec3, f: &Vec3, h: &Vec3, dt: f64) -> Estimate {
        let e = self.0.update(&w.cast(), &f.cast(), &h.cast(), dt as f32);
        Estimate {
            q: widen(e.q),
            flags: e.flags,
            mu_a: e.mu_a as f64,
            mu_m: e.mu_m as f64,
            e_a: e.e_a as f64,
            e_m: e.e_m as f64,
        }
    }

    fn reset(&mut self) {
        self.0.reset();
    }

    fn attitude(&self) -> Quat {
        widen(self.0.attitude())
    }
}

fn widen(q: Quat<f32>) -> Quat {
    Quat::from_array(q.to_array().map(f64::from))
}

/// The filter `name` (without the suffix) in f32, if margbus has it in both precisions.
pub fn build(name: &str) -> Option<Box<dyn AttitudeFilter + Send>> {
    fn boxed<F: AttitudeFilter<f32> + Send + 'static>(f: F) -> Box<dyn AttitudeFilter + Send> {
        Box::new(Single(f))
    }
    let ok = "the defaults are valid";
    Some(match name {
        "afcf-plus" => boxed(AfcfPlus::<f32>::in_precision(plus::Params::default()).expect(ok)),
        "afcf" => boxed(Afcf::<f32>::in_precision(afcf::Params::default()).expect(ok)),
        "fcf" => boxed(Afcf::<f32>::in_precision(afcf::Params::default().fcf()).expect(ok)),
        "ekf" => boxed(Ekf::<f32>::in_precision(ekf::Params::default()).expect(ok)),
        _ => return None,
    })
}

/// One filter in both precisions over one minute of the drift run.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Minute {
    pub filter: &'static str,
    pub minute: usize,
    /// RMS of the total error against the simulator's truth, degrees.
    pub rms_f64_deg: f64,
    pub rms_f32_deg: f64,
    /// The largest angle between the two precisions' attitudes, degrees.
    pub max_apart_deg: f64,
    /// The largest `| |q|² − 1 |` of the f32 attitude.
    pub max_norm_error_f32: f64,
    /// `|b_f32 − b_f64|` of the gyro bias estimate at the minute's end, deg/s (NaN: none).
    pub bias_apart_deg_s: f64,
}

/// `margbus-bench drift`: the simulator (SPEC §10 swing, noise and gyro bias) at 2 kHz for
/// `minutes`, through afcf-plus, AFCF and the EKF in f64 and in f32 side by side; per minute,
/// each one's error against the truth and how far the two precisions are apart. Rounding
/// that accumulated (a norm drifting, a bias state walking off) shows as a figure that
/// grows from minute to minute.
pub fn drift(minutes: usize) -> Vec<Minute> {
    let ok = "the defaults are valid";
    let mut out = pair(
        "afcf-plus",
        AfcfPlus::new(plus::Params::default()).expect(ok),
        AfcfPlus::<f32>::in_precision(plus::Params::default()).expect(ok),
        |a, b| (a.state().bias - widen3(b.state().bias)).norm(),
        minutes,
    );
    out.extend(pair(
        "afcf",
        Afcf::new(afcf::Params::default()).expect(ok),
        Afcf::<f32>::in_precision(afcf::Params::default()).expect(ok),
        |_, _| f64::NAN,
        minutes,
    ));
    out.extend(pair(
        "ekf",
        Ekf::new(ekf::Params::default()).expect(ok),
        Ekf::<f32>::in_precision(ekf::Params::default()).expect(ok),
        |a, b| (a.bias() - widen3(b.bias())).norm(),
        minutes,
    ));
    out
}

fn widen3(v: Vec3<f32>) -> Vec3 {
    v.cast()
}

/// [`drift`] for one filter: `a` in f64 and `b` in f32 over the same samples.
fn pair<A: AttitudeFilter, B: AttitudeFilter<f32>>(
    filter: &'static str,
    mut a: A,
    mut b: B,
    bias_apart: impl Fn(&A, &B) -> f64,
    minutes: usize,
) -> Vec<Minute> {
    use margbus_filters::math::DEG;
    use margbus_publisher::sim::{SimConfig, Simulator};
    let cfg = SimConfig {
        rate_hz: 2000.0,
        ..SimConfig::default()
    };
    let per_minute = (60.0 * cfg.rate_hz) as usize;
    let sim = Simulator::new(cfg);
    let dt = sim.dt();
    let mut samples = sim.take(minutes * per_minute);
    let mut out = Vec::new();
    for minute in 1..=minutes {
        let (mut s64, mut s32, mut apart, mut norm) = (0.0, 0.0, 0.0f64, 0.0f64);
        for s in samples.by_ref().take(per_minute) {
            let e64 = a.update(&s.gyro_rad_s, &s.accel_m_s2, &s.mag_ut, dt);
            let (w, f, h) = (s.gyro_rad_s.cast(), s.accel_m_s2.cast(), s.mag_ut.cast());
            let e32 = b.update(&w, &f, &h, dt as f32);
            let q32 = widen(e32.q);
            s64 += (e64.q.angle_to(&s.q_true) / DEG).powi(2);
            s32 += (q32.angle_to(&s.q_true) / DEG).powi(2);
            apart = apart.max(e64.q.angle_to(&q32) / DEG);
            norm = norm.max(f64::from((e32.q.norm_squared() - 1.0).abs()));
        }
        out.push(Minute {
            filter,
            minute,
            rms_f64_deg: (s64 / per_minute as f64).sqrt(),
            rms_f32_deg: (s32 / per_minute as f64).sqrt(),
            max_apart_deg: apart,
            max_norm_error_f32: norm,
            bias_apart_deg_s: bias_apart(&a, &b) / DEG,
        });
    }
    out
}

/// The drift run as a markdown table, and whether nothing grew: for each filter, the f32
/// error's RMS and the precisions' distance in the last fifth of the run within 1.5 times
/// (plus 0.001°) of the second fifth's (the first holds the start), and every norm within the
/// filters' own guard.
pub fn drift_markdown(rows: &[Minute]) -> (String, bool) {
    let mut md = String::from(
        "| filter | minute | RMS error f64 ° | RMS error f32 ° | f32 apart from f64, max ° \
         | max \\| \\|q\\|² − 1 \\| f32 | bias apart °/s |\n|---|---:|---:|---:|---:|---:|---:|\n",
    );
    let mut ok = true;
    for filter in ["afcf-plus", "afcf", "ekf"] {
        let r: Vec<&Minute> = rows.iter().filter(|m| m.filter == filter).collect();
        let n = r.len();
        for m in &r {
            md += &format!(
                "| {} | {} | {:.4} | {:.4} | {:.5} | {:.1e} | {:.2e} |\n",
                m.filter,
                m.minute,
                m.rms_f64_deg,
                m.rms_f32_deg,
                m.max_apart_deg,
                m.max_norm_error_f32,
                m.bias_apart_deg_s
            );
            ok &= m.max_norm_error_f32 < 2e-5;
        }
        if n >= 5 {
            let mean = |sel: &dyn Fn(&Minute) -> f64, lo: usize, hi: usize| {
                r[lo..hi].iter().map(|m| sel(m)).sum::<f64>() / (hi - lo) as f64
            };
            let (a, b) = (n / 5, 2 * n / 5);
            let (c, d) = (n - n / 5, n);
            for sel in [
                &(|m: &Minute| m.rms_f32_deg) as &dyn Fn(&Minute) -> f64,
                &|m: &Minute| m.max_apart_deg,
            ] {
                ok &= mean(sel, c, d) <= 1.5 * mean(sel, a, b) + 0.001;
            }
        }
    }
    (md, ok)
}
