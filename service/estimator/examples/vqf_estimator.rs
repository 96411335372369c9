//! A third-party filter as a margbus estimator: `vqf-rs` (VQF) behind margbus's
//! `AttitudeFilter` trait, run by the margbus estimator runtime (same services, modes, RT
//! options, latency stages and summaries as `margbus-estimator`).
//!
//! ```sh
//! cargo run --release -p margbus-estimator --example vqf_estimator -- --name vqf-rs
//! ```
//! publishes on `margbus/attitude/vqf-rs`, beside any other estimator on the same samples.

use margbus_filters::quat::Q_NED_TO_ENU;
use margbus_filters::{AttitudeFilter, Estimate, Flags, Quat, Vec3};
use std::process::ExitCode;

/// VQF with its default parameters. VQF works in ENU with a fixed sample period, margbus in
/// NED with the measured interval: convert the output, and build VQF on the first interval.
struct VqfFilter {
    vqf: Option<vqf_rs::VQF>,
    /// VQF has taken at least one complete sample since (re)start.
    valid: bool,
}

impl VqfFilter {
    fn attitude_ned(&self) -> Quat {
        match &self.vqf {
            Some(v) => {
                let q = v.quat_9d();
                Q_NED_TO_ENU.conj().mul(&Quat::new(q.0, q.1, q.2, q.3))
            }
            None => Quat::IDENTITY,
        }
    }
}

impl AttitudeFilter for VqfFilter {
    fn update(&mut self, w: &Vec3, f: &Vec3, h: &Vec3, dt: f64) -> Estimate {
        let mut flags = Flags::EMPTY;
        if self.vqf.is_none() && dt.is_finite() && dt > 0.0 {
            self.vqf = Some(vqf_rs::VQF::new(dt, None, None, None));
        }
        let finite = |v: &Vec3| v.iter().all(|x| x.is_finite());
        // VQF has no input checks of its own: never feed it non-finite values
        for (ok, bit) in [
            (finite(w), Flags::GYRO_INVALID),
            (finite(f), Flags::ACC_INVALID),
            (finite(h), Flags::MAG_INVALID),
        ] {
            if !ok {
                flags.insert(bit);
            }
        }
        if let Some(v) = &mut self.vqf {
            if flags == Flags::EMPTY {
                v.update([w.x, w.y, w.z], [f.x, f.y, f.z], Some([h.x, h.y, h.z]));
                self.valid = true;
            }
        }
        if self.valid {
            flags.insert(Flags::ATTITUDE_VALID);
            flags.insert(Flags::HEADING_VALID);
        }
        Estimate {
            q: self.attitude_ned(),
            flags,
            mu_a: f64::NAN,
            mu_m: f64::NAN,
            e_a: f64::NAN,
            e_m: f64::NAN,
        }
    }

    fn reset(&mut self) {
        self.vqf = None;
        self.valid = false;
    }

    fn attitude(&self) -> Quat {
        self.attitude_ned()
    }
}

fn main() -> ExitCode {
    let cli: margbus_estimator::Cli = margbus_runtime::cli_config::parse();
    let filter = Box::new(VqfFilter {
        vqf: None,
        valid: false,
    });
    match margbus_estimator::run_with(cli, filter, Some("vqf-rs")) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("vqf_estimator: {e}");
            ExitCode::from(2)
        }
    }
}
