//! How a reader waits for its next sample: the estimator's and the controller's `--mode` (and
//! any reader built on this crate). `docs/latency.md` has the measured hop, end-to-end latency
//! and CPU of each on a 2-core machine, and when to use which.
//!
//! * `event`: sleep on the sample's iceoryx2 event. Every hop is a kernel wake-up (tens of µs
//!   on a VM), and the writer pays a `sendto` per sample.
//! * `timer`: the reader's own ABSTIME loop at `--rate-hz`; a hop waits for the next tick.
//! * `poll`: spin on the subscriber. A 1 µs hop for a whole core.
//! * `hybrid`: deadline-aligned polling. A periodic stream's next arrival is predictable, so
//!   the reader sleeps (clock_nanosleep, ABSTIME) until just before it is due and then polls
//!   the subscriber: a look is a few atomic loads, and between looks it yields the core
//!   (`sched_yield`) so a writer on the same core is not held up. The hop is polling's, and
//!   the CPU is the lead plus the poll, not the period. The [`Predictor`] below says how the
//!   arrival is predicted and how the lead adapts.
//!
//! **What hybrid costs the writer.** iceoryx2 0.10 coalesces notifications. A notifier sends
//! its datagram only when the listener's notification state is idle. Once one is pending, a
//! further `notify` only sets a bit in shared memory. A hybrid reader drains its listener
//! only before it falls back to an event wait. So while it keeps up, the writer's notify
//! makes no syscall and wakes nobody. That is the skipped notification, and it is safe. A
//! reader that does go to sleep first drains, then checks the subscriber, then waits. Any
//! sample sent after that check notifies an idle state, so it wakes the reader. No wake-up is
//! lost.

use crate::stats::Stage;
use crate::summary::HybridWait;
use crate::{now_ns, sleep_until_ns};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::ipc;
use std::time::Duration;

/// A reader's wait strategy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Sleep on the sample event; wake for each sample (a kernel wake-up per hop).
    Event,
    /// Own periodic loop (clock_nanosleep ABSTIME at --rate-hz); drain what arrived.
    Timer,
    /// Spin on the subscriber (use only on an isolated core).
    Poll,
    /// Sleep until just before the predicted arrival, then poll; fall back to the event
    /// when nothing comes (polling's hop at a sleeping reader's CPU).
    Hybrid,
}

impl Mode {
    /// The name on the command line and in summaries.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Event => "event",
            Mode::Timer => "timer",
            Mode::Poll => "poll",
            Mode::Hybrid => "hybrid",
        }
    }
}

/// Tuning of `hybrid` mode. The defaults are the ones `margbus-bench latency` measures.
#[derive(Clone, Copy, Debug)]
pub struct HybridParams {
    /// ε, the fraction of timed wakes allowed to find their sample already waiting. The lead
    /// is tracked to that quantile. Smaller means fewer late hops and more polling. Default
    /// 0.1: on a VM whose wake-ups are tens of µs late with a long tail, 0.02 cost 28 % of
    /// a core for the same end-to-end p50 (docs/latency.md).
    pub late_fraction: f64,
    /// The lead is never more than this fraction of the period. This caps the polling CPU on
    /// a machine whose wake-ups have a long tail. Default 0.25.
    pub max_lead_fraction: f64,
    /// How long after the predicted arrival the reader keeps polling, as a fraction of the
    /// period, before it falls back to the event. Default 0.25.
    pub give_up_fraction: f64,
    /// Half the window of arrivals that acquires (or re-acquires) the period: it takes
    /// `2n + 1` arrivals, 33 by default (16 ms at 2 kHz, 0.33 s at 100 Hz). At most 32.
    pub acquire_intervals: usize,
    /// Consecutive arrivals more than a quarter period off the prediction, by the same
    /// offset, that make the predictor re-acquire: a stepped clock or a changed rate.
    /// Default 6.
    pub relock_after: u32,
}

