//! The ingest process: takes the samples of a [`SampleSource`] (the simulator, a replay, the
//! calibration session, IIO) and publishes them on `margbus/marg`, notifying the sample
//! event after each so subscribers can sleep.
//!
//! Pacing: a paced source's sample is published at its deadline (an absolute
//! `clock_nanosleep`, so the rate does not drift), and its lateness is recorded; a device's
//! sample is published as it arrives.

use crate::calsim::{CalibrationSession, SensorErrors, SessionPlan};
use crate::sim::{Scenario, SimConfig, Simulator};
use crate::source::{self, SampleSource};
use clap::{Parser, Subcommand};
use margbus_filters::calib::Face;
use margbus_msg::{validity, MargSample};
use margbus_runtime::node::{Common, Node};
use margbus_runtime::stats::Stage;
use margbus_runtime::{now_ns, sleep_until_ns, summary, termination_requested, Error};
use std::path::{Path, PathBuf};

/// Publish MARG samples on margbus/marg
#[derive(Parser, Debug)]
#[command(name = "margbus-ingest")]
pub struct Cli {
    /// (`--seconds`: or until the source ends.)
    #[command(flatten)]
    pub common: Common,
    /// Before the first sample, wait until this many subscribers are connected (at most 10 s).
    #[arg(long, default_value_t = 0)]
    pub wait_subscribers: usize,
    #[command(flatten)]
    pub rt: margbus_runtime::rt::Request,
    /// Apply this calibration file (from `margbus calibrate`) to every sample before
    /// publishing, and mark the samples `CALIBRATED`.
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    #[command(subcommand)]
    pub source: Source,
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

/// `+X` … `-Z`.
fn parse_face(flag: &str, s: &str) -> Result<Face, Error> {
    Face::ALL
        .into_iter()
        .find(|f| f.name().eq_ignore_ascii_case(s))
        .ok_or_else(|| Error::value(flag, s, "one of +X, -X, +Y, -Y, +Z, -Z"))
}

fn rate_ok(rate_hz: f64) -> Result<f64, Error> {
    if rate_hz > 0.0 && rate_hz <= 100_000.0 {
        Ok(rate_hz)
    } else {
        Err(Error::value("--rate-hz", rate_hz, "must be in (0, 100000]"))
    }
}

/// The source the command line names, checked.
pub fn open_source(cli: &Cli) -> Result<Box<dyn SampleSource>, Error> {
    Ok(match &cli.source {
        Source::Iio(args) => {
            let iio = crate::iio::Iio::open((**args).clone()).map_err(|e| match e {
                crate::iio::OpenError::Arg(e) => e,
                crate::iio::OpenError::Device(e) => e.into(),
            })?;
            eprintln!("margbus-ingest: reading {}", iio.describe());
            Box::new(iio)
        }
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
            let rate_hz = rate_ok(*rate_hz)?;
            if !(*speed > 0.0 && speed.is_finite()) {
                return Err(Error::value("--speed", speed, "must be > 0"));
            }
            if !(*turn_deg >= 0.0 && *turn_deg <= 3600.0) {
                return Err(Error::value("--turn-deg", turn_deg, "must be in [0, 3600]"));
            }
            let face = |flag, f: &Option<String>| f.as_deref().map(|f| parse_face(flag, f));
            let plan = SessionPlan {
                rate_hz,
                seed: *seed,
                turn_deg: *turn_deg,
                skip: face("--skip-face", skip_face).transpose()?,
                shake: face("--shake-face", shake_face).transpose()?,
                errors: if *no_sensor_errors {
                    SensorErrors::none()
                } else {
                    SensorErrors::injected()
                },
                ..SessionPlan::default()
            };
            let session = CalibrationSession::new(plan);
            Box::new(source::Calibration::new(session, rate_hz, *speed))
        }
        Source::Sim {
            rate_hz,
            seed,
            disturbances,
            rest,
            mag_rate_hz,
            ..
        } => {
            let rate_hz = rate_ok(*rate_hz)?;
            let mag_ratio = match mag_rate_hz {
                None => 1.0,
                Some(m) if *m > 0.0 && *m <= rate_hz => m / rate_hz,
                Some(m) => {
                    let why = format!("must be in (0, --rate-hz {rate_hz}]");
                    return Err(Error::value("--mag-rate-hz", m, why));
                }
            };
            let cfg = SimConfig {
                rate_hz,
                seed: *seed,
                disturbances: *disturbances,
                scenario: if *rest {
                    Scenario::Rest
                } else {
                    Scenario::Swing
                },
                ..SimConfig::default()
            };
            Box::new(source::Sim::new(Simulator::new(cfg), rate_hz, mag_ratio))
        }
        Source::Replay {
            file,
            speed,
            start_at,
        } => {
            let calibrating = cli.calibration.is_some();
            Box::new(source::Replay::open(file, *speed, *start_at, calibrating)?)
        }
    })
}

