//! Where the ingest's samples come from: [`SampleSource`], one shape for the simulator, the
//! calibration session, a replayed recording or flight log, and a real IMU over IIO
//! ([`crate::iio::Iio`]).
//!
//! A source says what its next sample is and, when it is paced, the CLOCK_MONOTONIC time it
//! is due; a device's samples are due when they arrive. `ingest::run` only paces, publishes
//! and counts. The publisher numbers the samples (`seq`), marks the first `STREAM_START`
//! and applies the calibration file, so a source leaves `seq` and `t_publish_ns` at 0.
//!
//! Invariant: `next` does not allocate for the live sources (the simulator and IIO).

use crate::calsim::CalibrationSession;
use crate::csv;
use crate::sim::Simulator;
use margbus_filters::quat::Q_NED_TO_ENU;
use margbus_msg::{validity, MargSample};
use margbus_runtime::stats::Stage;
use margbus_runtime::{summary, Error};
use std::path::Path;

/// A source's next sample.
#[derive(Clone, Copy, Debug)]
pub struct Next {
    pub sample: MargSample,
    /// When it is to be published, CLOCK_MONOTONIC ns; `None`: now (a device delivered it).
    pub due_ns: Option<u64>,
}

/// A source of MARG samples.
pub trait SampleSource {
    /// Its name in the ingest's summary: `sim`, `calibration`, `replay` or `iio`.
    fn kind(&self) -> &'static str;
    /// The interval of a paced source, ns; `None` for a device.
    fn period_ns(&self) -> Option<u64>;
    /// The subscribers are there: a device enables its buffers (and, when it waits for one
    /// that is missing, stops waiting once `running` turns false). A paced source has
    /// nothing to do.
    fn start(&mut self, _running: &dyn Fn() -> bool) -> Result<(), Error> {
        Ok(())
    }
    /// The next sample; `None` at the source's end, or when `running` turned false while
    /// it waited. A paced source counts its deadlines from `t0_ns`, the stream's start
    /// (CLOCK_MONOTONIC).
    fn next(&mut self, t0_ns: u64, running: &dyn Fn() -> bool) -> Result<Option<Next>, Error>;
    /// The sample `next` gave went out at `t_publish_ns`.
    fn published(&mut self, _t_publish_ns: u64) {}
    /// What the source adds to the summary (a device's counts and rates).
    fn report(&self, _summary: &mut summary::Ingest) {}
    /// The source's own latency stages.
    fn stages(&self) -> Vec<&Stage> {
        Vec::new()
    }
}

/// The simulator's next sample as the payload, stamped with `deadline` (CLOCK_MONOTONIC ns)
/// as its sensor time; `t_publish_ns` is left for the publisher to fill in.
pub fn sim_sample(sim: &mut Simulator, seq: u64, deadline: u64, period_ns: u64) -> MargSample {
    let s = sim.next().expect("the simulator never ends");
    with_truth(
        seq,
        deadline,
        period_ns,
        [s.gyro_rad_s, s.accel_m_s2, s.mag_ut],
        &s.q_true,
    )
}

/// Sample `k` carries a new field reading when the magnetometer's own clock (at `ratio` times
/// the sample rate) ticked since sample `k − 1`; sample 0 always does.
pub fn field_due(k: u64, ratio: f64) -> bool {
    k == 0 || ratio >= 1.0 || (k as f64 * ratio).floor() != ((k - 1) as f64 * ratio).floor()
}

/// A simulated sample: all three sensors and ground truth present.
fn with_truth(
    seq: u64,
    t_sample_ns: u64,
    period_ns: u64,
    [gyro, accel, mag]: [margbus_filters::Vec3; 3],
    q_true: &margbus_filters::Quat,
) -> MargSample {
    MargSample {
        seq,
        t_sample_ns,
        t_publish_ns: 0,
        period_ns,
        gyro_rad_s: gyro.into(),
        specific_force_m_s2: accel.into(),
        mag_ut: mag.into(),
        truth_q_body_to_ned: q_true.to_array(),
        validity: validity::GYRO | validity::ACCEL | validity::MAG | validity::TRUTH,
        reserved: 0,
    }
}

/// The SPEC §10 simulator, a sample every period, stamped with its deadline.
pub struct Sim {
    sim: Simulator,
    k: u64,
    /// The field's rate relative to the samples' (1: on every sample).
    mag_ratio: f64,
    period_ns: u64,
}

impl Sim {
    pub fn new(sim: Simulator, rate_hz: f64, mag_ratio: f64) -> Sim {
        Sim {
            sim,
            k: 0,
            mag_ratio,
            period_ns: (1e9 / rate_hz).round() as u64,
        }
    }
}

impl SampleSource for Sim {
    fn kind(&self) -> &'static str {
        "sim"
    }
    fn period_ns(&self) -> Option<u64> {
        Some(self.period_ns)
    }
    fn next(&mut self, t0_ns: u64, _: &dyn Fn() -> bool) -> Result<Option<Next>, Error> {
        let d = t0_ns + self.k * self.period_ns;
        let mut s = sim_sample(&mut self.sim, 0, d, self.period_ns);
        if !field_due(self.k, self.mag_ratio) {
            s.mag_ut = [f64::NAN; 3];
            s.validity &= !validity::MAG;
        }
        self.k += 1;
        Ok(Some(Next {
            sample: s,
            due_ns: Some(d),
        }))
    }
}

/// A calibration session through a sensor with known errors, paced at `speed` times real
/// time and stamped with the session's own clock; it ends with the session.
pub struct Calibration {
    session: Box<CalibrationSession>,
    k: u64,
    period_ns: u64,
    speed: f64,
}