impl Default for HybridParams {
    fn default() -> Self {
        HybridParams {
            late_fraction: 0.1,
            max_lead_fraction: 0.25,
            give_up_fraction: 0.25,
            acquire_intervals: 16,
            relock_after: 6,
        }
    }
}

const MAX_ACQUIRE: usize = 32;

/// Predicts a periodic stream's next arrival from the arrivals themselves (the writer's
/// publish times, on the shared CLOCK_MONOTONIC), and the lead to wake with.
///
/// * **Acquire.** Collect `2n + 1` arrivals (`n = acquire_intervals`, 16) with their
///   sequence numbers. The period is the median of the slopes across `n` samples. The phase
///   is the median of the arrivals' phases on that grid. So a writer's jitter shrinks by `n`,
///   and a stall or a late sample does not matter. Until then the reader waits on the event.
/// * **Track.** A second-order phase-locked loop on the grid `next`, the predicted publish
///   time of the coming sample. The writer's sequence number says which grid point an
///   arrival belongs to, so a missing sample moves the grid by whole periods and a late one
///   is never mistaken for the next. The phase error `e = A - next` is clipped to ±P/8, so
///   one late wake-up of the writer cannot drag the grid. The loop does `next += P + e/8` and
///   `P += e/256`. It follows a rate that drifts (an IIO device's clock) without a bias.
///   An arrival more than P/4 off the grid (a stall, the backlog after it) does not move
///   the grid at all.
/// * **Re-acquire.** The predictor measures the period again after any of these: a
///   sequence number that goes back (a restarted writer), a gap of more than 64 samples,
///   `relock_after` arrivals in a row more than P/4 off the grid by the same offset
///   (within P/8: a stepped clock or a new rate, not a stall's backlog, whose offsets fall
///   by a period per sample), 32 arrivals in a row off the grid by any offsets (a period
///   acquired from a writer that was publishing in bursts), or an explicit
///   [`Predictor::restart`] (`STREAM_START`).
/// * **The lead** (the margin). Let `late` be the reader's own wake lateness (actual minus
///   asked) and `e` the arrival's phase. The sample is already waiting at the wake exactly
///   when `e - late < -lead`. So `-lead` is tracked as the ε-quantile of `e - late`, by
///   stochastic approximation: after each timed wake, `lead += η(1 - ε)` if the sample was
///   already there, else `lead -= ηε`, with `η = P/64`. It is clamped to
///   `[0, max_lead_fraction·P]`. The lead thus grows with the reader's wake-up tail and the
///   writer's jitter, and shrinks when both are tight.
/// * **Giving up.** Polling stops at `next + give_up_fraction·P`. The reader then waits on
///   the event, and a stopped source costs nothing. Once `next` is that far in the past,
///   the reader waits on the event without polling until a sample comes.
/// * **Backing off** ([`Waiter`]). When fewer than 16 of the last 64 timed wakes polled
///   until their sample, the reader waits on the event for the next 2048 samples. The
///   polling of an overloaded machine's readers would otherwise delay the writer they wait
///   for. While it polls, it yields the core rather than spinning, for the same reason.
#[derive(Clone, Debug)]
pub struct Predictor {
    p: HybridParams,
    locked: bool,
    last: Option<(u64, u64)>,
    window: [(u64, u64); 2 * MAX_ACQUIRE + 1],
    n_intervals: usize,
    period: f64,
    next: f64,
    lead: f64,
    outliers: u32,
    last_outlier: f64,
    off_grid: u32,
    /// Arrivals observed.
    pub arrivals: u64,
    /// Times the period was (re-)acquired.
    pub acquisitions: u64,
    /// Grid points skipped: samples that never came.
    pub missing: u64,
}

