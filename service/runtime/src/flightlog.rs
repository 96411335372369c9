//! The flight log's format: MCAP with zstd-compressed chunks, one channel per service, every
//! message protobuf with its schema in the file (a `FileDescriptorSet`, so Foxglove, the
//! `mcap` tools and any protobuf reader decode it with nothing else).
//!
//! | topic | schema | from |
//! |---|---|---|
//! | `margbus/marg` | `margbus.MargSample` | [`MargSample`], every field, NaN kept |
//! | `margbus/attitude/<name>` | `margbus.Attitude` | [`Attitude`], plus Euler angles and flags spelled out for plots |
//! | `margbus/tf/<name>` | `foxglove.FrameTransform` | written by the logger (Foxglove's own schema) |
//!
//! The log time of a message is its sample time (`t_sample_ns`, CLOCK_MONOTONIC), its publish
//! time `t_publish_ns`. A sample read back ([`read_samples`]) is bit for bit the one that was
//! published, which is what makes a replay reproduce the logged attitudes exactly.
//!
//! A file cut short (a killed logger, a power cut, a full disk) reads up to its last whole
//! chunk: [`read_channel`] stops there and says so.

use margbus_msg::{Attitude, MargSample};
use prost::Message;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet};
use std::path::{Path, PathBuf};

/// Schema name of [`MargRecord`].
pub const MARG_SCHEMA: &str = "margbus.MargSample";
/// Schema name of [`AttitudeRecord`].
pub const ATTITUDE_SCHEMA: &str = "margbus.Attitude";
/// Schema name of [`FrameTransformRecord`]: Foxglove's own, which its 3D panel knows.
pub const TF_SCHEMA: &str = "foxglove.FrameTransform";
/// MCAP's schema encoding and message encoding for protobuf.
pub const PROTOBUF: &str = "protobuf";

/// `google.protobuf.Timestamp`.
#[derive(Clone, Copy, PartialEq, Message)]
pub struct Timestamp {
    #[prost(int64, tag = "1")]
    pub seconds: i64,
    #[prost(int32, tag = "2")]
    pub nanos: i32,
}

/// `foxglove.Vector3`.
#[derive(Clone, Copy, PartialEq, Message)]
pub struct Vector3 {
    #[prost(double, tag = "1")]
    pub x: f64,
    #[prost(double, tag = "2")]
    pub y: f64,
    #[prost(double, tag = "3")]
    pub z: f64,
}

/// `foxglove.Quaternion`.
#[derive(Clone, Copy, PartialEq, Message)]
pub struct Quaternion {
    #[prost(double, tag = "1")]
    pub x: f64,
    #[prost(double, tag = "2")]
    pub y: f64,
    #[prost(double, tag = "3")]
    pub z: f64,
    #[prost(double, tag = "4")]
    pub w: f64,
}

/// `margbus/tf/<name>` on the wire: Foxglove's `FrameTransform` (field for field its
/// published schema, written here rather than linking the Foxglove SDK into every process).
#[derive(Clone, PartialEq, Message)]
pub struct FrameTransformRecord {
    #[prost(message, optional, tag = "1")]
    pub timestamp: Option<Timestamp>,
    #[prost(string, tag = "2")]
    pub parent_frame_id: String,
    #[prost(string, tag = "3")]
    pub child_frame_id: String,
    #[prost(message, optional, tag = "4")]
    pub translation: Option<Vector3>,
    #[prost(message, optional, tag = "5")]
    pub rotation: Option<Quaternion>,
}

/// `margbus/marg` on the wire: [`MargSample`] field for field (without `reserved`).
#[derive(Clone, PartialEq, Message)]
pub struct MargRecord {
    #[prost(uint64, tag = "1")]
    pub seq: u64,
    #[prost(uint64, tag = "2")]
    pub t_sample_ns: u64,
    #[prost(uint64, tag = "3")]
    pub t_publish_ns: u64,
    #[prost(uint64, tag = "4")]
    pub period_ns: u64,
    #[prost(double, repeated, tag = "5")]
    pub gyro_rad_s: Vec<f64>,
    #[prost(double, repeated, tag = "6")]
    pub specific_force_m_s2: Vec<f64>,
    #[prost(double, repeated, tag = "7")]
    pub mag_ut: Vec<f64>,
    #[prost(double, repeated, tag = "8")]
    pub truth_q_body_to_ned: Vec<f64>,
    #[prost(uint32, tag = "9")]
    pub validity: u32,
}

