//! `margbus ingest iio` against a real Linux kernel: Debian's kernel booted under
//! qemu-system-x86_64, the real bmi160 and ak8975 drivers on i2c-stub, two hrtimer triggers
//! (`tests/kernel/`). The guest runs once for all the tests here; they check what it left.
//!
//! Ignored in the README's test command (it installs Debian packages as root and boots a
//! guest for about a minute); `.ci/run` runs it with `--ignored`.

use margbus_filters::Quat;
use margbus_runtime::summary::{Ingest, Logger};
use margbus_tests::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The guest's output directory, the guest run once (set-up included) for every test.
fn guest() -> &'static Path {
    static OUT: OnceLock<PathBuf> = OnceLock::new();
    OUT.get_or_init(|| {
        // the checks again on a guest's output, without booting it (while working on them)
        if let Ok(d) = std::env::var("MARGBUS_KERNEL_OUT") {
            return PathBuf::from(d);
        }
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
        let out = root.join("target/kernel/out");
        let _ = std::fs::remove_dir_all(&out);
        let script = root.join("tests/kernel/run.sh");
        let st = Command::new("bash").arg(&script).arg("setup").status();
        assert!(
            st.as_ref().is_ok_and(|s| s.success()),
            "tests/kernel/run.sh setup failed: {st:?}"
        );
        let t0 = std::time::Instant::now();
        let st = Command::new("bash")
            .arg(&script)
            .args(["boot", out.to_str().unwrap(), "tests/kernel/guest.sh"])
            .status();
        let log = std::fs::read_to_string(out.join("guest.log")).unwrap_or_default();
        eprintln!(
            "the guest ran {:.0} s; its log:\n{log}",
            t0.elapsed().as_secs_f64()
        );
        assert!(
            st.as_ref().is_ok_and(|s| s.success()),
            "the guest's script failed ({st:?}); console: {}",
            out.join("console.log").display()
        );
        out
    })
}

/// Registers as the feeder wrote them: row → gyro, accelerometer, field (raw counts).
fn written(dir: &Path) -> Vec<[i64; 9]> {
    let (_, rows) = read_csv_strict(&dir.join("written.csv"));
    rows.iter()
        .enumerate()
        .map(|(k, r)| {
            assert_eq!(r[0] as usize, k, "written.csv row order");
            std::array::from_fn(|i| r[1 + i] as i64)
        })
        .collect()
}

struct Scales {
    gyro: f64,
    accel: f64,
    magn: [f64; 3],
}

fn scales(dir: &Path) -> Scales {
    let j = read_json(&dir.join("feeder.json"));
    let s = &j["scale"];
    Scales {
        gyro: s["anglvel"].as_f64().unwrap(),
        accel: s["accel"].as_f64().unwrap(),
        magn: std::array::from_fn(|i| s["magn"][i].as_f64().unwrap()),
    }
}

/// What the ingest publishes for raw counts: IIO's `raw × scale`, gauss → µT for the field.
fn expected(w: &[i64; 9], s: &Scales) -> [f64; 9] {
    std::array::from_fn(|i| match i {
        0..=2 => w[i] as f64 * s.gyro,
        3..=5 => w[i] as f64 * s.accel,
        _ => w[i] as f64 * s.magn[i - 6] * 100.0,
    })
}

/// Each published sample matched to the row it came from.
struct Matched {
    /// Published samples, rows of the logger's `marg.csv`.
    published: Vec<Vec<f64>>,
    /// The row each published sample's gyro and accelerometer came from.
    row: Vec<usize>,
    /// The largest |published − raw × scale| over every component matched.
    max_diff: f64,
    fields: usize,
    /// Published samples that repeat the one before (the trigger fired again before the
    /// feeder had written the next row).
    repeats: usize,
    /// Scans that straddle a write: the first channels of row j, the rest of row j + 1.
    /// The bmi160 driver reads each channel in its own transfer (gyro x, y, z, then
    /// accelerometer x, y, z), so a write between two of them lands inside the scan.
    torn: usize,
}

