//! margbus-mavlink: one estimator's attitude and the ingest's IMU samples as MAVLink 2, for
//! an autopilot, a ground station or MAVProxy.
//!
//! * `ATTITUDE_QUATERNION` (#31) and `ATTITUDE` (#30) from `margbus/attitude/<name>`. Both
//!   are body FRD → NED, as margbus computes them (the `FRAME` attribute of the services), so
//!   no frame change: `q1..q4` are `w, x, y, z`, and roll/pitch/yaw are the ZYX Euler angles.
//!   The rates are the body rates the filter used.
//! * `HIGHRES_IMU` (#105) from `margbus/marg`: specific force (m/s²), body rates (rad/s), and
//!   the field in gauss (µT / 100). `fields_updated` says which were valid in the sample: a
//!   magnetometer at its own rate updates the field bits only when it has a new reading.
//! * `HEARTBEAT` (#0) at 1 Hz: `MAV_TYPE_ONBOARD_CONTROLLER`, `MAV_AUTOPILOT_INVALID`. Its
//!   system status is `MAV_STATE_ACTIVE`, or `MAV_STATE_CRITICAL` while the attitude is stale.
//! * `ESTIMATOR_STATUS` (#230) and `NAMED_VALUE_INT` (#252) `SETTLED` at 1 Hz, from the
//!   attitude's settled flags: `ESTIMATOR_ATTITUDE` is set while the filter says its tilt is
//!   settled, and `SETTLED` is 1 (tilt) + 2 (heading), so a ground station sees both. Not sent
//!   while the attitude is stale.
//! * **Stale input sends no attitude.** That is an attitude older than `--stale-ms`, or one
//!   the estimator flagged `INPUT_STALE` or not valid. A ground station then sees the
//!   attitude stop, not freeze.
//!
//! Each message goes out on its own deadline (ABSTIME, so the rates do not drift). Between
//! deadlines the process sleeps and drains the subscribers at 1 kHz, outside the 2 kHz path.
//! The timestamps are CLOCK_MONOTONIC, time since boot, as MAVLink's `time_boot_ms` asks.

use clap::Parser;
use margbus_filters::Quat;
use margbus_msg::{validity, Attitude, MargSample};
use margbus_runtime::node::{Common, Every, Node, Wake};
use margbus_runtime::{now_ns, summary, Error};
use mavlink::dialects::common::{self as mav, MavMessage};
use mavlink::{MavConnection, MavHeader, MavlinkVersion};
use std::ops::ControlFlow;
use std::time::Duration;

/// margbus attitude and IMU as MAVLink 2 (ATTITUDE_QUATERNION, ATTITUDE, HIGHRES_IMU, HEARTBEAT)
#[derive(Parser, Debug, Clone)]
#[command(name = "margbus-mavlink")]
pub struct Cli {
    #[command(flatten)]
    pub common: Common,
    /// The estimator whose attitude is sent.
    #[arg(long, default_value = "afcf-plus")]
    pub attitude: String,
    /// Where to: `udpout:HOST:PORT` (send to a ground station or MAVProxy),
    /// `udpin:ADDR:PORT` (answer whoever sends to us), `serial:/dev/ttyS1:921600`,
    /// `tcpout:HOST:PORT`.
    #[arg(long, default_value = "udpout:127.0.0.1:14550")]
    pub target: String,
    /// ATTITUDE_QUATERNION rate, Hz (0: off).
    #[arg(long, default_value_t = 50.0)]
    pub attitude_quaternion_hz: f64,
    /// ATTITUDE rate, Hz (0: off).
    #[arg(long, default_value_t = 50.0)]
    pub attitude_hz: f64,
    /// HIGHRES_IMU rate, Hz (0: off).
    #[arg(long, default_value_t = 50.0)]
    pub highres_imu_hz: f64,
    /// An attitude older than this (ms) is not sent.
    #[arg(long, default_value_t = 20.0)]
    pub stale_ms: f64,
    /// MAVLink system id (the vehicle's).
    #[arg(long, default_value_t = 1)]
    pub system_id: u8,
    /// MAVLink component id (191: MAV_COMP_ID_ONBOARD_COMPUTER).
    #[arg(long, default_value_t = 191)]
    pub component_id: u8,
}