/// `margbus/attitude/<name>` on the wire: [`Attitude`]'s fields, and for the plots (the
/// layout in deploy/foxglove) its ZYX Euler angles, degrees, and its main flags as booleans.
#[derive(Clone, PartialEq, Message)]
pub struct AttitudeRecord {
    #[prost(uint64, tag = "1")]
    pub seq: u64,
    #[prost(uint64, tag = "2")]
    pub source_seq: u64,
    #[prost(uint64, tag = "3")]
    pub t_sample_ns: u64,
    #[prost(uint64, tag = "4")]
    pub t_publish_ns: u64,
    #[prost(double, repeated, tag = "5")]
    pub q_body_to_ned: Vec<f64>,
    #[prost(double, repeated, tag = "6")]
    pub rate_rad_s: Vec<f64>,
    #[prost(uint32, tag = "7")]
    pub flags: u32,
    #[prost(string, tag = "8")]
    pub estimator: String,
    #[prost(float, tag = "9")]
    pub roll_deg: f32,
    #[prost(float, tag = "10")]
    pub pitch_deg: f32,
    #[prost(float, tag = "11")]
    pub yaw_deg: f32,
    #[prost(bool, tag = "12")]
    pub attitude_valid: bool,
    #[prost(bool, tag = "13")]
    pub heading_valid: bool,
    #[prost(bool, tag = "14")]
    pub tilt_settled: bool,
    #[prost(bool, tag = "15")]
    pub heading_settled: bool,
    #[prost(bool, tag = "16")]
    pub input_stale: bool,
}

impl MargRecord {
    pub fn from_sample(s: &MargSample) -> Self {
        MargRecord {
            seq: s.seq,
            t_sample_ns: s.t_sample_ns,
            t_publish_ns: s.t_publish_ns,
            period_ns: s.period_ns,
            gyro_rad_s: s.gyro_rad_s.to_vec(),
            specific_force_m_s2: s.specific_force_m_s2.to_vec(),
            mag_ut: s.mag_ut.to_vec(),
            truth_q_body_to_ned: s.truth_q_body_to_ned.to_vec(),
            validity: s.validity,
        }
    }

    /// The sample, or what is wrong with the record.
    pub fn to_sample(&self) -> Result<MargSample, crate::Error> {
        fn arr<const N: usize>(v: &[f64], what: &str) -> Result<[f64; N], crate::Error> {
            v.try_into().map_err(|_| {
                crate::Error::value(
                    format!("MargSample.{what}"),
                    "",
                    format!("{} values, not {N}", v.len()),
                )
            })
        }
        Ok(MargSample {
            seq: self.seq,
            t_sample_ns: self.t_sample_ns,
            t_publish_ns: self.t_publish_ns,
            period_ns: self.period_ns,
            gyro_rad_s: arr(&self.gyro_rad_s, "gyro_rad_s")?,
            specific_force_m_s2: arr(&self.specific_force_m_s2, "specific_force_m_s2")?,
            mag_ut: arr(&self.mag_ut, "mag_ut")?,
            truth_q_body_to_ned: arr(&self.truth_q_body_to_ned, "truth_q_body_to_ned")?,
            validity: self.validity,
            reserved: 0,
        })
    }
}

impl AttitudeRecord {
    pub fn from_attitude(a: &Attitude) -> Self {
        use margbus_msg::attitude_flags as f;
        let q = a.q_body_to_ned;
        let [r, p, y] = margbus_filters::Quat::from_array(q).to_euler();
        AttitudeRecord {
            seq: a.seq,
            source_seq: a.source_seq,
            t_sample_ns: a.t_sample_ns,
            t_publish_ns: a.t_publish_ns,
            q_body_to_ned: q.to_vec(),
            rate_rad_s: a.rate_rad_s.to_vec(),
            flags: a.flags,
            estimator: a.estimator_name().to_string(),
            roll_deg: r.to_degrees() as f32,
            pitch_deg: p.to_degrees() as f32,
            yaw_deg: y.to_degrees() as f32,
            attitude_valid: a.flags & f::ATTITUDE_VALID != 0,
            heading_valid: a.flags & f::HEADING_VALID != 0,
            tilt_settled: a.flags & f::TILT_SETTLED != 0,
            heading_settled: a.flags & f::HEADING_SETTLED != 0,
            input_stale: a.flags & f::INPUT_STALE != 0,
        }
    }
}

