//! The MARG simulator of SPEC §10, with ground truth.
//!
//! Truth is a ZYX Euler trajectory built from sinusoids; body rates come analytically from the
//! Euler-rate transform; the accelerometer sits on a lever arm, so swinging makes real dynamic
//! acceleration. Noise densities, gyro bias and its random walk, and the disturbance episodes
//! (A1, A2, M1, M2) are those of the spec. Units: rad/s, m/s² (specific force), µT
//! (50 µT = 500 mG field, 55° dip), s. Frames: body FRD, nav NED, `q` body → NED.

use margbus_filters::math::DEG;
use margbus_filters::{Quat, Vec3};
use std::f64::consts::TAU;

/// Standard gravity, m/s².
pub const G: f64 = 9.80665;

/// The motion played.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scenario {
    /// SPEC §10 swinging: roll 32.82 + 35 sin(2π 0.4t) + 10 sin(2π 1.1t) deg, and so on.
    Swing,
    /// Held still at the swing's initial attitude (32.82, 42.72, 5.07) deg.
    Rest,
    /// A steady 45 deg/s heading spin with gentle tilt (exercises hemisphere alignment).
    Spin,
}

/// Simulator configuration; `Default` is SPEC §10 at 100 Hz, clean (no disturbances).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimConfig {
    pub rate_hz: f64,
    pub scenario: Scenario,
    /// Lever arm of the accelerometer from the centre of rotation, body axes, m.
    pub lever_arm_m: Vec3,
    /// Sensor white noise and gyro bias random walk.
    pub noise: bool,
    /// Constant gyro bias (0.25, −0.20, 0.15) deg/s.
    pub gyro_bias: bool,
    /// The A1/A2/M1/M2 episodes.
    pub disturbances: bool,
    pub seed: u64,
    /// Field magnitude, µT, and dip, rad.
    pub field_ut: f64,
    pub dip_rad: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            rate_hz: 100.0,
            scenario: Scenario::Swing,
            lever_arm_m: Vec3::new(0.05, 0.03, -0.08),
            noise: true,
            gyro_bias: true,
            disturbances: false,
            seed: 1,
            field_ut: 50.0,
            dip_rad: 55.0 * DEG,
        }
    }
}

/// Noise densities of SPEC §10.
pub const GYRO_NOISE_DENSITY: f64 = 0.01 * DEG; // rad/s/√Hz
pub const GYRO_BIAS_WALK: f64 = 0.002 * DEG; // rad/s/√s
pub const ACCEL_NOISE_DENSITY: f64 = 400e-6 * G; // m/s²/√Hz
pub const MAG_NOISE_DENSITY: f64 = 0.02; // µT/√Hz (0.2 mG)

/// A disturbance episode: start, end (s), with 0.5 s raised-cosine edges inside the window.
#[derive(Clone, Copy, Debug)]
pub struct Episode {
    pub name: &'static str,
    pub start_s: f64,
    pub end_s: f64,
}

pub const EPISODES: [Episode; 4] = [
    Episode {
        name: "A1",
        start_s: 10.0,
        end_s: 13.0,
    },
    Episode {
        name: "A2",
        start_s: 16.0,
        end_s: 18.0,
    },
    Episode {
        name: "M1",
        start_s: 21.0,
        end_s: 24.0,
    },
    Episode {
        name: "M2",
        start_s: 27.0,
        end_s: 30.0,
    },
];

impl Episode {
    /// Window weight at `t`: 0 outside, 1 inside, raised-cosine edges of 0.5 s.
    pub fn weight(&self, t: f64) -> f64 {
        const EDGE: f64 = 0.5;
        if t <= self.start_s || t >= self.end_s {
            0.0
        } else if t < self.start_s + EDGE {
            0.5 - 0.5 * (std::f64::consts::PI * (t - self.start_s) / EDGE).cos()
        } else if t > self.end_s - EDGE {
            0.5 - 0.5 * (std::f64::consts::PI * (self.end_s - t) / EDGE).cos()
        } else {
            1.0
        }
    }
}

/// One simulated sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimSample {
    pub t_s: f64,
    pub gyro_rad_s: Vec3,
    pub accel_m_s2: Vec3,
    pub mag_ut: Vec3,
    /// True attitude, body → NED.
    pub q_true: Quat,
}

/// Euler angles (rad) and their first derivatives at `t`.
fn euler(scenario: Scenario, t: f64) -> ([f64; 3], [f64; 3]) {
    // Σ A sin(2π f t): value and derivative
    let s = |c: f64, terms: &[(f64, f64)]| {
        let mut v = c;
        let mut d = 0.0;
        for &(a, f) in terms {
            v += a * (TAU * f * t).sin();
            d += a * TAU * f * (TAU * f * t).cos();
        }
        (v * DEG, d * DEG)
    };
    let (r, p, y) = match scenario {
        Scenario::Swing => (
            s(32.82, &[(35.0, 0.4), (10.0, 1.1)]),
            s(42.72, &[(20.0, 0.3), (5.0, 0.9)]),
            s(5.07, &[(60.0, 0.15), (10.0, 0.7)]),
        ),
        Scenario::Rest => ((32.82 * DEG, 0.0), (42.72 * DEG, 0.0), (5.07 * DEG, 0.0)),
        Scenario::Spin => (
            s(10.0, &[(8.0, 0.3)]),
            s(-5.0, &[(6.0, 0.2)]),
            (5.07 * DEG + 45.0 * DEG * t, 45.0 * DEG),
        ),
    };
    ([r.0, p.0, y.0], [r.1, p.1, y.1])
}

