//! The example configurations in deploy/config are accepted by their processes.

use margbus_tests::bin;
use std::path::PathBuf;

#[test]
fn every_example_config_is_accepted() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../deploy/config");
    for (file, process) in [
        ("ingest.toml", "margbus-ingest"),
        ("ingest-icm42688.toml", "margbus-ingest"),
        ("estimator.toml", "margbus-estimator"),
        ("logger.toml", "margbus-logger"),
        ("controller.toml", "margbus-controller"),
        ("bridge.toml", "margbus-bridge"),
        ("mavlink.toml", "margbus-mavlink"),
        ("viz.toml", "margbus-viz"),
    ] {
        let out = std::process::Command::new(bin(process))
            .args([
                "--config",
                dir.join(file).to_str().unwrap(),
                "--print-config",
            ])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{file}: {err}");
        assert!(
            String::from_utf8_lossy(&out.stdout).contains("domain = \"margbus\""),
            "{file}"
        );
    }
}

#[test]
fn the_example_filter_parameters_build_every_filter() {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../deploy/config/filter-params.toml");
    for kind in margbus_estimator::FilterKind::all() {
        margbus_estimator::build_filter(kind, Some(&p)).unwrap_or_else(|e| panic!("{kind:?}: {e}"));
    }
}
