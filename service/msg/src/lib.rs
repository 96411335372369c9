//! margbus-msg: what margbus processes say to each other over iceoryx2, and all a plug-in
//! depends on.
//!
//! * Payloads [`MargSample`] and [`Attitude`]: `#[repr(C)]`, fixed size, plain `Copy` data with
//!   units and frames in the field names, identical in Rust and in a C/Python struct
//!   (`docs/ABI.md`).
//! * Service names: `margbus/marg`, `margbus/attitude/<estimator>`; each has an event service of
//!   the same name that is notified after every sample.
//! * Service attributes (`margbus.payload_version`, …): a process built for another payload
//!   version is refused when it opens a service ([`open_marg`], [`open_attitude`]).
//! * Receive-side validation ([`Validator`]): a consumer never trusts what it reads.
//!
//! Every process opens its services through this crate, so they all agree on the settings.
//! It depends on iceoryx2 alone (re-exported as [`iceoryx2`], so a plug-in uses the same
//! version). Without the default `std` feature it builds `no_std`: the payloads, constants
//! and the validator (iceoryx2 0.10's `ZeroCopySend` derive allows it); opening services
//! needs `std`.
//!
//! # The smallest plug-in
//!
//! An estimator of your own: take every sample from `margbus/marg`, publish an [`Attitude`]
//! on `margbus/attitude/<name>`, notify the event after each. (`service/estimator/examples/
//! minimal-plugin` is the same as a process, with a real attitude.)
//!
//! ```
//! use margbus_msg::{attitude_flags, estimator_field, node, open_attitude, open_marg};
//! use margbus_msg::{sample_event, Attitude, MargSample, Validator};
//! # let domain = format!("doc{}", std::process::id());
//! # let domain = domain.as_str();
//! // the pipeline's domain ("margbus" unless its processes were given --domain)
//! let node = node(domain, "my-filter")?;
//! let (marg, out) = (open_marg(&node)?, open_attitude(&node, "my-filter")?);
//! let (samples, publisher, notifier) = (marg.subscriber()?, out.publisher()?, out.notifier()?);
//! # // an ingest stand-in publishes one sample
//! # let ingest = marg.publisher()?;
//! # let s0 = MargSample { seq: 0, t_sample_ns: 1, t_publish_ns: 1, period_ns: 500_000,
//! #     gyro_rad_s: [0.0; 3], specific_force_m_s2: [0.0, 0.0, -9.81], mag_ut: [20.0, 0.0, 40.0],
//! #     truth_q_body_to_ned: [f64::NAN; 4], validity: 0b111, reserved: 0 };
//! # ingest.loan_uninit().map_err(|e| format!("{e:?}"))?.write_payload(s0).send()
//! #     .map_err(|e| format!("{e:?}"))?;
//! let mut check = Validator::default();
//! let mut seq = 0;
//! while let Some(s) = samples.receive().map_err(|e| format!("{e:?}"))? {
//!     if check.marg(&s).is_err() {
//!         continue; // counted, never trusted
//!     }
//!     // your filter here, on s.gyro_rad_s, s.specific_force_m_s2, s.mag_ut
//!     let q = [1.0, 0.0, 0.0, 0.0];
//!     let a = Attitude {
//!         seq,
//!         source_seq: s.seq,
//!         t_sample_ns: s.t_sample_ns,
//!         t_sample_publish_ns: s.t_publish_ns,
//!         t_receive_ns: 0,
//!         t_publish_ns: 0,
//!         q_body_to_ned: q,
//!         rate_rad_s: s.gyro_rad_s,
//!         flags: attitude_flags::ATTITUDE_VALID,
//!         compute_ns: 0,
//!         estimator: estimator_field("my-filter"),
//!     };
//!     let loan = publisher.loan_uninit().map_err(|e| format!("{e:?}"))?;
//!     loan.write_payload(a).send().map_err(|e| format!("{e:?}"))?;
//!     notifier.notify_with_custom_event_id(sample_event()).map_err(|e| format!("{e:?}"))?;
//!     seq += 1;
//! }
//! # assert_eq!((seq, check.accepted), (1, 1));
//! # drop((samples, publisher, notifier, ingest, marg, out, node));
//! # // nothing of the example's domain stays in /dev/shm
//! # let cfg = margbus_msg::config_for_domain(domain)?;
//! # unsafe { margbus_msg::iceoryx2::testing::remove_global_mgmt_segment::<
//! #     margbus_msg::iceoryx2::prelude::ipc::Service>(&cfg) }.ok();
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![cfg_attr(not(feature = "std"), no_std)]
#![warn(missing_docs)]

