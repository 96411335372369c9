//! Offline evaluation of a filter on a recording in the `../shared/data` layout, with the
//! BROAD metrics (total / heading / inclination RMSE over `movement == 1`), the first-sample
//! error and the convergence time of SPEC §10.
//!
//! In-flight starts: [`Start`] crops a recording so the filter's first sample is
//! taken in motion (`--start-at`, `--start-after-motion`), or resets the filter every few
//! seconds over the whole recording (`--restart-every`, the seed paper's experiment). The
//! report then says how long the heading and the inclination took to converge after the
//! filter's first sample, and the error at 1, 2, 5 and 10 s.

use crate::Error;
use margbus_filters::math::DEG;
use margbus_filters::metrics::{broad_errors, convergence_time, ned_to_enu, Rms};
use margbus_filters::{AttitudeFilter, Flags, Quat};
use margbus_publisher::Recording;
use serde::Serialize;

/// Convergence threshold of SPEC §10, deg.
pub const CONVERGENCE_THRESHOLD_DEG: f64 = 3.0;

/// In-flight convergence: the heading within this (deg) ...
pub const HEADING_CONVERGED_DEG: f64 = 5.0;
/// ... and the inclination within this (deg) ...
pub const INCLINATION_CONVERGED_DEG: f64 = 2.0;
/// ... and staying there for at least this long, s.
pub const CONVERGED_HOLD_S: f64 = 10.0;
/// The times after the filter's first sample at which `error_at_s` reports the total error, s.
pub const ERROR_AT_S: [f64; 4] = [1.0, 2.0, 5.0, 10.0];

/// Where the filter starts on a recording, and whether it is restarted.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Start {
    /// Drop the rows before this time (s), re-zero the time; the filter starts on the first
    /// kept row. `Some(0.0)` and `None` are today's behaviour.
    pub at_s: Option<f64>,
    /// The same, relative to the first row with `movement == 1` and ground truth.
    pub after_motion_s: Option<f64>,
    /// Reset the filter every this many seconds of the recording's time (the first reset
    /// `S` after the first row) and score the whole recording.
    pub restart_every_s: Option<f64>,
    /// Keep the magnetometer on every N-th row only (a magnetometer at its own, lower rate:
    /// the other rows have no field, as a sample without the `MAG` bit).
    pub mag_every: Option<usize>,
}

/// The command-line options of [`Start`], shared by `margbus-eval` and `margbus-bench accuracy`.
#[derive(Clone, Copy, Debug, Default, clap::Args)]
pub struct StartArgs {
    /// Drop the rows before S seconds, re-zero the time and start the filter on the first
    /// kept row (a power-up in flight); 0 is the whole recording.
    #[arg(long, value_name = "S")]
    pub start_at: Option<f64>,
    /// As --start-at, S seconds after the first row with movement = 1 and ground truth.
    #[arg(long, value_name = "S", conflicts_with = "start_at")]
    pub start_after_motion: Option<f64>,
    /// Reset the filter every S seconds (the seed paper's restarts in flight) and score the
    /// whole recording.
    #[arg(long, value_name = "S")]
    pub restart_every: Option<f64>,
    /// Keep the field on every N-th row only (BROAD at 285.7 Hz: 10 gives a 28.6 Hz
    /// magnetometer); the other rows carry none.
    #[arg(long, value_name = "N")]
    pub mag_every: Option<usize>,
}

impl From<StartArgs> for Start {
    fn from(a: StartArgs) -> Start {
        Start {
            at_s: a.start_at,
            after_motion_s: a.start_after_motion,
            restart_every_s: a.restart_every,
            mag_every: a.mag_every,
        }
    }
}

impl Start {
    /// A crop or restarts are asked for (the report then speaks of an in-flight start).
    pub fn is_in_flight(&self) -> bool {
        self.at_s.is_some_and(|s| s > 0.0)
            || self.after_motion_s.is_some()
            || self.restart_every_s.is_some()
    }

