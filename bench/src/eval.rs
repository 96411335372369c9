//! Offline evaluation of a filter on a recording in the `../shared/data` layout, with the
//! BROAD metrics (total / heading / inclination RMSE over `movement == 1`), the first-sample
//! error and the convergence time of SPEC §10.

use margbus_filters::math::DEG;
use margbus_filters::metrics::{broad_errors, convergence_time, ned_to_enu, Rms};
use margbus_filters::{AttitudeFilter, Quat};
use margbus_publisher::Recording;
use serde::Serialize;

/// Convergence threshold of SPEC §10, deg.
pub const CONVERGENCE_THRESHOLD_DEG: f64 = 3.0;

/// What one run over a recording measured. Angles in degrees.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// Total-angle RMSE over the samples with `movement == 1` and finite ground truth.
    pub total_rmse_deg: f64,
    pub heading_rmse_deg: f64,
    pub inclination_rmse_deg: f64,
    /// Total error at the first sample with ground truth (NaN without ground truth). It is
    /// the filter's first-sample error only where the truth starts at row 0 (`first_truth_s`).
    pub first_error_deg: f64,
    /// Time of the first sample with ground truth, s (NaN without any).
    pub first_truth_s: f64,
    /// SPEC §10 convergence time (s from the first sample) over the initial segment that
    /// ends at the first `movement == 1` sample; `None` if not converged or no truth. It
    /// cannot be earlier than `first_truth_s`.
    pub convergence_s: Option<f64>,
    /// Rows processed (one estimate each).
    pub samples: usize,
    /// Rows that entered the RMSE.
    pub rmse_samples: u64,
    /// Estimates that were not finite or not unit (must be 0).
    pub bad_outputs: usize,
}

/// Runs `filter` over every row. `dt` is the difference of `t_s`; the first row uses the
/// second row's interval. Returns the report and one estimate per row, body → ENU, with the
/// sign aligned to the ground truth where there is one and to the previous estimate elsewhere.
pub fn evaluate(filter: &mut dyn AttitudeFilter, rec: &Recording) -> (Report, Vec<Quat>) {
    let rows = &rec.rows;
    let dt0 = if rows.len() > 1 {
        rows[1].t_s - rows[0].t_s
    } else {
        0.01
    };
    let t_q = rows
        .iter()
        .find(|r| r.movement)
        .map(|r| r.t_s)
        .unwrap_or(f64::NAN);
    let (mut tot, mut head, mut incl) = (Rms::default(), Rms::default(), Rms::default());
    let (mut first_error, mut first_truth) = (f64::NAN, f64::NAN);
    let mut bad = 0;
    let mut out: Vec<Quat> = Vec::with_capacity(rows.len());
    let mut errors_until_tq = Vec::new();
    let mut prev = Quat::IDENTITY;
    for (k, r) in rows.iter().enumerate() {
        let dt = if k == 0 { dt0 } else { r.t_s - rows[k - 1].t_s };
        let est = filter.update(&r.gyro_rad_s, &r.accel_m_s2, &r.mag_ut, dt);
        if !(est.q.is_finite() && (est.q.norm() - 1.0).abs() < 1e-6) {
            bad += 1;
        }
        let mut q = ned_to_enu(&est.q);
        let reference = r.q_sensor_to_enu.unwrap_or(prev);
        if q.dot(&reference) < 0.0 {
            q = q.neg();
        }
        prev = q;
        out.push(q);
        if let Some(q_ref) = r.q_sensor_to_enu {
            let (e_tot, e_head, e_incl) = broad_errors(&q, &q_ref);
            if first_error.is_nan() {
                first_error = e_tot / DEG;
                first_truth = r.t_s;
            }
            if r.t_s <= t_q {
                errors_until_tq.push((r.t_s, e_tot / DEG));
            }
            if r.movement {
                tot.push(e_tot / DEG);
                head.push(e_head / DEG);
                incl.push(e_incl / DEG);
            }
        }
    }
    let report = Report {
        total_rmse_deg: tot.value(),
        heading_rmse_deg: head.value(),
        inclination_rmse_deg: incl.value(),
        first_error_deg: first_error,
        first_truth_s: first_truth,
        convergence_s: convergence_time(errors_until_tq, CONVERGENCE_THRESHOLD_DEG, t_q),
        samples: rows.len(),
        rmse_samples: tot.count(),
        bad_outputs: bad,
    };
    (report, out)
}

/// `t_s,qw,qx,qy,qz` rows for `--output`.
pub fn write_estimates(path: &std::path::Path, rec: &Recording, q: &[Quat]) -> std::io::Result<()> {
    use std::io::Write;
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "t_s,qw,qx,qy,qz")?;
    for (r, q) in rec.rows.iter().zip(q) {
        // shortest round-trip formatting: the file holds the exact f64 values
        writeln!(w, "{},{},{},{},{}", r.t_s, q.w, q.x, q.y, q.z)?;
    }
    w.flush()
}
