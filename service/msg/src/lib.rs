//! margbus-msg: what margbus processes say to each other over iceoryx2.
//!
//! * Payloads [`MargSample`] and [`Attitude`]: `#[repr(C)]`, fixed size, plain `Copy` data with
//!   units and frames in the field names, identical in Rust and in a C/Python struct.
//! * Service names: `margbus/marg`, `margbus/attitude/<estimator>`; each has an event service of
//!   the same name that is notified after every sample.
//! * Service attributes (`margbus.payload_version`, …): a process built for another payload
//!   version is refused when it opens a service ([`open_marg`], [`open_attitude`]).
//! * Receive-side validation ([`Validator`]): a consumer never trusts what it reads.
//!
//! Every process opens its services through this crate, so they all agree on the settings.

pub mod calfile;
pub mod cli_config;
pub mod rt;

/// The iceoryx2 release margbus is built and tested against (checked against Cargo.lock by
/// `tests/validation.rs`); a plug-in must use the same version's bindings.
pub const ICEORYX2_VERSION: &str = "0.10.0";
pub mod stats;

use core::fmt;
use iceoryx2::port::event_id::EventId;
use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeKey, AttributeValue, AttributeVerifier};
use iceoryx2::service::port_factory::{event, publish_subscribe};

/// Bumped whenever a payload's layout or meaning changes.
pub const PAYLOAD_VERSION: u32 = 1;
/// Attribute keys every margbus service carries.
pub const ATTR_PAYLOAD_VERSION: &str = "margbus.payload_version";
pub const ATTR_FRAME: &str = "margbus.frame";
/// The frame convention of every payload: body FRD, navigation NED, q body → nav.
pub const FRAME: &str = "body=FRD,nav=NED,q=body_to_nav,scalar_first";

pub const MARG_SERVICE: &str = "margbus/marg";
pub const ATTITUDE_SERVICE_PREFIX: &str = "margbus/attitude/";

/// Event id notified after each published sample.
pub const EVENT_SAMPLE: usize = 1;

/// Samples a subscriber may hold unread: 1 s at 2 kHz (and a restarted estimator its whole history), so a logger that is descheduled for
/// a moment on a busy 2-core machine loses nothing. With safe overflow a reader that falls
/// further behind loses the oldest (and counts the gap); it never blocks a publisher.
pub const SUBSCRIBER_BUFFER: usize = 2000;
pub const MAX_SUBSCRIBERS: usize = 16;
pub const MAX_PUBLISHERS: usize = 2;
pub const MAX_NODES: usize = 32;

/// `MargSample::validity` bits.
pub mod validity {
    pub const GYRO: u32 = 1 << 0;
    pub const ACCEL: u32 = 1 << 1;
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
    /// The filter's `Flags` bits (`ATTITUDE_VALID` = bit 18, `HEADING_VALID` = bit 19, …),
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
    pub seq: u64,
    /// `seq` of the Attitude this answers (`u64::MAX` in failsafe without one).
    pub source_seq: u64,
    pub t_publish_ns: u64,
    /// Body torque demand, normalised units (PD law), body FRD.
    pub torque_cmd: [f64; 3],
    /// 0 waiting for a first attitude, 1 active, 2 failsafe (stale or invalid attitude).
    pub state: u32,
    pub reserved: u32,
}

pub const ACTUATOR_SERVICE: &str = "margbus/actuator";

/// `margbus/actuator`.
pub fn open_actuator(node: &Node<ipc::Service>) -> Result<Topic<ActuatorCommand>, OpenError> {
    open_topic(node, ACTUATOR_SERVICE, 0)
}