use iceoryx2::prelude::ZeroCopySend;

/// The iceoryx2 this crate is built on: a plug-in names its ports' types through it, so it
/// never links a second version.
pub use iceoryx2;

#[cfg(feature = "std")]
mod services;
#[cfg(feature = "std")]
pub use services::*;

/// The iceoryx2 release margbus is built and tested against (checked against Cargo.lock by
/// `tests/validation.rs`); a plug-in must use the same version's bindings.
pub const ICEORYX2_VERSION: &str = "0.10.0";

/// Bumped whenever a payload's layout or meaning changes.
pub const PAYLOAD_VERSION: u32 = 1;
/// Attribute key every margbus service carries: its [`PAYLOAD_VERSION`].
pub const ATTR_PAYLOAD_VERSION: &str = "margbus.payload_version";
/// Attribute key every margbus service carries: its [`FRAME`] convention.
pub const ATTR_FRAME: &str = "margbus.frame";
/// The frame convention of every payload: body FRD, navigation NED, q body → nav.
pub const FRAME: &str = "body=FRD,nav=NED,q=body_to_nav,scalar_first";

/// The service the ingest publishes [`MargSample`]s on (one writer).
pub const MARG_SERVICE: &str = "margbus/marg";
/// Estimator `<name>` publishes [`Attitude`]s on `margbus/attitude/<name>` (one writer each).
pub const ATTITUDE_SERVICE_PREFIX: &str = "margbus/attitude/";

/// Event id notified after each published sample.
pub const EVENT_SAMPLE: usize = 1;

/// Samples a subscriber may hold unread: 1 s at 2 kHz (and a restarted estimator its whole
/// history), so a logger that is descheduled for a moment on a busy 2-core machine loses
/// nothing. With safe overflow a reader that falls
/// further behind loses the oldest (and counts the gap); it never blocks a publisher.
pub const SUBSCRIBER_BUFFER: usize = 2000;
/// Subscribers (and event listeners) a margbus service admits.
pub const MAX_SUBSCRIBERS: usize = 16;
/// Publishers (and event notifiers) a margbus service admits: one. A topic has one writer, so
/// a second ingest, or a second estimator of the same name, is refused at its start
/// ([`Topic::publisher`] names the process already writing).
pub const MAX_PUBLISHERS: usize = 1;
/// Nodes (processes) that may open one margbus service.
pub const MAX_NODES: usize = 32;

/// `MargSample::validity` bits.
pub mod validity {
    /// `gyro_rad_s` holds a measurement.
    pub const GYRO: u32 = 1 << 0;
    /// `specific_force_m_s2` holds a measurement.
    pub const ACCEL: u32 = 1 << 1;
    /// `mag_ut` holds a measurement (a magnetometer slower than the gyro leaves it unset
    /// between its samples).
    pub const MAG: u32 = 1 << 2;
    /// The ingest applied a calibration before publishing.
    pub const CALIBRATED: u32 = 1 << 3;
    /// `truth_q_body_to_ned` holds the source's ground truth (simulator, replay).
    pub const TRUTH: u32 = 1 << 4;
    /// First sample of a new ingest stream: estimators re-initialise as at power-up.
    pub const STREAM_START: u32 = 1 << 5;
}

/// One MARG sample, as published on `margbus/marg`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("margbus::MargSample::v1")]
#[repr(C)]
pub struct MargSample {
    /// Sequence number of this ingest stream, from 0, +1 per sample.
    pub seq: u64,
    /// Sensor time, CLOCK_MONOTONIC domain (replay: the recording's clock), ns.
    pub t_sample_ns: u64,
    /// When the ingest published it, CLOCK_MONOTONIC, ns.
    pub t_publish_ns: u64,
    /// The source's nominal sample period, ns (the interval to use for the first sample).
    pub period_ns: u64,
    /// Angular rate, body FRD, rad/s.
    pub gyro_rad_s: [f64; 3],
    /// Specific force, body FRD, m/s² (an axis pointing up reads about +9.81).
    pub specific_force_m_s2: [f64; 3],
    /// Magnetic field, body FRD, µT.
    pub mag_ut: [f64; 3],
    /// Ground truth, body → NED, scalar first, when `validity::TRUTH` is set; else NaN.
    pub truth_q_body_to_ned: [f64; 4],
    /// `validity::*` bits.
    pub validity: u32,
    /// Zero; keeps the size a multiple of 8 bytes.
    pub reserved: u32,
}