/// Every published sample's gyro and accelerometer equal one written row's, rows in order;
/// every field equals the field of a row no later than its sample's, fields in order.
fn match_rows(dir: &Path) -> Matched {
    let w = written(dir);
    let s = scales(dir);
    let exp: Vec<[f64; 9]> = w.iter().map(|r| expected(r, &s)).collect();
    let (h, published) = read_csv_strict(&dir.join("marg.csv"));
    assert_eq!(
        &h[..10],
        ["t_s", "gx", "gy", "gz", "ax", "ay", "az", "mx", "my", "mz"]
    );
    assert!(!published.is_empty(), "nothing published");
    let (mut row, mut k, mut kf) = (Vec::new(), 0usize, 0usize);
    let (mut max_diff, mut fields, mut repeats, mut torn) = (0f64, 0, 0, 0);
    for (n, p) in published.iter().enumerate() {
        let diff = |e: &[f64; 9], r: std::ops::Range<usize>| {
            r.map(|i| (p[1 + i] - e[i]).abs()).fold(0.0, f64::max)
        };
        // tolerance: the ingest's and this test's roundings of raw × scale
        let same = |j: usize, r: std::ops::Range<usize>| diff(&exp[j], r) <= 1e-12;
        let j = match (k..exp.len()).find(|&j| same(j, 0..6)) {
            Some(j) => {
                repeats += usize::from(n > 0 && j == k);
                max_diff = max_diff.max(diff(&exp[j], 0..6));
                j
            }
            None => {
                // torn: channels 0..c of row j, c..6 of row j + 1, in the driver's read order
                let tear = (k..exp.len() - 1).find_map(|j| {
                    (1..6)
                        .find(|&c| same(j, 0..c) && same(j + 1, c..6))
                        .map(|_| j + 1)
                });
                let j = tear.unwrap_or_else(|| {
                    panic!(
                        "published sample {n} {:?} is no row written at or after row {k} \
                         (row {k}: {:?}), nor two adjacent rows split in read order",
                        &p[1..7],
                        &exp[k][..6]
                    )
                });
                torn += 1;
                j
            }
        };
        k = j;
        if p[7].is_finite() {
            // up to the row after its sample's: the feeder writes a row's field just before
            // its gyro and accelerometer, and the ingest pairs a reading with the first gyro
            // scan not earlier than it by more than half a period
            let last = (k + 1).min(exp.len() - 1);
            let f = (kf..=last).find(|&j| diff(&exp[j], 6..9) <= 1e-12);
            let jf = f.unwrap_or_else(|| {
                panic!(
                    "published field {n} {:?} equals no row's field from row {kf} to {last} \
                     (its sample's row and the next)",
                    &p[7..10]
                )
            });
            max_diff = max_diff.max(diff(&exp[jf], 6..9));
            kf = jf;
            fields += 1;
        }
        row.push(k);
    }
    Matched {
        published,
        row,
        max_diff,
        fields,
        repeats,
        torn,
    }
}

/// The IIO timestamps (`marg.csv`'s `t_s`, from the first sample) strictly increase;
/// returns the mean interval, s.
fn monotonic_timestamps(m: &Matched) -> f64 {
    let t: Vec<f64> = m.published.iter().map(|r| r[0]).collect();
    for (i, w) in t.windows(2).enumerate() {
        assert!(
            w[1] > w[0],
            "timestamps {i}, {}: {} then {}",
            i + 1,
            w[0],
            w[1]
        );
    }
    (t[t.len() - 1] - t[0]) / (t.len() - 1) as f64
}

/// Attitude rows `(source_seq, q, flags)` of a logger's `attitude_<name>.csv`.
fn attitudes(p: &Path) -> Vec<(u64, Quat, u32)> {
    let (_, rows) = read_csv_strict(p);
    rows.iter()
        .map(|r| (r[1] as u64, Quat::new(r[3], r[4], r[5], r[6]), r[7] as u32))
        .collect()
}

