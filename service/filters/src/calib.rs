//! Quick MARG calibration (SPEC §3, corrections C12–C14): six-face accelerometer, gyro bias
//! from the static windows, magnetometer ellipsoid least squares, and the face-by-face
//! sequencing of §3.4 as a pure state machine. No allocation: the magnetometer samples of the
//! turns go into a buffer whose capacity is a const parameter of [`Session`].

use crate::math::{self, DEG};
use crate::quat::Vec3;
use nalgebra::{Matrix3, SMatrix, SVector, SymmetricEigen};
use serde::{Deserialize, Serialize};

/// Why a calibration was refused.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CalibError {
    /// Not every face was seen; the mask has bit `Face::index()` set for each one present.
    MissingFaces {
        /// Bit `Face::index()` set for each face present.
        present_mask: u8,
    },
    /// The six face means give a singular sensitivity matrix.
    SingularAccel,
    /// A gyro bias component exceeds the datasheet limit (rad/s).
    GyroBiasTooLarge {
        /// The estimate, rad/s.
        bias: [f64; 3],
        /// The limit, rad/s.
        limit: f64,
    },
    /// No static window was pooled for the gyro bias.
    NoStaticWindow,
    /// Fewer magnetometer samples than the fit needs.
    TooFewMagSamples {
        /// Samples taken.
        got: usize,
        /// Samples the fit needs.
        need: usize,
    },
    /// The least-squares system is rank deficient (poor orientation coverage).
    MagDegenerate,
    /// `M` has a non-positive eigenvalue: the data is not an ellipsoid (poor coverage).
    NotAnEllipsoid {
        /// The eigenvalues of `M`.
        eigenvalues: [f64; 3],
    },
    /// Fit residual `std(|h|)/B_ref` above the limit.
    MagResidualTooHigh {
        /// The residual.
        residual: f64,
        /// The limit.
        limit: f64,
    },
    /// Ratio of the longest to the shortest ellipsoid radius above the limit.
    RadiiRatioTooHigh {
        /// The ratio.
        ratio: f64,
        /// The limit.
        limit: f64,
    },
    /// Condition number of the (conditioned) design matrix above the limit.
    IllConditioned {
        /// The condition number.
        cond: f64,
        /// The limit.
        limit: f64,
    },
    /// The session's magnetometer buffer filled up before the turns were complete.
    MagBufferFull {
        /// The buffer's capacity, samples.
        capacity: usize,
    },
}

impl core::fmt::Display for CalibError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CalibError::MissingFaces { present_mask } => {
                write!(f, "faces missing:")?;
                for face in Face::ALL {
                    if present_mask & (1 << face.index()) == 0 {
                        write!(f, " {}", face.name())?;
                    }
                }
                Ok(())
            }
            CalibError::SingularAccel => write!(f, "accelerometer sensitivity matrix is singular"),
            CalibError::GyroBiasTooLarge { bias, limit } => write!(
                f,
                "gyro bias ({:.3}, {:.3}, {:.3}) deg/s exceeds the limit {:.3} deg/s",
                bias[0] / DEG,
                bias[1] / DEG,
                bias[2] / DEG,
                limit / DEG
            ),
            CalibError::NoStaticWindow => write!(f, "no static window for the gyro bias"),
            CalibError::TooFewMagSamples { got, need } => {
                write!(
                    f,
                    "{got} magnetometer samples, the fit needs at least {need}"
                )
            }
            CalibError::MagDegenerate => write!(
                f,
                "magnetometer data is rank deficient: turn the unit through more orientations"
            ),
            CalibError::NotAnEllipsoid { eigenvalues } => write!(
                f,
                "magnetometer data is not an ellipsoid (eigenvalues {:.3e}, {:.3e}, {:.3e}): \
                 poor orientation coverage",
                eigenvalues[0], eigenvalues[1], eigenvalues[2]
            ),
            CalibError::MagResidualTooHigh { residual, limit } => write!(
                f,
                "magnetometer fit residual {:.2} % above the limit {:.2} %",
                residual * 100.0,
                limit * 100.0
            ),
            CalibError::RadiiRatioTooHigh { ratio, limit } => {
                write!(
                    f,
                    "ellipsoid radii ratio {ratio:.2} above the limit {limit:.2}"
                )
            }
            CalibError::IllConditioned { cond, limit } => {
                write!(
                    f,
                    "design matrix condition number {cond:.3e} above {limit:.3e}"
                )
            }
            CalibError::MagBufferFull { capacity } => {
                write!(f, "magnetometer buffer full ({capacity} samples)")
            }
        }
    }
}