impl Calibration {
    pub fn new(session: CalibrationSession, rate_hz: f64, speed: f64) -> Calibration {
        Calibration {
            session: Box::new(session),
            k: 0,
            period_ns: (1e9 / rate_hz).round() as u64,
            speed,
        }
    }
}

impl SampleSource for Calibration {
    fn kind(&self) -> &'static str {
        "calibration"
    }
    fn period_ns(&self) -> Option<u64> {
        Some(self.period_ns)
    }
    fn next(&mut self, t0: u64, _: &dyn Fn() -> bool) -> Result<Option<Next>, Error> {
        let Some(r) = self.session.next() else {
            return Ok(None);
        };
        let (k, p) = (self.k, self.period_ns);
        let due = t0 + ((k * p) as f64 / self.speed) as u64;
        self.k += 1;
        let v = [r.gyro_rad_s, r.accel_m_s2, r.mag_ut];
        Ok(Some(Next {
            sample: with_truth(0, t0 + k * p, p, v, &r.q_true),
            due_ns: Some(due),
        }))
    }
}

/// A recording (CSV in the `../shared/data` layout, or a flight log's samples), replayed
/// at `speed` times real time; the samples keep the recording's timestamps.
pub struct Replay {
    samples: Vec<MargSample>,
    next: usize,
    /// The sensor time of the first sample replayed, ns.
    first_ns: u64,
    period_ns: u64,
    speed: f64,
}

impl Replay {
    /// `file` from `start_at` s into it; `calibrating`: the ingest applies a calibration
    /// file, which a flight log of calibrated samples refuses.
    pub fn open(
        file: &Path,
        speed: f64,
        start_at: f64,
        calibrating: bool,
    ) -> Result<Replay, Error> {
        if !(speed > 0.0 && speed.is_finite()) {
            return Err(Error::value("--speed", speed, "must be > 0"));
        }
        if !(start_at >= 0.0 && start_at.is_finite()) {
            return Err(Error::value(
                "--start-at",
                start_at,
                "must be a time >= 0 s",
            ));
        }
        let samples = if file.extension().is_some_and(|e| e == "mcap") {
            let log = margbus_runtime::flightlog::read_samples(file).map_err(Error::source)?;
            if log.truncated {
                eprintln!(
                    "margbus-ingest: {} was cut short (a crash or a full disk): replaying \
                     its {} samples up to its last whole chunk",
                    file.display(),
                    log.samples.len()
                );
            }
            if calibrating
                && log
                    .samples
                    .iter()
                    .any(|x| x.validity & validity::CALIBRATED != 0)
            {
                let why = "its samples are calibrated already; replay it without --calibration";
                return Err(Error::content(file, why));
            }
            log.samples
        } else {
            let rec = csv::read_recording(file).map_err(Error::source)?;
            let p = match &rec.rows[..] {
                [a, b, ..] => ((b.t_s - a.t_s) * 1e9).round() as u64,
                _ => 10_000_000,
            };
            rec.rows.iter().map(|r| row_sample(r, p)).collect()
        };
        let Some(first) = samples.first() else {
            let why = format!("no samples ({})", margbus_msg::MARG_SERVICE);
            return Err(Error::content(file, why));
        };
        let (t0, period_ns) = (first.t_sample_ns, first.period_ns.max(1));
        let from = t0 + (start_at * 1e9) as u64;
        let next = samples.partition_point(|x| x.t_sample_ns < from);
        if next >= samples.len() {
            let end = samples.last().map_or(0, |x| x.t_sample_ns - t0) as f64 * 1e-9;
            let why = format!("{} ends at {end:.3} s", file.display());
            return Err(Error::value("--start-at", start_at, why));
        }
        Ok(Replay {
            first_ns: samples[next].t_sample_ns,
            samples,
            next,
            period_ns,
            speed,
        })
    }
}

/// A recording's row as the payload (`seq` and `t_publish_ns` left to the publisher).
fn row_sample(r: &csv::Row, period_ns: u64) -> MargSample {
    let fin = |v: &margbus_filters::Vec3| v.iter().all(|x| x.is_finite());
    let mut bits = 0;
    for (ok, bit) in [
        (fin(&r.gyro_rad_s), validity::GYRO),
        (fin(&r.accel_m_s2), validity::ACCEL),
        (fin(&r.mag_ut), validity::MAG),
    ] {
        if ok {
            bits |= bit;
        }
    }
    let truth = match r.q_sensor_to_enu {
        Some(q) => {
            bits |= validity::TRUTH;
            Q_NED_TO_ENU.conj().mul(&q).to_array()
        }
        None => [f64::NAN; 4],
    };
    MargSample {
        seq: 0,
        t_sample_ns: (r.t_s * 1e9).round() as u64,
        t_publish_ns: 0,
        period_ns,
        gyro_rad_s: r.gyro_rad_s.into(),
        specific_force_m_s2: r.accel_m_s2.into(),
        mag_ut: r.mag_ut.into(),
        truth_q_body_to_ned: truth,
        validity: bits,
        reserved: 0,
    }
}

impl SampleSource for Replay {
    fn kind(&self) -> &'static str {
        "replay"
    }
    fn period_ns(&self) -> Option<u64> {
        Some(self.period_ns)
    }
    fn next(&mut self, t0_ns: u64, _: &dyn Fn() -> bool) -> Result<Option<Next>, Error> {
        let Some(x) = self.samples.get(self.next) else {
            return Ok(None);
        };
        let since = x.t_sample_ns.saturating_sub(self.first_ns);
        let due = t0_ns + (since as f64 / self.speed) as u64;
        self.next += 1;
        // as recorded, a restart's STREAM_START included; the publisher numbers it
        Ok(Some(Next {
            sample: *x,
            due_ns: Some(due),
        }))
    }
}