/// True attitude and body rate (rad/s) at `t`, from the Euler-rate transform.
pub fn truth(scenario: Scenario, t: f64) -> (Quat, Vec3) {
    let ([r, p, y], [dr, dp, dy]) = euler(scenario, t);
    let q = Quat::from_euler(r, p, y);
    let w = Vec3::new(
        dr - dy * p.sin(),
        dp * r.cos() + dy * r.sin() * p.cos(),
        -dp * r.sin() + dy * r.cos() * p.cos(),
    );
    (q, w)
}

/// xoshiro256++ seeded through splitmix64, with Box–Muller normals: small, deterministic,
/// and the same on every platform (no dependency needed for a simulator's noise).
#[derive(Clone, Debug)]
pub struct Rng {
    s: [u64; 4],
    spare: Option<f64>,
}

impl Rng {
    pub fn new(seed: u64) -> Self {
        let mut z = seed;
        let mut next = || {
            z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut x = z;
            x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            x ^ (x >> 31)
        };
        Rng {
            s: [next(), next(), next(), next()],
            spare: None,
        }
    }

    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let r = (s[0].wrapping_add(s[3])).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        r
    }

    /// Uniform in (0, 1].
    pub fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        if let Some(v) = self.spare.take() {
            return v;
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        self.spare = Some(r * (TAU * u2).sin());
        r * (TAU * u2).cos()
    }

    pub fn normal3(&mut self, sigma: f64) -> Vec3 {
        Vec3::new(self.normal(), self.normal(), self.normal()) * sigma
    }
}

/// The simulator: an iterator of samples at `rate_hz`, from t = 0, without end.
#[derive(Clone, Debug)]
pub struct Simulator {
    cfg: SimConfig,
    k: u64,
    rng: Rng,
    bias_walk: Vec3,
}

impl Simulator {
    pub fn new(cfg: SimConfig) -> Self {
        Simulator {
            cfg,
            k: 0,
            rng: Rng::new(cfg.seed),
            bias_walk: Vec3::zeros(),
        }
    }

    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// Sample interval, s.
    pub fn dt(&self) -> f64 {
        1.0 / self.cfg.rate_hz
    }

    /// The reference field in NED, µT.
    pub fn field_ned(&self) -> Vec3 {
        let (b, d) = (self.cfg.field_ut, self.cfg.dip_rad);
        Vec3::new(b * d.cos(), 0.0, b * d.sin())
    }

    /// Linear acceleration (nav, m/s²) and field disturbance (nav, µT) at `t`.
    fn disturbance(&self, t: f64) -> (Vec3, Vec3) {
        if !self.cfg.disturbances {
            return (Vec3::zeros(), Vec3::zeros());
        }
        let b = self.cfg.field_ut;
        let m = self.field_ned() / b;
        let w = |i: usize| EPISODES[i].weight(t);
        let acc = w(0) * 0.4 * G * Vec3::new(0.6, 0.0, -0.8) + w(1) * 0.6 * G * Vec3::x();
        // M2: 0.4 B, at ~99° to the field so that |h| barely changes (e_m ≈ 0.016).
        let m2 = 0.4 * b * (-0.16 * m + (1.0f64 - 0.16 * 0.16).sqrt() * Vec3::y());
        let mag = w(2) * 0.5 * b * Vec3::new(0.0, 0.6, 0.8) + w(3) * m2;
        (acc, mag)
    }

    /// Sample `k` (deterministic given the seed and the samples before it).
    fn sample(&mut self) -> SimSample {
        let cfg = self.cfg;
        let dt = self.dt();
        let t = self.k as f64 * dt;
        let (q, w) = truth(cfg.scenario, t);
        // angular acceleration by a central difference of the analytic rate
        let hs = 1e-5;
        let wd = (truth(cfg.scenario, t + hs).1 - truth(cfg.scenario, t - hs).1) / (2.0 * hs);
        let r = cfg.lever_arm_m;
        let a_lever_b = wd.cross(&r) + w.cross(&w.cross(&r));
        let (a_dist_n, h_dist_n) = self.disturbance(t);
        let g_n = Vec3::new(0.0, 0.0, G);
        let f_b = a_lever_b + q.rotate_inv(&(a_dist_n - g_n));
        let h_b = q.rotate_inv(&(self.field_ned() + h_dist_n));
        let mut gyro = w;
        let (mut acc, mut mag) = (f_b, h_b);
        if cfg.gyro_bias {
            gyro += Vec3::new(0.25, -0.20, 0.15) * DEG;
        }
        if cfg.noise {
            let sq = cfg.rate_hz.sqrt();
            gyro += self.bias_walk + self.rng.normal3(GYRO_NOISE_DENSITY * sq);
            acc += self.rng.normal3(ACCEL_NOISE_DENSITY * sq);
            mag += self.rng.normal3(MAG_NOISE_DENSITY * sq);
            self.bias_walk += self.rng.normal3(GYRO_BIAS_WALK * dt.sqrt());
        }
        self.k += 1;
        SimSample {
            t_s: t,
            gyro_rad_s: gyro,
            accel_m_s2: acc,
            mag_ut: mag,
            q_true: q,
        }
    }
}

impl Iterator for Simulator {
    type Item = SimSample;
    fn next(&mut self) -> Option<SimSample> {
        Some(self.sample())
    }
}
