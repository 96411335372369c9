//! `margbus calibrate`: the SPEC §3.4 calibration session on the live `margbus/marg` stream
//! (any ingest source), guiding the person at the terminal face by face, and writing the
//! calibration file only if the fit passes every check.
//!
//! The session runs on ~100 Hz block means of the stream (a 2 kHz stream is averaged in
//! blocks of 20), which also lowers the noise the stillness test sees.

use clap::Parser;
use margbus_filters::calib::{CalibError, Calibration, Event, Face, Session, SessionConfig};
use margbus_filters::math::DEG;
use margbus_filters::Vec3;
use margbus_msg::validity;
use margbus_runtime::calfile::{
    AccelSection, CalibrationFile, GyroSection, MagSection, QualitySection,
    CALIBRATION_FILE_VERSION,
};
use margbus_runtime::node::{Node, Wake};
use margbus_runtime::{now_ns, Error};
use std::io::{IsTerminal, Write};
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::Duration;

/// Calibrate the accelerometer, gyro bias and magnetometer from the live stream
#[derive(Parser, Debug)]
#[command(name = "margbus-calibrate")]
pub struct Cli {
    #[arg(long, default_value = "margbus")]
    pub domain: String,
    /// Where to write the calibration file (only if the fit passes).
    #[arg(long, default_value = "calibration.toml")]
    pub output: PathBuf,
    /// The sensor's name, recorded in the file.
    #[arg(long, default_value = "imu0")]
    pub sensor_id: String,
    /// Give up after this many seconds without a complete session.
    #[arg(long, default_value_t = 300.0)]
    pub timeout_s: f64,
    /// Plain event lines instead of the live terminal display (for a recording or a rig).
    #[arg(long)]
    pub non_interactive: bool,
    /// Field magnitude the magnetometer is scaled to, µT (the filters' m0).
    #[arg(long, default_value_t = 50.0)]
    pub field_ut: f64,
    /// Rate the session runs at (block means of the stream), Hz.
    #[arg(long, default_value_t = 100.0)]
    pub session_hz: f64,
}

/// SESSION_MAG samples at 100 Hz hold six 4-second turns with room to spare.
const SESSION_MAG: usize = 8192;

fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // civil date from days since 1970-01-01 (Howard Hinnant's algorithm)
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// Why a session was refused, for a person.
pub fn explain(e: &CalibError) -> String {
    match e {
        CalibError::MissingFaces { present_mask } => {
            let missing: Vec<&str> = Face::ALL
                .into_iter()
                .filter(|f| present_mask & (1 << f.index()) == 0)
                .map(Face::name)
                .collect();
            format!("faces missing: {}", missing.join(", "))
        }
        CalibError::MagResidualTooHigh { residual, limit } => format!(
            "magnetometer fit residual {:.2} % above {:.2} %: turn slowly and fully on every face, away from iron",
            residual * 100.0,
            limit * 100.0
        ),
        CalibError::TooFewMagSamples { got, need } => {
            format!("only {got} magnetometer samples, {need} needed: the turns were too short")
        }
        other => format!("{other:?}"),
    }
}

fn to_file(c: &Calibration, sensor_id: &str) -> CalibrationFile {
    let rows = |m: &nalgebra::Matrix3<f64>| {
        [
            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
        ]
    };
    let v = |v: &Vec3| [v.x, v.y, v.z];
    CalibrationFile {
        version: CALIBRATION_FILE_VERSION,
        sensor_id: sensor_id.to_string(),
        created_utc: utc_now(),
        accel: AccelSection {
            k: rows(&c.accel.k),
            b: v(&c.accel.b_corr),
        },
        gyro: GyroSection {
            bias_rad_s: v(&c.gyro_bias),
        },
        mag: MagSection {
            w: rows(&c.mag.w),
            c: v(&c.mag.c),
            m0: c.mag.m0,
        },
        quality: QualitySection {
            accel_residual_m_s2: c.accel_residual,
            mag_residual: c.mag.quality.residual,
            mag_radii_ratio: c.mag.quality.radii_ratio,
            mag_condition: c.mag.quality.cond,
            mag_samples: c.mag.quality.samples,
        },
    }
}