/// `Attitude::flags` bits set by the estimator process (the filter uses bits 0–19).
pub mod attitude_flags {
    /// The filter's tilt is valid (same bit as the filter's `ATTITUDE_VALID`).
    pub const ATTITUDE_VALID: u32 = 1 << 18;
    /// The filter's heading is valid.
    pub const HEADING_VALID: u32 = 1 << 19;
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
    pub fn estimator_name(&self) -> &str {
        let n = self.estimator.iter().position(|&b| b == 0).unwrap_or(16);
        core::str::from_utf8(&self.estimator[..n]).unwrap_or("?")
    }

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

/// CLOCK_MONOTONIC now, ns.
pub fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec it is given; CLOCK_MONOTONIC always exists.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until the CLOCK_MONOTONIC instant `t_ns` (absolute: drift-free periodic loops).
pub fn sleep_until_ns(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: a valid absolute timespec; a null remainder is allowed with TIMER_ABSTIME.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                core::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            break;
        }
        if termination_requested() {
            break;
        }
    }
}

static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// SIGINT or SIGTERM has arrived (iceoryx2's handler, installed by every node). Sticky: iceoryx2
/// resets its own flag when read, and a process asks from more than one place.
pub fn termination_requested() -> bool {
    use std::sync::atomic::Ordering;
    if STOP.load(Ordering::Relaxed) {
        return true;
    }
    let now = iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
    if now {
        STOP.store(true, Ordering::Relaxed);
    }
    now
}

/// An error opening a margbus service, with what to do about it.
#[derive(Debug)]
pub struct OpenError(pub String);

impl fmt::Display for OpenError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for OpenError {}

/// iceoryx2 configuration for a margbus domain: processes of one domain share services,
/// processes of different domains never see each other (tests, side-by-side deployments).
/// The domain becomes the prefix of every shared-memory file (`/dev/shm/margbus_<domain>_…`).
pub fn config_for_domain(domain: &str) -> Result<Config, OpenError> {
    let mut cfg = Config::global_config().clone();
    let prefix = format!("mb_{domain}_");
    cfg.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| {
        OpenError(format!(
            "invalid domain `{domain}` (letters, digits, _ and -, short): {e:?}"
        ))
    })?;
    Ok(cfg)
}

/// A node in `domain`, with iceoryx2's SIGINT/SIGTERM handling; dead nodes' resources
/// (a crashed process's) are cleaned up on the way in.
pub fn node(domain: &str, name: &str) -> Result<Node<ipc::Service>, OpenError> {
    let cfg = config_for_domain(domain)?;
    let node = NodeBuilder::new()
        .name(&NodeName::new(name).map_err(|e| OpenError(format!("node name `{name}`: {e:?}")))?)
        .config(&cfg)
        .create::<ipc::Service>()
        .map_err(|e| {
            let s = format!("{e:?}");
            let hint = if s.contains("Permission") {
                PERMISSION_HINT.to_string()
            } else {
                root_path_denied(&cfg).unwrap_or_default()
            };
            OpenError(format!(
                "cannot create iceoryx2 node `{name}` in domain `{domain}`: {s}{hint}"
            ))
        })?;
    let _ = node.try_cleanup_dead_nodes();
    Ok(node)
}

/// Files of `domain` that iceoryx2 left in `/dev/shm` and its root path (`/tmp/iceoryx2`):
/// every name that starts with the domain's prefix `mb_<domain>_`.
pub fn domain_resources(domain: &str) -> Vec<std::path::PathBuf> {
    let prefix = format!("mb_{domain}_");
    let mut found = Vec::new();
    let root = Config::global_config().global.root_path();
    let root = std::path::PathBuf::from(root.to_string());
    fn walk(dir: &std::path::Path, prefix: &str, found: &mut Vec<std::path::PathBuf>) {
        let Ok(rd) = std::fs::read_dir(dir) else {
            return;
        };
        for e in rd.flatten() {
            let p = e.path();
            if e.file_name().to_string_lossy().starts_with(prefix) {
                found.push(p);
            } else if p.is_dir() {
                walk(&p, prefix, found);
            }
        }
    }
    walk(std::path::Path::new("/dev/shm"), &prefix, &mut found);
    walk(&root, &prefix, &mut found);
    found.sort();
    found
}