/// One attitude estimate, as published on `margbus/attitude/<estimator>`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("margbus::Attitude::v1")]
#[repr(C)]
pub struct Attitude {
    /// Sequence number of this estimator's stream, from 0.
    pub seq: u64,
    /// `seq` of the MargSample this answers.
    pub source_seq: u64,
    /// The answered sample's `t_sample_ns`.
    pub t_sample_ns: u64,
    /// The answered sample's `t_publish_ns` (ingest publish time).
    pub t_sample_publish_ns: u64,
    /// When the estimator took the sample, CLOCK_MONOTONIC ns.
    pub t_receive_ns: u64,
    /// When this attitude was published, CLOCK_MONOTONIC ns.
    pub t_publish_ns: u64,
    /// Attitude, body FRD → NED, scalar first, unit.
    pub q_body_to_ned: [f64; 4],
    /// Angular rate used, body FRD, rad/s.
    pub rate_rad_s: [f64; 3],
    /// The filter's `Flags` bits (`ATTITUDE_VALID` = bit 18, `HEADING_VALID` = 19,
    /// `TILT_SETTLED` = 20, `HEADING_SETTLED` = 21, …),
    /// plus [`attitude_flags`].
    pub flags: u32,
    /// Filter compute time for this update, ns.
    pub compute_ns: u32,
    /// Estimator name, UTF-8, zero padded.
    pub estimator: [u8; 16],
}

/// The controller stub's output, on `margbus/actuator`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("margbus::ActuatorCommand::v1")]
#[repr(C)]
pub struct ActuatorCommand {
    /// Sequence number of the controller's stream, from 0.
    pub seq: u64,
    /// `seq` of the Attitude this answers (`u64::MAX` in failsafe without one).
    pub source_seq: u64,
    /// When this command was published, CLOCK_MONOTONIC ns.
    pub t_publish_ns: u64,
    /// Body torque demand, normalised units (PD law), body FRD.
    pub torque_cmd: [f64; 3],
    /// 0 waiting for a first attitude, 1 active, 2 failsafe (stale or invalid attitude).
    pub state: u32,
    /// Zero; keeps the size a multiple of 8 bytes.
    pub reserved: u32,
}

/// The service the controller stub publishes [`ActuatorCommand`]s on.
pub const ACTUATOR_SERVICE: &str = "margbus/actuator";

/// `Attitude::flags` bits set by the filter (18–21) or the estimator process (24–26); the filter's
/// reasons are bits 0–17.
pub mod attitude_flags {
    /// The filter's tilt is valid (same bit as the filter's `ATTITUDE_VALID`).
    pub const ATTITUDE_VALID: u32 = 1 << 18;
    /// The filter's heading is valid.
    pub const HEADING_VALID: u32 = 1 << 19;
    /// The filter's own evidence says the tilt is settled (within about a degree; afcf-plus
    /// sets it, a filter without such evidence never does).
    pub const TILT_SETTLED: u32 = 1 << 20;
    /// The filter's own evidence says the heading is settled.
    pub const HEADING_SETTLED: u32 = 1 << 21;
    /// No sample arrived within the estimator's input deadline: this attitude is the last
    /// estimate, republished, and is not fresh.
    pub const INPUT_STALE: u32 = 1 << 24;
    /// The estimator re-initialised on this sample (new stream or gap).
    pub const STREAM_RESTART: u32 = 1 << 25;
    /// The filter started from the mean of the samples published before this estimator
    /// connected (iceoryx2 history), not from this one sample alone.
    pub const WARM_START: u32 = 1 << 26;
}

impl Attitude {
    /// The estimator's name (`?` if the field is not UTF-8).
    pub fn estimator_name(&self) -> &str {
        let n = self.estimator.iter().position(|&b| b == 0).unwrap_or(16);
        core::str::from_utf8(&self.estimator[..n]).unwrap_or("?")
    }

