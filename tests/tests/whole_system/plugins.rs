//! Plug-ins: a Python estimator (the `vqf` package over iceoryx2's Python
//! bindings) runs beside margbus's AFCF and EKF on a replayed BROAD trial, all as separate
//! processes; the comparison consumer gets every estimator's answer to every sample, and the
//! Python plug-in is as accurate live as the `vqf` package run offline on the same file.

use margbus_filters::metrics::{broad_errors, Rms};
use margbus_filters::quat::Q_NED_TO_ENU;
use margbus_filters::Quat;
use margbus_tests::*;
use std::process::Command;
use std::time::Duration;

const TRIAL: &str = "broad/07_undisturbed_fast_rotation_B.csv";

/// BROAD total RMSE (°) over `movement == 1` of per-row estimates (sensor → ENU).
fn total_rmse(rec: &margbus_publisher::Recording, est: &[Option<Quat>]) -> (f64, u64) {
    let mut tot = Rms::default();
    for (r, q) in rec.rows.iter().zip(est) {
        if let (true, Some(t), Some(q)) = (r.movement, r.q_sensor_to_enu, q) {
            tot.push(broad_errors(q, &t).0.to_degrees());
        }
    }
    (tot.value(), tot.count())
}

#[test]
fn a_python_vqf_plugin_answers_every_sample_beside_afcf_and_ekf_as_accurately_as_offline_vqf() {
    let python = plugin_python();
    // found before any process starts: a panic after would leave their services behind
    let example = bin("examples/vqf_estimator");
    let (dom, out, o, _clean) = case("plug");
    let trial = data_dir().join(TRIAL);
    let names = "afcf,ekf,vqf-py,vqf-rs";
    let [logger, compare, afcf, ekf] = start_lines(
        &dom,
        [
            &format!("margbus-logger --csv --attitude {names} --out {o} --no-mcap"),
            &format!("margbus-compare --estimators {names} --out {o}"),
            "margbus-estimator --filter afcf --report-every-s 0",
            "margbus-estimator --filter ekf --report-every-s 0",
        ],
    );
    // the Rust plug-in template: vqf-rs behind AttitudeFilter, run by the estimator runtime
    let mut c = Command::new(example);
    c.args([
        "--domain",
        &dom,
        "--name",
        "vqf-rs",
        "--report-every-s",
        "0",
    ]);
    let vqf_rs = start_cmd("vqf_estimator", c);
    let mut c = Command::new(&python);
    c.arg(plugin_script("vqf_plugin.py"))
        .args(["--domain", &dom, "--name", "vqf-py", "--out", &o]);
    let vqf = start_cmd("vqf_plugin.py", c);
    // 285.7 Hz recorded, replayed 8x faster: a 2.3 kHz stream with the recording's own dt
    let ingest = start_line(
        &dom,
        &format!(
            "margbus-ingest --wait-subscribers 6 replay {} --speed 8",
            trial.display()
        ),
    );
    ingest.wait_clean(Duration::from_secs(120));
    std::thread::sleep(Duration::from_millis(500));
    let cmp_out = compare.stop();
    stop_all([afcf, ekf, vqf, vqf_rs, logger]);
    assert_domain_clean(&dom);

    let rec = margbus_publisher::read_recording(&trial).unwrap();
    let n = rec.rows.len();
    // every estimator answered every sample, by source_seq
    let c: margbus_runtime::summary::Compare = summary(&out, "");
    assert_eq!(c.samples, n as u64, "{c:?}");
    for e in ["afcf", "ekf", "vqf-py", "vqf-rs"] {
        let r = &c.estimators[e];
        assert_eq!(r.answers, n as u64, "{e}: {r:?}\n{cmp_out}");
        assert_eq!(r.missing, 0, "{e}: {r:?}");
        assert_eq!(r.duplicates, 0, "{e}: {r:?}");
    }
    eprintln!("side by side:\n{cmp_out}\n{c:#?}");

    // the live plug-in's accuracy, from what the logger recorded (source_seq = row)
    let (_, rows) = read_csv_strict(&out.join("attitude_vqf-py.csv"));
    let mut live = vec![None; n];
    for r in &rows {
        if (r[7] as u32) & margbus_msg::attitude_flags::INPUT_STALE != 0 {
            continue;
        }
        let q = Q_NED_TO_ENU.mul(&Quat::new(r[3], r[4], r[5], r[6]));
        live[r[1] as usize] = Some(q);
    }
    assert!(
        live.iter().all(Option::is_some),
        "a row without a vqf-py answer"
    );
    // the vqf package offline on the same file
    let off_csv = out.join("offline_vqf.csv");
    let st = Command::new(&python)
        .arg(plugin_script("offline_vqf.py"))
        .arg(&trial)
        .arg(&off_csv)
        .status()
        .unwrap();
    assert!(st.success());
    let (_, off_rows) = read_csv_strict(&off_csv);
    assert_eq!(off_rows.len(), n);
    let offline: Vec<Option<Quat>> = off_rows
        .iter()
        .map(|r| Some(Quat::new(r[1], r[2], r[3], r[4])))
        .collect();
    let (rmse_live, k) = total_rmse(&rec, &live);
    let (rmse_off, _) = total_rmse(&rec, &offline);
    eprintln!(
        "vqf-py live {rmse_live:.3}° vs the vqf package offline {rmse_off:.3}° over {k} samples"
    );
    assert!(k > 10_000);
    assert!(
        (rmse_live - rmse_off).abs() <= 0.5,
        "live {rmse_live:.3}° vs offline {rmse_off:.3}°"
    );
}

