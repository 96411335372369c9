//! margbus-bench: evaluation harnesses shared by `margbus-eval`, the accuracy tests and the
//! benchmarks.

pub mod accuracy;
pub mod bridges;
pub mod cv;
pub mod eval;
pub mod iio;
pub mod latency;
pub mod peers;
pub mod plot;
pub mod simeval;
pub mod single;
pub mod soak;

use std::path::PathBuf;

pub use margbus_estimator::FilterKind;
/// Every harness's error: margbus's own (it names the file, topic, option or process it is
/// about), or a run that could not be finished and why.
pub use margbus_runtime::Error;

/// `../shared/data` beside the project root, or `MARGBUS_DATA`.
pub fn data_dir() -> PathBuf {
    if let Ok(d) = std::env::var("MARGBUS_DATA") {
        return PathBuf::from(d);
    }
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data")
}

/// The five BROAD trials in `../shared/data/broad`, by file stem.
pub const BROAD_TRIALS: [&str; 5] = [
    "01_undisturbed_slow_rotation_A",
    "07_undisturbed_fast_rotation_B",
    "16_undisturbed_fast_translation_B",
    "24_disturbed_tapping_A",
    "29_disturbed_stationary_magnet_B",
];
