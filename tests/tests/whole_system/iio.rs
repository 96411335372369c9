//! `margbus ingest iio` on fake IIO trees (`margbus_fake_iio`: the drivers' sysfs
//! files, a FIFO for each `/dev/iio:deviceN`), with the real processes over real shared
//! memory. No timing is asserted; the figures are printed for the record.

use margbus_fake_iio::{FakeTree, Family, Writer};
use margbus_filters::Quat;
use margbus_publisher::iio::device::{apply, Kind, IDENTITY};
use margbus_runtime::summary::{Ingest, Logger};
use margbus_tests::*;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// Attitude rows `(source_seq, q)` of a logger's `attitude_<name>.csv`, fresh estimates only.
fn attitudes(p: &Path) -> Vec<(u64, Quat, u32)> {
    let (_, rows) = read_csv(p);
    rows.iter()
        .filter(|r| (r[7] as u32) & margbus_msg::attitude_flags::INPUT_STALE == 0)
        .map(|r| (r[1] as u64, Quat::new(r[3], r[4], r[5], r[6]), r[7] as u32))
        .collect()
}

/// The rows of BROAD trial 07 from 20 s to 50 s: rest, then fast rotation.
fn broad_part() -> Vec<margbus_publisher::Row> {
    let rec = margbus_publisher::read_recording(
        &data_dir().join("broad/07_undisturbed_fast_rotation_B.csv"),
    )
    .unwrap();
    rec.rows
        .into_iter()
        .filter(|r| r.t_s >= 20.0 && r.t_s < 50.0)
        .collect()
}

fn fmt_row(t: f64, g: [f64; 3], a: [f64; 3], m: [f64; 3], r: &margbus_publisher::Row) -> String {
    let q = r.q_sensor_to_enu.map_or([f64::NAN; 4], |q| q.to_array());
    let v: Vec<String> = [t]
        .iter()
        .chain(&g)
        .chain(&a)
        .chain(&m)
        .chain(&q)
        .map(|x| format!("{x}"))
        .collect();
    format!("{},{}", v.join(","), r.movement as u8)
}

/// `margbus-ingest iio` on `tree` for a logger and an estimator on `dom`, its summary in
/// `out`, with `extra` iio options.
fn start_ingest(dom: &str, out: &str, tree: &FakeTree, extra: &[&str]) -> Proc {
    let mut c = Command::new(bin("margbus-ingest"));
    c.args(["--domain", dom, "--wait-subscribers", "2", "--out"])
        .arg(out)
        .args(tree.ingest_args())
        .args(extra);
    start_cmd("margbus-ingest", c)
}

/// Gyro scan `k` into device `ig`, every 7th in two writes (the reader keeps the partial scan).
fn write_gyro(w: &mut Writer, ig: usize, s: &[u8], k: usize) {
    if k % 7 == 3 {
        w.write(ig, &s[..5]).unwrap();
        std::thread::sleep(Duration::from_micros(300));
        w.write(ig, &s[5..]).unwrap();
    } else {
        w.write(ig, s).unwrap();
    }
}