// ---- statistics ----------------------------------------------------------------------------

/// Running mean and variance per axis (Welford).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Stats3 {
    n: u64,
    mean: Vec3,
    m2: Vec3,
}

impl Stats3 {
    /// Adds one sample (Welford: one pass, no buffer).
    pub fn push(&mut self, x: &Vec3) {
        self.n += 1;
        let d = x - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d.component_mul(&(x - self.mean));
    }
    /// Samples added.
    pub fn count(&self) -> u64 {
        self.n
    }
    /// Mean per axis (0 before the first sample).
    pub fn mean(&self) -> Vec3 {
        self.mean
    }
    /// Sample standard deviation per axis (0 for fewer than 2 samples).
    pub fn std(&self) -> Vec3 {
        if self.n < 2 {
            return Vec3::zeros();
        }
        (self.m2 / (self.n - 1) as f64).map(math::sqrt)
    }
}

// ---- faces ---------------------------------------------------------------------------------

/// One of the six faces: `axis` (0 = x, 1 = y, 2 = z) pointing up (`up = true`, specific force
/// +g along the axis) or down.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Face {
    /// The axis: 0 = x, 1 = y, 2 = z.
    pub axis: u8,
    /// The axis points up (specific force +g along it).
    pub up: bool,
}

impl Face {
    /// The six faces, in `index()` order: +X, −X, +Y, −Y, +Z, −Z.
    pub const ALL: [Face; 6] = [
        Face { axis: 0, up: true },
        Face { axis: 0, up: false },
        Face { axis: 1, up: true },
        Face { axis: 1, up: false },
        Face { axis: 2, up: true },
        Face { axis: 2, up: false },
    ];

    /// Position in [`Face::ALL`], 0 to 5.
    pub fn index(self) -> usize {
        2 * self.axis as usize + (!self.up) as usize
    }

    /// `+X`, `-X`, … for an operator.
    pub fn name(self) -> &'static str {
        ["+X", "-X", "+Y", "-Y", "+Z", "-Z"][self.index()]
    }

    /// Unit vector of the axis that points up, in body axes.
    pub fn up_body(self) -> Vec3 {
        let mut v = Vec3::zeros();
        v[self.axis as usize] = if self.up { 1.0 } else { -1.0 };
        v
    }
}

/// Thresholds of the face and stillness tests (SPEC §3.1 step 1, §3.2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Thresholds {
    /// Gravity in accelerometer units.
    pub g: f64,
    /// Face tolerance `Delta_a` in accelerometer units (must exceed scale/misalignment errors).
    pub delta_a: f64,
    /// Per-axis accelerometer std below which a window is still (about 5x the noise std).
    pub sigma_still: f64,
    /// Per-axis gyro std below which a window is still, rad/s.
    pub sigma_g_still: f64,
    /// Datasheet gyro bias limit, rad/s.
    pub gyro_bias_max: f64,
}

impl Default for Thresholds {
    fn default() -> Self {
        Thresholds {
            g: 9.80665,
            delta_a: 0.1 * 9.80665,
            sigma_still: 0.2,
            sigma_g_still: 0.5 * DEG,
            gyro_bias_max: 5.0 * DEG,
        }
    }
}

/// SPEC §3.1 step 1 (corrected P-1): which face a still window's mean shows, if any.
pub fn classify_face(mean: &Vec3, th: &Thresholds) -> Option<Face> {
    let mut found = None;
    for i in 0..3 {
        let others_small = (0..3)
            .filter(|&j| j != i)
            .all(|j| mean[j].abs() <= th.delta_a);
        if (mean[i].abs() - th.g).abs() <= th.delta_a && others_small {
            if found.is_some() {
                return None;
            }
            found = Some(Face {
                axis: i as u8,
                up: mean[i] > 0.0,
            });
        }
    }
    found
}

/// `true` when a window's accelerometer and gyro spreads are below the stillness limits and
/// the mean rate is no more than a gyro bias can be. (The spreads alone pass a steady turn
/// about the vertical: constant rate, constant specific force. Measured on the simulated
/// session: a 90 °/s turn was accepted as a still face.)
pub fn is_still(acc: &Stats3, gyro: &Stats3, th: &Thresholds) -> bool {
    acc.std().iter().all(|&s| s < th.sigma_still)
        && gyro.std().iter().all(|&s| s < th.sigma_g_still)
        && gyro.mean().iter().all(|m| m.abs() < th.gyro_bias_max)
}

