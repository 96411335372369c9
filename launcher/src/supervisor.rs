//! The demo's supervisor: starts a graph's processes in order (each ready before the next),
//! injects the requested SIGKILLs, restarts a process that died (with back-off) when asked
//! to, and stops them by rank. Every child is in its own process group and gets SIGTERM
//! when the launcher dies; one still alive when the supervisor is dropped is killed.

use crate::graph::Spec;
use crate::{command, stop_signal, supervise, Error};
use margbus_runtime::child::{AfterReady, Child, ChildError};
use std::process::{ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// A running process of the graph.
struct Proc {
    spec: Spec,
    child: Child,
    restarts: u32,
    started: Instant,
    /// When a dead child may be respawned (back-off).
    respawn_at: Option<Instant>,
    backoff: Duration,
    /// Ended by itself, successfully, and not to be restarted (a replay's ingest at the
    /// end of its log).
    finished: bool,
}

/// How the supervisor treats the children while it runs.
pub struct Policy {
    /// Respawn a child that died, instead of failing the run.
    pub restart: bool,
    /// The run ends when the ingest ends by itself, successfully (a replay at the end of its
    /// log), instead of that being a failure.
    pub ingest_may_finish: bool,
}

#[derive(Default)]
pub struct Supervisor {
    procs: Vec<Proc>,
}

/// Spawns `name args…` as a supervised child and waits for its `READY` line
/// (30 s at most, a guard against a hang: a slow board's first start from a cold disk, or an
/// emulated one, takes seconds; less if the demo is asked to stop); what it prints after
/// that is the demo's output too, if the spec says so.
fn spawn(spec: &Spec, args: &[String]) -> Result<Child, Error> {
    let name = &spec.name;
    let mut c = command(name)?;
    supervise(&mut c);
    c.args(args).stderr(Stdio::inherit());
    let limit = Duration::from_secs(30);
    let after = if spec.forward_stdout {
        AfterReady::Forward
    } else {
        AfterReady::Discard
    };
    Child::start(name, &mut c, after, limit, &|| stop_signal().is_some()).map_err(|e| {
        match (e, stop_signal()) {
            (ChildError::Cancelled { .. }, Some(signal)) => Error::Signalled {
                signal,
                starting: name.clone(),
            },
            (e, _) => Error::Child(e),
        }
    })
}

impl Supervisor {
    /// Starts every process of `graph` in its order, each ready before the next. On an
    /// error, the ones already started keep running until [`Supervisor::stop`].
    pub fn start(&mut self, graph: Vec<Spec>) -> Result<(), Error> {
        for spec in graph {
            let child = spawn(&spec, &spec.args)?;
            self.procs.push(Proc {
                spec,
                child,
                restarts: 0,
                started: Instant::now(),
                respawn_at: None,
                backoff: Duration::from_millis(100),
                finished: false,
            });
        }
        Ok(())
    }

    /// SIGKILL to every process named `name`, `at_s` into the run (fault injection).
    pub fn kill(&mut self, name: &str, at_s: f64) {
        for p in self.procs.iter_mut().filter(|p| p.spec.name == name) {
            eprintln!("margbus demo: SIGKILL {name} at {at_s} s (fault injection)");
            p.child.signal(libc::SIGKILL);
        }
    }

    /// One round of supervision: a child that died is respawned (after its back-off) under
    /// `policy.restart`, and is an error otherwise. `Ok(true)` once the run is over by
    /// itself (the replayed log has ended).
    pub fn watch(&mut self, policy: &Policy) -> Result<bool, Error> {
        for p in self.procs.iter_mut() {
            if p.respawn_at.is_none() && !p.finished {
                if let Some(st) = p.child.try_wait()? {
                    if policy.ingest_may_finish && p.spec.name == "margbus-ingest" && st.success() {
                        p.finished = true;
                        return Ok(true);
                    }
                    died(p, st, policy.restart)?;
                }
            }
            if p.respawn_at.is_some_and(|r| Instant::now() >= r) {
                let args = p.spec.restart_args.as_ref().unwrap_or(&p.spec.args);
                p.child = spawn(&p.spec, args)?;
                p.restarts += 1;
                p.started = Instant::now();
                p.respawn_at = None;
                eprintln!(
                    "margbus demo: {} restarted ({} so far)",
                    p.spec.name, p.restarts
                );
            }
        }
        Ok(false)
    }

    /// Stops every running child by rank (SIGTERM, 5 s each; 100 ms between ranks so that
    /// what a rank published drains to the next). Returns what went wrong.
    pub fn stop(&mut self) -> Vec<ChildError> {
        let mut errors = Vec::new();
        let mut ranks: Vec<u8> = self.procs.iter().map(|p| p.spec.stop_rank).collect();
        ranks.sort_unstable();
        ranks.dedup();
        for rank in ranks {
            for p in self.procs.iter_mut().filter(|p| p.spec.stop_rank == rank) {
                if p.respawn_at.is_some() || p.finished {
                    continue; // dead and not yet respawned, or ended by itself
                }
                if let Err(e) = p.child.terminate(Duration::from_secs(5)) {
                    errors.push(e);
                }
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        errors
    }

    /// How often each restarted process was restarted.
    pub fn restarts(&self) -> std::collections::BTreeMap<String, u32> {
        self.procs
            .iter()
            .filter(|p| p.restarts > 0)
            .map(|p| (p.spec.name.clone(), p.restarts))
            .collect()
    }
}

/// A child died: scheduled for a respawn with back-off (reset after 5 s of good running),
/// or the run's error.
fn died(p: &mut Proc, st: ExitStatus, restart: bool) -> Result<(), Error> {
    if !restart {
        let process = p.spec.name.clone();
        return Err(Error::Died {
            process,
            status: st,
        });
    }
    if p.started.elapsed() > Duration::from_secs(5) {
        p.backoff = Duration::from_millis(100);
    }
    eprintln!(
        "margbus demo: {} exited ({st}); restarting in {:?}",
        p.spec.name, p.backoff
    );
    p.respawn_at = Some(Instant::now() + p.backoff);
    p.backoff = (p.backoff * 2).min(Duration::from_secs(2));
    Ok(())
}
