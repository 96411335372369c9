//! The packages installed as an operator installs them: a Debian root (debootstrap) booted
//! with systemd under qemu (`tests/system/`), where `apt install` puts margbus and
//! margbus-network in, `systemctl start margbus.target` runs the pipeline under the
//! sandboxed units, `systemctl stop` ends it and `apt purge` takes it all out again. The
//! guest boots once for all the tests here; they check what it left.

use margbus_runtime::summary::{Estimator, Logger};
use margbus_tests::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The guest's findings: the one boot every test here shares (a failed boot fails them all,
/// without booting again). `MARGBUS_SYSTEM_OUT=DIR` checks a finished guest's DIR again
/// without booting.
fn guest() -> &'static Path {
    static OUT: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    let r = OUT.get_or_init(|| {
        std::panic::catch_unwind(boot).map_err(|e| {
            e.downcast_ref::<String>()
                .cloned()
                .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_default()
        })
    });
    match r {
        Ok(p) => p,
        Err(e) => panic!("the guest failed: {e}"),
    }
}

fn boot() -> PathBuf {
    {
        if let Some(d) = std::env::var_os("MARGBUS_SYSTEM_OUT") {
            return PathBuf::from(d);
        }
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
        let script = root.join("tests/system/run.sh");
        let st = Command::new("bash")
            .arg(&script)
            .arg("setup")
            .status()
            .unwrap();
        assert!(st.success(), "tests/system/run.sh setup failed: {st:?}");
        let debs = root.join("target/system/debs");
        let _ = std::fs::remove_dir_all(&debs);
        let dir = bin("margbus").parent().unwrap().to_path_buf();
        let o = run_ok(
            Command::new("bash")
                .arg(root.join("deploy/deb.sh"))
                .args(["amd64", debs.to_str().unwrap()])
                .env("MARGBUS_BIN_DIR", &dir),
        );
        let paths: Vec<String> = String::from_utf8_lossy(&o.stdout)
            .lines()
            .filter(|l| !l.contains("-dbgsym_"))
            .map(str::to_string)
            .collect();
        let out = root.join("target/system/out");
        let _ = std::fs::remove_dir_all(&out);
        let t = std::time::Instant::now();
        let st = Command::new("bash")
            .arg(&script)
            .arg("boot")
            .arg(&out)
            .args(&paths)
            .status()
            .unwrap();
        eprintln!("system guest: {:.0} s", t.elapsed().as_secs_f64());
        let log = std::fs::read_to_string(out.join("guest.log")).unwrap_or_default();
        assert!(
            st.success(),
            "the guest's install test failed ({st:?}):\n{log}"
        );
        eprintln!("{log}");
        out
    }
}