/// A BROAD recording quantized to the family's formats and played through the fake devices
/// gives the same samples and estimates as the CSV replay of the same quantized data.
fn replay_through(family: Family, mag_every: usize) {
    let tag = family.name().replace('+', "-");
    let out = scratch(&format!("iio-{tag}"));
    let tree = FakeTree::build(&out.join("tree"), family).unwrap();
    // the kernel's part of the configfs mkdirs: the trigger devices appear
    tree.add_triggers().unwrap();
    let rows = broad_part();
    let (ia, ig, im) = (
        tree.device_of(Kind::Accel),
        tree.device_of(Kind::AnglVel),
        tree.device_of(Kind::Magn),
    );
    // the quantized data, and what the ingest should make of it
    let mut raw = Vec::new();
    let mut csv = String::from("t_s,gx,gy,gz,ax,ay,az,mx,my,mz,qw,qx,qy,qz,movement\n");
    for (k, r) in rows.iter().enumerate() {
        let ra = tree.quantize(ia, Kind::Accel, r.accel_m_s2.into());
        let rg = tree.quantize(ig, Kind::AnglVel, r.gyro_rad_s.into());
        let rm = tree.quantize(im, Kind::Magn, r.mag_ut.into());
        let field = k % mag_every == 0;
        let body = |v: [f64; 3]| apply(&IDENTITY, v);
        let m = if field {
            body(tree.decoded(im, Kind::Magn, rm))
        } else {
            [f64::NAN; 3]
        };
        csv += &fmt_row(
            r.t_s,
            body(tree.decoded(ig, Kind::AnglVel, rg)),
            body(tree.decoded(ia, Kind::Accel, ra)),
            m,
            r,
        );
        csv.push('\n');
        raw.push(((r.t_s * 1e9).round() as i64, ra, rg, rm, field));
    }
    let csv_path = out.join("quantized.csv");
    std::fs::write(&csv_path, csv).unwrap();

    // 1. through the fake devices
    let (dom, o) = (domain(&format!("iio{tag}")), out.join("iio"));
    let os = o.to_str().unwrap();
    std::fs::create_dir_all(&o).unwrap();
    let (logger, est) = logger_and_afcf_plus(&dom, os, &[]);
    let ingest = start_ingest(&dom, os, &tree, &["--rate-hz", "285.714286"]);
    let mut w = Writer::open(&tree, Duration::from_secs(10)).unwrap();
    let separate_magn = im != ig;
    let separate_accel = ia != ig;
    for k in 0..raw.len() {
        // a separate magnetometer's reading is written one row early: it is in its FIFO
        // before the gyro scan it belongs to
        if separate_magn && k == 0 && raw[0].4 {
            let s = w.scan(im, &[(Kind::Magn, raw[0].3)], raw[0].0);
            w.write(im, &s).unwrap();
        }
        if separate_magn && k + 1 < raw.len() && raw[k + 1].4 {
            let (t, .., rm, _) = raw[k + 1];
            let s = w.scan(im, &[(Kind::Magn, rm)], t);
            w.write(im, &s).unwrap();
        }
        let (t, ra, rg, rm, _) = raw[k];
        if separate_accel {
            let s = w.scan(ia, &[(Kind::Accel, ra)], t);
            w.write(ia, &s).unwrap();
            let s = w.scan(ig, &[(Kind::AnglVel, rg)], t);
            write_gyro(&mut w, ig, &s, k);
        } else {
            // one device, one scan; with its field every scan where it has one (MPU-9250:
            // the AK8963's last)
            let mut v = vec![(Kind::Accel, ra), (Kind::AnglVel, rg)];
            if !separate_magn {
                v.push((Kind::Magn, rm));
            }
            let s = w.scan(ig, &v, t);
            write_gyro(&mut w, ig, &s, k);
        }
        std::thread::sleep(Duration::from_micros(400));
    }
    std::thread::sleep(Duration::from_millis(300));
    let err = ingest.stop();
    est.stop();
    logger.stop();
    drop(w);
    assert_domain_clean(&dom);
    // the set-up was put back
    for i in 0..tree.devices.len() {
        let en = std::fs::read_to_string(tree.dir(i).join("buffer/enable")).unwrap();
        assert_eq!(
            en.trim(),
            "0",
            "{}: buffer left enabled",
            tree.devices[i].name
        );
        let clk = std::fs::read_to_string(tree.dir(i).join("current_timestamp_clock")).unwrap();
        assert_eq!(clk.trim(), "realtime");
    }
    assert!(!tree
        .configfs()
        .join("iio/triggers/hrtimer/magn-100")
        .exists());
    let ingest_summary: Ingest = summary(&o, "");
    let counts = ingest_summary.iio.clone().expect("the IIO counts");

    // 2. the CSV replay of the same quantized data
    let (dom2, o2) = (domain(&format!("csv{tag}")), out.join("csv"));
    let os2 = o2.to_str().unwrap();
    std::fs::create_dir_all(&o2).unwrap();
    let (logger2, est2) = logger_and_afcf_plus(&dom2, os2, &[]);
    let replay = start_line(
        &dom2,
        &format!(
            "margbus-ingest --wait-subscribers 2 replay {} --speed 10",
            csv_path.display()
        ),
    );
    run_to_its_end(&dom2, replay, 60, 300, [est2, logger2]);

    let a = attitudes(&o.join("attitude_afcf-plus.csv"));
    let b = attitudes(&o2.join("attitude_afcf-plus.csv"));
    assert_eq!(a.len(), rows.len(), "{tag}: one estimate per scan ({err})");
    assert_eq!(b.len(), rows.len(), "{tag}: one estimate per replayed row");
    let mut worst: f64 = 0.0;
    for (k, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x.0, k as u64, "{tag}: source_seq");
        worst = worst.max(same_rotation(&x.1, &y.1));
    }
    // the samples themselves, as the logger wrote them
    let (_, ma) = read_csv_strict(&o.join("marg.csv"));
    let (_, mb) = read_csv_strict(&o2.join("marg.csv"));
    assert_eq!(ma.len(), mb.len());
    let mut fields = 0;
    for (x, y) in ma.iter().zip(&mb) {
        for c in 0..10 {
            assert!(
                x[c] == y[c] || (x[c].is_nan() && y[c].is_nan()),
                "{tag}: sample differs in column {c}: {} vs {}",
                x[c],
                y[c]
            );
        }
        fields += x[7].is_finite() as usize;
    }
    let gaps = summary::<Logger>(&o, "").sequence_gaps;
    assert_eq!(gaps, 0, "{tag}: sequence gaps");
    assert_eq!(counts.accel_missing, 0, "{tag}: {ingest_summary:?}");
    eprintln!(
        "{tag}: {} scans, {} samples, {fields} with a field, {gaps} gaps, partial reads {}, \
         max |q_iio - q_csv| {worst:e}",
        rows.len(),
        a.len(),
        counts.partial_reads
    );
    assert!(
        worst <= 1e-12,
        "{tag}: IIO vs CSV replay differ by {worst:e}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_broad_trial_through_a_fake_icm42688_gives_the_csv_replays_estimates() {
    // the AK09916 at a third of the IMU's rate: 95 Hz against 286 Hz
    replay_through(Family::Icm42688, 3);
}