/// The four outputs, each on its own deadline.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Out {
    Heartbeat,
    AttitudeQuaternion,
    Attitude,
    HighresImu,
    EstimatorStatus,
    Settled,
}

const OUTS: [Out; 6] = [
    Out::Heartbeat,
    Out::AttitudeQuaternion,
    Out::Attitude,
    Out::HighresImu,
    Out::EstimatorStatus,
    Out::Settled,
];

fn rate_ok(name: &str, hz: f64) -> Result<(), Error> {
    if hz.is_finite() && (0.0..=1000.0).contains(&hz) {
        Ok(())
    } else {
        Err(Error::value(
            format!("--{name}"),
            hz,
            "must be in [0, 1000] Hz",
        ))
    }
}

/// `ATTITUDE_QUATERNION` for `a` (frames as margbus's: body FRD → NED, w-x-y-z).
pub fn attitude_quaternion(a: &Attitude) -> mav::ATTITUDE_QUATERNION_DATA {
    let q = a.q_body_to_ned;
    mav::ATTITUDE_QUATERNION_DATA {
        time_boot_ms: (a.t_sample_ns / 1_000_000) as u32,
        q1: q[0] as f32,
        q2: q[1] as f32,
        q3: q[2] as f32,
        q4: q[3] as f32,
        rollspeed: a.rate_rad_s[0] as f32,
        pitchspeed: a.rate_rad_s[1] as f32,
        yawspeed: a.rate_rad_s[2] as f32,
        repr_offset_q: [0.0; 4],
    }
}

/// `ATTITUDE` for `a`: ZYX Euler angles of body FRD → NED.
pub fn attitude(a: &Attitude) -> mav::ATTITUDE_DATA {
    let [roll, pitch, yaw] = Quat::from_array(a.q_body_to_ned).to_euler();
    mav::ATTITUDE_DATA {
        time_boot_ms: (a.t_sample_ns / 1_000_000) as u32,
        roll: roll as f32,
        pitch: pitch as f32,
        yaw: yaw as f32,
        rollspeed: a.rate_rad_s[0] as f32,
        pitchspeed: a.rate_rad_s[1] as f32,
        yawspeed: a.rate_rad_s[2] as f32,
    }
}

/// The settled flags of `a` as `NAMED_VALUE_INT`'s value: 1 the tilt, 2 the heading.
pub fn settled(a: &Attitude) -> i32 {
    use margbus_msg::attitude_flags as f;
    i32::from(a.flags & f::TILT_SETTLED != 0) | (i32::from(a.flags & f::HEADING_SETTLED != 0) << 1)
}

/// `ESTIMATOR_STATUS` for `a`: `ESTIMATOR_ATTITUDE` while the tilt is settled; the ratios and
/// accuracies margbus does not estimate are 0.
pub fn estimator_status(a: &Attitude) -> mav::ESTIMATOR_STATUS_DATA {
    mav::ESTIMATOR_STATUS_DATA {
        time_usec: a.t_sample_ns / 1000,
        flags: if settled(a) & 1 != 0 {
            mav::EstimatorStatusFlags::ESTIMATOR_ATTITUDE
        } else {
            mav::EstimatorStatusFlags::empty()
        },
        ..Default::default()
    }
}

/// `NAMED_VALUE_INT` `SETTLED` for `a`.
pub fn settled_value(a: &Attitude) -> mav::NAMED_VALUE_INT_DATA {
    mav::NAMED_VALUE_INT_DATA {
        time_boot_ms: (a.t_sample_ns / 1_000_000) as u32,
        value: settled(a),
        name: "SETTLED".into(),
    }
}