fn read(name: &str) -> String {
    let p = guest().join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn json(name: &str) -> Value {
    serde_json::from_str(&read(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// `Overall exposure level for margbus-X.service: 1.2 OK` → (unit, 1.2)
fn exposures() -> Vec<(String, f64)> {
    read("security.txt")
        .lines()
        .filter_map(|l| {
            let rest = l.split("Overall exposure level for ").nth(1)?;
            let (unit, tail) = rest.rsplit_once(": ")?;
            Some((
                unit.to_string(),
                tail.split_whitespace().next()?.parse().ok()?,
            ))
        })
        .collect()
}

#[test]
#[ignore = "boots a Debian system under qemu as root: tests/system/run.sh, run by .ci/run"]
fn every_margbus_unit_is_sandboxed_to_its_threshold_and_verifies() {
    let e = exposures();
    eprintln!("systemd-analyze security in the guest: {e:?}");
    assert_eq!(e.len(), 8, "{e:?}");
    for (unit, level) in &e {
        let limit = if unit.starts_with("margbus-ingest") {
            4.0
        } else {
            3.0
        };
        assert!(*level <= limit, "{unit}: exposure {level} > {limit}");
    }
    let verify = read("verify.txt");
    assert!(
        verify.trim() == "rc=0",
        "systemd-analyze verify found problems:\n{verify}"
    );
}

#[test]
#[ignore = "boots a Debian system under qemu as root: tests/system/run.sh, run by .ci/run"]
fn the_installed_pipeline_runs_under_systemd_with_every_sample_logged() {
    let stopped = read("stopped.txt");
    for l in read("active.txt").lines() {
        let f: Vec<&str> = l.split_whitespace().collect();
        assert_eq!(
            f.get(1),
            Some(&"active"),
            "not running: {l}\n{}",
            read("journal.txt")
        );
        assert_eq!(
            f.get(2),
            Some(&"0"),
            "restarted: {l}\n{}",
            read("journal.txt")
        );
    }
    for l in stopped.lines() {
        // stopped, and ended cleanly on SIGTERM (each writes its summary on the way out)
        let f: Vec<&str> = l.split_whitespace().collect();
        assert_eq!(
            &f[1..],
            ["inactive", "success", "0"],
            "{l}\n{}",
            read("journal.txt")
        );
    }
    let logger: Logger = summary(&guest().join("state/log"), "");
    let rows = logger.marg_rows;
    let est: Estimator = summary(&guest().join("state"), "afcf-plus");
    eprintln!(
        "guest: logger {rows} rows, gaps {}; estimator {est:?}",
        logger.sequence_gaps
    );
    assert_eq!(logger.sequence_gaps, 0, "{logger:?}");
    assert_eq!(logger.marg_sequence_gaps, 0, "{logger:?}");
    // the ingest's rate, for the seconds it ran (at least)
    let settings = json("settings.json");
    let (hz, secs) = (
        settings["rate_hz"].as_f64().unwrap(),
        settings["seconds"].as_f64().unwrap(),
    );
    assert!(
        rows as f64 > 0.95 * secs * hz,
        "{rows} rows in {secs} s at {hz} Hz"
    );
    assert_eq!(est.sequence_gaps, 0, "{est:?}");
    // the units' order stops the ingest first and the estimator before the logger: each
    // reader drains what was sent to it, so nothing is lost on the way down
    assert_eq!(est.samples_received, rows, "{est:?}");
    let att = &logger.attitude["afcf-plus"];
    assert_eq!(att.sequence_gaps, 0, "{att:?}");
    // from the estimator's first attitude: the logger's readers are there before the ingest
    // starts
    assert_eq!(att.first_seq, Some(0), "{att:?}");
    // (and the ones it republished flagged stale while the input was late)
    let sent = est.attitudes_published + est.stale_published;
    assert_eq!(att.rows, sent, "{att:?} {est:?}");
    // the network edge ran beside it, sandboxed, on loopback
    assert_eq!(read("viz-port.txt").trim(), "open");
    let mavlink: margbus_runtime::summary::Mavlink = summary(&guest().join("state"), "");
    eprintln!("guest: mavlink {mavlink:?}");
    // iceoryx2 shared its directory through /run/margbus, and /dev/shm holds segments
    assert!(read("shm-running.txt").contains("mb_margbus_"));
    assert!(read("iceoryx2-running.txt").lines().count() > 2);
}

#[test]
#[ignore = "boots a Debian system under qemu as root: tests/system/run.sh, run by .ci/run"]
fn the_manual_and_the_completion_work_once_installed() {
    let page = read("man-margbus-demo.txt");
    assert!(page.contains("margbus-demo"), "{page}");
    assert!(read("man-margbus.txt").contains("demo"));
    assert!(read("man-margbus-mavlink.txt").contains("--target"));
    let words = read("completion.txt");
    assert!(words.lines().any(|w| w == "demo"), "{words}");
}

#[test]
#[ignore = "boots a Debian system under qemu as root: tests/system/run.sh, run by .ci/run"]
fn purging_leaves_no_file_user_or_shared_memory_behind() {
    let before = read("files-before.txt");
    let after = read("files-after.txt");
    let b: std::collections::BTreeSet<&str> = before.lines().collect();
    let added: Vec<&str> = after.lines().filter(|l| !b.contains(l)).collect();
    assert!(added.is_empty(), "left after purge: {added:?}");
    assert!(read("user.txt").starts_with("margbus:"));
    assert_eq!(read("user-after.txt"), "", "the user is still there");
    assert_eq!(read("left-after.txt"), "");
    assert_eq!(read("shm-after.txt"), read("shm-before.txt"));
    assert_eq!(
        read("shm-stopped.txt")
            .lines()
            .filter(|l| l.contains("mb_"))
            .count(),
        0,
        "segments left once every service stopped:\n{}",
        read("shm-stopped.txt")
    );
}
