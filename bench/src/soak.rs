//! `margbus-bench soak`: the whole pipeline (`margbus demo`) at 2 kHz for a long time, then
//! the sequence accounting end to end: samples published = attitudes published = logger
//! rows, every gap counted with its cause. Optionally with injected crashes (`--kill`,
//! which turns on `--restart`), whose gaps are then expected and attributed to them. The
//! logger runs as deployed (the flight log only, no CSV): the report has its bytes per hour
//! and its CPU.

use crate::Error;
use margbus_runtime::summary::{self, Summary};
use serde_json::{json, Value};
use std::path::Path;
use std::process::Command;

/// Runs the soak; returns the report and whether the accounting closed.
pub fn run(seconds: f64, kills: &[String], out: &Path) -> Result<(Value, bool), Error> {
    let margbus = crate::latency::sibling("margbus")?;
    // an earlier soak's segments would be counted (and the logger would number on)
    for e in std::fs::read_dir(out).into_iter().flatten().flatten() {
        if e.path().extension().is_some_and(|x| x == "mcap") {
            std::fs::remove_file(e.path()).map_err(Error::writing(e.path()))?;
        }
    }
    let mut c = Command::new(&margbus);
    c.args(["demo", "--seconds", &seconds.to_string()])
        .args(["--domain", &format!("soak{}", std::process::id())])
        .arg("--no-csv")
        .arg("--out")
        .arg(out);
    if !kills.is_empty() {
        c.arg("--restart").args(["--kill", &kills.join(",")]);
    }
    let t = std::time::Instant::now();
    let o = c.output().map_err(Error::reading(&margbus))?;
    if !o.status.success() {
        return Err(Error::unfinished(format!(
            "margbus demo failed ({}): {}",
            o.status,
            String::from_utf8_lossy(&o.stderr)
        )));
    }
    let s = summary::Demo::read(out, "")?;
    let logger = summary::Logger::read(out, "")?;
    let est = s
        .estimators
        .get(margbus_estimator::FilterKind::default().name())
        .ok_or_else(|| Error::content(summary::Demo::path(out, ""), "no default estimator"))?;
    let published = s.samples_published;
    let attitudes = est.attitudes_published;
    let stale = est.stale_published;
    let logger_samples = s.logger_sample_rows;
    let logger_rows = s.logger_rows;
    let crashes = s.restarts.len();
    let mut log_bytes = 0u64;
    for e in std::fs::read_dir(out).map_err(Error::reading(out))? {
        let p = e.map_err(Error::reading(out))?.path();
        if p.extension().is_some_and(|x| x == "mcap") {
            log_bytes += std::fs::metadata(&p).map_err(Error::reading(&p))?.len();
        }
    }
    let per_s = log_bytes as f64 / seconds;
    let flight_log = json!({
        "bytes": log_bytes,
        "bytes_per_s": per_s.round(),
        "mb_per_hour": (per_s * 3600.0 / 1e6 * 10.0).round() / 10.0,
        "dropped": logger.flight_log.as_ref().map(|f| f.dropped),
        "logger_cpu_pct": logger.cpu.pct,
    });
    let gaps = json!({
        "estimator_input": est.sequence_gaps,
        "logger_samples": logger.marg_sequence_gaps,
        "total": s.sequence_gaps,
        "cause": if crashes > 0 {
            "crash (injected kills: the dead process's samples are missing)"
        } else if s.sequence_gaps > 0 {
            "overflow (a reader fell more than the subscriber buffer behind)"
        } else {
            "none"
        },
    });
    let closed = crashes > 0
        || (published == attitudes
            && published == logger_samples
            && logger_rows == attitudes + stale
            && s.sequence_gaps == 0);
    let report = json!({
        "seconds": seconds,
        "wall_s": t.elapsed().as_secs_f64(),
        "samples_published": published,
        "attitudes_published": attitudes,
        "stale_republished_at_shutdown": stale,
        "logger_sample_rows": logger_samples,
        "logger_attitude_rows": logger_rows,
        "sequence_gaps": gaps,
        "restarts": s.restarts,
        "kills": kills,
        "ingest_deadline_misses": s.ingest_deadline_misses,
        "controller_failsafe_ms": s.failsafe_ms,
        "accounting_closed": closed,
        "flight_log": flight_log,
    });
    let p = out.join("soak.json");
    margbus_runtime::stats::write_json(&p, &report).map_err(Error::writing(&p))?;
    Ok((report, closed))
}
