//! margbus-estimator: subscribes to `margbus/marg`, runs one filter per sample, publishes the
//! `Attitude` on `margbus/attitude/<name>` and notifies its event. Latency of every stage is
//! recorded in HdrHistograms and written as `.hgrm` files and a JSON summary on exit.
//!
//! Loop modes (`margbus_runtime::wait`): `event` (sleep on the sample event, wake per
//! sample), `timer` (own ABSTIME deadline loop at `--rate-hz`, drains what arrived), `poll`
//! (spin; only on an isolated core), `hybrid` (sleep until just before the predicted arrival,
//! then poll; fall back to the event).

// Doc comments of clap arguments are also the --help text, where `<name>` is a placeholder.
#![allow(rustdoc::invalid_html_tags)]
pub mod filter;

pub use filter::{BoxedFilter, FilterKind, ParamsError, ParamsFile, REGISTRY};

use clap::Parser;
use margbus_filters::{AttitudeFilter, Vec3};
use margbus_msg::{attitude_flags, estimator_field, validity, Attitude, MargSample};

/// The field passed to a filter for a sample without a fresh magnetometer reading.
const NO_FIELD: [f64; 3] = [f64::NAN; 3];
use margbus_runtime::node::{Common, Node, Wake};
use margbus_runtime::stats::{table_header, Stage};
use margbus_runtime::summary;
use margbus_runtime::{now_ns, Error};
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::Duration;

/// The wait strategies of `--mode` (they live in the runtime crate, for every reader).
pub use margbus_runtime::wait::Mode;
use margbus_runtime::wait::Waiter;

/// Run an attitude filter on margbus/marg
#[derive(Parser, Debug)]
#[command(name = "margbus-estimator")]
pub struct Cli {
    #[command(flatten)]
    pub common: Common,
    #[arg(long, value_parser = FilterKind::parser(), default_value = FilterKind::default().name())]
    pub filter: FilterKind,
    /// Service name suffix: publishes on margbus/attitude/<name> (default: the filter's name).
    #[arg(long)]
    pub name: Option<String>,
    #[arg(long, value_enum, default_value_t = Mode::Event)]
    pub mode: Mode,
    /// Loop rate of `timer` mode.
    #[arg(long, default_value_t = 2000.0)]
    pub rate_hz: f64,
    #[command(flatten)]
    pub rt: margbus_runtime::rt::Request,
    /// Input deadline, ms: when no sample has arrived for this long (the ingest died or
    /// stalled), the last attitude is republished flagged `INPUT_STALE` (not valid), once per
    /// deadline, until samples return. 0 disables it.
    #[arg(long, default_value_t = 20.0)]
    pub input_timeout_ms: f64,
    /// Refuse samples that the ingest did not calibrate (`CALIBRATED` bit unset): counted as
    /// rejected, never used.
    #[arg(long)]
    pub require_calibrated: bool,
    /// Print a latency table every this many seconds (0: only at exit).
    #[arg(long, default_value_t = 5.0)]
    pub report_every_s: f64,
    /// Filter parameters: a TOML file with a table per filter (`[afcf-plus]`, `[afcf]` for
    /// AFCF and FCF, `[ekf]`), keys as in the filter's `Params` (`margbus_filters::plus`,
    /// `afcf`, `ekf`); missing keys keep their defaults.
    #[arg(long)]
    pub filter_params: Option<PathBuf>,
}

/// Builds the chosen filter with the parameters of `file` (defaults without one); every
/// table of the file is checked, whichever filter is chosen.
pub fn build_filter(
    kind: FilterKind,
    file: Option<&std::path::Path>,
) -> Result<BoxedFilter, ParamsError> {
    match file {
        None => Ok(kind.build()),
        Some(p) => kind.build_from(&ParamsFile::load(p)?),
    }
}

/// The latency stages this process measures (ARCHITECTURE.md).
struct Stages {
    receive: Stage,
    compute: Stage,
    sample_to_publish: Stage,
    ingest_to_publish: Stage,
    period: Stage,
    wake_late: Stage,
}

impl Stages {
    fn new() -> Self {
        Stages {
            receive: Stage::new("publish -> estimator receive"),
            compute: Stage::new("filter compute"),
            sample_to_publish: Stage::new("sample -> attitude publish"),
            ingest_to_publish: Stage::new("ingest publish -> attitude"),
            period: Stage::new("loop period"),
            wake_late: Stage::new("timer wake lateness"),
        }
    }
    fn all(&self) -> [&Stage; 6] {
        [
            &self.receive,
            &self.compute,
            &self.sample_to_publish,
            &self.ingest_to_publish,
            &self.period,
            &self.wake_late,
        ]
    }
}

/// How far back a restarted estimator's warm start reaches into the history, s.
pub const WARM_WINDOW_S: f64 = 1.0;