#[test]
fn a_broad_trial_through_a_fake_mpu9250_gives_the_csv_replays_estimates() {
    replay_through(Family::Mpu9250, 1);
}

#[test]
fn a_broad_trial_through_a_fake_lsm6dso_and_lis3mdl_gives_the_csv_replays_estimates() {
    replay_through(Family::Lsm6dsoLis3mdl, 1);
}

#[test]
fn a_broad_trial_through_a_fake_bmi160_and_ak8975_gives_the_csv_replays_estimates() {
    // the field at a third of the IMU's rate, both on hrtimer triggers
    replay_through(Family::Bmi160Ak8975, 3);
}

#[test]
fn a_missing_a_busy_and_a_malformed_device_each_exit_2_naming_the_file() {
    let out = scratch("iio-errors");
    let tree = FakeTree::build(&out.join("tree"), Family::Lsm6dsoLis3mdl).unwrap();
    let dom = domain("iioerr");
    let mut base = tree.ingest_args();
    // a device that does not exist
    let k = base.iter().position(|a| a == "--gyro").unwrap();
    base[k + 1] = "icm42688-gyro".into();
    let (code, err) = run_to_end("margbus-ingest", &dom, &base);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("no IIO device `icm42688-gyro`") && err.contains("/sys:"),
        "{err}"
    );
    assert!(err.contains("lsm6dso_gyro"), "lists what is there: {err}");
    // busy: the gyro's buffer already enabled
    let good = tree.ingest_args();
    let enable = tree.dir(1).join("buffer/enable");
    std::fs::write(&enable, "1\n").unwrap();
    let (code, err) = run_to_end("margbus-ingest", &dom, &good);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains(&enable.display().to_string()) && err.contains("busy"),
        "{err}"
    );
    // and nothing the failed start touched on the other devices stays changed
    for i in [0, 2] {
        let en = std::fs::read_to_string(tree.dir(i).join("buffer/enable")).unwrap();
        assert_eq!(en.trim(), "0");
    }
    std::fs::write(&enable, "0\n").unwrap();
    // a malformed _type
    let ty = tree.dir(2).join("scan_elements/in_magn_y_type");
    std::fs::write(&ty, "le:s16/12>>0\n").unwrap();
    let (code, err) = run_to_end("margbus-ingest", &dom, &good);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains(&ty.display().to_string()) && err.contains("le:s16/12>>0"),
        "{err}"
    );
    std::fs::write(&ty, "le:s16/16>>0\n").unwrap();
    // a device named by its label and by its compatible: found
    let tree_args = |magn: &str| {
        let mut a = tree.ingest_args();
        let k = a.iter().position(|x| x == "--magn").unwrap();
        a[k + 1] = magn.into();
        a
    };
    for spec in ["magnetometer", "st,lis3mdl-magn", "iio:device2"] {
        let mut a = vec!["--seconds".to_string(), "0.2".into()];
        a.extend(tree_args(spec));
        let (code, err) = run_to_end("margbus-ingest", &dom, &a);
        assert_eq!(code, 0, "{spec}: {err}");
    }
    assert_domain_clean(&dom);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_removed_device_makes_the_estimate_stale_and_the_ingest_recovers_when_it_returns() {
    let out = scratch("iio-unplug");
    let tree = FakeTree::build(&out.join("tree"), Family::Mpu9250).unwrap();
    let dom = domain("iiounplug");
    let o = out.join("run");
    std::fs::create_dir_all(&o).unwrap();
    let os = o.to_str().unwrap();
    let (logger, est) = logger_and_afcf_plus(&dom, os, &["--input-timeout-ms", "50"]);
    let ingest = start_ingest(&dom, os, &tree, &["--reopen"]);
    let mut w = Writer::open(&tree, Duration::from_secs(10)).unwrap();
    let level = |k: i64| {
        // level and still: gravity on −z of the body is +z up for the accelerometer
        let a = tree.quantize(0, Kind::Accel, [0.0, 0.0, 9.81]);
        let g = tree.quantize(0, Kind::AnglVel, [0.0, 0.0, 0.0]);
        let m = tree.quantize(0, Kind::Magn, [20.0, 0.0, 45.0]);
        let _ = k;
        [(Kind::Accel, a), (Kind::AnglVel, g), (Kind::Magn, m)]
    };
    let t0 = margbus_runtime::now_ns() as i64;
    let mut t = t0;
    let feed = |w: &mut Writer, n: usize, t: &mut i64| {
        for k in 0..n {
            let s = w.scan(0, &level(k as i64), *t);
            w.write(0, &s).unwrap();
            *t += 5_000_000;
            std::thread::sleep(Duration::from_millis(5));
        }
    };
    feed(&mut w, 100, &mut t);
    // unplugged: the files go and the character device falls silent, as on the real kernel
    // (an unregistered device's buffer answers poll with nothing, drivers/iio/
    // industrialio-buffer.c; seen with the bmi160 unbound in tests/kernel): the FIFO stays
    // open, no hang-up
    tree.remove(0).unwrap();
    std::thread::sleep(Duration::from_millis(500));
    // back
    tree.add(0).unwrap();
    w.reopen(&tree, 0, Duration::from_secs(10)).unwrap();
    t = margbus_runtime::now_ns() as i64;
    feed(&mut w, 100, &mut t);
    std::thread::sleep(Duration::from_millis(200));
    let err = ingest.stop();
    est.stop();
    logger.stop();
    assert_domain_clean(&dom);
    assert!(err.contains("went away") && err.contains("back:"), "{err}");
    let s: Ingest = summary(&o, "");
    assert_eq!(s.iio.as_ref().map(|c| c.reopened), Some(1), "{s:?}");
    assert_eq!(s.samples_published, 200, "{s:?}");
    let (_, rows) = read_csv(&o.join("attitude_afcf-plus.csv"));
    let stale = margbus_msg::attitude_flags::INPUT_STALE;
    let restart = margbus_msg::attitude_flags::STREAM_RESTART;
    let flags: Vec<u32> = rows.iter().map(|r| r[7] as u32).collect();
    let first_stale = flags
        .iter()
        .position(|f| f & stale != 0)
        .expect("stale reported");
    assert!(first_stale >= 100, "stale only after the unplug");
    let fresh_after = flags[first_stale..]
        .iter()
        .filter(|f| *f & stale == 0)
        .count();
    assert_eq!(
        fresh_after, 100,
        "every sample after the return is answered"
    );
    assert!(
        flags[first_stale..].iter().any(|f| f & restart != 0),
        "the returned device starts a new stream"
    );
    assert_eq!(summary::<Logger>(&o, "").sequence_gaps, 0);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_gyro_that_goes_away_is_noticed_while_the_magnetometer_keeps_streaming() {
    // the real kernel's case: the bmi160 unbound falls silent, the ak8975 on its own trigger
    // goes on waking the ingest (before, only a wholly quiet poll made it look)
    let out = scratch("iio-gyro-gone");
    let tree = FakeTree::build(&out.join("tree"), Family::Bmi160Ak8975).unwrap();
    tree.add_triggers().unwrap();
    let dom = domain("iiogyrogone");
    let _guard = DomainGuard(dom.clone());
    let o = out.join("run");
    std::fs::create_dir_all(&o).unwrap();
    let os = o.to_str().unwrap();
    let (logger, est) = logger_and_afcf_plus(&dom, os, &[]);
    let ingest = start_ingest(&dom, os, &tree, &[]);
    let mut w = Writer::open(&tree, Duration::from_secs(10)).unwrap();
    let (ia, ig, im) = (
        tree.device_of(Kind::Accel),
        tree.device_of(Kind::AnglVel),
        tree.device_of(Kind::Magn),
    );
    assert_eq!(ia, ig, "one device for both");
    let a = tree.quantize(ia, Kind::Accel, [0.0, 0.0, 9.81]);
    let g = tree.quantize(ig, Kind::AnglVel, [0.0, 0.0, 0.0]);
    let m = tree.quantize(im, Kind::Magn, [20.0, 0.0, 45.0]);
    let mut t = margbus_runtime::now_ns() as i64;
    for k in 0..100 {
        if k % 2 == 0 {
            let s = w.scan(im, &[(Kind::Magn, m)], t);
            w.write(im, &s).unwrap();
        }
        let s = w.scan(ig, &[(Kind::Accel, a), (Kind::AnglVel, g)], t);
        w.write(ig, &s).unwrap();
        t += 5_000_000;
        std::thread::sleep(Duration::from_millis(5));
    }
    // the IMU's files go, its character device stays open and silent; the field goes on at
    // 100 Hz, more often than the ingest's 50 ms poll timeout
    tree.remove(ig).unwrap();
    let mut written = 0;
    for _ in 0..50 {
        let s = w.scan(im, &[(Kind::Magn, m)], t);
        if w.write(im, &s).is_err() {
            break; // the ingest has closed the device: it ended
        }
        written += 1;
        t += 10_000_000;
        std::thread::sleep(Duration::from_millis(10));
    }
    // without --reopen it ends with an error; one that had not noticed is stopped here
    let mut ingest = ingest;
    // SAFETY: signalling our own child.
    unsafe { libc::kill(ingest.pid(), libc::SIGTERM) };
    let status = ingest.child.process().wait().unwrap();
    let mut err = String::new();
    if let Some(mut e) = ingest.child.process().stderr.take() {
        use std::io::Read;
        e.read_to_string(&mut err).unwrap();
    }
    est.stop();
    logger.stop();
    drop(w);
    assert_domain_clean(&dom);
    assert!(
        err.contains("went away") && !status.success(),
        "the ingest did not notice the gyro had gone ({status}, {written} fields after): {err}"
    );
    eprintln!("noticed after {written} of 50 fields at 100 Hz: {err}");
    let s: Ingest = summary(&o, "");
    assert_eq!(s.samples_published, 100, "{s:?}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_buffers_are_enabled_only_once_the_subscribers_are_there() {
    // an ingest that waits for its estimator must not let the kernel fill the buffer with
    // scans nobody reads (the real bmi160: 256 stale scans, then a gap of seconds where the
    // full buffer dropped the rest)
    let out = scratch("iio-late");
    let tree = FakeTree::build(&out.join("tree"), Family::Bmi160Ak8975).unwrap();
    tree.add_triggers().unwrap();
    let dom = domain("iiolate");
    let _guard = DomainGuard(dom.clone());
    let mut c = Command::new(bin("margbus-ingest"));
    c.args(["--domain", &dom, "--wait-subscribers", "1"])
        .args(tree.ingest_args())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
    let ingest = Proc {
        name: "margbus-ingest".into(),
        child: margbus_runtime::child::Child::spawn("margbus-ingest", &mut c).unwrap(),
    };
    let read = |f: &str| std::fs::read_to_string(tree.dir(0).join(f)).unwrap_or_default();
    let until = |what: &str, ok: &dyn Fn() -> bool| {
        let t0 = std::time::Instant::now();
        while !ok() {
            assert!(t0.elapsed() < Duration::from_secs(10), "{what}");
            std::thread::sleep(Duration::from_millis(10));
        }
    };
    // set up (its trigger chosen) but not started while nobody listens
    until("the ingest set the device up", &|| {
        read("trigger/current_trigger").trim() == "imu-286"
    });
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(
        read("buffer/enable").trim(),
        "0",
        "enabled before anyone listens"
    );
    let logger = start_on(
        &dom,
        "margbus-logger",
        &[
            "--csv",
            "--out",
            out.join("log").to_str().unwrap(),
            "--no-mcap",
        ],
    );
    until("enabled once the subscriber came", &|| {
        read("buffer/enable").trim() == "1"
    });
    ingest.stop();
    logger.stop();
    assert_domain_clean(&dom);
    assert_eq!(read("buffer/enable").trim(), "0", "put back");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_simulated_magnetometer_at_100_hz_gives_every_twentieth_sample_a_field() {
    let (dom, out, o, _clean) = case("simmag");
    let (logger, est) = logger_and_afcf_plus(&dom, &o, &[]);
    let ingest = start_line(
        &dom,
        "margbus-ingest --wait-subscribers 2 --seconds 2 sim --mag-rate-hz 100",
    );
    run_to_its_end(&dom, ingest, 20, 200, [est, logger]);
    let (_, marg) = read_csv_strict(&out.join("marg.csv"));
    assert!(marg.len() > 3000, "{} samples", marg.len());
    let with: Vec<usize> = (0..marg.len())
        .filter(|&k| marg[k][7].is_finite())
        .collect();
    assert_eq!(with.len(), (marg.len() - 1) / 20 + 1);
    assert!(
        with.windows(2).all(|w| w[1] - w[0] == 20),
        "one field every 20 samples"
    );
    // an absent field is not an invalid one, and the heading is found from the fields there are
    let att = attitudes(&out.join("attitude_afcf-plus.csv"));
    let invalid = margbus_filters::Flags::MAG_INVALID.0;
    assert!(
        att.iter().all(|a| a.2 & invalid == 0),
        "MAG_INVALID on an absent field"
    );
    let heading = margbus_msg::attitude_flags::HEADING_VALID;
    assert!(att.last().unwrap().2 & heading != 0);
    let _ = std::fs::remove_dir_all(&out);
}