/// What the person sees. Interactive: one live status line (redrawn), plus a line per step.
struct Guide {
    interactive: bool,
    last_status: String,
}

impl Guide {
    fn line(&mut self, s: &str) {
        if self.interactive && !self.last_status.is_empty() {
            print!("\r\x1b[2K");
            self.last_status.clear();
        }
        println!("{s}");
        let _ = std::io::stdout().flush();
    }

    fn status(&mut self, s: String) {
        if self.interactive && s != self.last_status {
            print!("\r\x1b[2K{s}");
            let _ = std::io::stdout().flush();
            self.last_status = s;
        }
    }

    fn bar(frac: f64) -> String {
        let n = (frac.clamp(0.0, 1.0) * 24.0).round() as usize;
        format!("[{}{}]", "#".repeat(n), "-".repeat(24 - n))
    }
}

/// Runs the session; `Ok` once the file is written, `Err` with the reason otherwise.
pub fn run(cli: Cli) -> Result<(), Error> {
    if !(cli.timeout_s > 0.0 && cli.timeout_s.is_finite()) {
        return Err(Error::value("--timeout-s", cli.timeout_s, "must be > 0"));
    }
    if !(cli.field_ut > 0.0 && cli.field_ut.is_finite()) {
        return Err(Error::value("--field-ut", cli.field_ut, "must be > 0"));
    }
    if !(cli.session_hz >= 20.0 && cli.session_hz <= 1000.0) {
        let why = "must be in [20, 1000]";
        return Err(Error::value("--session-hz", cli.session_hz, why));
    }
    let node = Node::join("margbus-calibrate", &cli.domain)?;
    let mut marg = node.input(node.marg()?, Wake::Event(Duration::from_millis(20)), 0)?;
    let mut guide = Guide {
        interactive: !cli.non_interactive && std::io::stdout().is_terminal(),
        last_status: String::new(),
    };
    margbus_runtime::node::ready();
    guide.line(
        "margbus calibrate: six faces, each held still, then turned once about the vertical.",
    );
    guide.line("Place the unit on any face and hold it still.");

    let cfg = SessionConfig {
        b_ref: cli.field_ut,
        ..SessionConfig::default()
    };
    let mut session: Box<Session<SESSION_MAG>> = Box::new(Session::new(cfg));
    let deadline = now_ns() + (cli.timeout_s * 1e9) as u64;
    let block_ns = (1e9 / cli.session_hz) as u64;
    // block mean accumulator
    let (mut gs, mut fs, mut hs, mut n) = (Vec3::zeros(), Vec3::zeros(), Vec3::zeros(), 0u32);
    let (mut block_start, mut last_t): (Option<u64>, Option<u64>) = (None, None);
    let mut last_event_line = String::new();
    let mut turning: Option<(Face, f64)> = None;
    let mut calibrated_input = false;
    let mut done = None;
    node.run(&mut marg, |marg, tick| {
        if tick.last {
            return Err(Error::Unfinished("interrupted; nothing written".into()));
        }
        if tick.now_ns > deadline {
            return Err(timed_out(&cli, &session, turning));
        }
        marg.drain(|r| {
            let s = r.sample;
            if done.is_some() {
                return;
            }
            if s.validity & validity::CALIBRATED != 0 {
                calibrated_input = true;
            }
            let fin = |a: &[f64; 3]| a.iter().all(|x| x.is_finite());
            if !(fin(&s.gyro_rad_s) && fin(&s.specific_force_m_s2) && fin(&s.mag_ut)) {
                return;
            }
            let b0 = *block_start.get_or_insert(last_t.unwrap_or(s.t_sample_ns));
            gs += Vec3::from(s.gyro_rad_s);
            fs += Vec3::from(s.specific_force_m_s2);
            hs += Vec3::from(s.mag_ut);
            n += 1;
            last_t = Some(s.t_sample_ns);
            let span = s.t_sample_ns.saturating_sub(b0);
            if span + s.period_ns / 2 < block_ns {
                return;
            }
            let k = 1.0 / f64::from(n);
            let dt = span.max(1) as f64 * 1e-9;
            let e = session.push(&(gs * k), &(fs * k), &(hs * k), dt);
            (gs, fs, hs, n) = (Vec3::zeros(), Vec3::zeros(), Vec3::zeros(), 0);
            block_start = Some(s.t_sample_ns);
            match e {
                Event::Turning { face, degrees } => turning = Some((face, degrees)),
                Event::TurnComplete { .. } | Event::Complete(_) => turning = None,
                _ => {}
            }
            done = session_event(&mut guide, &mut last_event_line, &e, &session);
        });
        match done.take() {
            Some(result) => {
                finish(&cli, &mut guide, result, calibrated_input)?;
                Ok(ControlFlow::Break(()))
            }
            None => Ok(ControlFlow::Continue(())),
        }
    })
}

