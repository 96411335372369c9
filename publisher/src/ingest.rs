//! The ingest process: reads a sample source and publishes `MargSample`s on `margbus/marg`,
//! notifying the sample event after each so subscribers can sleep.
//!
//! Pacing: an absolute `clock_nanosleep` deadline per sample (`next += period`), so the rate
//! does not drift; lateness of each publish against its deadline is recorded.

use crate::calsim::{CalibrationSession, SensorErrors, SessionPlan};
use crate::csv;
use crate::sim::{Scenario, SimConfig, Simulator};
use margbus_filters::calib::Face;

/// `+X` … `-Z`.
fn parse_face(s: &str) -> Result<Face, String> {
    Face::ALL
        .into_iter()
        .find(|f| f.name().eq_ignore_ascii_case(s))
        .ok_or_else(|| format!("face `{s}`: one of +X, -X, +Y, -Y, +Z, -Z"))
}
use clap::{Parser, Subcommand};
use margbus_filters::quat::Q_NED_TO_ENU;
use margbus_msg::{validity, MargSample};
use margbus_runtime::stats::Stage;
use margbus_runtime::summary::{self, Summary};
use margbus_runtime::{now_ns, sleep_until_ns, termination_requested};
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(
    name = "margbus-ingest",
    about = "Publish MARG samples on margbus/marg"
)]
pub struct Cli {
    /// iceoryx2 domain (processes of one domain share services).
    #[arg(long, default_value = "margbus")]
    pub domain: String,
    /// Stop after this many seconds (default: run until SIGTERM / end of recording).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Before the first sample, wait until this many subscribers are connected (at most 10 s).
    #[arg(long, default_value_t = 0)]
    pub wait_subscribers: usize,
    /// Write a JSON summary here on exit.
    #[arg(long)]
    pub summary: Option<PathBuf>,
    #[command(flatten)]
    pub rt: margbus_runtime::rt::Request,
    /// Apply this calibration file (from `margbus calibrate`) to every sample before
    /// publishing, and mark the samples `CALIBRATED`.
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    #[command(subcommand)]
    pub source: Source,
}

impl margbus_runtime::process::ProcessArgs for Cli {
    fn domain(&self) -> &str {
        &self.domain
    }
}

#[derive(Subcommand, Debug)]
pub enum Source {
    /// The SPEC §10 simulator with ground truth.
    Sim {
        #[arg(long, default_value_t = 2000.0)]
        rate_hz: f64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Play the A1/A2/M1/M2 disturbance episodes.
        #[arg(long)]
        disturbances: bool,
        /// Hold still at the initial attitude instead of swinging.
        #[arg(long)]
        rest: bool,
        /// Play a calibration session instead (six faces held, each turned once about the
        /// vertical) through a sensor with known errors, then end.
        #[arg(long)]
        calibration_session: bool,
        /// Calibration session: play it this many times faster than real time (the sample
        /// timestamps keep the session's own clock).
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Calibration session: degrees turned on each face.
        #[arg(long, default_value_t = 370.0)]
        turn_deg: f64,
        /// Calibration session: leave this face out (+X, -X, +Y, -Y, +Z, -Z).
        #[arg(long)]
        skip_face: Option<String>,
        /// Calibration session: wobble while holding this face.
        #[arg(long)]
        shake_face: Option<String>,
        /// Calibration session: a perfect sensor instead of the injected errors.
        #[arg(long)]
        no_sensor_errors: bool,
        /// A magnetometer at its own rate (Hz, at most --rate-hz): a sample carries the field
        /// (the `MAG` bit) only when a new reading is due; the others have none.
        #[arg(long, value_name = "HZ")]
        mag_rate_hz: Option<f64>,
    },
    /// A real IMU (and magnetometer) through the Linux IIO buffered interface: see
    /// docs/iio.md and `margbus iio list`.
    Iio(Box<crate::iio::IioArgs>),
    /// Replay a recording: a CSV in the ../shared/data layout, or a flight log
    /// (`margbus-NNNN.mcap`), whose samples are published as they were logged, bit for bit.
    Replay {
        file: PathBuf,
        /// Replay speed (1 = real time); the payload keeps the recording's timestamps.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Skip the rows before this time of the recording, s (a power-up in flight); the
        /// payload keeps the recording's timestamps.
        #[arg(long, value_name = "S", default_value_t = 0.0)]
        start_at: f64,
    },
}

