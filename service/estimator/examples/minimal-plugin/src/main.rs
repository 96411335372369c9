//! The smallest margbus plug-in: an estimator process that depends on `margbus-msg` alone.
//!
//! ```sh
//! cargo run --release -p margbus-minimal-plugin -- --domain margbus --name triad
//! ```
//! takes every sample from `margbus/marg` and publishes, on `margbus/attitude/<name>`, the
//! attitude of that one sample: the TRIAD solution from its specific force (down) and field
//! (north). It has no memory and no gyro, so it is only as good as one sample (no filter
//! of its own: a place to start yours). SIGINT/SIGTERM end it cleanly.

use margbus_msg::iceoryx2::node::NodeWaitFailure;
use margbus_msg::{attitude_flags, estimator_field, node, open_attitude, open_marg, validity};
use margbus_msg::{sample_event, Attitude, MargSample, Validator};
use std::process::ExitCode;
use std::time::Duration;

/// `a × b`.
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn unit(v: [f64; 3]) -> Option<[f64; 3]> {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    (n > 1e-9 && n.is_finite()).then(|| [v[0] / n, v[1] / n, v[2] / n])
}

/// TRIAD: body → NED from one sample (down is against the specific force, north is the
/// field's horizontal part), scalar first; `None` for a degenerate sample.
fn triad(s: &MargSample) -> Option<[f64; 4]> {
    let f = s.specific_force_m_s2;
    let d = unit([-f[0], -f[1], -f[2]])?;
    let e = unit(cross(d, s.mag_ut))?;
    let n = cross(e, d);
    // rows of body → NED are the NED axes in body coordinates
    let r = [n, e, d];
    let t = r[0][0] + r[1][1] + r[2][2];
    let q = if t > 0.0 {
        let w = (1.0 + t).sqrt() * 0.5;
        let k = 0.25 / w;
        [
            w,
            (r[2][1] - r[1][2]) * k,
            (r[0][2] - r[2][0]) * k,
            (r[1][0] - r[0][1]) * k,
        ]
    } else if r[0][0] > r[1][1] && r[0][0] > r[2][2] {
        let x = (1.0 + r[0][0] - r[1][1] - r[2][2]).sqrt() * 0.5;
        let k = 0.25 / x;
        [
            (r[2][1] - r[1][2]) * k,
            x,
            (r[0][1] + r[1][0]) * k,
            (r[0][2] + r[2][0]) * k,
        ]
    } else if r[1][1] > r[2][2] {
        let y = (1.0 + r[1][1] - r[0][0] - r[2][2]).sqrt() * 0.5;
        let k = 0.25 / y;
        [
            (r[0][2] - r[2][0]) * k,
            (r[0][1] + r[1][0]) * k,
            y,
            (r[1][2] + r[2][1]) * k,
        ]
    } else {
        let z = (1.0 + r[2][2] - r[0][0] - r[1][1]).sqrt() * 0.5;
        let k = 0.25 / z;
        [
            (r[1][0] - r[0][1]) * k,
            (r[0][2] + r[2][0]) * k,
            (r[1][2] + r[2][1]) * k,
            z,
        ]
    };
    Some(q)
}

/// `--domain D --name N`, by hand: a plug-in needs no argument parser.
fn args() -> Result<(String, String), String> {
    let (mut domain, mut name) = ("margbus".to_string(), "triad".to_string());
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let v = it.next().ok_or(format!("{a} needs a value"))?;
        match a.as_str() {
            "--domain" => domain = v,
            "--name" => name = v,
            _ => return Err(format!("unknown argument {a} (--domain D, --name N)")),
        }
    }
    Ok((domain, name))
}

fn run() -> Result<(), String> {
    let (domain, name) = args()?;
    let e = |e: &dyn std::fmt::Debug| format!("{e:?}");
    let node = node(&domain, &format!("margbus-plugin-{name}")).map_err(|x| x.to_string())?;
    let marg = open_marg(&node).map_err(|x| x.to_string())?;
    let out = open_attitude(&node, &name).map_err(|x| x.to_string())?;
    let samples = marg.subscriber().map_err(|x| x.to_string())?;
    let listener = marg.listener().map_err(|x| x.to_string())?;
    let publisher = out.publisher().map_err(|x| x.to_string())?;
    let notifier = out.notifier().map_err(|x| x.to_string())?;
    println!("READY");
    let mut check = Validator::default();
    let mut seq = 0u64;
    loop {
        // sleep on the sample event (at most 20 ms), then take every sample that arrived
        let _ = listener.timed_wait(|_| {}, Duration::from_millis(20));
        while let Some(s) = samples.receive().map_err(|x| e(&x))? {
            if check.marg(&s).is_err() {
                continue;
            }
            let usable =
                s.validity & (validity::ACCEL | validity::MAG) == validity::ACCEL | validity::MAG;
            let (q, flags) = match triad(&s).filter(|_| usable) {
                Some(q) => (
                    q,
                    attitude_flags::ATTITUDE_VALID | attitude_flags::HEADING_VALID,
                ),
                None => ([1.0, 0.0, 0.0, 0.0], 0),
            };
            let a = Attitude {
                seq,
                source_seq: s.seq,
                t_sample_ns: s.t_sample_ns,
                t_sample_publish_ns: s.t_publish_ns,
                t_receive_ns: 0,
                t_publish_ns: 0,
                q_body_to_ned: q,
                rate_rad_s: if s.gyro_rad_s.iter().all(|v| v.is_finite()) {
                    s.gyro_rad_s
                } else {
                    [0.0; 3]
                },
                flags,
                compute_ns: 0,
                estimator: estimator_field(&name),
            };
            let loan = publisher.loan_uninit().map_err(|x| e(&x))?;
            loan.write_payload(a).send().map_err(|x| e(&x))?;
            let _ = notifier.notify_with_custom_event_id(sample_event());
            seq += 1;
        }
        if let Err(NodeWaitFailure::TerminationRequest) = node.wait(Duration::ZERO) {
            break;
        }
    }
    // the closing summary, on stderr beside any error (stdout carries READY)
    eprintln!(
        "{{\"process\":\"margbus-plugin\",\"name\":\"{name}\",\"published\":{seq},\"gaps\":{},\"rejected\":{}}}",
        check.gaps,
        check.rejected()
    );
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("margbus-minimal-plugin: {e}");
            ExitCode::from(1)
        }
    }
}
