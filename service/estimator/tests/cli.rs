//! The command line: help works, bad values are refused with exit code 2 and no panic; the
//! filter registry and the parameters file behind `--filter` and `--params`.

use margbus_estimator::{FilterKind, ParamsFile};
use std::process::Command;

#[macro_use]
#[path = "../../../tests/common/cli.rs"]
mod cli;

const BIN: &str = env!("CARGO_BIN_EXE_margbus-estimator");

command_line! {
    bin: BIN,
    help: &["afcf", "fcf", "ekf", "event", "timer", "poll", "--rt-priority", "--cpu"],
    first: &[],
    refused: &[
        (&["--rate-hz", "-5"], "--rate-hz"),
        (&["--name", "has space"], "--name"),
        (&["--name", "seventeen-chars-x"], "--name"),
        (&["--filter", "kalman"], "--filter"),
        (&["--mode", "fast"], "--mode"),
        (&["--input-timeout-ms", "-1"], "--input-timeout-ms"),
        (&["--rt-priority", "many"], "--rt-priority"),
    ],
}

#[test]
fn filter_parameters_come_from_toml_and_bad_ones_are_named() {
    let dir = std::env::temp_dir().join(format!("margbus-fp-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    use margbus_estimator::filter::TableError;
    use margbus_estimator::{build_filter, FilterKind, ParamsError};
    let afcf = FilterKind::named("afcf").unwrap();
    let run = |text: &str| {
        let p = dir.join("p.toml");
        std::fs::write(&p, text).unwrap();
        build_filter(afcf, Some(&p)).map(|_| ())
    };
    assert!(run("[afcf]\nmu_a0 = 0.02\n").is_ok());
    let e = run("[afcf]\nmu_a = 0.02\n").unwrap_err();
    assert!(
        matches!(
            e,
            ParamsError::Table {
                table: "afcf",
                error: TableError::Keys(_),
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("mu_a"), "{e}");
    let e = run("[afcf]\nmu_a0 = 2.0\n").unwrap_err();
    assert!(
        matches!(&e, ParamsError::Table { error: TableError::Value(v), .. } if v.key == "mu_a0"),
        "{e}"
    );
    assert!(e.to_string().contains("`mu_a0` must be in (0, 1]"), "{e}");
    assert!(e.to_string().contains("p.toml: [afcf]"), "{e}");
    let e = run("[kalman]\n").unwrap_err();
    assert!(
        matches!(&e, ParamsError::UnknownTable { table, .. } if table == "kalman"),
        "{e}"
    );
    // the [ekf] table is checked whichever filter is built
    let e = run("[ekf]\nsigma_acc = -1\n").unwrap_err();
    assert!(
        e.to_string()
            .contains("[ekf] parameter `sigma_acc` must be finite and > 0"),
        "{e}"
    );
    // kept when the test fails, for a look; removed when it passes
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_config_files_are_refused_by_key_with_exit_code_2() {
    let dir = std::env::temp_dir().join(format!("margbus-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (text, flag, must_name) in [
        ("rate_hz = -5\n", "--config", "rate-hz"),
        ("unknown_key = 1\n", "--config", "unknown_key"),
        ("mode = 7\n", "--config", "mode"),
        ("[afcf]\nmu_a0 = 2.0\n", "--filter-params", "mu_a0"),
        ("[afcf]\ne1 = 0.3\ne2 = 0.1\n", "--filter-params", "e"),
    ] {
        let p = dir.join("bad.toml");
        std::fs::write(&p, text).unwrap();
        let out = Command::new(BIN)
            .args([flag, p.to_str().unwrap(), "--seconds", "0.1"])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{text:?}: {err}");
        assert!(err.contains(must_name), "{text:?}: {err}");
        assert!(
            !err.contains("panicked") && !err.contains("backtrace"),
            "{err}"
        );
    }
    // kept when the test fails, for a look; removed when it passes
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn every_name_is_registered_once_and_builds_with_its_defaults() {
    let names: Vec<&str> = FilterKind::all().map(FilterKind::name).collect();
    for (i, n) in names.iter().enumerate() {
        assert!(!names[..i].contains(n), "{n} twice");
        assert_eq!(FilterKind::named(n).unwrap().name(), *n);
        FilterKind::named(n).unwrap().build();
    }
    assert_eq!(FilterKind::default().name(), "afcf-plus");
}

#[test]
fn a_table_no_filter_reads_is_refused_with_the_tables_there_are() {
    let p = std::env::temp_dir().join(format!("margbus-params-{}.toml", std::process::id()));
    std::fs::write(&p, "[afcf_plus]\ntau_acc_s = 5.0\n").unwrap();
    let e = ParamsFile::load(&p).err().expect("refused").to_string();
    std::fs::remove_file(&p).unwrap();
    assert!(
        e.contains("[afcf_plus] is no filter's table") && e.contains("afcf-plus, afcf, ekf"),
        "{e}"
    );
}
