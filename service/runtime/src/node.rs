//! The node skeleton: what every margbus reader and writer does around its own work.
//!
//! - [`Common`]: the flags every process shares (`#[command(flatten)]`): the domain, the
//!   output directory and `--seconds`.
//! - [`Node`]: the process's iceoryx2 node in its domain, with the time and CPU use since it
//!   opened. It opens the process's [`Input`]s and [`Output`]s, and [`Node::run`] owns the
//!   loop: `READY`, then wait (on an input, or [`Every`] period), the process's step, until
//!   SIGINT/SIGTERM, `--seconds` or the step says stop. [`Node::histograms`] and [`Node::summary`] write
//!   into `--out`.
//! - [`Input`]: a subscriber with the one-writer check ([`WriterCheck`]), the [`Validator`]
//!   and a way to wait ([`Wake`]). Only samples of the stream's writer that pass the
//!   validator reach the process.
//! - [`Output`]: a topic's publisher and the notifier of its event.
//!
//! Invariant: nothing here allocates, locks or logs per sample; a process's per-sample work
//! is the closure it hands to [`Input::drain`].

use crate::error::Error;
use crate::stats::Stage;
use crate::summary::{self, Summary};
use crate::wait::Waiter;
use crate::{now_ns, process_cpu_ns, termination_requested};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use margbus_msg::{validity, ActuatorCommand, Attitude, MargSample, Topic, Validator, WriterCheck};
use std::io::Write;
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::Duration;

/// The flags every margbus process takes.
#[derive(Clone, Debug, PartialEq, clap::Args)]
pub struct Common {
    /// The domain: the set of services this process joins (processes of another domain
    /// never see each other).
    #[arg(long, default_value = "margbus")]
    pub domain: String,
    /// Directory for the JSON summary and the .hgrm latency histograms written on exit.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Stop after this many seconds (default: until SIGINT/SIGTERM).
    #[arg(long)]
    pub seconds: Option<f64>,
}

/// A payload an [`Input`] hands on: how the validator checks it and what the waiter and the
/// writer check read from it.
pub trait Payload: Copy + core::fmt::Debug + ZeroCopySend + 'static {
    /// [`Validator`]'s check for this type; `Ok(true)` starts a new stream.
    fn validate(&self, v: &mut Validator) -> Result<bool, margbus_msg::Reject>;
    /// The writer says this sample starts its stream.
    fn stream_start(&self) -> bool;
    fn seq(&self) -> u64;
    fn t_publish_ns(&self) -> u64;
}

/// `Payload` for a type whose validator check is `$check` and whose stream start is
/// `$start(&self)`.
macro_rules! payload {
    ($t:ty, $check:ident, $start:expr) => {
        impl Payload for $t {
            fn validate(&self, v: &mut Validator) -> Result<bool, margbus_msg::Reject> {
                v.$check(self)
            }
            fn stream_start(&self) -> bool {
                $start(self)
            }
            fn seq(&self) -> u64 {
                self.seq
            }
            fn t_publish_ns(&self) -> u64 {
                self.t_publish_ns
            }
        }
    };
}

/// The ingest says where its stream starts; attitudes and commands do not.
fn marg_starts(s: &MargSample) -> bool {
    s.validity & validity::STREAM_START != 0
}

fn never<T>(_: &T) -> bool {
    false
}

payload!(MargSample, marg, marg_starts);
payload!(Attitude, attitude, never);
payload!(ActuatorCommand, actuator, never);

/// How [`Node::run`] waits for an input before each step.
// (the waiter is large, and held in place once per input: boxing it would only add a
// pointer chase to every wake of the hot path)
#[allow(clippy::large_enum_variant)]
pub enum Wake {
    /// As `--mode` says ([`Waiter`]: event, timer, poll or hybrid), on the input's event.
    Waiter(Waiter),
    /// On the input's event, at most this long.
    Event(Duration),
    /// Sleep this long, with no listener: a batch reader that neither wakes per sample nor
    /// costs the writer a notification.
    Sleep(Duration),
    /// Never waited on: an input that a step drains after another input's wake.
    Never,
}

/// [`Wake`] with the listener it waits on.
#[allow(clippy::large_enum_variant)]
enum Waiting {
    Waiter(Waiter, Listener<ipc::Service>),
    Event(Duration, Listener<ipc::Service>),
    Sleep(Duration),
}