/// The fresh estimates only (not the estimator's stale-input reports once the stream ends).
fn fresh(a: Vec<(u64, Quat, u32)>) -> Vec<(u64, Quat, u32)> {
    let stale = margbus_msg::attitude_flags::INPUT_STALE;
    a.into_iter().filter(|a| a.2 & stale == 0).collect()
}

/// The files the ingest set up, as `before.txt` / `after.txt` list them.
fn snapshot(p: &Path) -> String {
    std::fs::read_to_string(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .replace('\0', "")
}

#[test]
#[ignore = "boots Debian's kernel under qemu as root: tests/kernel/run.sh, run by .ci/run"]
fn every_sample_of_the_real_bmi160_and_ak8975_is_what_the_feeder_wrote() {
    let run = guest().join("run");
    let m = match_rows(&run);
    let f = read_json(&run.join("feeder.json"));
    let rows = f["rows"].as_u64().unwrap() as usize;
    assert_eq!(f["rows_written"], rows, "{f}");
    assert_eq!(f["clipped"], 0, "{f}");
    // every row written reached the stream, in order (the feeder waits for each)
    let mut seen = m.row.clone();
    seen.dedup();
    assert_eq!(seen, (0..rows).collect::<Vec<_>>(), "rows published");
    let mean_dt = monotonic_timestamps(&m);
    let s: Ingest = summary(&run, "");
    // stamped on CLOCK_MONOTONIC, as the ingest asked: on the kernel's default (realtime) the
    // age at publish would be decades
    let age = s.latency_ns["iio_timestamp_to_publish"];
    assert_eq!(age.count as usize, m.published.len(), "{s:?}");
    assert!(age.max < 10_000_000_000, "{age:?}");
    assert_eq!(s.iio.as_ref().map(|c| c.accel_missing), Some(0), "{s:?}");
    let logger: Logger = summary(&run, "");
    assert_eq!(logger.sequence_gaps, 0, "{logger:?}");
    // the rate the ingest says is the trigger's, not the chip's own register
    let rates = format!("{:?}", s.rates_hz);
    eprintln!(
        "real kernel ({}): {rows} rows written, {} samples published ({} repeats, {} torn), {} fields, \
         max |published - raw x scale| {:e}, mean interval {:.4} ms, IIO timestamp -> publish \
         p50 {} us p99 {} us; rates {rates}",
        std::fs::read_to_string(guest().join("kernel.txt"))
            .unwrap_or_default()
            .trim(),
        m.published.len(),
        m.repeats,
        m.torn,
        m.fields,
        m.max_diff,
        mean_dt * 1e3,
        age.p50 / 1000,
        age.p99 / 1000,
    );
    assert!(m.fields > 0, "no field published");
    let set = read_json(&guest().join("settings.json"));
    for hz in [&set["imu_hz"], &set["magn_hz"]] {
        let want = hz.as_f64();
        assert!(
            s.rates_hz.iter().any(|r| r.rate_hz == want),
            "{want:?} Hz not in {rates}"
        );
    }
}

#[test]
#[ignore = "boots Debian's kernel under qemu as root: tests/kernel/run.sh, run by .ci/run"]
fn the_real_drivers_are_put_back_as_they_were_after_the_run() {
    let run = guest().join("run");
    let before = snapshot(&run.join("before.txt"));
    let after = snapshot(&run.join("after.txt"));
    assert_eq!(before, after, "the set-up was not put back");
    assert!(before.contains("bmi160 buffer/enable 0"), "{before}");
    assert!(
        before.contains("bmi160 trigger/current_trigger \n"),
        "{before}"
    );
    assert!(before.contains("hrtimers \n"), "{before}");
    let list = std::fs::read_to_string(guest().join("iio-list.txt")).unwrap();
    eprintln!("margbus iio list on the real sysfs:\n{list}");
    for want in ["bmi160", "ak8975", "le:s16/16>>0"] {
        assert!(list.contains(want), "`{want}` not in:\n{list}");
    }
}

#[test]
#[ignore = "boots Debian's kernel under qemu as root: tests/kernel/run.sh, run by .ci/run"]
fn afcf_plus_on_the_real_kernels_stream_equals_the_replay_of_its_samples() {
    let run = guest().join("run");
    let live = fresh(attitudes(&run.join("attitude_afcf-plus.csv")));
    let published = read_csv_strict(&run.join("marg.csv")).1.len();
    assert_eq!(live.len(), published, "one estimate per sample");
    // the logger's marg.csv, replayed here on the host through the same processes
    let out = scratch("kernel-replay");
    let (dom, os) = (domain("kreplay"), out.to_str().unwrap().to_string());
    let _guard = DomainGuard(dom.clone());
    let (logger, est) = logger_and_afcf_plus(&dom, &os, &[]);
    let replay = start_on(
        &dom,
        "margbus-ingest",
        &[
            "--wait-subscribers",
            "2",
            "replay",
            run.join("marg.csv").to_str().unwrap(),
            "--speed",
            "10",
        ],
    );
    run_to_its_end(&dom, replay, 120, 300, [est, logger]);
    let again = fresh(attitudes(&out.join("attitude_afcf-plus.csv")));
    assert_eq!(again.len(), live.len());
    let mut worst: f64 = 0.0;
    for (a, b) in live.iter().zip(&again) {
        assert_eq!(a.0, b.0, "source_seq");
        worst = worst.max(same_rotation(&a.1, &b.1));
    }
    eprintln!(
        "afcf-plus, {} estimates: max |q_kernel - q_replay| {worst:e}",
        live.len()
    );
    assert!(
        worst <= 1e-12,
        "the kernel's stream and its replay differ by {worst:e}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
#[ignore = "boots Debian's kernel under qemu as root: tests/kernel/run.sh, run by .ci/run"]
fn unbinding_the_real_driver_makes_the_estimate_stale_and_the_ingest_recovers_on_bind() {
    let f = guest().join("faults");
    let s: Ingest = summary(&f, "");
    assert_eq!(s.iio.as_ref().map(|c| c.reopened), Some(1), "{s:?}");
    let att = attitudes(&f.join("attitude_afcf-plus.csv"));
    let stale = margbus_msg::attitude_flags::INPUT_STALE;
    let restart = margbus_msg::attitude_flags::STREAM_RESTART;
    let first_stale = att
        .iter()
        .position(|a| a.2 & stale != 0)
        .expect("the estimator reported stale input while the driver was unbound");
    assert!(
        first_stale > 300,
        "stale at {first_stale}, before the unbind"
    );
    let back = att[first_stale..]
        .iter()
        .position(|a| a.2 & restart != 0)
        .map(|i| first_stale + i)
        .expect("the rebound device started a new stream");
    let fresh_after = att[back..].iter().filter(|a| a.2 & stale == 0).count();
    assert!(
        fresh_after > 300,
        "{fresh_after} fresh estimates after the bind"
    );
    // the samples before and after are still what the feeder wrote
    let m = match_rows(&f);
    let logger: Logger = summary(&f, "");
    assert_eq!(logger.sequence_gaps, 0, "{logger:?}");
    let after = snapshot(&f.join("after.txt"));
    assert_eq!(
        after,
        snapshot(&guest().join("run/before.txt")),
        "put back after the rebind"
    );
    let list = std::fs::read_to_string(f.join("iio-list-after.txt")).unwrap();
    assert!(list.contains("bmi160"), "{list}");
    eprintln!(
        "unbind/bind: stale from estimate {first_stale}, new stream at {back}, {fresh_after} \
         fresh after; {} samples ({} torn), max difference {:e}",
        m.published.len(),
        m.torn,
        m.max_diff
    );
}