// ---- accelerometer -------------------------------------------------------------------------

/// Accelerometer calibration: forward model `raw = S f + b`, correction `f = K raw − B`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AccelCalibration {
    /// Sensitivity (scale and misalignment) of the forward model.
    pub s: Matrix3<f64>,
    /// Bias of the forward model, accelerometer units.
    pub b: Vec3,
    /// Correction matrix, `S⁻¹`.
    pub k: Matrix3<f64>,
    /// Correction offset, `S⁻¹ b`.
    pub b_corr: Vec3,
}

impl AccelCalibration {
    /// No correction: `f = raw`.
    pub fn identity() -> Self {
        AccelCalibration {
            s: Matrix3::identity(),
            b: Vec3::zeros(),
            k: Matrix3::identity(),
            b_corr: Vec3::zeros(),
        }
    }

    /// The corrected specific force of a raw reading.
    pub fn apply(&self, raw: &Vec3) -> Vec3 {
        self.k * raw - self.b_corr
    }
}

/// SPEC §3.1 steps 2–4 (corrected P-3): `u[j]`, `d[j]` are the mean readings with axis j up
/// and down; `g` is gravity in the same units.
pub fn solve_six_face(
    u: &[Vec3; 3],
    d: &[Vec3; 3],
    g: f64,
) -> Result<AccelCalibration, CalibError> {
    let mut s = Matrix3::zeros();
    let mut b = Vec3::zeros();
    for j in 0..3 {
        s.set_column(j, &((u[j] - d[j]) / (2.0 * g)));
        b += (u[j] + d[j]) / 2.0;
    }
    b /= 3.0;
    let k = s.try_inverse().ok_or(CalibError::SingularAccel)?;
    if !k.iter().all(|v| v.is_finite()) {
        return Err(CalibError::SingularAccel);
    }
    Ok(AccelCalibration {
        s,
        b,
        k,
        b_corr: k * b,
    })
}

// ---- gyroscope -----------------------------------------------------------------------------

/// Gyro bias pooled over static windows (SPEC §3.2).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GyroBias {
    sum: Vec3,
    n: u64,
}

impl GyroBias {
    /// Adds a static window (its mean and sample count).
    pub fn add_window(&mut self, window: &Stats3) {
        self.sum += window.mean() * window.count() as f64;
        self.n += window.count();
    }

    /// The pooled bias, refused if a component exceeds `limit` (rad/s) or no window was added.
    pub fn finish(&self, limit: f64) -> Result<Vec3, CalibError> {
        if self.n == 0 {
            return Err(CalibError::NoStaticWindow);
        }
        let b = self.sum / self.n as f64;
        if b.iter().any(|v| !(v.abs() <= limit)) {
            return Err(CalibError::GyroBiasTooLarge {
                bias: [b.x, b.y, b.z],
                limit,
            });
        }
        Ok(b)
    }
}

// ---- magnetometer --------------------------------------------------------------------------

/// Acceptance limits of the ellipsoid fit (SPEC §3.3 step 7).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EllipsoidLimits {
    /// Largest accepted `std(|h|)/B_ref`.
    pub max_residual: f64,
    /// Largest accepted ratio of ellipsoid radii (soft iron is a few percent).
    pub max_radii_ratio: f64,
    /// Largest accepted condition number of the conditioned design matrix.
    pub max_cond: f64,
    /// Fewest samples accepted.
    pub min_samples: usize,
}

impl Default for EllipsoidLimits {
    fn default() -> Self {
        EllipsoidLimits {
            max_residual: 0.01,
            max_radii_ratio: 1.5,
            max_cond: 1e6,
            min_samples: 50,
        }
    }
}

/// Fit quality figures.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MagQuality {
    /// `std(|h|)/B_ref` over the fitted samples.
    pub residual: f64,
    /// Longest over shortest ellipsoid radius.
    pub radii_ratio: f64,
    /// Condition number of the conditioned design matrix.
    pub cond: f64,
    /// Samples fitted.
    pub samples: usize,
}

/// Magnetometer calibration: `h = W (raw − c)`, with `|h| = m0` on the fitted data.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MagCalibration {
    /// Soft-iron correction (symmetric).
    pub w: Matrix3<f64>,
    /// Hard-iron offset, raw units.
    pub c: Vec3,
    /// Reference magnitude `B_ref` (the AFCF's `m0`).
    pub m0: f64,
    /// How well the fit holds.
    pub quality: MagQuality,
}