/// Where every source's samples go: `margbus/marg` and its event, with the calibration file
/// applied, the sequence numbered and the first sample marked `STREAM_START`.
struct Outlet {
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
    fn open(node: &Node, calibration: Option<&Path>) -> Result<Outlet, Error> {
        let calibration = calibration
            .map(margbus_runtime::calfile::CalibrationFile::load)
            .transpose()?;
        let topic = node.marg()?;
        Ok(Outlet {
            publisher: topic.publisher()?,
            notifier: topic.notifier()?,
            topic,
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
    fn wait_subscribers(&self, n: usize) -> Result<(), Error> {
        let t_wait = now_ns();
        while self.topic.subscribers() < n {
            if termination_requested() || now_ns() - t_wait > 10_000_000_000 {
                let got = self.topic.subscribers();
                let why = format!("only {got} of {n} subscribers connected after 10 s");
                return Err(Error::value(&self.topic.name, "", why));
            }
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
        margbus_runtime::node::ready();
        Ok(())
    }

    /// Publishes one sample (its `seq` and `t_publish_ns` filled in here) and notifies;
    /// returns the publish time.
    fn send(&mut self, mut sample: MargSample) -> Result<u64, Error> {
        sample.seq = self.seq;
        if self.seq == 0 {
            sample.validity |= validity::STREAM_START;
        }
        if let Some(c) = &self.calibration {
            let [g, a, m] = c.apply(sample.gyro_rad_s, sample.specific_force_m_s2, sample.mag_ut);
            (sample.gyro_rad_s, sample.specific_force_m_s2, sample.mag_ut) = (g, a, m);
            sample.validity |= validity::CALIBRATED;
        }
        let failed = |what: &str, e: String| {
            let why = format!("{what} failed after {} samples: {e}", self.seq);
            Error::value(&self.topic.name, "", why)
        };
        let t_loan = now_ns();
        let loan = self
            .publisher
            .loan_uninit()
            .map_err(|e| failed("loan", format!("{e:?}")))?;
        let t_pub = now_ns();
        sample.t_publish_ns = t_pub;
        loan.write_payload(sample)
            .send()
            .map_err(|e| failed("send", format!("{e:?}")))?;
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

/// Runs the ingest until the source ends, the time is up, or SIGINT/SIGTERM.
pub fn run(cli: Cli) -> Result<(), Error> {
    let mut source = open_source(&cli)?;
    let rt = margbus_runtime::rt::setup("margbus-ingest", cli.rt);
    let node = Node::open("margbus-ingest", &cli.common)?;
    let mut out = Outlet::open(&node, cli.calibration.as_deref())?;
    out.wait_subscribers(cli.wait_subscribers)?;

    let t0 = now_ns() + 2_000_000;
    let end_ns = cli.common.seconds.map(|s| t0 + (s * 1e9) as u64);
    let running = || !(termination_requested() || end_ns.is_some_and(|e| now_ns() >= e));
    source.start(&running)?;
    let period_ns = source.period_ns();
    let mut lateness = Stage::new("ingest deadline -> publish");
    let (mut published, mut deadline_misses) = (0u64, 0u64);
    let result = loop {
        if termination_requested() {
            break Ok(());
        }
        let next = match source.next(t0, &running) {
            Ok(Some(n)) => n,
            Ok(None) => break Ok(()),
            Err(e) => break Err(e),
        };
        if let (Some(due), Some(p)) = (next.due_ns, period_ns) {
            if end_ns.is_some_and(|e| due >= e) {
                break Ok(());
            }
            let now = now_ns();
            if now < due {
                sleep_until_ns(due);
            } else if now > due + p {
                deadline_misses += 1;
            }
        }
        let t_pub = match out.send(next.sample) {
            Ok(t) => t,
            Err(e) => break Err(e),
        };
        if let Some(due) = next.due_ns {
            lateness.record(t_pub.saturating_sub(due));
        }
        source.published(t_pub);
        published += 1;
    };
    let mut summary = summary::Ingest {
        source: source.kind().into(),
        samples_published: published,
        deadline_misses,
        period_ns,
        cpu: Some(node.cpu()),
        realtime: rt,
        calibrated: out.calibration.is_some(),
        ..Default::default()
    };
    source.report(&mut summary);
    match &summary.iio {
        Some(c) => eprintln!(
            "margbus-ingest: published {published} samples from {} gyro scans ({} without the accelerometer, {} with a field)",
            c.gyro_scans, c.accel_missing, c.magn_published
        ),
        None => eprintln!("margbus-ingest: published {published} samples, {deadline_misses} deadlines missed by more than a period"),
    }
    let paced = period_ns.map(|_| &lateness);
    let stages: Vec<&Stage> = (paced.into_iter())
        .chain(source.stages())
        .chain(out.cost.stages())
        .collect();
    summary.latency_ns = margbus_runtime::stats::latencies(stages.iter().copied());
    node.summary(&summary, "")?;
    node.histograms("", stages)?;
    result
}
