//! margbus-viz: a live Foxglove WebSocket server of the estimators' attitudes and the
//! controller, for the engineer watching the pipeline.
//!
//! * Per estimator: `margbus/attitude/<name>` (the attitude with roll/pitch/yaw in degrees
//!   and its flags spelled out, for the Plot and State Transitions panels) and
//!   `margbus/tf/<name>` (a `foxglove.FrameTransform` `ned` → `body_frd/<name>`, for the 3D
//!   panel). `margbus/actuator`: the controller's state and torque demand.
//! * The channels, schemas and JSON are [`margbus_consumers::foxglove`]'s, the same as in
//!   the logger's MCAP file, so `deploy/foxglove/margbus.json` opens live data and a
//!   recording alike.
//! * **Outside the 2 kHz path.** The server drains its subscribers at `--rate-hz` (≤ 100)
//!   and sends the latest of each; it has no listener, so no estimator's notify wakes it,
//!   and the WebSocket work runs on the SDK's own threads. A slow client is the SDK's to
//!   buffer (its message backlog), never the pipeline's.
//! * Times: messages are stamped with the wall clock when sent; a transform's timestamp is
//!   its sample's time moved onto the wall clock, so the 3D panel finds it at the log time.

use clap::Parser;
use foxglove::{Context, RawChannel, Schema, WebSocketServer};
use margbus_consumers::foxglove as fx;
use margbus_msg::{ActuatorCommand, Attitude};
use margbus_runtime::node::{Common, Every, Input, Node, Wake};
use margbus_runtime::{now_ns, summary, Error};
use serde_json::Value;
use std::ops::ControlFlow;
use std::sync::Arc;

/// A live Foxglove WebSocket server of margbus's attitudes and controller (decimated, ≤ 100 Hz)
#[derive(Parser, Debug, Clone)]
#[command(name = "margbus-viz")]
pub struct Cli {
    #[command(flatten)]
    pub common: Common,
    /// Estimators to show, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "afcf-plus")]
    pub attitude: Vec<String>,
    /// Address to listen on (`0.0.0.0` for other machines; the protocol has no
    /// authentication, so only on a network you trust).
    #[arg(long, default_value = "127.0.0.1")]
    pub bind: String,
    /// WebSocket port (Foxglove's default is 8765).
    #[arg(long, default_value_t = 8765)]
    pub port: u16,
    /// Messages per second per channel, at most 100.
    #[arg(long, default_value_t = 50.0)]
    pub rate_hz: f64,
}

fn channel(
    ctx: &Arc<Context>,
    topic: &str,
    (name, schema): (&str, Value),
) -> Result<Arc<RawChannel>, Error> {
    ctx.channel_builder(topic)
        .message_encoding("json")
        .schema(Schema::new(
            name,
            "jsonschema",
            schema.to_string().into_bytes(),
        ))
        .build_raw()
        .map_err(|e| Error::value("the Foxglove channel", topic, e))
}

struct Shown {
    name: String,
    input: Input<Attitude>,
    att: Arc<RawChannel>,
    tf: Arc<RawChannel>,
    sent: u64,
}

/// The wall clock now, ns since the epoch, and CLOCK_MONOTONIC now.
fn wall_and_mono() -> (u64, u64) {
    let wall = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    (wall, now_ns())
}

/// Runs until SIGINT/SIGTERM (or `--seconds`).
pub fn run(cli: Cli) -> Result<(), Error> {
    if !(cli.rate_hz > 0.0 && cli.rate_hz <= 100.0) {
        return Err(Error::value(
            "--rate-hz",
            cli.rate_hz,
            "must be in (0, 100]",
        ));
    }
    if cli.attitude.is_empty() || cli.attitude.iter().any(|n| n.is_empty() || n.len() > 16) {
        let why = "estimator names of 1-16 bytes, comma-separated";
        return Err(Error::value("--attitude", cli.attitude.join(","), why));
    }
    let node = Node::open("margbus-viz", &cli.common)?;
    let ctx = Context::new();
    let mut shown = Vec::new();
    for name in &cli.attitude {
        shown.push(Shown {
            name: name.clone(),
            input: node.input(node.attitude(name)?, Wake::Never, 0)?,
            att: channel(&ctx, &fx::attitude_topic(name), fx::attitude_schema())?,
            tf: channel(&ctx, &fx::tf_topic(name), fx::frame_transform_schema())?,
            sent: 0,
        });
    }
    let mut act = node.input(node.actuator()?, Wake::Never, 0)?;
    let act_ch = channel(&ctx, margbus_msg::ACTUATOR_SERVICE, fx::actuator_schema())?;
    let server = WebSocketServer::new()
        .name("margbus")
        .bind(cli.bind.clone(), cli.port)
        .context(&ctx)
        .start_blocking()
        .map_err(|e| {
            let why = format!("cannot serve Foxglove there: {e}");
            Error::value("--bind/--port", format!("{}:{}", cli.bind, cli.port), why)
        })?;
    eprintln!(
        "margbus-viz: Foxglove WebSocket on ws://{}:{} (open it in Foxglove: Open connection → Foxglove WebSocket)",
        cli.bind,
        server.port()
    );

    let start = now_ns();
    let mut act_sent = 0u64;
    let mut received = 0u64;
    // no listener: every channel is drained at --rate-hz
    let mut clock = Every::new(std::time::Duration::from_secs_f64(1.0 / cli.rate_hz));
    node.run(&mut clock, |_, _| {
        let (wall, mono) = wall_and_mono();
        for s in shown.iter_mut() {
            let mut latest = None;
            received += s.input.drain(|r| latest = Some(r.sample)) as u64;
            if let Some(a) = latest {
                let t = wall.saturating_sub(mono.saturating_sub(a.t_sample_ns));
                s.att.log(fx::attitude(&a).to_string().as_bytes());
                s.tf.log(fx::frame_transform(&a, t).to_string().as_bytes());
                s.sent += 1;
            }
        }
        let mut latest: Option<ActuatorCommand> = None;
        act.drain(|r| latest = Some(r.sample));
        if let Some(c) = latest {
            act_ch.log(fx::actuator(&c).to_string().as_bytes());
            act_sent += 1;
        }
        Ok::<_, Error>(ControlFlow::Continue(()))
    })?;
    let clients = server.client_count();
    server.stop().wait_blocking();
    let summary = summary::Viz {
        port: cli.port,
        rate_hz: cli.rate_hz,
        attitudes_received: received,
        sent: shown.iter().map(|s| (s.name.clone(), s.sent)).collect(),
        actuator_sent: act_sent,
        clients_at_exit: clients,
        seconds: (now_ns() - start) as f64 / 1e9,
    };
    eprintln!(
        "margbus-viz: {} attitude messages per estimator at most, {act_sent} actuator; {clients} clients at exit",
        shown.iter().map(|s| s.sent).max().unwrap_or(0)
    );
    node.summary(&summary, "")
}