enum Feed {
    /// The simulator, the next sample's index, and the field's rate relative to the samples'
    /// (1 = every sample).
    Sim(Simulator, u64, f64),
    Cal(Box<CalibrationSession>, u64),
    Replay(Vec<csv::Row>, usize),
    /// A flight log's samples, and the next one's index.
    Log(Vec<MargSample>, usize),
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

/// Where every source's samples go: `margbus/marg` and its event, with the calibration file
/// applied, the sequence numbered and the first sample marked `STREAM_START`.
struct Outlet {
    _node: iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
    topic: margbus_msg::Topic<MargSample>,
    publisher:
        iceoryx2::port::publisher::Publisher<iceoryx2::service::ipc::Service, MargSample, ()>,
    notifier: iceoryx2::port::notifier::Notifier<iceoryx2::service::ipc::Service>,
    calibration: Option<margbus_runtime::calfile::CalibrationFile>,
    seq: u64,
    /// What a publish costs the ingest, step by step.
    cost: PublishCost,
}

/// The writer's side of a publish: the loan, the write and send, and the notification
/// (which iceoryx2 makes a `sendto` only when the listener has no notification pending).
struct PublishCost {
    loan: Stage,
    send: Stage,
    notify: Stage,
}

impl PublishCost {
    fn stages(&self) -> [&Stage; 3] {
        [&self.loan, &self.send, &self.notify]
    }
}

impl Outlet {
    fn open(cli: &Cli) -> Result<Outlet, String> {
        let calibration = cli
            .calibration
            .as_deref()
            .map(margbus_runtime::calfile::CalibrationFile::load)
            .transpose()?;
        let node = margbus_msg::node(&cli.domain, "margbus-ingest").map_err(|e| e.to_string())?;
        let topic = margbus_msg::open_marg(&node).map_err(|e| e.to_string())?;
        let publisher = topic.publisher().map_err(|e| e.to_string())?;
        let notifier = topic.notifier().map_err(|e| e.to_string())?;
        Ok(Outlet {
            _node: node,
            topic,
            publisher,
            notifier,
            calibration,
            seq: 0,
            cost: PublishCost {
                loan: Stage::new("publish loan"),
                send: Stage::new("publish write and send"),
                notify: Stage::new("publish notify"),
            },
        })
    }

