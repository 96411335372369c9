//! margbus's payloads as Foxglove shows them: the JSON forms of `margbus viz`'s live channels,
//! with the topics and field names of the flight log's protobuf records
//! (`margbus_runtime::flightlog`), so one layout (`deploy/foxglove/margbus.json`) opens both;
//! and the flight log's transform in Foxglove's protobuf `FrameTransform`
//! ([`frame_transform_pb`]).
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `margbus/attitude/<name>` | `margbus.Attitude` | the fields, plus `roll_deg`, `pitch_deg`, `yaw_deg` (ZYX of body FRD → NED) |
//! | `margbus/tf/<name>` | `foxglove.FrameTransform` | `ned` → `body_frd/<name>`, for the 3D panel |
//! | `margbus/actuator` | `margbus.ActuatorCommand` | the controller's state and torque demand (live only) |
//!
//! Live: message encoding `json`, schema encoding `jsonschema`. A transform's timestamp is on
//! the clock of its source's log times: CLOCK_MONOTONIC in the flight log (its log time is
//! the sample time), the wall clock live (the server stamps messages with it).

use margbus_filters::Quat;
use margbus_msg::{ActuatorCommand, Attitude};
use serde_json::{json, Value};

/// Topic of an estimator's attitude.
pub fn attitude_topic(name: &str) -> String {
    format!("{}{name}", margbus_msg::ATTITUDE_SERVICE_PREFIX)
}

/// Topic of an estimator's frame transform.
pub fn tf_topic(name: &str) -> String {
    format!("margbus/tf/{name}")
}

/// The body frame of estimator `name` in the 3D panel.
pub fn body_frame(name: &str) -> String {
    format!("body_frd/{name}")
}

fn num() -> Value {
    json!({"type": "number"})
}

fn arr(n: usize) -> Value {
    json!({"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n})
}

/// `(name, jsonschema)` of [`attitude`].
pub fn attitude_schema() -> (&'static str, Value) {
    object_schema(
        "margbus.Attitude",
        json!({
            "seq": num(), "source_seq": num(), "t_sample_ns": num(), "t_publish_ns": num(),
            "q_body_to_ned": arr(4), "rate_rad_s": arr(3), "flags": num(),
            "estimator": {"type": "string"},
            "roll_deg": num(), "pitch_deg": num(), "yaw_deg": num(),
            "attitude_valid": {"type": "boolean"}, "heading_valid": {"type": "boolean"},
            "tilt_settled": {"type": "boolean"}, "heading_settled": {"type": "boolean"},
            "input_stale": {"type": "boolean"}
        }),
    )
}

/// `(name, jsonschema)` of an object called `name` with `properties`.
fn object_schema(name: &'static str, properties: Value) -> (&'static str, Value) {
    let schema = json!({"type": "object", "title": name, "properties": properties});
    (name, schema)
}

/// An attitude, with its ZYX Euler angles and its main flags spelled out for the Plot panel.
pub fn attitude(a: &Attitude) -> Value {
    use margbus_msg::attitude_flags as f;
    let q = a.q_body_to_ned;
    let [r, p, y] = Quat::from_array(q).to_euler();
    json!({
        "seq": a.seq, "source_seq": a.source_seq, "t_sample_ns": a.t_sample_ns,
        "t_publish_ns": a.t_publish_ns, "q_body_to_ned": q, "rate_rad_s": a.rate_rad_s,
        "flags": a.flags, "estimator": a.estimator_name(),
        "roll_deg": r.to_degrees(), "pitch_deg": p.to_degrees(), "yaw_deg": y.to_degrees(),
        "attitude_valid": a.flags & f::ATTITUDE_VALID != 0,
        "heading_valid": a.flags & f::HEADING_VALID != 0,
        "tilt_settled": a.flags & f::TILT_SETTLED != 0,
        "heading_settled": a.flags & f::HEADING_SETTLED != 0,
        "input_stale": a.flags & f::INPUT_STALE != 0,
    })
}

/// `(name, jsonschema)` of [`frame_transform`]: Foxglove's `FrameTransform`.
pub fn frame_transform_schema() -> (&'static str, Value) {
    let vec3 = json!({"type": "object", "properties": {"x": num(), "y": num(), "z": num()}});
    object_schema(
        "foxglove.FrameTransform",
        json!({
            "timestamp": {"type": "object", "properties": {"sec": num(), "nsec": num()}},
            "parent_frame_id": {"type": "string"},
            "child_frame_id": {"type": "string"},
            "translation": vec3,
            "rotation": {"type": "object", "properties": {
                "x": num(), "y": num(), "z": num(), "w": num()}}
        }),
    )
}

/// `ned` → `body_frd/<name>`: the body frame's orientation in NED, which is
/// `q_body_to_ned` (Foxglove orders it x, y, z, w), stamped `t_ns`.
pub fn frame_transform(a: &Attitude, t_ns: u64) -> Value {
    let q = a.q_body_to_ned;
    json!({
        "timestamp": {"sec": t_ns / 1_000_000_000, "nsec": t_ns % 1_000_000_000},
        "parent_frame_id": "ned",
        "child_frame_id": body_frame(a.estimator_name()),
        "translation": {"x": 0.0, "y": 0.0, "z": 0.0},
        "rotation": {"x": q[1], "y": q[2], "z": q[3], "w": q[0]},
    })
}

/// `(name, jsonschema)` of [`actuator`].
pub fn actuator_schema() -> (&'static str, Value) {
    object_schema(
        "margbus.ActuatorCommand",
        json!({
            "seq": num(), "source_seq": num(), "t_publish_ns": num(),
            "torque_cmd": arr(3), "state": num(), "state_name": {"type": "string"}
        }),
    )
}

/// The controller's output; `state_name` is `waiting`, `active` or `failsafe`.
pub fn actuator(c: &ActuatorCommand) -> Value {
    let state = match c.state {
        0 => "waiting",
        1 => "active",
        2 => "failsafe",
        _ => "unknown",
    };
    json!({
        "seq": c.seq,
        "source_seq": if c.source_seq == u64::MAX { Value::Null } else { c.source_seq.into() },
        "t_publish_ns": c.t_publish_ns, "torque_cmd": c.torque_cmd, "state": c.state,
        "state_name": state,
    })
}

/// [`frame_transform`] as Foxglove's protobuf `FrameTransform` (the flight log's form),
/// stamped with the attitude's sample time.
pub fn frame_transform_pb(a: &Attitude) -> margbus_runtime::flightlog::FrameTransformRecord {
    use margbus_runtime::flightlog::{FrameTransformRecord, Quaternion, Timestamp, Vector3};
    let q = a.q_body_to_ned;
    let t = a.t_sample_ns;
    FrameTransformRecord {
        timestamp: Some(Timestamp {
            seconds: (t / 1_000_000_000) as i64,
            nanos: (t % 1_000_000_000) as i32,
        }),
        parent_frame_id: "ned".into(),
        child_frame_id: body_frame(a.estimator_name()),
        translation: Some(Vector3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        }),
        rotation: Some(Quaternion {
            x: q[1],
            y: q[2],
            z: q[3],
            w: q[0],
        }),
    }
}
