//! What every margbus process does around its own work: [`main`] reads the command line
//! (and `--config`), runs the process, leaves its domain and turns the result into the exit
//! code; [`leave_domain`] is how the last process out of a domain removes what the domain
//! left, however the processes were started (by `margbus demo`, by systemd, by hand).

use crate::{alive_nodes, cleanup_domain};
use std::ffi::OsString;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Set in a child's environment by `margbus demo`: the launcher's pid. A child whose parent
/// is that pid leaves the domain's clean-up to it.
pub const SUPERVISOR_PID: &str = "MARGBUS_SUPERVISOR_PID";

/// A margbus process's whole `main`: iceoryx2 logs errors only (unless `IOX2_LOG_LEVEL`
/// says otherwise), the command line and `--config` ([`crate::cli_config::parse_from`],
/// which exits 2 on a bad one), `run`, [`leave_domain`], and the exit code: 0, or 2 with the
/// error on stderr under the process's name. `argv[0]` is the process's name; the domain is
/// its `--domain` ([`crate::node::Common`], flattened into every process's command line).
pub fn main<C: clap::CommandFactory + clap::FromArgMatches, E: std::fmt::Display>(
    argv: Vec<OsString>,
    run: impl FnOnce(C) -> Result<(), E>,
) -> ExitCode {
    use iceoryx2::prelude::*;
    set_log_level_from_env_or(LogLevel::Error);
    let (cli, matches) = crate::cli_config::parse_with_matches::<C>(argv);
    let name = C::command().get_name().to_string();
    let domain = matches
        .get_one::<String>("domain")
        .expect("every margbus process takes --domain (node::Common)")
        .clone();
    let result = run(cli);
    leave_domain(&domain);
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: {e}");
            ExitCode::from(2)
        }
    }
}

/// Called once this process's node in `domain` is gone: if no process of the domain is
/// left, removes what the domain left in `/dev/shm` and iceoryx2's root path
/// ([`cleanup_domain`]: a crashed process's files, the node counter iceoryx2 keeps).
///
/// - A child of a live `margbus demo` does nothing: the launcher cleans after its children.
/// - A demo's child whose launcher was killed waits up to 3 s for its siblings (they got the
///   same SIGTERM), so that the last of them cleans.
/// - Any other process checks once: when it is the last, it cleans.
///
/// The check and the clean-up hold an exclusive lock on [`margbus_msg::DOMAIN_LOCK_DIR`],
/// under whose shared lock [`margbus_msg::node`] creates nodes: a process starting
/// meanwhile is either counted or starts after the clean-up.
pub fn leave_domain(domain: &str) {
    let orphaned = match std::env::var(SUPERVISOR_PID) {
        // SAFETY: getppid has no preconditions.
        Ok(pid) if pid.parse::<libc::pid_t>().ok() == Some(unsafe { libc::getppid() }) => return,
        Ok(_) => true,
        Err(_) => false,
    };
    let patience = if orphaned {
        Duration::from_secs(3)
    } else {
        Duration::ZERO
    };
    let t = Instant::now();
    loop {
        let lock = std::fs::File::open(margbus_msg::DOMAIN_LOCK_DIR).ok();
        if let Some(l) = &lock {
            let _ = l.lock();
        }
        // (a domain that cannot be listed is left alone)
        if matches!(alive_nodes(domain), Ok(0)) {
            let _ = cleanup_domain(domain);
            return;
        }
        drop(lock);
        if t.elapsed() >= patience {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}