impl Predictor {
    pub fn new(p: HybridParams) -> Predictor {
        Predictor {
            p: HybridParams {
                acquire_intervals: p.acquire_intervals.clamp(1, MAX_ACQUIRE),
                ..p
            },
            locked: false,
            last: None,
            window: [(0, 0); 2 * MAX_ACQUIRE + 1],
            n_intervals: 0,
            period: 0.0,
            next: 0.0,
            lead: 0.0,
            outliers: 0,
            last_outlier: 0.0,
            off_grid: 0,
            arrivals: 0,
            acquisitions: 0,
            missing: 0,
        }
    }

    /// Forget the stream (it restarted): measure the period again from the next arrivals.
    pub fn restart(&mut self) {
        self.locked = false;
        self.n_intervals = 0;
        self.outliers = 0;
        self.off_grid = 0;
    }

    /// Whether the period is known and the next arrival predicted.
    pub fn locked(&self) -> bool {
        self.locked
    }

    /// The period, ns (0 before the first acquisition).
    pub fn period_ns(&self) -> f64 {
        self.period
    }

    /// The predicted publish time of the next sample, ns.
    pub fn next_ns(&self) -> f64 {
        self.next
    }

    /// How long before the predicted arrival the reader wakes, ns.
    pub fn lead_ns(&self) -> f64 {
        self.lead
    }

    /// `(wake at, poll until)` for the next sample, ns, once locked.
    pub fn window(&self) -> Option<(u64, u64)> {
        if !self.locked {
            return None;
        }
        let wake = (self.next - self.lead).max(0.0) as u64;
        let give_up = (self.next + self.p.give_up_fraction * self.period).max(0.0) as u64;
        Some((wake, give_up))
    }

    /// One timed wake's outcome: whether its sample was already waiting when the reader woke.
    /// Moves the lead toward the ε-quantile.
    pub fn wake_outcome(&mut self, sample_was_waiting: bool) {
        if !self.locked {
            return;
        }
        let eta = self.period / 64.0;
        let eps = self.p.late_fraction;
        if sample_was_waiting {
            self.lead += eta * (1.0 - eps);
        } else {
            self.lead -= eta * eps;
        }
        self.lead = self.lead.clamp(0.0, self.p.max_lead_fraction * self.period);
    }

    /// The sample `seq` (the writer's sequence number), published at `t_ns`, arrived.
    /// Returns its phase error against the prediction (ns) when locked.
    pub fn observe(&mut self, t_ns: u64, seq: u64) -> Option<f64> {
        self.arrivals += 1;
        let step = match self.last {
            Some((lt, ls)) if seq > ls && seq - ls <= 64 && t_ns > lt => Some(seq - ls),
            _ => None,
        };
        let phase = match step {
            None => {
                // the first sample, a restarted writer (its sequence went back), or a long
                // silence: the old phase says nothing about the next sample
                if self.last.is_some() {
                    self.restart();
                }
                None
            }
            Some(k) if self.locked => self.track(t_ns, k),
            Some(k) => {
                self.acquire_step(t_ns, k);
                None
            }
        };
        self.last = Some((t_ns, seq));
        phase
    }

    /// Acquisition: collect `2·acquire_intervals + 1` arrivals with their sequence numbers
    /// (relative, gaps allowed), then fit.
    fn acquire_step(&mut self, t: u64, k: u64) {
        if self.n_intervals == 0 {
            let (lt, _) = self.last.expect("a step follows an arrival");
            self.window[0] = (lt, 0);
            self.n_intervals = 1;
        }
        let (_, s_prev) = self.window[self.n_intervals - 1];
        self.window[self.n_intervals] = (t, s_prev + k);
        self.n_intervals += 1;
        self.acquire();
    }