    /// Checks the values and that the two crops are not both given.
    pub fn validate(&self) -> Result<(), Error> {
        if self.at_s.is_some() && self.after_motion_s.is_some() {
            return Err(Error::value(
                "--start-at",
                "",
                "--start-at and --start-after-motion exclude each other",
            ));
        }
        for (v, name) in [
            (self.at_s, "--start-at"),
            (self.after_motion_s, "--start-after-motion"),
        ] {
            if let Some(v) = v {
                if !(v.is_finite() && v >= 0.0) {
                    return Err(Error::value(name, v, "must be a finite time >= 0 s"));
                }
            }
        }
        if let Some(v) = self.restart_every_s {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::value(
                    "--restart-every",
                    v,
                    "must be a finite time > 0 s",
                ));
            }
        }
        if self.mag_every == Some(0) {
            return Err(Error::value("--mag-every", 0, "must be at least 1"));
        }
        Ok(())
    }

    /// The recording as the filter sees it: cropped at the start time and re-zeroed. An
    /// error if the crop leaves fewer than two rows or the recording never moves with truth.
    pub fn apply(&self, rec: &Recording) -> Result<Recording, Error> {
        self.validate()?;
        let t0 = rec.rows.first().map_or(0.0, |r| r.t_s);
        let from = match (self.at_s, self.after_motion_s) {
            (Some(s), _) => t0 + s,
            (_, Some(s)) => {
                let m = rec
                    .rows
                    .iter()
                    .find(|r| r.movement && r.q_sensor_to_enu.is_some())
                    .ok_or_else(|| {
                        Error::content(&rec.path, "no row with movement = 1 and ground truth")
                    })?;
                m.t_s + s
            }
            _ => t0,
        };
        let k = rec.rows.partition_point(|r| r.t_s < from);
        let cropped = self.at_s.is_some() || self.after_motion_s.is_some();
        if cropped && rec.rows.len() - k < 2 {
            return Err(Error::content(
                &rec.path,
                format!(
                    "the start at {:.3} s leaves fewer than two rows (the recording ends at {:.3} s)",
                    from - t0,
                    rec.rows.last().map_or(0.0, |r| r.t_s - t0)
                ),
            ));
        }
        // no crop: the recording's own times
        let z = if k == 0 { 0.0 } else { rec.rows[k].t_s };
        let every = self.mag_every.unwrap_or(1);
        let rows = rec.rows[k..]
            .iter()
            .enumerate()
            .map(|(i, r)| margbus_publisher::csv::Row {
                t_s: r.t_s - z,
                mag_ut: if (k + i) % every == 0 {
                    r.mag_ut
                } else {
                    margbus_filters::Vec3::new(f64::NAN, f64::NAN, f64::NAN)
                },
                ..*r
            })
            .collect();
        Ok(Recording {
            path: rec.path.clone(),
            rows,
        })
    }
}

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
    /// Time after the filter's first sample (s) until the heading error enters and then
    /// stays within [`HEADING_CONVERGED_DEG`] for at least [`CONVERGED_HOLD_S`] (over the
    /// samples with ground truth); `None` if never (also when the recording ends first).
    pub heading_converged_s: Option<f64>,
    /// The same for the inclination and [`INCLINATION_CONVERGED_DEG`].
    pub inclination_converged_s: Option<f64>,
    /// Total error (deg) at [`ERROR_AT_S`] after the filter's first sample, keyed by the
    /// time (`"1"`, `"2"`, `"5"`, `"10"`): the first sample with ground truth at or after it.
    pub error_at_s: std::collections::BTreeMap<String, Option<f64>>,
    /// The settled flags against the truth: samples with ground truth and the flag set, and
    /// of those the ones within [`INCLINATION_CONVERGED_DEG`] (tilt) or
    /// [`HEADING_CONVERGED_DEG`] (heading).
    pub tilt_settled_samples: u64,
    pub tilt_settled_within: u64,
    pub heading_settled_samples: u64,
    pub heading_settled_within: u64,
    /// Time after the filter's first sample (s) when `TILT_SETTLED` was first set (on a
    /// sample with ground truth); `None` if never or with restarts.
    pub tilt_settled_s: Option<f64>,
    /// The same for `HEADING_SETTLED`.
    pub heading_settled_s: Option<f64>,
    /// Filter resets of `--restart-every` (0 without it).
    pub restarts: usize,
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
    evaluate_restarting(filter, rec, None)
}