/// A clock of its own for [`Node::run`]: every period, on CLOCK_MONOTONIC deadlines
/// (drift-free; after a stall of more than ten periods it starts afresh rather than
/// bursting to catch up). What a sender at its own rates waits on.
#[derive(Clone, Copy, Debug)]
pub struct Every {
    period_ns: u64,
    next_ns: u64,
}

impl Every {
    /// Starts now; the first wake is one period away.
    pub fn new(period: Duration) -> Every {
        Every {
            period_ns: period.as_nanos().clamp(1, u64::MAX as u128) as u64,
            next_ns: now_ns(),
        }
    }
}

/// What [`Node::run`] waits on before each step: an [`Input`] or an [`Every`].
pub trait Waits {
    /// Waits; in `timer` mode returns how late the wake was, ns.
    fn wait(&mut self) -> Option<u64>;
}

impl Waits for Every {
    fn wait(&mut self) -> Option<u64> {
        self.next_ns += self.period_ns;
        crate::sleep_until_ns(self.next_ns);
        let now = now_ns();
        if now > self.next_ns + 10 * self.period_ns {
            self.next_ns = now;
        }
        None
    }
}

impl<T: Payload> Waits for Input<T> {
    fn wait(&mut self) -> Option<u64> {
        Input::wait(self)
    }
}

/// One sample handed on by [`Input::drain`].
#[derive(Clone, Copy, Debug)]
pub struct Received<T> {
    pub sample: T,
    /// CLOCK_MONOTONIC when it was taken off the subscriber, ns.
    pub t_receive_ns: u64,
    /// It starts a new stream (the validator's verdict: the first sample, a restarted
    /// writer, `STREAM_START`).
    pub restart: bool,
}

/// A reader of one topic.
pub struct Input<T: Payload> {
    /// The topic (its services stay open while the input lives).
    pub topic: Topic<T>,
    subscriber: Subscriber<ipc::Service, T, ()>,
    waiting: Waiting,
    writers: WriterCheck,
    /// Sequence gaps, restarts and rejects of what arrived from the stream's writer.
    pub validator: Validator,
    /// Receives that failed (the subscriber's error; the batch ends there).
    pub receive_errors: u64,
    connected_ns: u64,
    who: String,
}

impl<T: Payload> Input<T> {
    /// The waiter, when the input waits as `--mode` says.
    pub fn waiter(&self) -> Option<&Waiter> {
        match &self.waiting {
            Waiting::Waiter(w, _) => Some(w),
            _ => None,
        }
    }

    /// CLOCK_MONOTONIC when the subscriber connected, ns: a sample published before it
    /// came from the topic's history.
    pub fn connected_ns(&self) -> u64 {
        self.connected_ns
    }

    /// Samples of another writer than the stream's, skipped.
    pub fn foreign_writer_samples(&self) -> u64 {
        self.writers.foreign
    }

    /// Waits as [`Wake`] says; in `timer` mode returns how late the wake was, ns.
    pub fn wait(&mut self) -> Option<u64> {
        let sub = &self.subscriber;
        match &mut self.waiting {
            Waiting::Waiter(w, l) => w.wait(l, || sub.has_samples().unwrap_or(true)),
            Waiting::Event(d, l) => {
                let _ = l.timed_wait(|_| {}, *d);
                None
            }
            Waiting::Sleep(d) => {
                std::thread::sleep(*d);
                None
            }
        }
    }

    /// Hands every waiting sample of the stream's writer that passes the validator to `f`,
    /// in order; returns how many. A sample of a second writer is skipped and counted, one
    /// that starts a stream restarts the waiter's prediction, and every one of the stream's
    /// is shown to the waiter.
    #[inline]
    pub fn drain(&mut self, mut f: impl FnMut(Received<T>)) -> usize {
        self.try_drain(|r| {
            f(r);
            Ok::<(), std::convert::Infallible>(())
        })
        .unwrap_or_else(|e| match e {})
    }