fn field(name: &str, number: i32, ty: Type, repeated: bool) -> FieldDescriptorProto {
    FieldDescriptorProto {
        name: Some(name.into()),
        number: Some(number),
        label: Some(if repeated {
            Label::Repeated
        } else {
            Label::Optional
        } as i32),
        r#type: Some(ty as i32),
        json_name: Some(name.into()),
        ..Default::default()
    }
}

/// The `FileDescriptorSet` of `margbus.proto` (proto3, package `margbus`): both messages, as
/// MCAP's protobuf schemas carry them. Its fields are the ones of the structs above (a test
/// decodes through it).
pub fn file_descriptor_set() -> Vec<u8> {
    use Type::*;
    let u64f = |n, i| field(n, i, Uint64, false);
    let rep = |n, i| field(n, i, Double, true);
    let marg = DescriptorProto {
        name: Some("MargSample".into()),
        field: vec![
            u64f("seq", 1),
            u64f("t_sample_ns", 2),
            u64f("t_publish_ns", 3),
            u64f("period_ns", 4),
            rep("gyro_rad_s", 5),
            rep("specific_force_m_s2", 6),
            rep("mag_ut", 7),
            rep("truth_q_body_to_ned", 8),
            field("validity", 9, Uint32, false),
        ],
        ..Default::default()
    };
    let mut att_fields = vec![
        u64f("seq", 1),
        u64f("source_seq", 2),
        u64f("t_sample_ns", 3),
        u64f("t_publish_ns", 4),
        rep("q_body_to_ned", 5),
        rep("rate_rad_s", 6),
        field("flags", 7, Uint32, false),
        field("estimator", 8, String, false),
        field("roll_deg", 9, Float, false),
        field("pitch_deg", 10, Float, false),
        field("yaw_deg", 11, Float, false),
    ];
    for (i, n) in [
        "attitude_valid",
        "heading_valid",
        "tilt_settled",
        "heading_settled",
        "input_stale",
    ]
    .into_iter()
    .enumerate()
    {
        att_fields.push(field(n, 12 + i as i32, Bool, false));
    }
    let att = DescriptorProto {
        name: Some("Attitude".into()),
        field: att_fields,
        ..Default::default()
    };
    FileDescriptorSet {
        file: vec![FileDescriptorProto {
            name: Some("margbus.proto".into()),
            package: Some("margbus".into()),
            message_type: vec![marg, att],
            syntax: Some("proto3".into()),
            ..Default::default()
        }],
    }
    .encode_to_vec()
}

fn message_field(name: &str, number: i32, type_name: &str) -> FieldDescriptorProto {
    FieldDescriptorProto {
        type_name: Some(type_name.into()),
        ..field(name, number, Type::Message, false)
    }
}

/// The `FileDescriptorSet` of `foxglove.FrameTransform`: `google/protobuf/timestamp.proto`
/// and Foxglove's `FrameTransform`, `Vector3` and `Quaternion`.
pub fn tf_descriptor_set() -> Vec<u8> {
    use Type::*;
    let msg = |name: &str, field: Vec<FieldDescriptorProto>| DescriptorProto {
        name: Some(name.into()),
        field,
        ..Default::default()
    };
    let xyz = |w: bool| {
        let mut f: Vec<_> = ["x", "y", "z"]
            .iter()
            .enumerate()
            .map(|(i, n)| field(n, i as i32 + 1, Double, false))
            .collect();
        if w {
            f.push(field("w", 4, Double, false));
        }
        f
    };
    let timestamp = FileDescriptorProto {
        name: Some("google/protobuf/timestamp.proto".into()),
        package: Some("google.protobuf".into()),
        message_type: vec![msg(
            "Timestamp",
            vec![
                field("seconds", 1, Int64, false),
                field("nanos", 2, Int32, false),
            ],
        )],
        syntax: Some("proto3".into()),
        ..Default::default()
    };
    let tf = FileDescriptorProto {
        name: Some("foxglove/FrameTransform.proto".into()),
        package: Some("foxglove".into()),
        dependency: vec!["google/protobuf/timestamp.proto".into()],
        message_type: vec![
            msg(
                "FrameTransform",
                vec![
                    message_field("timestamp", 1, ".google.protobuf.Timestamp"),
                    field("parent_frame_id", 2, String, false),
                    field("child_frame_id", 3, String, false),
                    message_field("translation", 4, ".foxglove.Vector3"),
                    message_field("rotation", 5, ".foxglove.Quaternion"),
                ],
            ),
            msg("Vector3", xyz(false)),
            msg("Quaternion", xyz(true)),
        ],
        syntax: Some("proto3".into()),
        ..Default::default()
    };
    FileDescriptorSet {
        file: vec![timestamp, tf],
    }
    .encode_to_vec()
}