/// [`evaluate`] over `rec` as [`Start`] crops it, with its restarts.
pub fn evaluate_from(
    filter: &mut dyn AttitudeFilter,
    rec: &Recording,
    start: &Start,
) -> Result<(Report, Vec<Quat>, Recording), Error> {
    let cropped = start.apply(rec)?;
    let (r, q) = evaluate_restarting(filter, &cropped, start.restart_every_s);
    Ok((r, q, cropped))
}

/// The first time `t` such that every `(t, e)` sample in `[t, t + hold]` is within `limit`
/// and the samples reach `t + hold`; `None` if there is none.
pub fn converged_after(samples: &[(f64, f64)], limit: f64, hold: f64) -> Option<f64> {
    let mut since: Option<f64> = None;
    for &(t, e) in samples {
        if e <= limit {
            let t_in = *since.get_or_insert(t);
            if t - t_in >= hold {
                return Some(t_in);
            }
        } else {
            since = None;
        }
    }
    None
}

fn evaluate_restarting(
    filter: &mut dyn AttitudeFilter,
    rec: &Recording,
    restart_every_s: Option<f64>,
) -> (Report, Vec<Quat>) {
    let rows = &rec.rows;
    let t_start = rows.first().map_or(0.0, |r| r.t_s);
    let mut next_restart = restart_every_s.map_or(f64::INFINITY, |s| t_start + s);
    let mut restarts = 0;
    // (t since the first sample, heading error, inclination error, total error), deg
    let mut errors: Vec<(f64, f64, f64, f64)> = Vec::new();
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
    let mut settled = [(0u64, 0u64, None::<f64>); 2];
    for (k, r) in rows.iter().enumerate() {
        let dt = if k == 0 { dt0 } else { r.t_s - rows[k - 1].t_s };
        if r.t_s >= next_restart {
            filter.reset();
            restarts += 1;
            next_restart += restart_every_s.unwrap_or(f64::INFINITY);
        }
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
            errors.push((r.t_s - t_start, e_head / DEG, e_incl / DEG, e_tot / DEG));
            for (i, (flag, e, limit)) in [
                (Flags::TILT_SETTLED, e_incl, INCLINATION_CONVERGED_DEG),
                (Flags::HEADING_SETTLED, e_head, HEADING_CONVERGED_DEG),
            ]
            .into_iter()
            .enumerate()
            {
                if est.flags.contains(flag) {
                    let s = &mut settled[i];
                    s.0 += 1;
                    s.1 += u64::from(e / DEG <= limit);
                    s.2.get_or_insert(r.t_s - t_start);
                }
            }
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
    let series = |f: fn(&(f64, f64, f64, f64)) -> f64| -> Vec<(f64, f64)> {
        errors.iter().map(|e| (e.0, f(e))).collect()
    };
    let error_at_s = ERROR_AT_S
        .iter()
        .map(|&at| {
            let v = errors.iter().find(|e| e.0 >= at - 1e-9).map(|e| e.3);
            (format!("{at}"), v)
        })
        .collect();
    let report = Report {
        total_rmse_deg: tot.value(),
        heading_rmse_deg: head.value(),
        inclination_rmse_deg: incl.value(),
        first_error_deg: first_error,
        first_truth_s: first_truth,
        convergence_s: convergence_time(errors_until_tq, CONVERGENCE_THRESHOLD_DEG, t_q),
        heading_converged_s: converged_after(
            &series(|e| e.1),
            HEADING_CONVERGED_DEG,
            CONVERGED_HOLD_S,
        ),
        inclination_converged_s: converged_after(
            &series(|e| e.2),
            INCLINATION_CONVERGED_DEG,
            CONVERGED_HOLD_S,
        ),
        error_at_s,
        tilt_settled_samples: settled[0].0,
        tilt_settled_within: settled[0].1,
        heading_settled_samples: settled[1].0,
        heading_settled_within: settled[1].1,
        tilt_settled_s: settled[0].2.filter(|_| restart_every_s.is_none()),
        heading_settled_s: settled[1].2.filter(|_| restart_every_s.is_none()),
        restarts,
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
