//! How a reader waits for its next sample: the estimator's `--mode` (and any reader built on
//! this crate). On a 2-core machine none of the three wins everywhere; `docs/benchmarks.md`
//! has the measured hop and end-to-end latency of each.

use crate::{now_ns, sleep_until_ns};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::ipc;
use std::time::Duration;

/// A reader's wait strategy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Sleep on the sample event; wake for each sample (lowest latency without spinning).
    Event,
    /// Own periodic loop (clock_nanosleep ABSTIME at --rate-hz); drain what arrived.
    Timer,
    /// Spin on the subscriber (use only on an isolated core).
    Poll,
}

/// One reader's wait: call [`Waiter::wait`] before draining the subscriber.
#[derive(Debug)]
pub struct Waiter {
    mode: Mode,
    period_ns: u64,
    next_tick: u64,
    event_wait: Duration,
    deadline_misses: u64,
}

impl Waiter {
    /// `rate_hz` paces `timer` mode, whose first tick is one period after `start_ns`;
    /// `event_wait` bounds an `event` wait (so a reader without samples still looks at its
    /// clock).
    pub fn new(mode: Mode, rate_hz: f64, start_ns: u64, event_wait: Duration) -> Waiter {
        let period_ns = (1e9 / rate_hz) as u64;
        Waiter {
            mode,
            period_ns,
            next_tick: start_ns + period_ns,
            event_wait,
            deadline_misses: 0,
        }
    }

    /// Waits as the mode says. In `timer` mode returns how late the wake was, ns.
    pub fn wait(&mut self, listener: &Listener<ipc::Service>) -> Option<u64> {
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
        }
    }

    /// `timer` mode: wakes later than one period.
    pub fn deadline_misses(&self) -> u64 {
        self.deadline_misses
    }

    /// The strategy.
    pub fn mode(&self) -> Mode {
        self.mode
    }
}
