//! The flight log as an operator meets it: read by the stock MCAP readers after a crash,
//! bounded on disk, through a full disk without the pipeline noticing, and replayed through
//! the estimator bit for bit. Real processes over real shared memory, each test on its own
//! domain.

use margbus_runtime::flightlog::{read_attitudes, read_samples};
use margbus_runtime::summary::{Controller, Estimator, Ingest, Logger};
use margbus_tests::*;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The stock Python reader's view of a log (tests/clients/mcap_read.py).
fn stock_read(log: &Path) -> serde_json::Value {
    let o = run_ok(
        std::process::Command::new(clients_python())
            .arg(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("clients/mcap_read.py"))
            .arg(log),
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

/// The flight-log segments in `dir`, in order.
fn segments(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    v.sort();
    v
}

fn sleep_ms(ms: u64) {
    std::thread::sleep(Duration::from_millis(ms));
}

#[test]
fn a_sigkilled_loggers_log_reads_in_the_stock_reader_up_to_its_last_chunk() {
    let (dom, out, o, _clean) = case("flkill");
    let chunk_ms = 250;
    let [log, est, ingest] = start_lines(
        &dom,
        [
            &format!("margbus-logger --out {o} --chunk-ms {chunk_ms}"),
            "margbus-estimator --report-every-s 0",
            &format!("margbus-ingest --wait-subscribers 2 --seconds 2 --out {o} sim"),
        ],
    );
    ingest.wait_clean(Duration::from_secs(60));
    let published = summary::<Ingest>(&out, "").samples_published;
    // the kill comes more than a chunk interval after the last sample (and the logger's
    // 5 ms batches): every sample's chunk is on disk by then, so the crash loses none
    sleep_ms(chunk_ms + 1500);
    log.kill9();
    // a logger started again continues the numbering and leaves the crashed file alone
    let first = out.join("margbus-0001.mcap");
    let len = std::fs::metadata(&first).unwrap().len();
    let log2 = start_line(&dom, &format!("margbus-logger --out {o}"));
    sleep_ms(300);
    stop_all([log2, est]);
    assert_eq!(std::fs::metadata(&first).unwrap().len(), len);
    assert!(out.join("margbus-0002.mcap").exists());

    let stock = stock_read(&first);
    assert_eq!(stock["reader"], "NonSeekingReader", "{stock}");
    assert_eq!(stock["first_seq"], 0, "{stock}");
    assert_eq!(stock["contiguous"], true, "{stock}");
    assert_eq!(stock["schemas"]["margbus/marg"], "margbus.MargSample");
    assert_eq!(stock["last_seq"].as_u64(), Some(published - 1), "{stock}");
    // margbus's own reader agrees, and says the file was cut short (no footer)
    let ours = read_samples(&first).unwrap();
    assert!(ours.truncated);
    assert_eq!(ours.samples.len() as u64, published);
    assert_domain_clean(&dom);
}

/// A tmpfs of `size` at a fresh directory, unmounted when dropped (also when the test fails),
/// before its scratch directory goes.
struct SmallDisk {
    path: PathBuf,
    _dir: Scratch,
}

impl SmallDisk {
    fn mount(test: &str, size: &str) -> Self {
        let dir = scratch(test);
        let d = dir.join("disk");
        std::fs::create_dir_all(&d).unwrap();
        let st = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&d)
            .status()
            .unwrap();
        assert!(
            st.success(),
            "mount -t tmpfs failed ({st}): this test needs root, as CI runs it"
        );
        SmallDisk { path: d, _dir: dir }
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount")
            .arg(&self.path)
            .status();
    }
}

#[test]
fn a_full_disk_drops_log_messages_never_samples_and_logging_resumes() {
    let (dom, out, o, _clean) = case("flfull");
    let disk = SmallDisk::mount("flfull", "4m");
    let d = disk.path.to_str().unwrap();
    let [ctl, log, est, ingest] = start_lines(
        &dom,
        [
            &format!("margbus-controller --engage valid --out {o}"),
            &format!("margbus-logger --out {d} --chunk-ms 100"),
            &format!("margbus-estimator --report-every-s 0 --out {o}"),
            &format!("margbus-ingest --wait-subscribers 2 --seconds 6 --out {o} sim"),
        ],
    );
    // fill the disk after a second, free it two seconds later
    sleep_ms(1000);
    let filler = disk.path.join("filler");
    {
        use std::io::Write;
        let mut f = std::fs::File::create(&filler).unwrap();
        let block = vec![0u8; 64 << 10];
        while f.write_all(&block).is_ok() {}
    }
    sleep_ms(2000);
    std::fs::remove_file(&filler).unwrap();
    run_to_its_end(&dom, ingest, 30, 200, [est, ctl, log]);

    let published = summary::<Ingest>(&out, "").samples_published;
    let e: Estimator = summary(&out, "afcf-plus");
    assert_eq!(e.sequence_gaps, 0, "{e:?}");
    let c: Controller = summary(&out, "");
    assert_eq!(c.sequence_gaps, 0, "{c:?}");
    // the logger itself received every sample; only its file dropped some
    let l: Logger = summary(&disk.path, "");
    assert_eq!(l.marg_rows, published, "{l:?}");
    let f = l.flight_log.as_ref().expect("the flight log's account");
    assert!(f.dropped > 0, "{l:?}");
    assert!(f.write_errors >= 1, "{l:?}");
    assert!(
        f.last_error
            .as_deref()
            .unwrap_or("")
            .contains("No space left"),
        "{l:?}"
    );
    // logging resumed in a new segment, which was finished cleanly and holds the end
    let segs = segments(&disk.path);
    assert!(segs.len() >= 2, "{segs:?}");
    let last = read_samples(segs.last().unwrap()).unwrap();
    assert!(!last.truncated);
    assert_eq!(last.samples.last().unwrap().seq, published - 1);
    // every segment reads (the one the disk cut short up to its last whole chunk), and
    // together they hold every sample but the dropped ones
    let mut logged = 0u64;
    for s in &segs {
        logged += read_samples(s).unwrap().samples.len() as u64;
    }
    assert!(
        logged < published && logged > published / 2,
        "{logged} of {published}"
    );
}

#[test]
fn segments_rotate_within_the_budget_or_logging_stops_at_it() {
    let dom = domain("flbudget");
    let _g = DomainGuard(dom.clone());
    let out = scratch("flbudget");
    let (rot, stop) = (out.join("rotate"), out.join("stop"));
    let budget = [
        "--segment-mb",
        "0.1",
        "--budget-mb",
        "0.3",
        "--chunk-ms",
        "100",
    ];
    let l1 = start_on(
        &dom,
        "margbus-logger",
        &[&["--out", rot.to_str().unwrap()][..], &budget].concat(),
    );
    let l2 = start_on(
        &dom,
        "margbus-logger",
        &[
            &["--out", stop.to_str().unwrap()][..],
            &budget,
            &["--when-full", "stop"],
        ]
        .concat(),
    );
    let [est, ingest] = start_lines(
        &dom,
        [
            "margbus-estimator --report-every-s 0",
            "margbus-ingest --wait-subscribers 3 --seconds 4 sim",
        ],
    );
    run_to_its_end(&dom, ingest, 30, 0, [est, l1, l2]);

    let bytes = |d: &Path| -> u64 {
        segments(d)
            .iter()
            .map(|p| std::fs::metadata(p).unwrap().len())
            .sum()
    };
    // a chunk at 100 ms is about 30 kB: the budget holds to within one
    let limit = (0.3 * 1048576.0) as u64 + (64 << 10);
    let r = summary::<Logger>(&rot, "").flight_log.unwrap();
    assert!(r.segments_removed >= 2, "{r:?}");
    assert!(bytes(&rot) <= limit, "{} bytes: {r:?}", bytes(&rot));
    // the oldest went first: what is left is the newest, numbered on, each one whole
    let segs = segments(&rot);
    let newest = read_samples(segs.last().unwrap()).unwrap();
    assert!(!newest.truncated);
    assert!(!segs[0].ends_with("margbus-0001.mcap"), "{segs:?}");
    let s = summary::<Logger>(&stop, "").flight_log.unwrap();
    assert!(s.stopped_at_budget, "{s:?}");
    assert!(s.dropped > 0, "{s:?}");
    assert!(bytes(&stop) <= limit, "{} bytes: {s:?}", bytes(&stop));
    // stopping keeps the oldest: the first segment is still there
    assert!(stop.join("margbus-0001.mcap").exists());
}

#[test]
fn a_replayed_flight_log_reproduces_the_logged_attitudes_bit_for_bit() {
    let (live, again) = (scratch("flreplay-live"), scratch("flreplay-again"));
    let run = |args: &[&str]| {
        drop(run_ok(
            std::process::Command::new(bin("margbus")).args(args),
        ))
    };
    let d1 = domain("flreplay1");
    run(&[
        "demo",
        "--seconds",
        "3",
        "--no-csv",
        "--domain",
        &d1,
        "--out",
        live.to_str().unwrap(),
    ]);
    let log = live.join("margbus-0001.mcap");
    let d2 = domain("flreplay2");
    run(&[
        "replay",
        log.to_str().unwrap(),
        "--speed",
        "1",
        "--no-csv",
        "--domain",
        &d2,
        "--out",
        again.to_str().unwrap(),
    ]);
    assert!(!again.join("marg.csv").exists(), "--no-csv");
    let samples = read_samples(&log).unwrap().samples;
    let replayed: Ingest = summary(&again, "");
    assert_eq!(replayed.samples_published, samples.len() as u64);
    // the replay's log holds the same samples, bit for bit
    let samples2 = read_samples(&again.join("margbus-0001.mcap"))
        .unwrap()
        .samples;
    let bits = |s: &margbus_msg::MargSample| {
        (
            s.t_sample_ns,
            s.gyro_rad_s.map(f64::to_bits),
            s.mag_ut.map(f64::to_bits),
        )
    };
    assert!(samples.iter().map(bits).eq(samples2.iter().map(bits)));
    // and the estimator's attitudes for them, at the logged tenth
    let fresh = |p: &Path| {
        read_attitudes(p, "afcf-plus")
            .unwrap()
            .0
            .into_iter()
            .filter(|a| !a.input_stale)
            .map(|a| {
                (
                    a.source_seq,
                    (
                        a.q_body_to_ned
                            .iter()
                            .map(|v| v.to_bits())
                            .collect::<Vec<_>>(),
                        a.flags,
                    ),
                )
            })
            .collect::<std::collections::BTreeMap<_, _>>()
    };
    let (a, b) = (fresh(&log), fresh(&again.join("margbus-0001.mcap")));
    assert!(
        a.len() as u64 >= samples.len() as u64 / 10 - 2,
        "{} attitudes",
        a.len()
    );
    let common: Vec<_> = a.keys().filter(|k| b.contains_key(k)).collect();
    assert!(
        common.len() >= a.len() - 2,
        "{} of {} in both",
        common.len(),
        a.len()
    );
    for k in common {
        assert_eq!(a[k], b[k], "the attitude of sample {k}");
    }
    assert_domain_clean(&d1);
    assert_domain_clean(&d2);
}
