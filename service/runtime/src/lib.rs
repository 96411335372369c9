//! margbus-runtime: what margbus's processes share, beside the payloads of `margbus-msg`.
//!
//! * The clock: [`now_ns`] (CLOCK_MONOTONIC) and [`sleep_until_ns`] (ABSTIME, drift-free
//!   periodic loops), and [`termination_requested`] (SIGINT/SIGTERM, read without a syscall).
//! * [`wait`]: how a reader waits for the next sample (event, timer, poll).
//! * [`rt`]: real-time set-up (CPU pinning, SCHED_FIFO, mlockall) as asked and as granted.
//! * [`stats`]: HdrHistogram latency stages; [`summary`]: every process's summary file, typed.
//! * [`cli_config`]: clap arguments that may also come from a TOML file.
//! * [`calfile`]: the calibration file the ingest applies.
//! * [`error`]: the library functions' errors, naming the file, argument or key.
//! * [`child`]: child processes started, made ready (`READY`), stopped and reaped.
//! * Domain clean-up: [`domain_resources`] and [`cleanup_domain`], so nothing of a domain stays
//!   in `/dev/shm` after its processes exit.
//! * [`node`]: the node skeleton every process is built on: the common flags, its inputs
//!   (one-writer check, validator, wait) and outputs, the loop, the summary and histograms.
//! * [`process`]: every process's `main` (command line, run, exit code) and leaving the domain
//!   (the last one out cleans it).
//!
//! A plug-in needs none of this: `margbus-msg` alone speaks the services.

pub mod calfile;
pub mod child;
pub mod cli_config;
pub mod docs;
pub mod error;
pub mod flightlog;
pub mod node;
pub mod process;
pub mod rt;
pub mod stats;
pub mod summary;
pub mod wait;

pub use error::Error;
use iceoryx2::prelude::*;
use margbus_msg::{config_for_domain, OpenError};

/// `clock`'s time, ns.
fn clock_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec it is given; both clocks used here exist.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// CLOCK_MONOTONIC now, ns.
pub fn now_ns() -> u64 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// CPU time this process has used, ns (CLOCK_PROCESS_CPUTIME_ID: the scheduler's exact
/// run time, not tick samples, so a loop phase-locked to the tick is still counted).
pub fn process_cpu_ns() -> u64 {
    clock_ns(libc::CLOCK_PROCESS_CPUTIME_ID)
}

/// A process's CPU use since `(cpu_ns, wall_ns)` were read, for its summary:
/// `{busy_ns, wall_ns, pct}` (pct of one core).
pub fn cpu_since(cpu_ns: u64, wall_ns: u64) -> summary::Cpu {
    let busy = process_cpu_ns().saturating_sub(cpu_ns);
    let wall = now_ns().saturating_sub(wall_ns).max(1);
    summary::Cpu {
        busy_ns: busy,
        wall_ns: wall,
        pct: (busy as f64 / wall as f64 * 1000.0).round() / 10.0,
    }
}

/// Sleeps until the CLOCK_MONOTONIC instant `t_ns` (absolute: drift-free periodic loops).
pub fn sleep_until_ns(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: a valid absolute timespec; a null remainder is allowed with TIMER_ABSTIME.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                core::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            break;
        }
        if termination_requested() {
            break;
        }
    }
}

static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Makes [`termination_requested`] true in every thread of this process, as a signal would:
/// a process whose set-up failed half-way stops the threads it had started.
pub fn request_stop() {
    STOP.store(true, std::sync::atomic::Ordering::Relaxed);
}

/// Installs the SIGINT/SIGTERM handlers [`termination_requested`] reads. Every process
/// calls it first thing ([`cli_config::parse`] does): until then a SIGTERM ends the process
/// by the default action, and iceoryx2 installs its own handlers only on their first use,
/// not when the node is created. Idempotent.
pub fn catch_termination() {
    use std::sync::atomic::Ordering;
    static INSTALL: std::sync::Once = std::sync::Once::new();
    INSTALL.call_once(|| {
        if iceoryx2_bb_posix::signal::SignalHandler::termination_requested() {
            STOP.store(true, Ordering::Relaxed);
        }
        signals::install();
    });
}

/// SIGINT or SIGTERM has arrived. Sticky: once true, true in every thread.
///
/// iceoryx2's handler keeps only the *last* signal, and systemd stops a service with SIGTERM
/// followed at once by SIGCONT: a process that looked after the SIGCONT would never see the
/// SIGTERM. So [`catch_termination`] (called here too, in case a process did not) puts a
/// handler of ours in front of iceoryx2's for SIGINT and SIGTERM (it passes each on), which
/// only sets a flag.
pub fn termination_requested() -> bool {
    use std::sync::atomic::Ordering;
    catch_termination();
    if STOP.load(Ordering::Relaxed) {
        return true;
    }
    let now = iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
    if now {
        STOP.store(true, Ordering::Relaxed);
    }
    now
}

