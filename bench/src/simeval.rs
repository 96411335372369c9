//! Closed-loop evaluation on the SPEC §10 simulator: the filter's estimate against the
//! simulator's truth, with the metrics of SPEC §10 (first-sample error, convergence time,
//! per-axis RMSE after `T_ss`, disturbance-episode RMS/max).

use margbus_filters::math::DEG;
use margbus_filters::metrics::{convergence_time, Rms};
use margbus_filters::quat::wrap_pi;
use margbus_filters::{AttitudeFilter, Quat};
use margbus_publisher::sim::{Episode, SimConfig, Simulator};

/// One run: estimate and truth per sample.
pub struct Run {
    pub t: Vec<f64>,
    pub est: Vec<Quat>,
    pub truth: Vec<Quat>,
}

/// Runs `filter` over `seconds` of the simulator.
pub fn run(filter: &mut dyn AttitudeFilter, cfg: SimConfig, seconds: f64) -> Run {
    let sim = Simulator::new(cfg);
    let dt = sim.dt();
    let n = (seconds * cfg.rate_hz).round() as usize;
    let mut r = Run {
        t: Vec::with_capacity(n),
        est: Vec::with_capacity(n),
        truth: Vec::with_capacity(n),
    };
    for s in sim.take(n) {
        let e = filter.update(&s.gyro_rad_s, &s.accel_m_s2, &s.mag_ut, dt);
        r.t.push(s.t_s);
        r.est.push(e.q);
        r.truth.push(s.q_true);
    }
    r
}

impl Run {
    /// Total error (deg) at sample `k`.
    pub fn total_error_deg(&self, k: usize) -> f64 {
        self.est[k].angle_to(&self.truth[k]) / DEG
    }

    /// Euler errors (roll, pitch, yaw), deg, wrapped into (−180, 180].
    pub fn euler_error_deg(&self, k: usize) -> [f64; 3] {
        let (a, b) = (self.est[k].to_euler(), self.truth[k].to_euler());
        [0, 1, 2].map(|i| wrap_pi(a[i] - b[i]) / DEG)
    }

    /// SPEC §10 convergence time with threshold 3 deg up to `t_q`.
    pub fn convergence_s(&self, t_q: f64) -> Option<f64> {
        convergence_time(
            (0..self.t.len()).map(|k| (self.t[k], self.total_error_deg(k))),
            3.0,
            t_q,
        )
    }

    /// Per-axis RMSE (roll, pitch, yaw), deg, over `t >= t_ss`.
    pub fn rmse_rpy_deg(&self, t_ss: f64) -> [f64; 3] {
        let mut acc = [Rms::default(); 3];
        for k in (0..self.t.len()).filter(|&k| self.t[k] >= t_ss) {
            let e = self.euler_error_deg(k);
            for i in 0..3 {
                acc[i].push(e[i]);
            }
        }
        acc.map(|a| a.value())
    }

    /// RMS and max of the total error over `[start, end + 1 s]` of an episode, deg.
    pub fn episode_error_deg(&self, ep: &Episode) -> (f64, f64) {
        let mut rms = Rms::default();
        let mut max: f64 = 0.0;
        for k in
            (0..self.t.len()).filter(|&k| self.t[k] >= ep.start_s && self.t[k] <= ep.end_s + 1.0)
        {
            let e = self.total_error_deg(k);
            rms.push(e);
            max = max.max(e);
        }
        (rms.value(), max)
    }
}