impl MagCalibration {
    /// The corrected field of a raw reading.
    pub fn apply(&self, raw: &Vec3) -> Vec3 {
        self.w * (raw - self.c)
    }
}

/// SPEC §3.3: ellipsoid least squares on `samples` (raw magnetometer readings), normalised to
/// `b_ref`. Linear least squares by Givens QR, row by row; quality checked against `limits`.
pub fn fit_ellipsoid(
    samples: &[Vec3],
    b_ref: f64,
    limits: &EllipsoidLimits,
) -> Result<MagCalibration, CalibError> {
    let n = samples.len();
    if n < limits.min_samples.max(9) {
        return Err(CalibError::TooFewMagSamples {
            got: n,
            need: limits.min_samples.max(9),
        });
    }
    // 1. condition
    let mu = samples.iter().fold(Vec3::zeros(), |a, x| a + x) / n as f64;
    let s = samples.iter().map(|x| (x - mu).amax()).fold(0.0, f64::max);
    if !(s > 0.0 && s.is_finite()) {
        return Err(CalibError::MagDegenerate);
    }
    // 2. D v = 1 by Givens QR of [D | 1]
    let mut r = SMatrix::<f64, 9, 10>::zeros();
    for x in samples {
        let p = (x - mu) / s;
        let mut row = [
            p.x * p.x,
            p.y * p.y,
            p.z * p.z,
            2.0 * p.x * p.y,
            2.0 * p.x * p.z,
            2.0 * p.y * p.z,
            2.0 * p.x,
            2.0 * p.y,
            2.0 * p.z,
            1.0,
        ];
        for i in 0..9 {
            if row[i] == 0.0 {
                continue;
            }
            let (a, b) = (r[(i, i)], row[i]);
            let rho = math::sqrt(a * a + b * b);
            let (c, sn) = (a / rho, b / rho);
            for j in i..10 {
                let (rij, xj) = (r[(i, j)], row[j]);
                r[(i, j)] = c * rij + sn * xj;
                row[j] = -sn * rij + c * xj;
            }
        }
    }
    let rr: SMatrix<f64, 9, 9> = r.fixed_view::<9, 9>(0, 0).into_owned();
    let sv = rr.singular_values();
    let (smax, smin) = (sv.max(), sv.min());
    if !(smin > 1e-12 * smax) {
        return Err(CalibError::MagDegenerate);
    }
    let cond = smax / smin;
    let rhs: SVector<f64, 9> = r.fixed_view::<9, 1>(0, 9).into_owned();
    let v = rr
        .solve_upper_triangular(&rhs)
        .ok_or(CalibError::MagDegenerate)?;
    // 3. M, n; eigenvalue check
    let m = Matrix3::new(v[0], v[3], v[4], v[3], v[1], v[5], v[4], v[5], v[2]);
    let nv = Vec3::new(v[6], v[7], v[8]);
    let eig = SymmetricEigen::new(m);
    let ev = eig.eigenvalues;
    if !ev.iter().all(|&l| l > 0.0) {
        return Err(CalibError::NotAnEllipsoid {
            eigenvalues: [ev[0], ev[1], ev[2]],
        });
    }
    // 4. centre and normalisation
    let m_inv = m.try_inverse().ok_or(CalibError::MagDegenerate)?;
    let cx = -(m_inv * nv);
    let k = 1.0 + cx.dot(&(m * cx));
    if !(k > 0.0) {
        return Err(CalibError::NotAnEllipsoid {
            eigenvalues: [ev[0], ev[1], ev[2]],
        });
    }
    // 5. symmetric square root of Q = M / k
    let l = ev / k;
    let wn = eig.eigenvectors
        * Matrix3::from_diagonal(&l.map(math::sqrt))
        * eig.eigenvectors.transpose();
    // 6. back to sensor units
    let c = mu + s * cx;
    let w = wn * (b_ref / s);
    let radii_ratio = math::sqrt(l.max() / l.min());
    // 7. quality
    let mut st = (0.0, 0.0);
    for x in samples {
        let h = (w * (x - c)).norm();
        st.0 += h;
        st.1 += h * h;
    }
    let mean = st.0 / n as f64;
    let residual = math::sqrt((st.1 / n as f64 - mean * mean).max(0.0)) / b_ref;
    let cal = MagCalibration {
        w,
        c,
        m0: b_ref,
        quality: MagQuality {
            residual,
            radii_ratio,
            cond,
            samples: n,
        },
    };
    if cond > limits.max_cond {
        return Err(CalibError::IllConditioned {
            cond,
            limit: limits.max_cond,
        });
    }
    if residual > limits.max_residual {
        return Err(CalibError::MagResidualTooHigh {
            residual,
            limit: limits.max_residual,
        });
    }
    if radii_ratio > limits.max_radii_ratio {
        return Err(CalibError::RadiiRatioTooHigh {
            ratio: radii_ratio,
            limit: limits.max_radii_ratio,
        });
    }
    Ok(cal)
}