    /// A fresh, valid attitude: `ATTITUDE_VALID` set and `INPUT_STALE` not.
    pub fn is_valid(&self) -> bool {
        self.flags & attitude_flags::ATTITUDE_VALID != 0
            && self.flags & attitude_flags::INPUT_STALE == 0
    }
}

/// `name` as the fixed 16-byte field (truncated, zero padded).
pub fn estimator_field(name: &str) -> [u8; 16] {
    let mut f = [0u8; 16];
    let b = name.as_bytes();
    let n = b.len().min(16);
    f[..n].copy_from_slice(&b[..n]);
    f
}

/// Samples `margbus/marg` keeps for subscribers that connect later (1 s at 2 kHz): a
/// restarted estimator starts from their mean instead of one sample.
pub const MARG_HISTORY: usize = 2000;

// ---- validation -------------------------------------------------------------------------

/// Why a received payload was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reject {
    /// A quaternion or rate component is NaN or infinite.
    NonFinite,
    /// The quaternion's norm is off 1 by more than 1e-6.
    NotUnit,
    /// The sequence number did not increase (and is not a restart at 0).
    SeqNotIncreasing,
}

/// Receive-side bookkeeping: sequence gaps, restarts and rejects, counted, never fatal.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Validator {
    last_seq: Option<u64>,
    /// Payloads looked at.
    pub received: u64,
    /// Payloads that passed.
    pub accepted: u64,
    /// Samples missing between accepted ones (overflow of a slow reader, or loss).
    pub gaps: u64,
    /// Streams that restarted at a lower seq (a restarted publisher).
    pub restarts: u64,
    /// Rejected as [`Reject::NonFinite`].
    pub rejected_non_finite: u64,
    /// Rejected as [`Reject::NotUnit`].
    pub rejected_not_unit: u64,
    /// Rejected as [`Reject::SeqNotIncreasing`].
    pub rejected_seq: u64,
}

impl Validator {
    /// Sequence accounting; `Ok(true)` when this sample starts a new stream.
    fn check_seq(&mut self, seq: u64, stream_start: bool) -> Result<bool, Reject> {
        let restart = match self.last_seq {
            None => true,
            Some(last) if stream_start || seq < last && seq == 0 => {
                self.restarts += 1;
                true
            }
            Some(last) if seq <= last => {
                self.rejected_seq += 1;
                return Err(Reject::SeqNotIncreasing);
            }
            Some(last) => {
                self.gaps += seq - last - 1;
                false
            }
        };
        self.last_seq = Some(seq);
        Ok(restart)
    }

    /// A MargSample: sensor values may be non-finite (the filter handles and flags that), but
    /// the sequence must increase. `Ok(true)` marks a new stream.
    pub fn marg(&mut self, s: &MargSample) -> Result<bool, Reject> {
        self.received += 1;
        let r = self.check_seq(s.seq, s.validity & validity::STREAM_START != 0)?;
        self.accepted += 1;
        Ok(r)
    }

    /// An Attitude: finite, unit quaternion, increasing sequence.
    pub fn attitude(&mut self, a: &Attitude) -> Result<bool, Reject> {
        self.received += 1;
        let q = a.q_body_to_ned;
        if !q.iter().all(|v| v.is_finite()) || !a.rate_rad_s.iter().all(|v| v.is_finite()) {
            self.rejected_non_finite += 1;
            return Err(Reject::NonFinite);
        }
        let n2: f64 = q.iter().map(|v| v * v).sum();
        if (n2 - 1.0).abs() > 1e-6 {
            self.rejected_not_unit += 1;
            return Err(Reject::NotUnit);
        }
        let r = self.check_seq(a.seq, false)?;
        self.accepted += 1;
        Ok(r)
    }

    /// An ActuatorCommand: a finite torque demand, increasing sequence.
    pub fn actuator(&mut self, c: &ActuatorCommand) -> Result<bool, Reject> {
        self.received += 1;
        if !c.torque_cmd.iter().all(|v| v.is_finite()) {
            self.rejected_non_finite += 1;
            return Err(Reject::NonFinite);
        }
        let r = self.check_seq(c.seq, false)?;
        self.accepted += 1;
        Ok(r)
    }

    /// Every payload rejected, for whatever reason.
    pub fn rejected(&self) -> u64 {
        self.rejected_non_finite + self.rejected_not_unit + self.rejected_seq
    }
}