/// What [`read_samples`] could not do.
#[derive(Debug)]
pub enum FlightLogError {
    Io(PathBuf, std::io::Error),
    /// Not an MCAP file at all (its magic or its header is wrong).
    NotMcap(PathBuf, String),
    /// A record that does not decode.
    BadRecord {
        path: PathBuf,
        index: usize,
        why: String,
    },
}

impl std::fmt::Display for FlightLogError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FlightLogError::Io(p, e) => write!(f, "{}: {e}", p.display()),
            FlightLogError::NotMcap(p, why) => {
                write!(f, "{}: not an MCAP file ({why})", p.display())
            }
            FlightLogError::BadRecord { path, index, why } => {
                write!(f, "{}: sample {index}: {why}", path.display())
            }
        }
    }
}

impl std::error::Error for FlightLogError {}

/// The samples of a flight log, in the order they were logged.
pub struct Samples {
    pub samples: Vec<MargSample>,
    /// The file ends without its footer (cut short); `samples` holds what its whole chunks had.
    pub truncated: bool,
}

/// Reads every `margbus/marg` sample of an MCAP flight log, also one cut short.
pub fn read_samples(path: &Path) -> Result<Samples, FlightLogError> {
    let (records, truncated) =
        read_channel::<MargRecord>(path, margbus_msg::MARG_SERVICE, MARG_SCHEMA)?;
    let samples = records
        .iter()
        .enumerate()
        .map(|(index, r)| {
            r.to_sample().map_err(|why| FlightLogError::BadRecord {
                path: path.into(),
                index,
                why: why.to_string(),
            })
        })
        .collect::<Result<_, _>>()?;
    Ok(Samples { samples, truncated })
}

/// Reads the attitudes of estimator `name` (`margbus/attitude/<name>`) of a flight log, and
/// whether it was cut short.
pub fn read_attitudes(
    path: &Path,
    name: &str,
) -> Result<(Vec<AttitudeRecord>, bool), FlightLogError> {
    let topic = format!("{}{name}", margbus_msg::ATTITUDE_SERVICE_PREFIX);
    read_channel(path, &topic, ATTITUDE_SCHEMA)
}

/// Every message of `topic` (whose schema is `schema`) of an MCAP file, decoded, in file
/// order (none if it has none: a segment opened just before the logger stopped), and
/// whether the file was cut short (then up to its last whole chunk).
pub fn read_channel<M: Message + Default>(
    path: &Path,
    topic: &str,
    schema: &str,
) -> Result<(Vec<M>, bool), FlightLogError> {
    let bytes = std::fs::read(path).map_err(|e| FlightLogError::Io(path.into(), e))?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(FlightLogError::NotMcap(path.into(), "no MCAP magic".into()));
    }
    let mut out = Vec::new();
    let mut truncated = false;
    let stream = mcap::MessageStream::new(&bytes)
        .map_err(|e| FlightLogError::NotMcap(path.into(), e.to_string()))?;
    for m in stream {
        let Ok(m) = m else {
            // a record or chunk cut short: the end of what was written
            truncated = true;
            break;
        };
        let ch = &m.channel;
        if ch.topic != topic || ch.schema.as_ref().is_none_or(|s| s.name != schema) {
            continue;
        }
        let r = M::decode(&m.data[..]).map_err(|e| FlightLogError::BadRecord {
            path: path.into(),
            index: out.len(),
            why: e.to_string(),
        })?;
        out.push(r);
    }
    if !bytes.ends_with(mcap::MAGIC) {
        truncated = true;
    }
    Ok((out, truncated))
}