// ---- sequencing (SPEC §3.4) ---------------------------------------------------------------

/// Session configuration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SessionConfig {
    /// Stillness and face thresholds.
    pub thresholds: Thresholds,
    /// Limits the magnetometer fit must meet.
    pub ellipsoid: EllipsoidLimits,
    /// Length of a static face window, s.
    pub window_s: f64,
    /// Rotation about the vertical required on each face, rad.
    pub turn_rad: f64,
    /// Magnitude the magnetometer is normalised to (`B_ref`, the AFCF's `m0`).
    pub b_ref: f64,
}

impl Default for SessionConfig {
    fn default() -> Self {
        SessionConfig {
            thresholds: Thresholds::default(),
            ellipsoid: EllipsoidLimits::default(),
            window_s: 1.5,
            turn_rad: 360.0 * DEG,
            b_ref: 1.0,
        }
    }
}

/// The full result.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Accelerometer correction.
    pub accel: AccelCalibration,
    /// Gyro bias, rad/s: `w = w_raw − gyro_bias`.
    pub gyro_bias: Vec3,
    /// Magnetometer correction.
    pub mag: MagCalibration,
    /// Largest accelerometer residual `| |f| − g |` over the six face means, after correction
    /// (accelerometer units).
    pub accel_residual: f64,
}

/// What one sample did to the session: for an operator display.
// `Complete` carries the whole result by value: a no-alloc crate cannot box it, and the
// event is returned, not stored, so its size costs one copy per sample at most.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Event {
    /// Waiting for a still face; `progress` of the window in [0, 1).
    Collecting {
        /// Fraction of the window collected, 0 to 1.
        progress: f64,
    },
    /// The window was not still: hold the unit steady.
    NotStill,
    /// Still, but no face is level within `delta_a`.
    NotAFace,
    /// This face was already accepted: turn to another one.
    FaceAlreadySeen(Face),
    /// Face accepted; now turn about the vertical.
    FaceAccepted(Face),
    /// Turning on `face`: degrees covered so far.
    Turning {
        /// The face held.
        face: Face,
        /// Degrees turned about the vertical so far.
        degrees: f64,
    },
    /// The turn on `face` is complete; `faces_done` of 6.
    TurnComplete {
        /// The face held.
        face: Face,
        /// Faces complete, of 6.
        faces_done: usize,
    },
    /// All six faces and turns are in: the solved calibration or the reason it was refused.
    Complete(Result<Calibration, CalibError>),
    /// Nothing more to do (after `Complete`).
    Finished,
}

#[derive(Clone, Copy, Debug)]
enum Phase {
    WaitFace,
    Turn { face: Face, angle: f64, bias: Vec3 },
    Done,
}

/// SPEC §3.4 state machine: `WAIT_FACE → face window → MAG_TURN → next face … → solve`.
/// `N` is the magnetometer buffer's capacity (about 200 samples per turn suffice).
#[derive(Clone, Debug)]
pub struct Session<const N: usize> {
    cfg: SessionConfig,
    phase: Phase,
    acc: Stats3,
    gyro: Stats3,
    elapsed: f64,
    up: [Option<Vec3>; 3],
    down: [Option<Vec3>; 3],
    bias: GyroBias,
    mag: [Vec3; N],
    mag_len: usize,
    overflow: bool,
}

impl<const N: usize> Session<N> {
    /// A session waiting for its first face.
    pub fn new(cfg: SessionConfig) -> Self {
        Session {
            cfg,
            phase: Phase::WaitFace,
            acc: Stats3::default(),
            gyro: Stats3::default(),
            elapsed: 0.0,
            up: [None; 3],
            down: [None; 3],
            bias: GyroBias::default(),
            mag: [Vec3::zeros(); N],
            mag_len: 0,
            overflow: false,
        }
    }

    /// Bit mask of the accepted faces (bit `Face::index()`).
    pub fn faces_mask(&self) -> u8 {
        let mut m = 0;
        for f in Face::ALL {
            if self.face_mean(f).is_some() {
                m |= 1 << f.index();
            }
        }
        m
    }