#[test]
fn the_minimal_plugin_crate_depends_on_margbus_msg_alone() {
    // its normal dependencies, with iceoryx2's own subtree left out: iceoryx2 0.10 itself
    // depends on toml (it reads iceoryx2.toml), unconditionally; margbus-msg adds nothing
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let tree = |extra: &[&str]| {
        let mut c = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
        c.current_dir(&root).args([
            "tree",
            "--offline",
            "-p",
            "margbus-minimal-plugin",
            "-e",
            "normal",
            "--prefix",
            "none",
        ]);
        let out = c.args(extra).output().expect("cargo tree runs");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    let own: Vec<String> = tree(&["--prune", "iceoryx2"])
        .lines()
        .map(|l| l.split_whitespace().next().unwrap_or("").to_string())
        .collect();
    assert_eq!(own, ["margbus-minimal-plugin", "margbus-msg"], "{own:?}");
    let all = tree(&[]);
    for name in [
        "clap",
        "hdrhistogram",
        "core_affinity",
        "margbus-runtime",
        "serde_json",
    ] {
        assert!(
            !all.lines().any(|l| l.starts_with(&format!("{name} "))),
            "{name} in the plug-in's tree:\n{all}"
        );
    }
}

#[test]
fn a_plugin_on_margbus_msg_alone_answers_every_sample_with_its_attitude() {
    let (dom, out, o, _clean) = case("minplug");
    let summary = out.join("ingest.json");
    let [logger, plugin, ingest] = start_lines(
        &dom,
        [
            &format!("margbus-logger --csv --attitude triad --out {o} --no-mcap"),
            "margbus-minimal-plugin --name triad",
            &format!("margbus-ingest --wait-subscribers 2 --seconds 2 --out {o} sim --rest"),
        ],
    );
    ingest.wait_clean(Duration::from_secs(20));
    std::thread::sleep(Duration::from_millis(100));
    let said = plugin.stop();
    logger.stop();
    assert_domain_clean(&dom);
    use margbus_runtime::summary::Summary;
    let published = margbus_runtime::summary::Ingest::read_file(&summary)
        .unwrap()
        .samples_published;
    assert!(published > 3000, "{published}");
    let (_, marg) = read_csv_strict(&out.join("marg.csv"));
    let (_, att) = read_csv_strict(&out.join("attitude_triad.csv"));
    // one attitude per sample, in order, each valid; one sample's TRIAD carries that
    // sample's noise (the simulator's at 2 kHz), so its error scatters about the truth
    assert_eq!(att.len() as u64, published, "{said}");
    let truth = |r: &Vec<f64>| Quat::new(r[10], r[11], r[12], r[13]);
    let mut errors = Vec::new();
    for (k, (a, m)) in att.iter().zip(&marg).enumerate() {
        assert_eq!(a[1] as usize, k, "source_seq");
        assert!((a[7] as u32) & margbus_msg::attitude_flags::ATTITUDE_VALID != 0);
        let e = Q_NED_TO_ENU
            .mul(&Quat::new(a[3], a[4], a[5], a[6]))
            .angle_to(&truth(m))
            .to_degrees();
        errors.push(e);
    }
    errors.sort_by(f64::total_cmp);
    let (median, p99) = (errors[errors.len() / 2], errors[errors.len() * 99 / 100]);
    eprintln!("TRIAD error at rest: median {median:.2}°, p99 {p99:.2}°");
    assert!(
        median < 3.0 && p99 < 10.0,
        "median {median:.2}°, p99 {p99:.2}°"
    );
    assert!(said.contains("\"gaps\":0"), "{said}");
}
