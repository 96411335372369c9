//! margbus-bench: evaluation harnesses shared by `margbus-eval`, the accuracy tests and the
//! benchmarks.

pub mod eval;
pub mod simeval;

use margbus_filters::{afcf, ekf, Afcf, AttitudeFilter, Ekf, ParamError};
use std::path::PathBuf;

/// The filters margbus ships, by their command-line names.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum FilterKind {
    /// AFCF (Li et al. 2017) with margbus's real-data defaults.
    Afcf,
    /// Plain FCF (Wu et al. 2016): AFCF without switching and adaptation, same gains.
    Fcf,
    /// The comparison EKF (SPEC §9), gated, two-vector init.
    Ekf,
}

impl FilterKind {
    pub const ALL: [FilterKind; 3] = [FilterKind::Afcf, FilterKind::Fcf, FilterKind::Ekf];

    pub fn name(self) -> &'static str {
        match self {
            FilterKind::Afcf => "afcf",
            FilterKind::Fcf => "fcf",
            FilterKind::Ekf => "ekf",
        }
    }

    /// The filter with its default parameters.
    pub fn build(self) -> Box<dyn AttitudeFilter> {
        self.build_with(afcf::Params::default(), ekf::Params::default())
            .expect("default parameters are valid")
    }

    /// The filter with the given AFCF/FCF or EKF parameters (the other set is unused).
    pub fn build_with(
        self,
        ap: afcf::Params,
        ep: ekf::Params,
    ) -> Result<Box<dyn AttitudeFilter>, ParamError> {
        Ok(match self {
            FilterKind::Afcf => Box::new(Afcf::new(ap)?),
            FilterKind::Fcf => Box::new(Afcf::new(ap.fcf())?),
            FilterKind::Ekf => Box::new(Ekf::new(ep)?),
        })
    }
}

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