/// Why a session that ran out of time failed: the faces still missing and how far the
/// last turn got.
fn timed_out(cli: &Cli, session: &Session<SESSION_MAG>, turning: Option<(Face, f64)>) -> Error {
    let missing: Vec<&str> = session.missing_faces().map(Face::name).collect();
    let turn = match turning {
        Some((f, deg)) => format!(
            "; the turn on {} covered only {deg:.0}° of 360° (rotate a full turn about the vertical)",
            f.name()
        ),
        None => String::new(),
    };
    Error::Unfinished(format!(
        "timed out after {:.0} s; faces still missing: {}{turn}; nothing written",
        cli.timeout_s,
        if missing.is_empty() {
            "none".to_string()
        } else {
            missing.join(", ")
        }
    ))
}

/// Shows one event; `Some` when the session has ended.
fn session_event(
    guide: &mut Guide,
    last: &mut String,
    e: &Event,
    session: &Session<SESSION_MAG>,
) -> Option<Result<Calibration, CalibError>> {
    let faces_done = session.faces_mask().count_ones();
    let next_faces = || {
        session
            .missing_faces()
            .map(Face::name)
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut say = |g: &mut Guide, s: String| {
        if *last != s {
            g.line(&s);
            *last = s;
        }
    };
    match e {
        Event::Collecting { progress } => {
            guide.status(format!(
                "holding still {} {:3.0} %   faces {faces_done}/6",
                Guide::bar(*progress),
                progress * 100.0
            ));
        }
        Event::NotStill => say(guide, "not still: hold the unit steady".into()),
        Event::NotAFace => say(guide, "not on a face: set it down flat on one face".into()),
        Event::FaceAlreadySeen(f) => say(
            guide,
            format!(
                "already have {}, turn to another face ({} to go)",
                f.name(),
                next_faces()
            ),
        ),
        Event::FaceAccepted(f) => say(
            guide,
            format!(
                "face {} accepted: now rotate it slowly through 360° about the vertical",
                f.name()
            ),
        ),
        Event::Turning { degrees, .. } => {
            guide.status(format!(
                "rotate slowly {} {degrees:3.0}° of 360°",
                Guide::bar(degrees / 360.0)
            ));
        }
        Event::TurnComplete { face, faces_done } => say(
            guide,
            format!(
                "turn on {} complete ({faces_done}/6 faces); next: any of {}",
                face.name(),
                next_faces()
            ),
        ),
        Event::Complete(r) => return Some(*r),
        Event::Finished => {}
    }
    None
}

fn finish(
    cli: &Cli,
    guide: &mut Guide,
    result: Result<Calibration, CalibError>,
    calibrated_input: bool,
) -> Result<(), Error> {
    let c = result.map_err(|e| {
        Error::Unfinished(format!(
            "calibration refused: {}; nothing written to {}",
            explain(&e),
            cli.output.display()
        ))
    })?;
    let file = to_file(&c, &cli.sensor_id);
    file.save(&cli.output)?;
    guide.line(&format!(
        "calibration written to {}: accelerometer residual {:.2} mg, gyro bias ({:.3}, {:.3}, {:.3}) °/s, magnetometer residual {:.2} %, |h| = {} µT",
        cli.output.display(),
        c.accel_residual / 9.80665 * 1000.0,
        c.gyro_bias.x / DEG,
        c.gyro_bias.y / DEG,
        c.gyro_bias.z / DEG,
        c.mag.quality.residual * 100.0,
        c.mag.m0
    ));
    if calibrated_input {
        guide.line("note: the stream was already calibrated: this file is a check of the first one, not for use on raw samples");
    }
    Ok(())
}
