//! The filters a margbus estimator can run, by their command-line names.

use margbus_filters::{afcf, ekf, plus, Afcf, AttitudeFilter, Ekf, ParamError};

#[derive(
    Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum FilterKind {
    /// AFCF (Li et al. 2017) with margbus's real-data defaults.
    Afcf,
    /// Plain FCF (Wu et al. 2016): AFCF without switching and adaptation, same gains.
    Fcf,
    /// The comparison EKF (SPEC §9), gated, two-vector init.
    Ekf,
    /// The default: AFCF's first-sample start with a non-starving tilt correction,
    /// tracked-field heading and online gyro bias (docs/accuracy.md).
    AfcfPlus,
}

impl Default for FilterKind {
    /// `afcf-plus`: on real data (BROAD) it is 4× more accurate than `afcf` (README).
    fn default() -> Self {
        FilterKind::AfcfPlus
    }
}

impl FilterKind {
    pub const ALL: [FilterKind; 4] = [
        FilterKind::Afcf,
        FilterKind::Fcf,
        FilterKind::Ekf,
        FilterKind::AfcfPlus,
    ];

    pub fn name(self) -> &'static str {
        match self {
            FilterKind::Afcf => "afcf",
            FilterKind::Fcf => "fcf",
            FilterKind::Ekf => "ekf",
            FilterKind::AfcfPlus => "afcf-plus",
        }
    }

    /// The filter with its default parameters.
    pub fn build(self) -> Box<dyn AttitudeFilter + Send> {
        self.build_with(
            afcf::Params::default(),
            ekf::Params::default(),
            plus::Params::default(),
        )
        .expect("default parameters are valid")
    }

    /// The filter with the given AFCF/FCF, EKF or afcf-plus parameters (the others are
    /// unused).
    pub fn build_with(
        self,
        ap: afcf::Params,
        ep: ekf::Params,
        pp: plus::Params,
    ) -> Result<Box<dyn AttitudeFilter + Send>, ParamError> {
        Ok(match self {
            FilterKind::Afcf => Box::new(Afcf::new(ap)?),
            FilterKind::Fcf => Box::new(Afcf::new(ap.fcf())?),
            FilterKind::Ekf => Box::new(Ekf::new(ep)?),
            FilterKind::AfcfPlus => Box::new(plus::AfcfPlus::new(pp)?),
        })
    }
}
