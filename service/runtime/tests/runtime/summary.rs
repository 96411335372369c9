//! The processes' summaries read back as their types, and a wrong file is refused by name.

use margbus_runtime::summary::*;

#[test]
fn a_summary_reads_back_what_was_written() {
    let dir = std::env::temp_dir().join(format!("margbus-summary-{}", std::process::id()));
    let mut e = Estimator {
        name: "afcf-plus".into(),
        attitudes_published: 7,
        ..Default::default()
    };
    e.latency_ns.insert(
        "filter_compute".into(),
        Latency {
            p50: 400,
            count: 7,
            ..Default::default()
        },
    );
    e.write(&dir, "afcf-plus").unwrap();
    assert!(dir.join("estimator_afcf-plus.json").exists());
    assert_eq!(Estimator::read(&dir, "afcf-plus").unwrap(), e);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_file_of_another_process_is_refused_with_its_name() {
    let dir = std::env::temp_dir().join(format!("margbus-summary-x-{}", std::process::id()));
    Viz::default().write(&dir, "").unwrap();
    std::fs::rename(dir.join("viz.json"), dir.join("logger.json")).unwrap();
    let err = Logger::read(&dir, "").unwrap_err().to_string();
    assert!(
        err.contains("logger.json") && err.contains("marg_rows"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