/// The SIGINT/SIGTERM handler in front of iceoryx2's (see [`termination_requested`]).
mod signals {
    use super::STOP;
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// The handlers that were there before ours (iceoryx2's), by signal.
    static PREVIOUS: [AtomicUsize; 2] = [AtomicUsize::new(0), AtomicUsize::new(0)];
    const SIGNALS: [libc::c_int; 2] = [libc::SIGINT, libc::SIGTERM];

    extern "C" fn on_stop(sig: libc::c_int) {
        // async-signal-safe: atomics only, then the previous plain handler
        STOP.store(true, Ordering::Relaxed);
        let i = if sig == libc::SIGINT { 0 } else { 1 };
        let prev = PREVIOUS[i].load(Ordering::Relaxed);
        if prev != libc::SIG_DFL && prev != libc::SIG_IGN && prev != libc::SIG_ERR {
            // SAFETY: `prev` is the plain (non-SA_SIGINFO) handler sigaction returned for
            // this signal when ours replaced it (install checks the flag).
            let f: extern "C" fn(libc::c_int) = unsafe { std::mem::transmute(prev) };
            f(sig);
        }
    }

    pub(super) fn install() {
        // iceoryx2's handlers first (its signal handler installs them on first use), so that
        // ours goes in front of them rather than being replaced
        let _ = iceoryx2_bb_posix::signal::SignalHandler::call_and_fetch(|| {});
        for (i, &sig) in SIGNALS.iter().enumerate() {
            // SAFETY: plain sigaction calls with zeroed, then filled, structs.
            unsafe {
                let mut new: libc::sigaction = std::mem::zeroed();
                new.sa_sigaction = on_stop as extern "C" fn(libc::c_int) as usize;
                libc::sigemptyset(&mut new.sa_mask);
                let mut old: libc::sigaction = std::mem::zeroed();
                if libc::sigaction(sig, &new, &mut old) != 0 {
                    continue;
                }
                if old.sa_flags & libc::SA_SIGINFO == 0 {
                    PREVIOUS[i].store(old.sa_sigaction, Ordering::Relaxed);
                }
            }
        }
    }
}

/// Files of `domain` that iceoryx2 left in `/dev/shm` and its root path (`/tmp/iceoryx2`):
/// every name that starts with the domain's prefix `mb_<domain>_`.
pub fn domain_resources(domain: &str) -> Vec<std::path::PathBuf> {
    let prefix = format!("mb_{domain}_");
    let mut found = Vec::new();
    let root = Config::global_config().global.root_path();
    let root = std::path::PathBuf::from(root.to_string());
    fn walk(dir: &std::path::Path, prefix: &str, found: &mut Vec<std::path::PathBuf>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            if e.file_name().to_string_lossy().starts_with(prefix) {
                found.push(p);
            } else if p.is_dir() {
                walk(&p, prefix, found);
            }
        }
    }
    walk(std::path::Path::new("/dev/shm"), &prefix, &mut found);
    walk(&root, &prefix, &mut found);
    found.sort();
    found
}

/// The live nodes (processes) of `domain` now.
pub fn alive_nodes(domain: &str) -> Result<usize, OpenError> {
    let cfg = config_for_domain(domain)?;
    let mut n = 0;
    Node::<ipc::Service>::list(&cfg, |info| {
        if let NodeState::Alive(_) = info {
            n += 1;
        }
        CallbackProgression::Continue
    })
    .map_err(|e| OpenError(format!("cannot list the nodes of `{domain}`: {e:?}")))?;
    Ok(n)
}

/// After every process of `domain` has exited: removes what crashed (SIGKILLed) processes
/// left behind (iceoryx2's dead-node cleanup) and the domain's persistent node counter (the
/// `…node.<version>.global_mgmt` segment iceoryx2 keeps by design), so nothing of the domain
/// stays in `/dev/shm` or the iceoryx2 root path. Returns what is still there (empty when
/// clean). Must not run while a process of the domain is alive: that is the caller's promise
/// (the launcher calls it after its children exited; tests after theirs).
pub fn cleanup_domain(domain: &str) -> Result<Vec<std::path::PathBuf>, OpenError> {
    let cfg = config_for_domain(domain)?;
    {
        // a node of our own runs iceoryx2's dead-node cleanup over the whole domain
        let n = NodeBuilder::new()
            .config(&cfg)
            .create::<ipc::Service>()
            .map_err(|e| OpenError(format!("cannot create a node in `{domain}`: {e:?}")))?;
        let _ = n.try_cleanup_dead_nodes();
        let _ = Node::<ipc::Service>::list(&cfg, |info| {
            if let NodeState::Dead(dead) = info {
                let _ = dead.try_remove_stale_resources();
            }
            CallbackProgression::Continue
        });
    }
    // SAFETY: iceoryx2 requires that no other process uses the domain; see the doc above.
    let _ = unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&cfg) };
    Ok(domain_resources(domain))
}