    /// [`drain`](Self::drain) with a step that may fail: the first error ends the batch.
    #[inline]
    pub fn try_drain<E>(
        &mut self,
        mut f: impl FnMut(Received<T>) -> Result<(), E>,
    ) -> Result<usize, E> {
        let mut n = 0;
        loop {
            let sample = match self.subscriber.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(_) => {
                    self.receive_errors += 1;
                    break;
                }
            };
            let t_receive_ns = now_ns();
            let s = *sample.payload();
            let writer = sample.header().publisher_id();
            drop(sample);
            let start = s.stream_start();
            if !self.writers.check(&self.who, &self.topic, writer, start) {
                continue;
            }
            if let Waiting::Waiter(w, _) = &mut self.waiting {
                if start {
                    w.restart();
                }
                w.observe(s.t_publish_ns(), s.seq());
            }
            let Ok(restart) = s.validate(&mut self.validator) else {
                continue;
            };
            n += 1;
            f(Received {
                sample: s,
                t_receive_ns,
                restart,
            })?;
        }
        Ok(n)
    }
}

/// A writer of one topic: its publisher and the notifier of its event.
pub struct Output<T: core::fmt::Debug + ZeroCopySend + 'static> {
    /// The topic (its services stay open while the output lives).
    pub topic: Topic<T>,
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
    /// Samples that could not be loaned or sent.
    pub send_errors: u64,
}

impl<T: core::fmt::Debug + ZeroCopySend + 'static> Output<T> {
    /// Loans a sample, fills it with `make(t_publish_ns)`, sends it and notifies the
    /// topic's event; returns the publish time, or `None` (counted) when the loan or the
    /// send failed.
    #[inline]
    pub fn send(&mut self, make: impl FnOnce(u64) -> T) -> Option<u64> {
        let Ok(loan) = self.publisher.loan_uninit() else {
            self.send_errors += 1;
            return None;
        };
        let t = now_ns();
        if loan.write_payload(make(t)).send().is_err() {
            self.send_errors += 1;
            return None;
        }
        let _ = self
            .notifier
            .notify_with_custom_event_id(margbus_msg::sample_event());
        Some(t)
    }
}

/// What [`Node::run`] hands each step.
#[derive(Clone, Copy, Debug)]
pub struct Tick {
    /// CLOCK_MONOTONIC after the wait, ns.
    pub now_ns: u64,
    /// How late a `timer` wake was, ns.
    pub late_ns: Option<u64>,
    /// The last step: SIGINT/SIGTERM or `--seconds` came. The step drains what is left and
    /// flushes; the loop ends after it, whatever it returns.
    pub last: bool,
}

/// A margbus process's node in its domain.
pub struct Node {
    /// The iceoryx2 node.
    pub iox: iceoryx2::node::Node<ipc::Service>,
    name: String,
    out: Option<PathBuf>,
    end_ns: Option<u64>,
    started_ns: u64,
    cpu0_ns: u64,
}

impl Node {
    /// Joins `common.domain` as `name` (the process's name in `iox2 node list` and in its
    /// messages).
    pub fn open(name: &str, common: &Common) -> Result<Node, Error> {
        if let Some(s) = common.seconds {
            if !(s >= 0.0 && s.is_finite()) {
                return Err(Error::value("--seconds", s, "must be ≥ 0"));
            }
        }
        let iox = margbus_msg::node(&common.domain, name)?;
        let started_ns = now_ns();
        Ok(Node {
            iox,
            name: name.to_string(),
            out: common.out.clone(),
            end_ns: common.seconds.map(|s| started_ns + (s * 1e9) as u64),
            started_ns,
            cpu0_ns: process_cpu_ns(),
        })
    }

    /// Joins `domain` as `name`, for a process without `--out` and `--seconds`.
    pub fn join(name: &str, domain: &str) -> Result<Node, Error> {
        let common = Common {
            domain: domain.to_string(),
            out: None,
            seconds: None,
        };
        Node::open(name, &common)
    }

    /// CLOCK_MONOTONIC when the node opened, ns.
    pub fn started_ns(&self) -> u64 {
        self.started_ns
    }

    /// `margbus/marg`.
    pub fn marg(&self) -> Result<Topic<MargSample>, Error> {
        Ok(margbus_msg::open_marg(&self.iox)?)
    }

    /// `margbus/attitude/<estimator>`.
    pub fn attitude(&self, estimator: &str) -> Result<Topic<Attitude>, Error> {
        Ok(margbus_msg::open_attitude(&self.iox, estimator)?)
    }

