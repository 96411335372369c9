//! Real-time set-up shared by the processes on the hot path (ingest, estimator): pin to a
//! core, SCHED_FIFO, mlockall. Each request is tried once; a refusal is printed and reported
//! in the returned JSON (`granted: false`), never fatal, so the same command runs on a
//! developer laptop and on the flight computer.

use crate::summary::{Granted, Realtime};

/// What a process asks for: the same three flags on every hot-path process
/// (`#[command(flatten)]`), so their command lines and TOML keys agree.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::Args)]
pub struct Request {
    /// Pin to this CPU id.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority (1-99); needs CAP_SYS_NICE or an RLIMIT_RTPRIO.
    #[arg(long)]
    pub rt_priority: Option<i32>,
    /// Lock all memory (mlockall) so the loop never page-faults.
    #[arg(long)]
    pub mlockall: bool,
}

impl Request {
    /// The same request as command-line flags, for a child process.
    pub fn to_args(&self) -> Vec<String> {
        let mut v = Vec::new();
        if let Some(c) = self.cpu {
            v.extend(["--cpu".to_string(), c.to_string()]);
        }
        if let Some(p) = self.rt_priority {
            v.extend(["--rt-priority".to_string(), p.to_string()]);
        }
        if self.mlockall {
            v.push("--mlockall".to_string());
        }
        v
    }
}

/// Applies `req` to the calling thread / process; `who` prefixes the refusal messages.
pub fn setup(who: &str, req: Request) -> Realtime {
    let mut granted = Realtime::default();
    if let Some(cpu) = req.cpu {
        let ok = core_affinity::set_for_current(core_affinity::CoreId { id: cpu });
        if !ok {
            eprintln!("{who}: could not pin to CPU {cpu}; running unpinned");
        }
        granted.cpu = Some(Granted {
            requested: cpu,
            granted: ok,
        });
    }
    if let Some(p) = req.rt_priority {
        let param = libc::sched_param { sched_priority: p };
        // SAFETY: sched_setscheduler on the calling thread (pid 0) with a valid param.
        let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if r != 0 {
            eprintln!(
                "{who}: SCHED_FIFO {p} refused ({}); running SCHED_OTHER",
                std::io::Error::last_os_error()
            );
        }
        granted.rt_priority = Some(Granted {
            requested: p,
            granted: r == 0,
        });
    }
    if req.mlockall {
        // SAFETY: plain syscall with valid flags.
        let r = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if r != 0 {
            eprintln!(
                "{who}: mlockall refused ({}); memory may page",
                std::io::Error::last_os_error()
            );
        }
        granted.mlockall = Some(r == 0);
    }
    granted
}