/// The per-sample work: filter update and the Attitude it answers with.
pub struct Processor {
    filter: Box<dyn AttitudeFilter + Send>,
    name: [u8; 16],
    prev_t_sample_ns: Option<u64>,
    seq: u64,
    /// Samples published before this process subscribed (iceoryx2 history), held for the
    /// warm start; capacity fixed at construction, so pushing never allocates.
    history: Vec<MargSample>,
    /// CLOCK_MONOTONIC time of subscribing: samples published earlier are history.
    connected_ns: u64,
    /// History samples taken into a warm start.
    pub history_used: u64,
}

impl Processor {
    pub fn new(filter: Box<dyn AttitudeFilter + Send>, name: &str) -> Self {
        Processor {
            filter,
            name: estimator_field(name),
            prev_t_sample_ns: None,
            seq: 0,
            history: Vec::with_capacity(margbus_msg::MARG_HISTORY),
            connected_ns: 0,
            history_used: 0,
        }
    }

    /// Samples published before `t_ns` (CLOCK_MONOTONIC) are history: they are not answered,
    /// they seed the first estimate. Call it when the subscriber is created.
    pub fn set_connected(&mut self, t_ns: u64) {
        self.connected_ns = t_ns;
    }

    /// The first estimate's inputs from the history plus the sample `s` it answers: the mean
    /// specific force and field over the last [`WARM_WINDOW_S`], each sample's vectors carried
    /// into `s`'s body frame by integrating the gyro between them. A single sample is noisy
    /// and, while swinging, tilted by the lever-arm acceleration; their mean over a second is
    /// neither (measured on the SPEC simulator: a worst first-sample error of 14.9° from one
    /// sample, 3.9° from a 1 s window, over 387 restart times while swinging). `None`
    /// without usable history.
    fn warm_mean(&self, s: &MargSample) -> Option<(Vec3, Vec3)> {
        use margbus_filters::quat::{propagate, GyroMode};
        let fin = |v: &[f64; 3]| v.iter().all(|x| x.is_finite());
        // a magnetometer at its own rate leaves most samples without a field: the field is
        // averaged over the samples that have one
        let has_field = |k: &MargSample| k.validity & validity::MAG != 0 && fin(&k.mag_ut);
        let usable = |k: &MargSample| fin(&k.specific_force_m_s2) && fin(&k.gyro_rad_s);
        if !usable(s) {
            return None;
        }
        // the oldest history sample reachable from `s` without a gap or a bad value
        let h = &self.history;
        let mut start = h.len();
        let mut later = s.t_sample_ns;
        while start > 0 {
            let k = &h[start - 1];
            let dt = later as f64 * 1e-9 - k.t_sample_ns as f64 * 1e-9;
            let age = s.t_sample_ns as f64 * 1e-9 - k.t_sample_ns as f64 * 1e-9;
            if !(dt > 0.0 && dt < 0.05 && age <= WARM_WINDOW_S && usable(k)) {
                break;
            }
            later = k.t_sample_ns;
            start -= 1;
        }
        if start == h.len() {
            return None;
        }
        // integrate the body's turn from the oldest sample to `s`, summing in that frame
        let (mut q, mut f_sum, mut h_sum) = (
            margbus_filters::Quat::IDENTITY,
            Vec3::zeros(),
            Vec3::zeros(),
        );
        let mut prev_t = h[start].t_sample_ns;
        let (mut n, mut n_h) = (0usize, 0usize);
        for k in h[start..].iter().chain(core::iter::once(s)) {
            let dt = k.t_sample_ns.saturating_sub(prev_t) as f64 * 1e-9;
            if dt > 0.0 {
                q = propagate(&q, &Vec3::from(k.gyro_rad_s), dt, GyroMode::Exact).normalize();
            }
            prev_t = k.t_sample_ns;
            f_sum += q.rotate(&Vec3::from(k.specific_force_m_s2));
            if has_field(k) {
                h_sum += q.rotate(&Vec3::from(k.mag_ut));
                n_h += 1;
            }
            n += 1;
        }
        let h = if n_h > 0 {
            q.rotate_inv(&(h_sum * (1.0 / n_h as f64)))
        } else {
            Vec3::from(NO_FIELD)
        };
        Some((q.rotate_inv(&(f_sum * (1.0 / n as f64))), h))
    }

    /// Takes the next attitude sequence number for a message that is not a new estimate
    /// (a stale republish), so the attitude stream's `seq` stays gap-free.
    pub fn next_seq(&mut self) -> u64 {
        self.seq += 1;
        self.seq - 1
    }