    /// `margbus/actuator`.
    pub fn actuator(&self) -> Result<Topic<ActuatorCommand>, Error> {
        Ok(margbus_msg::open_actuator(&self.iox)?)
    }

    /// A reader of `topic` that waits as `wake` says and is also handed the last `history`
    /// samples sent before it connected (0: from the next one).
    pub fn input<T: Payload>(
        &self,
        topic: Topic<T>,
        wake: Wake,
        history: usize,
    ) -> Result<Input<T>, Error> {
        let subscriber = topic.subscriber_with_history(history)?;
        let connected_ns = now_ns();
        let waiting = match wake {
            Wake::Waiter(w) => Waiting::Waiter(w, topic.listener()?),
            Wake::Event(d) => Waiting::Event(d, topic.listener()?),
            Wake::Sleep(d) => Waiting::Sleep(d),
            Wake::Never => Waiting::Sleep(Duration::ZERO),
        };
        Ok(Input {
            topic,
            subscriber,
            waiting,
            writers: WriterCheck::default(),
            validator: Validator::default(),
            receive_errors: 0,
            connected_ns,
            who: self.name.clone(),
        })
    }

    /// The writer of `topic` (refused while another process writes it).
    pub fn output<T: core::fmt::Debug + ZeroCopySend + 'static>(
        &self,
        topic: Topic<T>,
    ) -> Result<Output<T>, Error> {
        Ok(Output {
            publisher: topic.publisher()?,
            notifier: topic.notifier()?,
            topic,
            send_errors: 0,
        })
    }

    /// SIGINT/SIGTERM has not come and `--seconds` has not passed.
    pub fn running(&self) -> bool {
        !(termination_requested() || self.end_ns.is_some_and(|e| now_ns() >= e))
    }

    /// Says `READY` (what a supervisor waits for), then: wait on `first`, `step`, until
    /// [`running`](Self::running) ends (one last step with [`Tick::last`]) or a step breaks
    /// or fails.
    pub fn run<W: Waits, E>(
        &self,
        first: &mut W,
        mut step: impl FnMut(&mut W, Tick) -> Result<ControlFlow<()>, E>,
    ) -> Result<(), E> {
        ready();
        loop {
            let last = !self.running();
            let late_ns = if last { None } else { first.wait() };
            let tick = Tick {
                now_ns: now_ns(),
                late_ns,
                last,
            };
            if step(first, tick)?.is_break() || last {
                return Ok(());
            }
        }
    }

    /// This process's CPU use since the node opened.
    pub fn cpu(&self) -> summary::Cpu {
        crate::cpu_since(self.cpu0_ns, self.started_ns)
    }

    /// Writes each of `stages` that recorded something as `--out/<prefix><key>.hgrm`.
    pub fn histograms<'a>(
        &self,
        prefix: &str,
        stages: impl IntoIterator<Item = &'a Stage>,
    ) -> Result<(), Error> {
        let Some(dir) = &self.out else { return Ok(()) };
        std::fs::create_dir_all(dir).map_err(Error::creating(dir))?;
        for s in stages.into_iter().filter(|s| s.count() > 0) {
            let p = dir.join(format!("{prefix}{}.hgrm", s.key()));
            s.write_hgrm(&p).map_err(Error::writing(&p))?;
        }
        Ok(())
    }

    /// Writes `stage` as `--out/<file>.hgrm`, also when it recorded nothing.
    pub fn histogram(&self, file: &str, stage: &Stage) -> Result<(), Error> {
        let Some(dir) = &self.out else { return Ok(()) };
        std::fs::create_dir_all(dir).map_err(Error::creating(dir))?;
        let p = dir.join(format!("{file}.hgrm"));
        stage.write_hgrm(&p).map_err(Error::writing(&p))
    }

    /// Writes `summary` into `--out` (`name`: the estimator's, for the files that have one
    /// per instance).
    pub fn summary<S: Summary>(&self, summary: &S, name: &str) -> Result<(), Error> {
        match &self.out {
            Some(dir) => Ok(summary.write(dir, name)?),
            None => Ok(()),
        }
    }
}

/// Says `READY` on stdout, flushed: what a supervisor waits for once the ports are open.
pub fn ready() {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{}", crate::child::READY);
    let _ = out.flush();
}