/// `HIGHRES_IMU` for `s`; `fields_updated` names the valid ones.
pub fn highres_imu(s: &MargSample) -> mav::HIGHRES_IMU_DATA {
    use mav::HighresImuUpdatedFlags as F;
    let finite = |v: &[f64; 3]| v.iter().all(|x| x.is_finite());
    let mut updated = F::empty();
    if s.validity & validity::ACCEL != 0 && finite(&s.specific_force_m_s2) {
        updated |=
            F::HIGHRES_IMU_UPDATED_XACC | F::HIGHRES_IMU_UPDATED_YACC | F::HIGHRES_IMU_UPDATED_ZACC;
    }
    if s.validity & validity::GYRO != 0 && finite(&s.gyro_rad_s) {
        updated |= F::HIGHRES_IMU_UPDATED_XGYRO
            | F::HIGHRES_IMU_UPDATED_YGYRO
            | F::HIGHRES_IMU_UPDATED_ZGYRO;
    }
    if s.validity & validity::MAG != 0 && finite(&s.mag_ut) {
        updated |=
            F::HIGHRES_IMU_UPDATED_XMAG | F::HIGHRES_IMU_UPDATED_YMAG | F::HIGHRES_IMU_UPDATED_ZMAG;
    }
    let (f, g, m) = (s.specific_force_m_s2, s.gyro_rad_s, s.mag_ut);
    mav::HIGHRES_IMU_DATA {
        time_usec: s.t_sample_ns / 1000,
        xacc: f[0] as f32,
        yacc: f[1] as f32,
        zacc: f[2] as f32,
        xgyro: g[0] as f32,
        ygyro: g[1] as f32,
        zgyro: g[2] as f32,
        xmag: (m[0] / 100.0) as f32,
        ymag: (m[1] / 100.0) as f32,
        zmag: (m[2] / 100.0) as f32,
        abs_pressure: 0.0,
        diff_pressure: 0.0,
        pressure_alt: 0.0,
        temperature: 0.0,
        fields_updated: updated,
        id: 0,
    }
}

fn heartbeat(stale: bool) -> mav::HEARTBEAT_DATA {
    mav::HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: mav::MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: mav::MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: mav::MavModeFlag::empty(),
        system_status: if stale {
            mav::MavState::MAV_STATE_CRITICAL
        } else {
            mav::MavState::MAV_STATE_ACTIVE
        },
        mavlink_version: 3,
    }
}