    /// Runs the filter on `s`, a sample the [`Validator`](margbus_msg::Validator) passed
    /// (`restart`: its verdict that `s` starts a new stream); `None` for a sample published
    /// before this process subscribed, kept for the warm start. Returns the attitude
    /// (without its publish time) and the compute time.
    #[inline]
    pub fn process(
        &mut self,
        s: &MargSample,
        restart: bool,
        t_receive_ns: u64,
    ) -> Option<(Attitude, u64)> {
        let mut extra = 0;
        if restart {
            // a new stream: power-on semantics, no dt carried over from the old one
            if self.prev_t_sample_ns.is_some() {
                self.filter.reset();
                extra |= attitude_flags::STREAM_RESTART;
            }
            self.prev_t_sample_ns = None;
            self.history.clear();
        }
        if self.prev_t_sample_ns.is_none() && s.t_publish_ns < self.connected_ns {
            // published before we subscribed: keep it for the warm start, do not answer it
            if self.history.len() == self.history.capacity() {
                self.history.remove(0);
            }
            self.history.push(*s);
            return None;
        }
        let mut f_in = Vec3::from(s.specific_force_m_s2);
        // no fresh reading (a magnetometer slower than the gyro): the filters take a
        // non-finite field as none, and the flags do not call an absent field invalid
        let fresh_field = s.validity & validity::MAG != 0;
        let mut h_in = Vec3::from(if fresh_field { s.mag_ut } else { NO_FIELD });
        if self.prev_t_sample_ns.is_none() && !self.history.is_empty() {
            if let Some((f, h)) = self.warm_mean(s) {
                (f_in, h_in) = (f, h);
                extra |= attitude_flags::WARM_START;
                self.history_used += self.history.len() as u64;
            }
            self.history.clear();
        }
        let dt_ns = match self.prev_t_sample_ns {
            Some(p) => s.t_sample_ns as i128 - p as i128,
            None => s.period_ns as i128,
        };
        self.prev_t_sample_ns = Some(s.t_sample_ns);
        let dt = dt_ns as f64 * 1e-9;
        let w = Vec3::from(s.gyro_rad_s);
        let t0 = now_ns();
        let e = self.filter.update(&w, &f_in, &h_in, dt);
        let compute = now_ns() - t0;
        let rate = if s.gyro_rad_s.iter().all(|v| v.is_finite()) {
            s.gyro_rad_s
        } else {
            [0.0; 3]
        };
        let a = Attitude {
            seq: self.seq,
            source_seq: s.seq,
            t_sample_ns: s.t_sample_ns,
            t_sample_publish_ns: s.t_publish_ns,
            t_receive_ns,
            t_publish_ns: 0,
            q_body_to_ned: e.q.to_array(),
            rate_rad_s: rate,
            flags: if fresh_field {
                e.flags.0 | extra
            } else {
                (e.flags.0 & !margbus_filters::Flags::MAG_INVALID.0) | extra
            },
            compute_ns: compute.min(u32::MAX as u64) as u32,
            estimator: self.name,
        };
        self.seq += 1;
        Some((a, compute))
    }
}

/// Runs the estimator until SIGINT/SIGTERM or `--seconds`.
pub fn run(cli: Cli) -> Result<(), Error> {
    let filter = build_filter(cli.filter, cli.filter_params.as_deref()).map_err(Error::source)?;
    run_with(cli, filter, None)
}