    fn acquire(&mut self) {
        let need = 2 * self.p.acquire_intervals + 1;
        if self.n_intervals < need {
            return;
        }
        // the period: the median, over the window, of the slope across half of it. Each
        // slope averages `acquire_intervals` intervals, so a writer's wake-up jitter
        // shrinks by that factor, and the median ignores a stall or two.
        let lag = self.p.acquire_intervals;
        let mut slopes = [0f64; MAX_ACQUIRE + 1];
        for (i, sl) in slopes.iter_mut().enumerate().take(need - lag) {
            let (t0, s0) = self.window[i];
            let (t1, s1) = self.window[i + lag];
            *sl = (t1 - t0) as f64 / (s1 - s0) as f64;
        }
        let v = &mut slopes[..need - lag];
        v.sort_unstable_by(f64::total_cmp);
        self.period = v[v.len() / 2];
        // the grid through the window's median phase
        let mut phases = [0f64; 2 * MAX_ACQUIRE + 1];
        let (tl, sl) = self.window[need - 1];
        for (ph, &(ti, si)) in phases.iter_mut().zip(&self.window[..need]) {
            *ph = ti as f64 + (sl - si) as f64 * self.period - tl as f64;
        }
        let ph = &mut phases[..need];
        ph.sort_unstable_by(f64::total_cmp);
        self.next = tl as f64 + ph[need / 2] + self.period;
        if self.acquisitions == 0 {
            self.lead = self.p.max_lead_fraction * self.period / 2.0;
        } else {
            self.lead = self.lead.min(self.p.max_lead_fraction * self.period);
        }
        self.locked = true;
        self.outliers = 0;
        self.acquisitions += 1;
        self.n_intervals = 0;
    }

    fn track(&mut self, t: u64, k: u64) -> Option<f64> {
        let p = self.period;
        // the grid point of this sample: `k - 1` samples never came
        self.missing += k - 1;
        self.next += (k - 1) as f64 * p;
        let e = t as f64 - self.next;
        if e.abs() > p / 4.0 {
            // a new phase shows the same offset sample after sample; the backlog after a
            // stall does not (each overdue sample goes out at once, a period less late
            // than the one before), and neither moves the grid
            let steady = self.outliers > 0 && (e - self.last_outlier).abs() < p / 8.0;
            self.outliers = if steady { self.outliers + 1 } else { 1 };
            self.last_outlier = e;
            self.off_grid += 1;
            // a steady new offset, or no arrival near the grid for 32 samples in a row (a
            // period acquired from a bursty writer): measure again
            if self.outliers >= self.p.relock_after || self.off_grid >= 32 {
                self.restart();
                return None;
            }
            self.next += p;
            return Some(e);
        }
        self.outliers = 0;
        self.off_grid = 0;
        let ec = e.clamp(-p / 8.0, p / 8.0);
        self.next += p + ec / 8.0;
        self.period += ec / 256.0;
        Some(e)
    }
}

/// Hybrid mode's counters and distributions, for the reader's summary.
struct HybridStats {
    wake_late: Stage,
    spin: Stage,
    waiting: Stage,
    phase_early: Stage,
    phase_late: Stage,
    timed_wakes: u64,
    on_time: u64,
    late: u64,
    fallbacks: u64,
    event_waits: u64,
    backoffs: u64,
}

/// The wake of the current hybrid wait, until its sample is observed.
#[derive(Clone, Copy, Debug)]
struct Pending {
    woke: u64,
    found: u64,
    was_waiting: bool,
}

/// One reader's wait: call [`Waiter::wait`] before draining the subscriber, and in `hybrid`
/// mode [`Waiter::observe`] with each drained sample's publish time.
pub struct Waiter {
    mode: Mode,
    period_ns: u64,
    next_tick: u64,
    event_wait: Duration,
    deadline_misses: u64,
    predictor: Predictor,
    pending: Option<Pending>,
    hybrid: HybridStats,
    window_wakes: u32,
    window_on_time: u32,
    backoff_until: u64,
}

impl std::fmt::Debug for Waiter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Waiter")
            .field("mode", &self.mode)
            .field("predictor", &self.predictor)
            .finish()
    }
}

impl Waiter {
    /// `rate_hz` paces `timer` mode, whose first tick is one period after `start_ns`;
    /// `event_wait` bounds an event wait (so a reader without samples still looks at its
    /// clock). `hybrid` mode takes its period from the stream, not from `rate_hz`.
    pub fn new(mode: Mode, rate_hz: f64, start_ns: u64, event_wait: Duration) -> Waiter {
        Waiter::with_params(mode, rate_hz, start_ns, event_wait, HybridParams::default())
    }