    /// Waits until `n` subscribers are connected (at most 10 s), then says READY.
    fn wait_subscribers(&self, n: usize) -> Result<(), String> {
        let t_wait = now_ns();
        while self.topic.subscribers() < n {
            if termination_requested() || now_ns() - t_wait > 10_000_000_000 {
                return Err(format!(
                    "only {} of {} subscribers connected to margbus/marg after 10 s",
                    self.topic.subscribers(),
                    n
                ));
            }
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
        println!("READY");
        Ok(())
    }

    /// Publishes one sample (its `seq` and `t_publish_ns` filled in here) and notifies;
    /// returns the publish time.
    fn send(&mut self, mut sample: MargSample) -> Result<u64, String> {
        sample.seq = self.seq;
        if self.seq == 0 {
            sample.validity |= validity::STREAM_START;
        }
        if let Some(c) = &self.calibration {
            let [g, a, m] = c.apply(sample.gyro_rad_s, sample.specific_force_m_s2, sample.mag_ut);
            (sample.gyro_rad_s, sample.specific_force_m_s2, sample.mag_ut) = (g, a, m);
            sample.validity |= validity::CALIBRATED;
        }
        let t_loan = now_ns();
        let loan = self
            .publisher
            .loan_uninit()
            .map_err(|e| format!("loan failed after {} samples: {e:?}", self.seq))?;
        let t_pub = now_ns();
        sample.t_publish_ns = t_pub;
        loan.write_payload(sample)
            .send()
            .map_err(|e| format!("send failed after {} samples: {e:?}", self.seq))?;
        let t_sent = now_ns();
        let _ = self
            .notifier
            .notify_with_custom_event_id(margbus_msg::sample_event());
        let t_notified = now_ns();
        self.cost.loan.record(t_pub - t_loan);
        self.cost.send.record(t_sent - t_pub);
        self.cost.notify.record(t_notified - t_sent);
        self.seq += 1;
        Ok(t_pub)
    }
}

/// Writes the summary (with the stages' latencies, and their histograms beside it) when
/// `--summary` asks for it.
fn write_summary(cli: &Cli, mut summary: summary::Ingest, stages: &[&Stage]) -> Result<(), String> {
    let Some(p) = &cli.summary else {
        return Ok(());
    };
    summary.latency_ns = margbus_runtime::stats::latencies(stages.iter().copied());
    summary.write_file(p).map_err(|e| e.to_string())?;
    if let Some(dir) = p.parent() {
        for s in stages {
            let _ = s.write_hgrm(&dir.join(format!("{}.hgrm", s.key())));
        }
    }
    Ok(())
}

/// The IIO source: samples as the devices deliver them.
fn run_iio(cli: &Cli, args: &crate::iio::IioArgs) -> Result<(), String> {
    let mut iio = crate::iio::Iio::open(args.clone())?;
    eprintln!("margbus-ingest: reading {}", iio.describe());
    let rt = margbus_runtime::rt::setup("margbus-ingest", cli.rt);
    let mut out = Outlet::open(cli)?;
    out.wait_subscribers(cli.wait_subscribers)?;
    let (cpu0, wall0) = (margbus_runtime::process_cpu_ns(), now_ns());
    let end_ns = cli.seconds.map(|s| now_ns() + (s * 1e9) as u64);
    let result = iio.run(end_ns, &mut |s| out.send(s));
    let published = out.seq;
    let c = &iio.counts;
    eprintln!(
        "margbus-ingest: published {published} samples from {} gyro scans ({} without the accelerometer, {} with a field)",
        c.gyro_scans, c.accel_missing, c.magn_published
    );
    let summary = summary::Ingest {
        source: "iio".into(),
        samples_published: published,
        cpu: Some(margbus_runtime::cpu_since(cpu0, wall0)),
        realtime: rt,
        calibrated: out.calibration.is_some(),
        iio: Some(c.clone()),
        rates_hz: iio
            .rates
            .iter()
            .map(|(device, rate_hz)| summary::DeviceRate {
                device: device.clone(),
                rate_hz: *rate_hz,
            })
            .collect(),
        ..Default::default()
    };
    write_summary(
        cli,
        summary,
        &[&[&iio.added_latency][..], &out.cost.stages()].concat(),
    )?;
    result
}

/// Runs the ingest until the source ends, the time is up, or SIGINT/SIGTERM.
pub fn run(cli: Cli) -> Result<(), String> {
    if let Source::Iio(args) = &cli.source {
        return run_iio(&cli, args);
    }
    let (mut feed, period_ns, speed) = match &cli.source {
        Source::Iio(_) => return Err("the IIO source is run above".into()),
        Source::Sim {
            rate_hz,
            seed,
            calibration_session: true,
            speed,
            turn_deg,
            skip_face,
            shake_face,
            no_sensor_errors,
            ..
        } => {
            if !(*rate_hz > 0.0 && *rate_hz <= 100_000.0) {
                return Err(format!("--rate-hz {rate_hz}: must be in (0, 100000]"));
            }
            if !(*speed > 0.0 && speed.is_finite()) {
                return Err(format!("--speed {speed}: must be > 0"));
            }
            if !(*turn_deg >= 0.0 && *turn_deg <= 3600.0) {
                return Err(format!("--turn-deg {turn_deg}: must be in [0, 3600]"));
            }
            let plan = SessionPlan {
                rate_hz: *rate_hz,
                seed: *seed,
                turn_deg: *turn_deg,
                skip: skip_face.as_deref().map(parse_face).transpose()?,
                shake: shake_face.as_deref().map(parse_face).transpose()?,
                errors: if *no_sensor_errors {
                    SensorErrors::none()
                } else {
                    SensorErrors::injected()
                },
                ..SessionPlan::default()
            };
            (
                Feed::Cal(Box::new(CalibrationSession::new(plan)), 0),
                (1e9 / rate_hz).round() as u64,
                *speed,
            )
        }
        Source::Sim {
            rate_hz,
            seed,
            disturbances,
            rest,
            mag_rate_hz,
            ..
        } => {
            if !(*rate_hz > 0.0 && *rate_hz <= 100_000.0) {
                return Err(format!("--rate-hz {rate_hz}: must be in (0, 100000]"));
            }
            let mag_ratio = match mag_rate_hz {
                None => 1.0,
                Some(m) if *m > 0.0 && *m <= *rate_hz => m / rate_hz,
                Some(m) => {
                    return Err(format!(
                        "--mag-rate-hz {m}: must be in (0, --rate-hz {rate_hz}]"
                    ))
                }
            };
            let cfg = SimConfig {
                rate_hz: *rate_hz,
                seed: *seed,
                disturbances: *disturbances,
                scenario: if *rest {
                    Scenario::Rest
                } else {
                    Scenario::Swing
                },
                ..SimConfig::default()
            };
            (
                Feed::Sim(Simulator::new(cfg), 0, mag_ratio),
                (1e9 / rate_hz).round() as u64,
                1.0,
            )
        }
        Source::Replay {
            file,
            speed,
            start_at,
        } => {
            if !(*speed > 0.0 && speed.is_finite()) {
                return Err(format!("--speed {speed}: must be > 0"));
            }
            if !(*start_at >= 0.0 && start_at.is_finite()) {
                return Err(format!("--start-at {start_at}: must be a time >= 0 s"));
            }
            if file.extension().is_some_and(|e| e == "mcap") {
                let log =
                    margbus_runtime::flightlog::read_samples(file).map_err(|e| e.to_string())?;
                if log.truncated {
                    eprintln!(
                        "margbus-ingest: {} was cut short (a crash or a full disk): replaying \
                         its {} samples up to its last whole chunk",
                        file.display(),
                        log.samples.len()
                    );
                }
                let s = log.samples;
                if s.is_empty() {
                    return Err(format!(
                        "{}: no samples ({})",
                        file.display(),
                        margbus_msg::MARG_SERVICE
                    ));
                }
                if cli.calibration.is_some()
                    && s.iter().any(|x| x.validity & validity::CALIBRATED != 0)
                {
                    return Err(format!(
                        "{}: its samples are calibrated already; replay it without --calibration",
                        file.display()
                    ));
                }
                let p = s.first().map_or(0, |x| x.period_ns).max(1);
                let t0 = s.first().map_or(0, |x| x.t_sample_ns);
                let k = s.partition_point(|x| x.t_sample_ns < t0 + (start_at * 1e9) as u64);
                if k >= s.len() {
                    return Err(format!(
                        "--start-at {start_at}: {} is shorter",
                        file.display()
                    ));
                }
                (Feed::Log(s, k), p, *speed)
            } else {
                let rec = csv::read_recording(file).map_err(|e| e.to_string())?;
                let p = if rec.rows.len() > 1 {
                    rec.rows[1].t_s - rec.rows[0].t_s
                } else {
                    0.01
                };
                let t0 = rec.rows.first().map_or(0.0, |r| r.t_s);
                let k = rec.rows.partition_point(|r| r.t_s < t0 + start_at);
                if k >= rec.rows.len() {
                    return Err(format!(
                        "--start-at {start_at}: {} ends at {:.3} s",
                        file.display(),
                        rec.rows.last().map_or(0.0, |r| r.t_s - t0)
                    ));
                }
                (Feed::Replay(rec.rows, k), (p * 1e9).round() as u64, *speed)
            }
        }
    };
    let rt = margbus_runtime::rt::setup("margbus-ingest", cli.rt);
    let mut out = Outlet::open(&cli)?;
    out.wait_subscribers(cli.wait_subscribers)?;

    let mut lateness = Stage::new("ingest deadline -> publish");
    let source = match feed {
        Feed::Sim(..) => "sim",
        Feed::Cal(..) => "calibration",
        Feed::Replay(..) | Feed::Log(..) => "replay",
    };
    let (cpu0, wall0) = (margbus_runtime::process_cpu_ns(), now_ns());
    let t0 = now_ns() + 2_000_000;
    let end_ns = cli.seconds.map(|s| t0 + (s * 1e9) as u64);
    let mut published = 0u64;
    let mut deadline_misses = 0u64;
    let first_t = match &feed {
        Feed::Replay(rows, k) => rows.get(*k).map_or(0.0, |r| r.t_s),
        Feed::Sim(..) | Feed::Cal(..) | Feed::Log(..) => 0.0,
    };
    let first_log_ns = match &feed {
        Feed::Log(s, k) => s.get(*k).map_or(0, |x| x.t_sample_ns),
        _ => 0,
    };
    loop {
        if termination_requested() {
            break;
        }
        // next sample and its deadline
        let seq = out.seq;
        let (deadline, sample) = match &mut feed {
            Feed::Sim(sim, k, mag_ratio) => {
                let d = t0 + *k * period_ns;
                let mut s = sim_sample(sim, seq, d, period_ns);
                if !field_due(*k, *mag_ratio) {
                    s.mag_ut = [f64::NAN; 3];
                    s.validity &= !validity::MAG;
                }
                *k += 1;
                (d, s)
            }
            Feed::Cal(session, k) => {
                let Some(r) = session.next() else { break };
                // paced at `speed`, stamped with the session's own clock
                let d = t0 + ((*k * period_ns) as f64 / speed) as u64;
                let t = t0 + *k * period_ns;
                *k += 1;
                let v = [r.gyro_rad_s, r.accel_m_s2, r.mag_ut];
                (d, with_truth(seq, t, period_ns, v, &r.q_true))
            }
            Feed::Log(samples, i) => {
                let Some(x) = samples.get(*i) else { break };
                *i += 1;
                let d = t0 + (x.t_sample_ns.saturating_sub(first_log_ns) as f64 / speed) as u64;
                // as logged, a restart's STREAM_START included; the outlet numbers it
                (d, *x)
            }
            Feed::Replay(rows, i) => {
                let Some(r) = rows.get(*i) else { break };
                *i += 1;
                let d = t0 + ((r.t_s - first_t) / speed * 1e9) as u64;
                let fin = |v: &margbus_filters::Vec3| v.iter().all(|x| x.is_finite());
                let mut bits = 0;
                if fin(&r.gyro_rad_s) {
                    bits |= validity::GYRO;
                }
                if fin(&r.accel_m_s2) {
                    bits |= validity::ACCEL;
                }
                if fin(&r.mag_ut) {
                    bits |= validity::MAG;
                }
                let truth = match r.q_sensor_to_enu {
                    Some(q) => {
                        bits |= validity::TRUTH;
                        Q_NED_TO_ENU.conj().mul(&q).to_array()
                    }
                    None => [f64::NAN; 4],
                };
                (
                    d,
                    MargSample {
                        seq,
                        t_sample_ns: (r.t_s * 1e9).round() as u64,
                        t_publish_ns: 0,
                        period_ns,
                        gyro_rad_s: r.gyro_rad_s.into(),
                        specific_force_m_s2: r.accel_m_s2.into(),
                        mag_ut: r.mag_ut.into(),
                        truth_q_body_to_ned: truth,
                        validity: bits,
                        reserved: 0,
                    },
                )
            }
        };
        if end_ns.is_some_and(|e| deadline >= e) {
            break;
        }
        let now = now_ns();
        if now < deadline {
            sleep_until_ns(deadline);
        } else if now > deadline + period_ns {
            deadline_misses += 1;
        }
        let t_pub = out.send(sample)?;
        lateness.record(t_pub.saturating_sub(deadline));
        published += 1;
    }
    let summary = summary::Ingest {
        source: source.into(),
        samples_published: published,
        deadline_misses,
        period_ns: Some(period_ns),
        cpu: Some(margbus_runtime::cpu_since(cpu0, wall0)),
        realtime: rt,
        calibrated: out.calibration.is_some(),
        ..Default::default()
    };
    eprintln!("margbus-ingest: published {published} samples, {deadline_misses} deadlines missed by more than a period");
    write_summary(
        &cli,
        summary,
        &[&[&lateness][..], &out.cost.stages()].concat(),
    )?;
    Ok(())
}