/// After every process of `domain` has exited: removes what crashed (SIGKILLed) processes
/// left behind (iceoryx2's dead-node cleanup) and the domain's persistent node counter (the
/// `…node.<version>.global_mgmt` segment iceoryx2 keeps by design), so nothing of the domain
/// stays in `/dev/shm` or the iceoryx2 root path. Returns what is still there (empty when
/// clean). Must not run while a process of the domain is alive: that is the caller's promise
/// (the launcher calls it after its children exited; tests after theirs).
pub fn cleanup_domain(domain: &str) -> Result<Vec<std::path::PathBuf>, OpenError> {
    let cfg = config_for_domain(domain)?;
    {
        // a node of our own runs iceoryx2's dead-node cleanup over the whole domain
        let n = NodeBuilder::new()
            .config(&cfg)
            .create::<ipc::Service>()
            .map_err(|e| OpenError(format!("cannot create a node in `{domain}`: {e:?}")))?;
        let _ = n.try_cleanup_dead_nodes();
        let _ = Node::<ipc::Service>::list(&cfg, |info| {
            if let NodeState::Dead(dead) = info {
                let _ = dead.try_remove_stale_resources();
            }
            CallbackProgression::Continue
        });
    }
    // SAFETY: iceoryx2 requires that no other process uses the domain; see the doc above.
    let _ = unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&cfg) };
    Ok(domain_resources(domain))
}

/// Why a node cannot be created when iceoryx2 only says `InternalError`: the root path
/// (`/tmp/iceoryx2`) exists but belongs to another user.
fn root_path_denied(cfg: &Config) -> Option<String> {
    use std::os::unix::fs::MetadataExt;
    let root = cfg.global.root_path().to_string();
    let md = std::fs::metadata(&root).ok()?;
    let c = std::ffi::CString::new(root.clone()).ok()?;
    // SAFETY: a valid NUL-terminated path.
    let ok = unsafe { libc::access(c.as_ptr(), libc::R_OK | libc::W_OK | libc::X_OK) } == 0;
    (!ok).then(|| {
        format!(
            ": permission denied on iceoryx2's root path {root} (owner uid {}, mode {:o}); \
             run every margbus process as the same service user",
            md.uid(),
            md.mode() & 0o7777
        )
    })
}

const PERMISSION_HINT: &str = ": permission denied (iceoryx2 segments belong to the user that \
created them; run every margbus process as the same service user)";

fn verifier() -> AttributeVerifier {
    let key = |k: &str| AttributeKey::try_from(k).expect("static key fits");
    let val = |v: &str| AttributeValue::try_from(v).expect("static value fits");
    AttributeVerifier::new()
        .require(
            &key(ATTR_PAYLOAD_VERSION),
            &val(&PAYLOAD_VERSION.to_string()),
        )
        .and_then(|v| v.require(&key(ATTR_FRAME), &val(FRAME)))
        .expect("two attributes fit")
}

fn explain<E: fmt::Debug>(what: &str, e: E) -> OpenError {
    let s = format!("{e:?}");
    let hint = if s.contains("IncompatibleAttributes") || s.contains("IncompatibleTypes") {
        format!(
            ": the service exists with another payload version or layout (this process speaks \
             {ATTR_PAYLOAD_VERSION} = {PAYLOAD_VERSION}); stop the other processes or rebuild them from the same margbus version"
        )
    } else if s.contains("Permission") {
        PERMISSION_HINT.to_string()
    } else {
        String::new()
    };
    OpenError(format!("cannot open `{what}`: {s}{hint}"))
}

/// The publish-subscribe and event services of one margbus topic.
pub struct Topic<T: core::fmt::Debug + ZeroCopySend + 'static> {
    pub pubsub: publish_subscribe::PortFactory<ipc::Service, T, ()>,
    pub event: event::PortFactory<ipc::Service>,
    pub name: String,
}

type Port<P> = Result<P, OpenError>;