    /// Faces not yet accepted.
    pub fn missing_faces(&self) -> impl Iterator<Item = Face> + '_ {
        Face::ALL
            .into_iter()
            .filter(|f| self.face_mean(*f).is_none())
    }

    fn face_mean(&self, f: Face) -> Option<Vec3> {
        if f.up {
            self.up[f.axis as usize]
        } else {
            self.down[f.axis as usize]
        }
    }

    /// The magnetometer samples collected so far.
    pub fn mag_samples(&self) -> &[Vec3] {
        &self.mag[..self.mag_len]
    }

    fn restart_window(&mut self) {
        self.acc = Stats3::default();
        self.gyro = Stats3::default();
        self.elapsed = 0.0;
    }

    /// Feeds one raw sample (gyro rad/s, accelerometer and magnetometer in sensor units) and
    /// its interval `dt` (s).
    pub fn push(&mut self, gyro: &Vec3, accel: &Vec3, mag: &Vec3, dt: f64) -> Event {
        if !(dt.is_finite() && dt > 0.0) {
            return Event::Collecting { progress: 0.0 };
        }
        match self.phase {
            Phase::Done => Event::Finished,
            Phase::WaitFace => {
                self.acc.push(accel);
                self.gyro.push(gyro);
                self.elapsed += dt;
                if self.elapsed < self.cfg.window_s {
                    return Event::Collecting {
                        progress: self.elapsed / self.cfg.window_s,
                    };
                }
                let th = &self.cfg.thresholds;
                let event = if !is_still(&self.acc, &self.gyro, th) {
                    Event::NotStill
                } else {
                    match classify_face(&self.acc.mean(), th) {
                        None => Event::NotAFace,
                        Some(face) if self.face_mean(face).is_some() => {
                            Event::FaceAlreadySeen(face)
                        }
                        Some(face) => {
                            let mean = Some(self.acc.mean());
                            if face.up {
                                self.up[face.axis as usize] = mean;
                            } else {
                                self.down[face.axis as usize] = mean;
                            }
                            self.bias.add_window(&self.gyro);
                            self.phase = Phase::Turn {
                                face,
                                angle: 0.0,
                                bias: self.gyro.mean(),
                            };
                            Event::FaceAccepted(face)
                        }
                    }
                };
                self.restart_window();
                event
            }
            Phase::Turn { face, angle, bias } => {
                if self.mag_len < N {
                    self.mag[self.mag_len] = *mag;
                    self.mag_len += 1;
                } else {
                    self.overflow = true;
                }
                // rotation about the vertical: the face's up axis, in body axes
                let angle = angle + (gyro - bias).dot(&face.up_body()) * dt;
                if angle.abs() < self.cfg.turn_rad {
                    self.phase = Phase::Turn { face, angle, bias };
                    return Event::Turning {
                        face,
                        degrees: angle.abs() / DEG,
                    };
                }
                let faces_done = self.faces_mask().count_ones() as usize;
                if faces_done < 6 {
                    self.phase = Phase::WaitFace;
                    return Event::TurnComplete { face, faces_done };
                }
                self.phase = Phase::Done;
                Event::Complete(self.solve())
            }
        }
    }

    /// Solves with what has been collected (refused if anything is missing).
    pub fn solve(&self) -> Result<Calibration, CalibError> {
        if self.overflow {
            return Err(CalibError::MagBufferFull { capacity: N });
        }
        let mask = self.faces_mask();
        let (u, d) = match (self.up, self.down) {
            ([Some(u0), Some(u1), Some(u2)], [Some(d0), Some(d1), Some(d2)]) => {
                ([u0, u1, u2], [d0, d1, d2])
            }
            _ => return Err(CalibError::MissingFaces { present_mask: mask }),
        };
        let th = &self.cfg.thresholds;
        let accel = solve_six_face(&u, &d, th.g)?;
        let accel_residual = u
            .iter()
            .chain(d.iter())
            .map(|m| (accel.apply(m).norm() - th.g).abs())
            .fold(0.0, f64::max);
        let gyro_bias = self.bias.finish(th.gyro_bias_max)?;
        let mag = fit_ellipsoid(self.mag_samples(), self.cfg.b_ref, &self.cfg.ellipsoid)?;
        Ok(Calibration {
            accel,
            gyro_bias,
            mag,
            accel_residual,
        })
    }
}
