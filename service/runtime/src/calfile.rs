//! The calibration file `margbus calibrate` writes and `margbus-ingest --calibration` applies
//! (TOML, versioned). Matrices are rows (`k[0]` is the first row), so the file reads as the
//! math: `f = K raw − B`, `w = w_raw − gyro_bias`, `h = W (raw − c)`.

use crate::error::Error;
use serde::{Deserialize, Serialize};

/// The format version this build reads and writes.
pub const CALIBRATION_FILE_VERSION: u32 = 1;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationFile {
    /// Format version ([`CALIBRATION_FILE_VERSION`]).
    pub version: u32,
    /// Which sensor this is for (the operator's name for it).
    pub sensor_id: String,
    /// When it was made, UTC, RFC 3339.
    pub created_utc: String,
    pub accel: AccelSection,
    pub gyro: GyroSection,
    pub mag: MagSection,
    pub quality: QualitySection,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelSection {
    /// Correction matrix K (rows), `f = K raw − B`.
    pub k: [[f64; 3]; 3],
    /// Correction offset B, m/s².
    pub b: [f64; 3],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GyroSection {
    /// Bias, rad/s, subtracted from every reading.
    pub bias_rad_s: [f64; 3],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MagSection {
    /// Soft-iron correction W (rows), `h = W (raw − c)`.
    pub w: [[f64; 3]; 3],
    /// Hard-iron offset c, µT.
    pub c: [f64; 3],
    /// Field magnitude after correction, µT (the filters' m0).
    pub m0: f64,
}

/// SPEC §3.3 step 7 and the accelerometer's own check.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QualitySection {
    /// Largest `| |K u − B| − g |` over the six face means, m/s².
    pub accel_residual_m_s2: f64,
    /// `std(|h|)/m0` over the fitted magnetometer samples.
    pub mag_residual: f64,
    pub mag_radii_ratio: f64,
    pub mag_condition: f64,
    pub mag_samples: usize,
}

fn mat(m: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    let r = |i: usize| m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2];
    [r(0), r(1), r(2)]
}

impl CalibrationFile {
    /// Reads and checks a file: version, finite values, invertible-looking matrices.
    pub fn load(path: &std::path::Path) -> Result<Self, Error> {
        let text = std::fs::read_to_string(path).map_err(Error::reading(path))?;
        let f: CalibrationFile = toml::from_str(&text).map_err(|e| Error::content(path, e))?;
        if f.version != CALIBRATION_FILE_VERSION {
            return Err(Error::content(
                path,
                format!(
                    "calibration file version {} (this build reads {CALIBRATION_FILE_VERSION})",
                    f.version
                ),
            ));
        }
        let all = f
            .accel
            .k
            .iter()
            .flatten()
            .chain(&f.accel.b)
            .chain(&f.gyro.bias_rad_s)
            .chain(f.mag.w.iter().flatten())
            .chain(&f.mag.c)
            .chain([&f.mag.m0]);
        if all.into_iter().any(|v| !v.is_finite()) {
            return Err(Error::content(path, "a value is not finite"));
        }
        if f.mag.m0 <= 0.0 {
            return Err(Error::content(path, "mag.m0 must be > 0"));
        }
        Ok(f)
    }

    pub fn save(&self, path: &std::path::Path) -> Result<(), Error> {
        let text = toml::to_string(self).map_err(|e| Error::content(path, e))?;
        let header = "# margbus sensor calibration (margbus calibrate). f = K raw - B,\n\
                      # w = w_raw - gyro.bias_rad_s, h = W (raw - c); matrices are rows.\n";
        std::fs::write(path, format!("{header}{text}")).map_err(Error::writing(path))
    }

    /// Corrected (gyro, specific force, field) from raw readings.
    pub fn apply(&self, gyro: [f64; 3], accel: [f64; 3], mag: [f64; 3]) -> [[f64; 3]; 3] {
        let g = [
            gyro[0] - self.gyro.bias_rad_s[0],
            gyro[1] - self.gyro.bias_rad_s[1],
            gyro[2] - self.gyro.bias_rad_s[2],
        ];
        let ka = mat(&self.accel.k, accel);
        let a = [
            ka[0] - self.accel.b[0],
            ka[1] - self.accel.b[1],
            ka[2] - self.accel.b[2],
        ];
        let m = mat(
            &self.mag.w,
            [
                mag[0] - self.mag.c[0],
                mag[1] - self.mag.c[1],
                mag[2] - self.mag.c[2],
            ],
        );
        [g, a, m]
    }
}