impl<T: core::fmt::Debug + ZeroCopySend + 'static> Topic<T> {
    /// A subscriber with the margbus buffer (1 s at 2 kHz) that starts with the next sample.
    pub fn subscriber(&self) -> Port<iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>> {
        self.subscriber_with_history(0)
    }

    /// A subscriber that is also handed the last `history` samples the publisher sent before
    /// it connected (at most the service's history size: [`MARG_HISTORY`] on `margbus/marg`,
    /// 0 elsewhere). A restarted estimator uses them for a warm start.
    pub fn subscriber_with_history(
        &self,
        history: usize,
    ) -> Port<iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>> {
        self.pubsub
            .subscriber_builder()
            .buffer_size(SUBSCRIBER_BUFFER)
            .history_request(history)
            .create()
            .map_err(|e| OpenError(format!("cannot subscribe to {}: {e:?}", self.name)))
    }

    pub fn publisher(&self) -> Port<iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>> {
        self.pubsub
            .publisher_builder()
            .create()
            .map_err(|e| OpenError(format!("cannot publish on {}: {e:?}", self.name)))
    }

    /// A listener on the topic's sample event.
    pub fn listener(&self) -> Port<iceoryx2::port::listener::Listener<ipc::Service>> {
        self.event
            .listener_builder()
            .create()
            .map_err(|e| OpenError(format!("cannot listen on {}: {e:?}", self.name)))
    }

    pub fn notifier(&self) -> Port<iceoryx2::port::notifier::Notifier<ipc::Service>> {
        self.event
            .notifier_builder()
            .create()
            .map_err(|e| OpenError(format!("cannot notify on {}: {e:?}", self.name)))
    }

    /// Subscribers connected now.
    pub fn subscribers(&self) -> usize {
        use iceoryx2::service::port_factory::PortFactory;
        self.pubsub.dynamic_config().number_of_subscribers()
    }
}

/// Samples `margbus/marg` keeps for subscribers that connect later (1 s at 2 kHz): a
/// restarted estimator starts from their mean instead of one sample.
pub const MARG_HISTORY: usize = 2000;

fn open_topic<T: core::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
    history: usize,
) -> Result<Topic<T>, OpenError> {
    let sn: ServiceName = name
        .try_into()
        .map_err(|e| OpenError(format!("service name `{name}`: {e:?}")))?;
    let pubsub = node
        .service_builder(&sn)
        .publish_subscribe::<T>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .history_size(history)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_publishers(MAX_PUBLISHERS)
        .max_nodes(MAX_NODES)
        .open_or_create_with_attributes(&verifier())
        .map_err(|e| explain(name, e))?;
    let event = node
        .service_builder(&sn)
        .event()
        .max_nodes(MAX_NODES)
        .max_listeners(MAX_SUBSCRIBERS)
        .max_notifiers(MAX_PUBLISHERS)
        .open_or_create_with_attributes(&verifier())
        .map_err(|e| explain(name, e))?;
    Ok(Topic {
        pubsub,
        event,
        name: name.to_string(),
    })
}

/// `margbus/marg`.
pub fn open_marg(node: &Node<ipc::Service>) -> Result<Topic<MargSample>, OpenError> {
    open_topic(node, MARG_SERVICE, MARG_HISTORY)
}

/// `margbus/attitude/<estimator>`.
pub fn open_attitude(
    node: &Node<ipc::Service>,
    estimator: &str,
) -> Result<Topic<Attitude>, OpenError> {
    open_topic(node, &format!("{ATTITUDE_SERVICE_PREFIX}{estimator}"), 0)
}

/// The event id every publisher notifies after a sample.
pub fn sample_event() -> EventId {
    EventId::new(EVENT_SAMPLE)
}

// ---- validation -------------------------------------------------------------------------

/// Why a received payload was rejected.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reject {
    NonFinite,
    NotUnit,
    SeqNotIncreasing,
}

/// Receive-side bookkeeping: sequence gaps, restarts and rejects, counted, never fatal.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Validator {
    last_seq: Option<u64>,
    pub received: u64,
    pub accepted: u64,
    /// Samples missing between accepted ones (overflow of a slow reader, or loss).
    pub gaps: u64,
    /// Streams that restarted at a lower seq (a restarted publisher).
    pub restarts: u64,
    pub rejected_non_finite: u64,
    pub rejected_not_unit: u64,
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

    pub fn rejected(&self) -> u64 {
        self.rejected_non_finite + self.rejected_not_unit + self.rejected_seq
    }
}