/// Runs until SIGINT/SIGTERM (or `--seconds`).
pub fn run(cli: Cli) -> Result<(), Error> {
    for (n, hz) in [
        ("attitude-quaternion-hz", cli.attitude_quaternion_hz),
        ("attitude-hz", cli.attitude_hz),
        ("highres-imu-hz", cli.highres_imu_hz),
    ] {
        rate_ok(n, hz)?;
    }
    if !(cli.stale_ms > 0.0 && cli.stale_ms.is_finite()) {
        return Err(Error::value("--stale-ms", cli.stale_ms, "must be > 0"));
    }
    let scheme = cli.target.split(':').next().unwrap_or("");
    if !["udpout", "udpin", "serial", "tcpout", "tcpin"].contains(&scheme) {
        let why =
            "expected udpout:HOST:PORT, udpin:ADDR:PORT, serial:DEVICE:BAUD or tcpout:HOST:PORT";
        return Err(Error::value("--target", format!("`{}`", cli.target), why));
    }
    let mut conn = mavlink::connect::<MavMessage>(&cli.target)
        .map_err(|e| Error::value("--target", &cli.target, e))?;
    conn.set_protocol_version(MavlinkVersion::V2);
    let node = Node::open("margbus-mavlink", &cli.common)?;
    let mut att = node.input(node.attitude(&cli.attitude)?, Wake::Never, 0)?;
    let mut marg = node.input(node.marg()?, Wake::Never, 0)?;

    let period = |hz: f64| (hz > 0.0).then(|| (1e9 / hz).round() as u64);
    let periods = [
        period(1.0),
        period(cli.attitude_quaternion_hz),
        period(cli.attitude_hz),
        period(cli.highres_imu_hz),
        period(1.0),
        period(1.0),
    ];
    let start = now_ns();
    let mut due: Vec<Option<u64>> = periods.iter().map(|p| p.map(|_| start)).collect();
    let mut sent = [0u64; 6];
    let (mut stale_skipped, mut send_errors) = (0u64, 0u64);
    let mut last_att: Option<Attitude> = None;
    let mut last_marg: Option<MargSample> = None;
    let mut header = MavHeader {
        system_id: cli.system_id as u32,
        component_id: cli.component_id,
        sequence: 0,
    };
    let stale_ns = (cli.stale_ms * 1e6) as u64;
    // every output is due on a 1 ms tick
    let mut clock = Every::new(Duration::from_millis(1));
    node.run(&mut clock, |_, tick| {
        att.drain(|r| last_att = Some(r.sample));
        marg.drain(|r| last_marg = Some(r.sample));
        let now = tick.now_ns;
        let fresh =
            last_att.filter(|a| a.is_valid() && now.saturating_sub(a.t_publish_ns) <= stale_ns);
        for (i, out) in OUTS.iter().enumerate() {
            let (Some(d), Some(p)) = (due[i], periods[i]) else {
                continue;
            };
            if now < d {
                continue;
            }
            let mut next = d + p;
            if next <= now {
                next = now + p;
            }
            due[i] = Some(next);
            let msg = match out {
                Out::Heartbeat => MavMessage::HEARTBEAT(heartbeat(fresh.is_none())),
                Out::AttitudeQuaternion | Out::Attitude | Out::EstimatorStatus | Out::Settled => {
                    let Some(a) = fresh else {
                        stale_skipped += 1;
                        continue;
                    };
                    match out {
                        Out::Attitude => MavMessage::ATTITUDE(attitude(&a)),
                        Out::AttitudeQuaternion => {
                            MavMessage::ATTITUDE_QUATERNION(attitude_quaternion(&a))
                        }
                        Out::EstimatorStatus => MavMessage::ESTIMATOR_STATUS(estimator_status(&a)),
                        _ => MavMessage::NAMED_VALUE_INT(settled_value(&a)),
                    }
                }
                Out::HighresImu => {
                    let Some(s) =
                        last_marg.filter(|s| now.saturating_sub(s.t_publish_ns) <= stale_ns)
                    else {
                        continue;
                    };
                    MavMessage::HIGHRES_IMU(highres_imu(&s))
                }
            };
            match conn.send(&header, &msg) {
                Ok(_) => sent[i] += 1,
                Err(_) => send_errors += 1,
            }
            header.sequence = header.sequence.wrapping_add(1);
        }
        Ok::<_, Error>(ControlFlow::Continue(()))
    })?;
    let summary = summary::Mavlink {
        target: cli.target.clone(),
        attitude: cli.attitude.clone(),
        sent: summary::MavlinkSent {
            HEARTBEAT: sent[0],
            ATTITUDE_QUATERNION: sent[1],
            ATTITUDE: sent[2],
            HIGHRES_IMU: sent[3],
            ESTIMATOR_STATUS: sent[4],
            NAMED_VALUE_INT: sent[5],
        },
        attitude_withheld_stale: stale_skipped,
        send_errors,
        seconds: (now_ns() - start) as f64 / 1e9,
    };
    eprintln!(
        "margbus-mavlink: sent {} ATTITUDE_QUATERNION, {} ATTITUDE, {} HIGHRES_IMU, {} HEARTBEAT; {stale_skipped} attitudes withheld (stale)",
        sent[1], sent[2], sent[3], sent[0]
    );
    node.summary(&summary, "")
}