    /// [`Waiter::new`] with hybrid mode's tuning.
    pub fn with_params(
        mode: Mode,
        rate_hz: f64,
        start_ns: u64,
        event_wait: Duration,
        params: HybridParams,
    ) -> Waiter {
        if mode == Mode::Hybrid {
            // SCHED_OTHER threads get 50 µs of timer slack by default: a wake-up that may
            // come 50 µs late defeats a lead of a few tens of µs
            // SAFETY: prctl(PR_SET_TIMERSLACK) takes a plain integer, for this thread.
            unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong) };
        }
        let period_ns = (1e9 / rate_hz) as u64;
        Waiter {
            mode,
            period_ns,
            next_tick: start_ns + period_ns,
            event_wait,
            deadline_misses: 0,
            predictor: Predictor::new(params),
            pending: None,
            window_wakes: 0,
            window_on_time: 0,
            backoff_until: 0,
            hybrid: HybridStats {
                wake_late: Stage::new("hybrid wake lateness"),
                spin: Stage::new("hybrid poll before arrival"),
                waiting: Stage::new("hybrid sample waited"),
                phase_early: Stage::new("hybrid arrival early"),
                phase_late: Stage::new("hybrid arrival late"),
                timed_wakes: 0,
                on_time: 0,
                late: 0,
                fallbacks: 0,
                event_waits: 0,
                backoffs: 0,
            },
        }
    }

    /// Waits as the mode says. `ready` tells whether a sample is waiting (the subscriber's
    /// `has_samples`; polled in `hybrid` mode, never a syscall). In `timer` mode returns how
    /// late the wake was, ns.
    pub fn wait(
        &mut self,
        listener: &Listener<ipc::Service>,
        mut ready: impl FnMut() -> bool,
    ) -> Option<u64> {
        match self.mode {
            Mode::Event => {
                let _ = listener.timed_wait(|_| {}, self.event_wait);
                None
            }
            Mode::Timer => {
                sleep_until_ns(self.next_tick);
                let late = now_ns().saturating_sub(self.next_tick);
                if late > self.period_ns {
                    self.deadline_misses += 1;
                }
                self.next_tick += self.period_ns;
                if late > 10 * self.period_ns {
                    // do not burst to catch up after a stall
                    self.next_tick = now_ns() + self.period_ns;
                }
                Some(late)
            }
            Mode::Poll => {
                std::hint::spin_loop();
                None
            }
            Mode::Hybrid => {
                self.wait_hybrid(listener, &mut ready);
                None
            }
        }
    }

    fn wait_hybrid(&mut self, listener: &Listener<ipc::Service>, ready: &mut dyn FnMut() -> bool) {
        self.pending = None;
        let now = now_ns();
        let backing_off = self.predictor.arrivals < self.backoff_until;
        if let Some((wake, give_up)) = self
            .predictor
            .window()
            .filter(|w| now < w.1 && !backing_off)
        {
            let woke = if now < wake {
                sleep_until_ns(wake);
                let w = now_ns();
                self.hybrid.wake_late.record(w.saturating_sub(wake));
                self.hybrid.timed_wakes += 1;
                Some(w)
            } else {
                None
            };
            let mut t = now_ns();
            let waiting = ready();
            let mut arrived = waiting;
            while !arrived && t < give_up {
                // yield, not spin: a writer (or anyone) runnable on this core at our
                // priority gets it; alone on the core, this returns at once
                // SAFETY: sched_yield has no arguments and cannot fail.
                unsafe { libc::sched_yield() };
                arrived = ready();
                t = now_ns();
            }
            if arrived {
                if let Some(woke) = woke {
                    self.pending = Some(Pending {
                        woke,
                        found: t,
                        was_waiting: waiting,
                    });
                }
                return;
            }
            self.hybrid.fallbacks += 1;
            self.judge(false);
        }
        // the event: drop notifications already pending (hybrid leaves them while it keeps
        // up), look once more, then sleep until the next one
        self.hybrid.event_waits += 1;
        let _ = listener.try_wait(|_| {});
        if ready() {
            return;
        }
        let _ = listener.timed_wait(|_| {}, self.event_wait);
    }

    /// `hybrid` mode: a drained sample, the writer's `seq`, was published at
    /// `t_publish_ns`. Call it for every sample, in order; other modes ignore it.
    pub fn observe(&mut self, t_publish_ns: u64, seq: u64) {
        if self.mode != Mode::Hybrid {
            return;
        }
        let phase = self.predictor.observe(t_publish_ns, seq);
        if let Some(e) = phase {
            if e < 0.0 {
                self.hybrid.phase_early.record(-e as u64);
            } else {
                self.hybrid.phase_late.record(e as u64);
            }
        }
        // the first sample after a timed wake decides whether the lead was enough
        if let Some(p) = self.pending.take() {
            if phase.is_some() {
                if p.was_waiting {
                    self.hybrid.late += 1;
                    self.hybrid
                        .waiting
                        .record(p.woke.saturating_sub(t_publish_ns));
                } else {
                    self.hybrid.on_time += 1;
                    self.hybrid.spin.record(p.found - p.woke);
                }
                self.predictor.wake_outcome(p.was_waiting);
                self.judge(!p.was_waiting);
            }
        }
    }

    /// Backs off to the event when polling does not pay: fewer than a quarter of the last
    /// 64 timed wakes polled until their sample (the rest found it waiting or gave up).
    /// That is a machine too loaded, or wake-ups too late, for the lead to cover. The
    /// reader then waits on the event for the next 2048 samples and tries again.
    fn judge(&mut self, on_time: bool) {
        self.window_wakes += 1;
        self.window_on_time += u32::from(on_time);
        if self.window_wakes < 64 {
            return;
        }
        if self.window_on_time < 16 {
            self.backoff_until = self.predictor.arrivals + 2048;
            self.hybrid.backoffs += 1;
        }
        self.window_wakes = 0;
        self.window_on_time = 0;
    }

    /// `hybrid` mode: the stream restarted (`STREAM_START`); re-acquire its period.
    pub fn restart(&mut self) {
        self.predictor.restart();
        self.pending = None;
    }

    /// `timer` mode: wakes later than one period.
    pub fn deadline_misses(&self) -> u64 {
        self.deadline_misses
    }

    /// The strategy.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The predictor (`hybrid` mode).
    pub fn predictor(&self) -> &Predictor {
        &self.predictor
    }

    /// `hybrid` mode's distributions, for `.hgrm` files.
    pub fn stages(&self) -> [&Stage; 5] {
        let h = &self.hybrid;
        [
            &h.wake_late,
            &h.spin,
            &h.waiting,
            &h.phase_early,
            &h.phase_late,
        ]
    }

    /// `hybrid` mode's summary: what it predicted, the lead it settled on, and how its wakes
    /// went (`None` in the other modes).
    pub fn summary(&self) -> Option<HybridWait> {
        if self.mode != Mode::Hybrid {
            return None;
        }
        let h = &self.hybrid;
        let p = &self.predictor;
        Some(HybridWait {
            period_ns: p.period_ns().round(),
            lead_ns: p.lead_ns().round(),
            locked: p.locked(),
            arrivals: p.arrivals,
            acquisitions: p.acquisitions,
            missing: p.missing,
            timed_wakes: h.timed_wakes,
            on_time: h.on_time,
            late: h.late,
            fallbacks: h.fallbacks,
            event_waits: h.event_waits,
            backoffs: h.backoffs,
            late_fraction_target: p.p.late_fraction,
            distributions_ns: crate::stats::latencies(self.stages()),
        })
    }
}
