//! The summary each process writes when it stops (`<out>/<file>.json`), as types. The process
//! fills one in; the launcher, the benchmarks and the tests read the same type back with
//! [`Summary::read`], so a key is spelled once, here, and a renamed field breaks the build
//! rather than a reader. Durations are ns unless a field's name says otherwise.
//!
//! Invariant: a field is required unless some writer may leave it out (a plug-in, a
//! source without pacing), so reading a wrong or truncated file fails with the file's
//! name ([`SummaryError`]) rather than giving zeros.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A summary file that could not be read or written.
#[derive(Debug)]
pub enum SummaryError {
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    Json {
        path: PathBuf,
        error: serde_json::Error,
    },
}

impl std::fmt::Display for SummaryError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SummaryError::Io { path, error } => write!(f, "{}: {error}", path.display()),
            SummaryError::Json { path, error } => {
                write!(f, "{}: not the summary expected: {error}", path.display())
            }
        }
    }
}

impl std::error::Error for SummaryError {}

/// A process's summary: the file it goes to, and reading and writing it.
pub trait Summary: Serialize + DeserializeOwned {
    /// The file's name in the output directory; `{name}` in it stands for the estimator's
    /// name, in the files that have one per instance.
    const FILE: &'static str;

    /// [`Self::FILE`] for the instance `name`.
    fn file_name(name: &str) -> String {
        Self::FILE.replace("{name}", name)
    }

    /// `dir/<file>`.
    fn path(dir: &Path, name: &str) -> PathBuf {
        dir.join(Self::file_name(name))
    }

    /// Reads a summary file.
    fn read_file(path: &Path) -> Result<Self, SummaryError> {
        let text = std::fs::read_to_string(path).map_err(|error| SummaryError::Io {
            path: path.into(),
            error,
        })?;
        serde_json::from_str(&text).map_err(|error| SummaryError::Json {
            path: path.into(),
            error,
        })
    }

    /// Reads `dir/<file>`.
    fn read(dir: &Path, name: &str) -> Result<Self, SummaryError> {
        Self::read_file(&Self::path(dir, name))
    }

    /// Writes the summary to `path` (pretty JSON, a newline at the end), creating its
    /// directory.
    fn write_file(&self, path: &Path) -> Result<(), SummaryError> {
        let io = |error| SummaryError::Io {
            path: path.into(),
            error,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let text = serde_json::to_string_pretty(self).map_err(|error| SummaryError::Json {
            path: path.into(),
            error,
        })?;
        std::fs::write(path, text + "\n").map_err(io)
    }

    /// Writes `dir/<file>`.
    fn write(&self, dir: &Path, name: &str) -> Result<(), SummaryError> {
        self.write_file(&Self::path(dir, name))
    }
}

/// One latency stage's distribution, ns.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Latency {
    pub p50: u64,
    pub p90: u64,
    pub p99: u64,
    pub p999: u64,
    pub max: u64,
    pub count: u64,
}

/// Stages by key (`Stage::key`), in key order.
pub type Latencies = BTreeMap<String, Latency>;

/// CPU time a process used over its run.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct Cpu {
    pub busy_ns: u64,
    pub wall_ns: u64,
    /// Of one core.
    pub pct: f64,
}

/// A real-time request and whether the kernel granted it.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
pub struct Granted<T> {
    pub requested: T,
    pub granted: bool,
}

/// What `rt::setup` was asked for and got; a field is absent when it was not asked for.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Realtime {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu: Option<Granted<usize>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rt_priority: Option<Granted<i32>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mlockall: Option<bool>,
}

/// The hybrid wait's account of a run (`null` in the other wait modes).
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct HybridWait {
    pub period_ns: f64,
    pub lead_ns: f64,
    pub locked: bool,
    pub arrivals: u64,
    pub acquisitions: u64,
    pub missing: u64,
    pub timed_wakes: u64,
    pub on_time: u64,
    pub late: u64,
    pub fallbacks: u64,
    pub event_waits: u64,
    pub backoffs: u64,
    pub late_fraction_target: f64,
    pub distributions_ns: Latencies,
}

/// What the IIO capture counted.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq, Eq)]
pub struct IioCounts {
    pub gyro_scans: u64,
    pub accel_scans: u64,
    pub magn_scans: u64,
    /// Samples published without the accelerometer (it skipped or was late).
    pub accel_missing: u64,
    /// Accelerometer scans that matched no gyro scan (dropped).
    pub accel_unpaired: u64,
    /// Field readings replaced by a newer one before a sample took them.
    pub magn_superseded: u64,
    /// Samples that carried a field.
    pub magn_published: u64,
    /// The device went away and came back.
    pub reopened: u64,
    pub partial_reads: u64,
}

/// A rate an IIO device reported.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct DeviceRate {
    pub device: String,
    pub rate_hz: Option<f64>,
}

