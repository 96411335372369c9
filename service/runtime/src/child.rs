//! Child processes as margbus starts them: the demo's supervisor, the benchmarks and the
//! tests all go through [`Child`].
//!
//! A child is spawned with its stdout piped and is *ready* when it prints [`READY`] on a line
//! of its own (every margbus process does once its ports are open). It is stopped with SIGTERM
//! and reaped; one that ignores SIGTERM past its limit is killed, and so is one still alive
//! when its `Child` is dropped, so a failing caller never leaves a process behind.

use std::io::{BufRead, BufReader, Read};
use std::process::{Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// The line a margbus process prints once it is ready to take samples.
pub const READY: &str = "READY";

/// Why a child could not be started, or did not end as it should.
#[derive(Debug)]
pub enum ChildError {
    /// The executable could not be started.
    Spawn {
        name: String,
        source: std::io::Error,
    },
    /// It exited or stayed silent instead of printing `READY` within `limit`; it was killed.
    /// `stderr` is what it wrote there, when its stderr was piped.
    NotReady {
        name: String,
        limit: Duration,
        status: Option<ExitStatus>,
        stderr: String,
    },
    /// The caller gave up waiting for `READY` (the demo was asked to stop); it was killed.
    Cancelled { name: String },
    /// It exited unsuccessfully.
    Failed { name: String, status: ExitStatus },
    /// It did not exit within `limit` (after SIGTERM, or by itself) and was killed.
    Hung { name: String, limit: Duration },
    /// Waiting for it failed.
    Wait {
        name: String,
        source: std::io::Error,
    },
}

impl std::fmt::Display for ChildError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Spawn { name, source } => write!(f, "cannot start {name}: {source}"),
            Self::NotReady {
                name,
                limit,
                status,
                stderr,
            } => {
                match status {
                    Some(st) => write!(f, "{name} exited with {st} before it was ready")?,
                    None => write!(f, "{name} did not become ready within {limit:?}")?,
                }
                if !stderr.trim().is_empty() {
                    write!(f, ": {}", stderr.trim_end())?;
                }
                Ok(())
            }
            Self::Cancelled { name } => write!(f, "stopped while starting {name}"),
            Self::Failed { name, status } => write!(f, "{name} exited with {status}"),
            Self::Hung { name, limit } => {
                write!(f, "{name} did not exit within {limit:?} and was killed")
            }
            Self::Wait { name, source } => write!(f, "cannot wait for {name}: {source}"),
        }
    }
}

impl std::error::Error for ChildError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Spawn { source, .. } | Self::Wait { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// What becomes of a child's stdout after its `READY` line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AfterReady {
    /// Printed on this process's stdout (the demo shows its children's reports).
    Forward,
    /// Read and dropped, so the child never blocks on a full pipe.
    Discard,
}

/// A started, ready child process; killed and reaped if still alive when dropped.
#[derive(Debug)]
pub struct Child {
    name: String,
    child: std::process::Child,
}

impl Child {
    /// Spawns `cmd` (its stdout is piped here; its stderr is the caller's choice) and waits
    /// up to `limit` for its `READY` line, giving up early when `cancel()` says so.
    pub fn start(
        name: &str,
        cmd: &mut Command,
        after: AfterReady,
        limit: Duration,
        cancel: &dyn Fn() -> bool,
    ) -> Result<Child, ChildError> {
        let mut c = Child::spawn(name, cmd.stdout(Stdio::piped()))?;
        let stdout = c.child.stdout.take().expect("stdout is piped");
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            let mut ready = false;
            for l in BufReader::new(stdout).lines().map_while(Result::ok) {
                if !ready && l.trim() == READY {
                    ready = true;
                    let _ = tx.send(());
                } else if ready && after == AfterReady::Forward {
                    println!("{l}");
                }
            }
        });
        let t = Instant::now();
        loop {
            match rx.recv_timeout(Duration::from_millis(20)) {
                Ok(()) => return Ok(c),
                Err(mpsc::RecvTimeoutError::Timeout) if t.elapsed() < limit && !cancel() => {}
                Err(e) => {
                    // exited by itself (its stdout closed), or still silent at the limit. A
                    // process's files close before its exit status can be waited for, so
                    // after the close the status is waited for a moment rather than missed.
                    let mut status = c.child.try_wait().ok().flatten();
                    let closed = Instant::now();
                    while status.is_none()
                        && e == mpsc::RecvTimeoutError::Disconnected
                        && closed.elapsed() < Duration::from_secs(2)
                    {
                        std::thread::sleep(Duration::from_millis(5));
                        status = c.child.try_wait().ok().flatten();
                    }
                    c.kill();
                    return Err(if cancel() {
                        ChildError::Cancelled {
                            name: c.name.clone(),
                        }
                    } else {
                        ChildError::NotReady {
                            status,
                            stderr: c.stderr_text(),
                            name: c.name.clone(),
                            limit,
                        }
                    });
                }
            }
        }
    }

    /// Spawns `cmd` without waiting for a `READY` line (a process that prints none, or
    /// whose stdout the caller reads itself); its pipes are as `cmd` sets them.
    pub fn spawn(name: &str, cmd: &mut Command) -> Result<Child, ChildError> {
        let child = cmd.spawn().map_err(|source| ChildError::Spawn {
            name: name.to_string(),
            source,
        })?;
        Ok(Child {
            name: name.to_string(),
            child,
        })
    }

    /// The process itself, for its pipes.
    pub fn process(&mut self) -> &mut std::process::Child {
        &mut self.child
    }

    /// The name it was started under.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Its pid, for signals.
    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    /// Its exit status if it has exited (reaped), `None` while it runs.
    pub fn try_wait(&mut self) -> Result<Option<ExitStatus>, ChildError> {
        self.child.try_wait().map_err(|source| ChildError::Wait {
            name: self.name.clone(),
            source,
        })
    }

    /// Sends `sig` (SIGKILL included: a crash, no clean-up of any kind).
    pub fn signal(&self, sig: i32) {
        // SAFETY: signalling our own child's pid; a reaped child is only reaped by us, so
        // the pid is not reused before this `Child` is gone.
        unsafe { libc::kill(self.child.id() as i32, sig) };
    }

    /// SIGTERM, then waits up to `limit` for a successful exit; killed if it ignores it.
    pub fn terminate(&mut self, limit: Duration) -> Result<(), ChildError> {
        if self.try_wait()?.is_none() {
            self.signal(libc::SIGTERM);
        }
        self.finish(limit)
    }

    /// Waits up to `limit` for it to end by itself, successfully; killed after that.
    pub fn finish(&mut self, limit: Duration) -> Result<(), ChildError> {
        let t = Instant::now();
        loop {
            if let Some(status) = self.try_wait()? {
                return if status.success() {
                    Ok(())
                } else {
                    Err(ChildError::Failed {
                        name: self.name.clone(),
                        status,
                    })
                };
            }
            if t.elapsed() > limit {
                self.kill();
                return Err(ChildError::Hung {
                    name: self.name.clone(),
                    limit,
                });
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// SIGKILL and reap.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// All of its piped stderr, once it has exited ("" if stderr was not piped).
    pub fn stderr_text(&mut self) -> String {
        let mut s = String::new();
        if let Some(mut e) = self.child.stderr.take() {
            let _ = e.read_to_string(&mut s);
        }
        s
    }
}

impl Drop for Child {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            self.kill();
        }
    }
}