/// The estimator runtime around any [`AttitudeFilter`]: what a third-party filter reuses to
/// become a margbus estimator (see `examples/vqf_estimator.rs`). `filter_label` names it in
/// the summary (default: `--filter`'s name); `--name` picks the service.
pub fn run_with(
    cli: Cli,
    filter: Box<dyn AttitudeFilter + Send>,
    filter_label: Option<&str>,
) -> Result<(), Error> {
    let label = filter_label.unwrap_or(cli.filter.name()).to_string();
    if !(cli.rate_hz > 0.0 && cli.rate_hz <= 100_000.0) {
        return Err(Error::value(
            "--rate-hz",
            cli.rate_hz,
            "must be in (0, 100000]",
        ));
    }
    let name = cli.name.clone().unwrap_or_else(|| label.clone());
    if name.is_empty()
        || name.len() > 16
        || !name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
    {
        let why = "1-16 characters of [A-Za-z0-9_-]";
        return Err(Error::value("--name", format!("`{name}`"), why));
    }
    if !(cli.input_timeout_ms >= 0.0 && cli.input_timeout_ms <= 60_000.0) {
        let why = "must be in [0, 60000]";
        return Err(Error::value(
            "--input-timeout-ms",
            cli.input_timeout_ms,
            why,
        ));
    }
    let rt = margbus_runtime::rt::setup("margbus-estimator", cli.rt);
    let node = Node::open(&format!("margbus-estimator-{name}"), &cli.common)?;
    let input_timeout_ns = (cli.input_timeout_ms * 1e6) as u64;
    let event_wait = if input_timeout_ns > 0 {
        Duration::from_nanos(input_timeout_ns.min(50_000_000) / 2)
    } else {
        Duration::from_millis(50)
    };
    let waiter = Waiter::new(cli.mode, cli.rate_hz, node.started_ns(), event_wait);
    let history = margbus_msg::MARG_HISTORY;
    let mut marg = node.input(node.marg()?, Wake::Waiter(waiter), history)?;
    let mut proc = Processor::new(filter, &name);
    proc.set_connected(marg.connected_ns());
    let mut att = node.output(node.attitude(&name)?)?;

    let mut st = Stages::new();
    let mut next_report = now_ns() + (cli.report_every_s.max(0.0) * 1e9) as u64;
    let mut last_wake: Option<u64> = None;
    let mut published = 0u64;
    let (mut last_input_ns, mut last_stale_ns) = (now_ns(), 0u64);
    let mut last_att: Option<Attitude> = None;
    let mut stale_published = 0u64;
    let mut uncalibrated = 0u64;
    node.run(&mut marg, |marg, tick| {
        if let Some(late) = tick.late_ns {
            st.wake_late.record(late);
        }
        let wake = tick.now_ns;
        let got = marg.drain(|r| {
            let (s, t_recv) = (r.sample, r.t_receive_ns);
            last_input_ns = t_recv;
            if cli.require_calibrated && s.validity & validity::CALIBRATED == 0 {
                uncalibrated += 1;
                return;
            }
            let Some((a, compute)) = proc.process(&s, r.restart, t_recv) else {
                return;
            };
            let Some(t_pub) = att.send(|t_publish_ns| Attitude { t_publish_ns, ..a }) else {
                return;
            };
            last_att = Some(Attitude {
                t_publish_ns: t_pub,
                ..a
            });
            published += 1;
            st.receive.record(t_recv.saturating_sub(s.t_publish_ns));
            st.compute.record(compute);
            st.ingest_to_publish
                .record(t_pub.saturating_sub(s.t_publish_ns));
            // the sensor clock is CLOCK_MONOTONIC for live sources; a replay keeps the
            // recording's clock, for which this stage means nothing
            if s.t_sample_ns <= t_pub && t_pub - s.t_sample_ns < 10_000_000_000 {
                st.sample_to_publish.record(t_pub - s.t_sample_ns);
            }
        }) > 0;
        // input deadline: say so rather than let the last attitude look fresh
        if input_timeout_ns > 0 && !got {
            let now = now_ns();
            if now - last_input_ns > input_timeout_ns && now - last_stale_ns > input_timeout_ns {
                if let Some(a) = last_att {
                    let stale = |t_publish_ns| Attitude {
                        seq: proc.next_seq(),
                        t_publish_ns,
                        flags: a.flags | attitude_flags::INPUT_STALE,
                        ..a
                    };
                    stale_published += u64::from(att.send(stale).is_some());
                }
                last_stale_ns = now;
            }
        }
        if got || cli.mode == Mode::Timer {
            if let Some(l) = last_wake {
                st.period.record(wake - l);
            }
            last_wake = Some(wake);
        }
        if cli.report_every_s > 0.0 && wake >= next_report {
            next_report = wake + (cli.report_every_s * 1e9) as u64;
            eprintln!("{}", table_header());
            for s in st.all().into_iter().filter(|s| s.count() > 0) {
                eprintln!("{}", s.table_row());
            }
        }
        Ok::<_, Error>(ControlFlow::Continue(()))
    })?;

    let v = &marg.validator;
    let waiter = marg.waiter();
    let summary = summary::Estimator {
        name: name.clone(),
        filter: label,
        mode: cli.mode.name().into(),
        samples_received: v.received,
        attitudes_published: published,
        stale_published,
        history_used: proc.history_used,
        rejected_uncalibrated: uncalibrated,
        sequence_gaps: v.gaps,
        stream_restarts: v.restarts,
        rejected_samples: v.rejected(),
        send_errors: att.send_errors,
        receive_errors: marg.receive_errors,
        foreign_writer_samples: marg.foreign_writer_samples(),
        deadline_misses: waiter.map_or(0, Waiter::deadline_misses),
        wait: waiter.and_then(Waiter::summary),
        cpu: Some(node.cpu()),
        realtime: rt,
        latency_ns: margbus_runtime::stats::latencies(st.all()),
    };
    eprintln!(
        "margbus-estimator[{name}]: {} samples received, {published} attitudes published, {} gaps",
        v.received, v.gaps
    );
    let waits = waiter.into_iter().flat_map(Waiter::stages);
    node.histograms(&format!("{name}_"), st.all().into_iter().chain(waits))?;
    node.summary(&summary, &name)
}