/// `ingest.json` (or the file `--summary` names).
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Ingest {
    /// `sim`, `replay`, `calibration` or `iio`.
    pub source: String,
    pub samples_published: u64,
    /// Sample deadlines missed by more than a period (paced sources only).
    #[serde(default)]
    pub deadline_misses: u64,
    /// Samples the transport refused (the benchmark's socket baseline; iceoryx2's ingest
    /// stops at a refused send).
    #[serde(default)]
    pub send_errors: u64,
    /// The pacing period (paced sources only).
    #[serde(default)]
    pub period_ns: Option<u64>,
    #[serde(default)]
    pub cpu: Option<Cpu>,
    pub realtime: Realtime,
    pub calibrated: bool,
    #[serde(default)]
    pub iio: Option<IioCounts>,
    #[serde(default)]
    pub rates_hz: Vec<DeviceRate>,
    pub latency_ns: Latencies,
}

impl Summary for Ingest {
    const FILE: &'static str = "ingest.json";
}

/// `estimator_<name>.json`. A plug-in (any estimator in the domain) writes at least
/// `name`, `samples_received`, `attitudes_published` and `sequence_gaps`; the rest is
/// margbus's estimator's own account and defaults to zero.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Estimator {
    pub name: String,
    pub samples_received: u64,
    pub attitudes_published: u64,
    pub sequence_gaps: u64,
    /// The filter and its parameters' label.
    #[serde(default)]
    pub filter: String,
    #[serde(default)]
    pub mode: String,
    /// The last attitude republished flagged INPUT_STALE when the input stopped.
    #[serde(default)]
    pub stale_published: u64,
    /// Samples of the service's history the estimator started from.
    #[serde(default)]
    pub history_used: u64,
    #[serde(default)]
    pub rejected_uncalibrated: u64,
    #[serde(default)]
    pub stream_restarts: u64,
    #[serde(default)]
    pub rejected_samples: u64,
    #[serde(default)]
    pub send_errors: u64,
    #[serde(default)]
    pub receive_errors: u64,
    #[serde(default)]
    pub foreign_writer_samples: u64,
    #[serde(default)]
    pub deadline_misses: u64,
    #[serde(default)]
    pub wait: Option<HybridWait>,
    #[serde(default)]
    pub cpu: Option<Cpu>,
    #[serde(default)]
    pub realtime: Realtime,
    #[serde(default)]
    pub latency_ns: Latencies,
}

impl Summary for Estimator {
    const FILE: &'static str = "estimator_{name}.json";
}

/// The logger's account of one estimator's attitudes.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq, Eq)]
pub struct LoggedAttitude {
    pub rows: u64,
    /// The sequence number of the first attitude logged (0 when the logger saw the stream
    /// from its start); none before the first.
    #[serde(default)]
    pub first_seq: Option<u64>,
    pub sequence_gaps: u64,
    pub rejected: u64,
    pub restarts: u64,
    pub foreign_writer_samples: u64,
}

/// What the flight-log recorder did.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq, Eq)]
pub struct FlightLog {
    pub messages: u64,
    /// Messages not in any file: refused while the disk was full or logging had stopped, and
    /// those of a chunk a write error cut off.
    pub dropped: u64,
    pub write_errors: u64,
    pub last_error: Option<String>,
    pub segments_opened: u64,
    pub segments_removed: u64,
    /// Bytes in this run's segments.
    pub bytes: u64,
    pub stopped_at_budget: bool,
}

/// `logger.json`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Logger {
    pub marg_rows: u64,
    pub marg_sequence_gaps: u64,
    pub marg_restarts: u64,
    pub marg_foreign_writer_samples: u64,
    /// By estimator name.
    pub attitude: BTreeMap<String, LoggedAttitude>,
    /// The samples' and every estimator's together.
    pub sequence_gaps: u64,
    pub flight_log: Option<FlightLog>,
    pub cpu: Cpu,
}

impl Summary for Logger {
    const FILE: &'static str = "logger.json";
}

/// `controller.json`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Controller {
    /// The estimator it follows.
    pub attitude: String,
    pub attitudes_received: u64,
    pub commands_published: u64,
    /// What it waits for before it engages: `valid` or `tilt-settled`.
    pub engage: String,
    /// Valid attitudes it waited through before it engaged.
    pub waited_unsettled: u64,
    pub sequence_gaps: u64,
    pub rejected: u64,
    pub failsafe_ms: f64,
    pub failsafe_entries: u64,
    /// `waiting`, `engaged` or `failsafe`.
    pub final_state: String,
    pub mode: String,
    pub wait: Option<HybridWait>,
    pub cpu: Cpu,
    pub realtime: Realtime,
    pub latency_ns: Latencies,
}

impl Summary for Controller {
    const FILE: &'static str = "controller.json";
}

/// p50 / p99 / max of a set of angles, degrees (`None` for an empty set).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct Angles {
    pub p50: Option<f64>,
    pub p99: Option<f64>,
    pub max: Option<f64>,
    pub count: u64,
}

