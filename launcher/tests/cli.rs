//! `margbus` command line (also makes `cargo test` build the real `margbus` binary), and the
//! demo's process graph that its flags declare.

use clap::Parser;
use margbus::graph::{demo_graph, Spec};
use margbus::Demo;
use std::process::Command;

#[macro_use]
#[path = "../../tests/common/cli.rs"]
mod cli;

const BIN: &str = env!("CARGO_BIN_EXE_margbus");

command_line! {
    bin: BIN,
    help: &["demo"],
    first: &["demo"],
    refused: &[(&["--seconds", "-1"], "--seconds")],
}

#[test]
fn an_unknown_filter_is_refused_before_any_process_starts() {
    let out_dir = std::env::temp_dir().join(format!("margbus-cli-filter-{}", std::process::id()));
    let domain = format!("clifilter{}", std::process::id());
    let out = Command::new(BIN)
        .args(["demo", "--seconds", "5", "--filters", "afcf-plus,vqf"])
        .args(["--domain", &domain, "--out"])
        .arg(&out_dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("no estimator `vqf`"), "{err}");
    // the list of what there is, registry and plug-ins
    for name in ["afcf-plus", "afcf", "fcf", "ekf", "vqf-py"] {
        assert!(err.contains(name), "{name} not in {err}");
    }
    // nothing ran: no output directory, nothing of the domain in /dev/shm
    assert!(!out_dir.exists());
    let shm: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(&domain))
        .collect();
    assert!(shm.is_empty(), "{shm:?}");
    let _ = std::fs::remove_dir_all(&out_dir);
}

#[test]
fn iio_list_shows_each_device_with_its_channels_scales_and_rate() {
    use margbus_fake_iio::{FakeTree, Family};
    let root = std::env::temp_dir().join(format!("margbus-iio-list-{}", std::process::id()));
    let tree = FakeTree::build(&root, Family::Lsm6dsoLis3mdl).unwrap();
    let out = Command::new(BIN)
        .args(["iio", "list", "--sysfs", tree.sysfs().to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for want in [
        "iio:device0 (lsm6dso_accel, st,lsm6dso)",
        "iio:device2 (lis3mdl, label magnetometer, st,lis3mdl-magn)",
        "in_accel_x       le:s16/16>>0 scale 0.004785645",
        "in_magn_z        le:s16/16>>0 scale 0.000146",
        "[3] in_timestamp     le:s64/64>>0",
        "rate 104.000000 Hz (available: 12.500000",
        "trigger `lis3mdl-trigger`",
        "timestamp clock realtime",
        "buffer enabled 0",
    ] {
        assert!(text.contains(want), "missing `{want}` in:\n{text}");
    }
    // a tree that is not there: exit 2 and the directory named
    let out = Command::new(BIN)
        .args(["iio", "list", "--sysfs", "/nonexistent/iio"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/iio"));
    let _ = std::fs::remove_dir_all(&root);
}

fn graph(args: &[&str]) -> Vec<Spec> {
    let d = Demo::try_parse_from(std::iter::once("demo").chain(args.iter().copied())).unwrap();
    demo_graph(&d, "dom", "out")
}

#[test]
fn the_ingest_starts_last_and_waits_for_every_estimator_the_logger_and_compare() {
    for (args, waited) in [
        (&["--filters", "afcf-plus"][..], 3),
        (&["--filters", "afcf,ekf,vqf-py"][..], 5),
    ] {
        let g = graph(args);
        let ingest = g.last().unwrap();
        assert_eq!(ingest.name, "margbus-ingest");
        let at = ingest
            .args
            .iter()
            .position(|a| a == "--wait-subscribers")
            .unwrap();
        assert_eq!(ingest.args[at + 1], waited.to_string(), "{args:?}");
        let again = ingest.restart_args.as_ref().unwrap();
        assert_eq!(
            again[again
                .iter()
                .position(|a| a == "--wait-subscribers")
                .unwrap()
                + 1],
            "0"
        );
        assert!(
            ingest
                .args
                .ends_with(&["sim".into(), "--rate-hz".into(), "2000".into()]),
            "{:?}",
            ingest.args
        );
    }
}

#[test]
fn the_controller_stops_first_and_the_logger_last() {
    let g = graph(&[
        "--filters",
        "afcf,ekf",
        "--mavlink",
        "udpout:127.0.0.1:14550",
        "--viz",
        "8765",
    ]);
    let rank = |n: &str| g.iter().find(|s| s.name == n).unwrap().stop_rank;
    let ranks: Vec<u8> = [
        "margbus-controller",
        "margbus-ingest",
        "margbus-estimator",
        "margbus-compare",
        "margbus-mavlink",
        "margbus-viz",
        "margbus-logger",
    ]
    .iter()
    .map(|n| rank(n))
    .collect();
    assert!(ranks.windows(2).all(|w| w[0] < w[1]), "{ranks:?}");
    assert!(g
        .iter()
        .all(|s| s.args.windows(2).any(|w| w == ["--domain", "dom"])));
}
