//! `margbus-bench iio`: the IIO ingest at a flight computer's rate on a fake ICM-42688 tree
//! (`margbus_fake_iio`): a writer thread feeds accelerometer and gyro scans at
//! `rate_hz` (CLOCK_MONOTONIC deadlines) and an AK09916 field at 100 Hz, each scan stamped
//! with the time it is written; the real `margbus-ingest` reads them; a subscriber in this
//! process counts what is published.
//!
//! Reported: scans written, samples received, duplicates and sequence gaps, samples without
//! the accelerometer, and the ingest's added latency (IIO timestamp = scan written → sample
//! published) p50/p99, from the ingest's own histogram.

use crate::latency::sibling;
use crate::Error;
use margbus_fake_iio::{FakeTree, Family, Writer};
use margbus_msg::Validator;
use margbus_publisher::iio::device::Kind;
use margbus_runtime::{now_ns, sleep_until_ns};
use serde_json::{json, Value};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Runs the benchmark; the JSON report (also written to `out/iio.json`).
pub fn run(seconds: f64, rate_hz: f64, out: &Path) -> Result<Value, Error> {
    if !(seconds > 0.0 && rate_hz > 0.0 && rate_hz <= 8000.0) {
        return Err(Error::value(
            "--seconds and --rate-hz",
            format!("{seconds} and {rate_hz}"),
            "the time must be > 0 s and the rate in (0, 8000] Hz",
        ));
    }
    use margbus_msg::iceoryx2::prelude::{set_log_level_from_env_or, LogLevel};
    set_log_level_from_env_or(LogLevel::Error);
    std::fs::create_dir_all(out).map_err(Error::creating(out))?;
    let root = out.join("tree");
    let tree = FakeTree::build(&root, Family::Icm42688).map_err(Error::creating(&root))?;
    tree.add_triggers().map_err(Error::creating(&root))?;
    let domain = format!("bench_iio_{}", std::process::id());
    let summary = out.join("ingest.json");
    let mut args = vec![
        "--domain".to_string(),
        domain.clone(),
        "--wait-subscribers".into(),
        "1".into(),
        "--out".into(),
        out.display().to_string(),
    ];
    args.extend(tree.ingest_args());
    args.extend(["--rate-hz".into(), format!("{rate_hz}")]);
    let node = margbus_msg::node(&domain, "bench-iio")?;
    let topic = margbus_msg::open_marg(&node)?;
    let sub = topic.subscriber()?;
    let ingest = sibling("margbus-ingest")?;
    let mut child = Command::new(&ingest)
        .args(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(Error::reading(&ingest))?;
    let result = (|| {
        let mut w = Writer::open(&tree, Duration::from_secs(10)).map_err(Error::writing(&root))?;
        let fifo = root.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let n_scans = (seconds * rate_hz).round() as u64;
        let period = (1e9 / rate_hz).round() as u64;
        let (ia, ig, im) = (0, 1, 2);
        let writer_stop = stop.clone();
        let writer = std::thread::spawn(move || -> Result<(u64, u64, Writer), Error> {
            let a = [0, 0, 2048]; // ~1 g on z at ±16 g
            let g = [3, -2, 1];
            let m = [130, -20, 300];
            let t0 = now_ns() + 5_000_000;
            let mut magn = 0;
            for k in 0..n_scans {
                if writer_stop.load(Ordering::Relaxed) {
                    break;
                }
                sleep_until_ns(t0 + k * period);
                let t = now_ns() as i64;
                if k % (rate_hz / 100.0).round().max(1.0) as u64 == 0 {
                    let s = w.scan(im, &[(Kind::Magn, m)], t);
                    w.write(im, &s).map_err(Error::writing(&fifo))?;
                    magn += 1;
                }
                let s = w.scan(ia, &[(Kind::Accel, a)], t);
                w.write(ia, &s).map_err(Error::writing(&fifo))?;
                let s = w.scan(ig, &[(Kind::AnglVel, g)], t);
                w.write(ig, &s).map_err(Error::writing(&fifo))?;
            }
            // the FIFOs stay open until the ingest has stopped: a closed one is an unplug
            Ok((n_scans, magn, w))
        });
        let mut v = Validator::default();
        let (mut received, mut no_accel, mut with_field) = (0u64, 0u64, 0u64);
        let mut last_seq: Option<u64> = None;
        let mut duplicates = 0u64;
        let t_end = Instant::now() + Duration::from_secs_f64(seconds + 10.0);
        let mut quiet_since: Option<Instant> = None;
        loop {
            let mut got = false;
            while let Ok(Some(s)) = sub.receive() {
                let s = *s.payload();
                got = true;
                if v.marg(&s).is_err() {
                    duplicates += 1;
                    continue;
                }
                if last_seq == Some(s.seq) {
                    duplicates += 1;
                }
                last_seq = Some(s.seq);
                received += 1;
                no_accel += (s.validity & margbus_msg::validity::ACCEL == 0) as u64;
                with_field += (s.validity & margbus_msg::validity::MAG != 0) as u64;
            }
            if writer.is_finished() {
                // drained: nothing new for 300 ms after the writer ended
                if got {
                    quiet_since = None;
                } else if quiet_since.get_or_insert_with(Instant::now).elapsed()
                    > Duration::from_millis(300)
                {
                    break;
                }
            }
            if Instant::now() > t_end {
                stop.store(true, Ordering::Relaxed);
                break;
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        let (written, magn, w) = writer
            .join()
            .map_err(|_| Error::unfinished("the writer thread panicked"))??;
        Ok::<_, Error>((
            written, magn, received, v.gaps, duplicates, no_accel, with_field, w,
        ))
    })();
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let status = child.wait().map_err(Error::reading(&ingest))?;
    let result = result.map(|(a, b, c, d, e, f, g, w)| {
        drop(w);
        (a, b, c, d, e, f, g)
    });
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        use std::io::Read;
        let _ = e.read_to_string(&mut err);
    }
    drop(sub);
    drop(topic);
    drop(node);
    let _ = margbus_runtime::cleanup_domain(&domain);
    let (written, magn, received, gaps, duplicates, no_accel, with_field) = result?;
    if !status.success() {
        return Err(Error::unfinished(format!(
            "margbus-ingest exited with {status}: {err}"
        )));
    }
    use margbus_runtime::summary::{Ingest, Summary};
    let s = Ingest::read_file(&summary)?;
    let lat = s.latency_ns.get("iio_timestamp_to_publish");
    let us = |f: fn(&margbus_runtime::summary::Latency) -> u64| lat.map(|l| f(l) as f64 / 1e3);
    let report = json!({
        "seconds": seconds,
        "rate_hz": rate_hz,
        "gyro_scans_written": written,
        "magn_scans_written": magn,
        "samples_received": received,
        "samples_published": s.samples_published,
        "sequence_gaps": gaps,
        "duplicates": duplicates,
        "samples_without_accel": no_accel,
        "samples_with_field": with_field,
        "exactly_once": received == written && gaps == 0 && duplicates == 0,
        "added_latency_us": {
            "p50": us(|l| l.p50),
            "p99": us(|l| l.p99),
            "max": us(|l| l.max),
        },
        "ingest": s,
    });
    let p = out.join("iio.json");
    margbus_runtime::stats::write_json(&p, &report).map_err(Error::writing(&p))?;
    let _ = std::fs::remove_dir_all(out.join("tree"));
    Ok(report)
}