/// BROAD's errors against the samples' truth, degrees (`None` without truth).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq)]
pub struct TruthErrors {
    pub samples: u64,
    pub total_rmse_deg: Option<f64>,
    pub heading_rmse_deg: Option<f64>,
    pub inclination_rmse_deg: Option<f64>,
}

/// `margbus-compare`'s account of one estimator.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Compared {
    pub answers: u64,
    pub missing: u64,
    pub duplicates: u64,
    pub stale: u64,
    pub rejected: u64,
    pub angle_to_reference_deg: Angles,
    /// Ingest publish → attitude publish.
    pub latency_ns: Latency,
    pub truth: TruthErrors,
}

/// `compare.json`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Compare {
    pub reference: String,
    pub samples: u64,
    pub samples_with_truth: u64,
    pub estimators: BTreeMap<String, Compared>,
}

impl Summary for Compare {
    const FILE: &'static str = "compare.json";
}

/// MAVLink messages sent, by message name.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq, Eq)]
#[allow(non_snake_case)]
pub struct MavlinkSent {
    pub HEARTBEAT: u64,
    pub ATTITUDE_QUATERNION: u64,
    pub ATTITUDE: u64,
    pub HIGHRES_IMU: u64,
    pub ESTIMATOR_STATUS: u64,
    pub NAMED_VALUE_INT: u64,
}

/// `mavlink.json`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Mavlink {
    pub target: String,
    pub attitude: String,
    pub sent: MavlinkSent,
    /// Attitudes not sent because they were flagged INPUT_STALE.
    pub attitude_withheld_stale: u64,
    pub send_errors: u64,
    pub seconds: f64,
}

impl Summary for Mavlink {
    const FILE: &'static str = "mavlink.json";
}

/// `viz.json`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Viz {
    pub port: u16,
    pub rate_hz: f64,
    pub attitudes_received: u64,
    /// Attitude messages sent, by estimator.
    pub sent: BTreeMap<String, u64>,
    pub actuator_sent: u64,
    pub clients_at_exit: usize,
    pub seconds: f64,
}

impl Summary for Viz {
    const FILE: &'static str = "viz.json";
}

/// One of the Zenoh bridge's exports: a local topic published on a Zenoh key.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct BridgeExport {
    pub topic: String,
    pub key: String,
    /// The rate it is decimated to (on the sample clock); `None`: every sample.
    pub rate_hz: Option<f64>,
    pub received: u64,
    pub sent: u64,
    pub send_errors: u64,
    pub last_seq: Option<u64>,
    /// Local publish → Zenoh put.
    pub latency_ns: Latency,
}

/// One of the Zenoh bridge's imports: a Zenoh key published on a local topic.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct BridgeImport {
    pub key: String,
    pub local: String,
    pub received: u64,
    pub published: u64,
    pub publish_errors: u64,
    /// Samples refused, by reason.
    pub refused: BTreeMap<String, u64>,
    pub seq_gaps: u64,
    pub seq_restarts: u64,
    pub last_seq: Option<u64>,
    /// Remote publish → local publish.
    pub latency_ns: Latency,
}

/// `bridge.json`.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Bridge {
    pub host: String,
    pub zenoh_id: String,
    pub exports: Vec<BridgeExport>,
    /// An import that could not be set up is absent.
    pub imports: Vec<BridgeImport>,
    pub seconds: f64,
}

impl Summary for Bridge {
    const FILE: &'static str = "bridge.json";
}

/// The signal that ended a demo early.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct StoppedBy {
    pub signal: i32,
    pub after_s: f64,
}

/// `summary.json`: `margbus demo`'s account of the whole run, built from the others.
#[derive(Serialize, Deserialize, Clone, Debug, Default, PartialEq)]
pub struct Demo {
    pub samples_published: u64,
    pub attitudes_published: u64,
    /// Attitude rows, every estimator's together.
    pub logger_rows: u64,
    pub logger_sample_rows: u64,
    /// The logger's, every estimator's and the controller's together.
    pub sequence_gaps: u64,
    pub failsafe_ms: f64,
    pub controller_attitudes_received: u64,
    pub controller_engage: String,
    pub controller_waited_unsettled: u64,
    pub controller_commands: u64,
    pub controller_final_state: String,
    pub ingest_deadline_misses: u64,
    pub ingest_realtime: Realtime,
    /// Restarts by process name.
    pub restarts: BTreeMap<String, u32>,
    /// The accuracy table (`None` with `--no-accuracy`).
    pub compare: Option<Compare>,
    pub mavlink: Option<Mavlink>,
    pub kills: Vec<String>,
    pub stopped_by_signal: Option<StoppedBy>,
    pub filters: Vec<String>,
    pub mode: String,
    pub controller_mode: String,
    pub seconds: f64,
    /// Every process's stages; an estimator's are prefixed `<name>/` when there are several.
    pub latency_ns: Latencies,
    pub estimators: BTreeMap<String, Estimator>,
}

impl Summary for Demo {
    const FILE: &'static str = "summary.json";
}
