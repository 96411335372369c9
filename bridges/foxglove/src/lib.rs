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
use margbus_runtime::summary::{self, Summary};
use margbus_runtime::{now_ns, sleep_until_ns, termination_requested};
use serde_json::Value;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Parser, Debug, Clone)]
#[command(
    name = "margbus-viz",
    about = "A live Foxglove WebSocket server of margbus's attitudes and controller (decimated, ≤ 100 Hz)"
)]
pub struct Cli {
    #[arg(long, default_value = "margbus")]
    pub domain: String,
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
    /// Directory for the JSON summary.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

impl margbus_runtime::process::ProcessArgs for Cli {
    fn domain(&self) -> &str {
        &self.domain
    }
}

fn channel(
    ctx: &Arc<Context>,
    topic: &str,
    (name, schema): (&str, Value),
) -> Result<Arc<RawChannel>, String> {
    ctx.channel_builder(topic)
        .message_encoding("json")
        .schema(Schema::new(
            name,
            "jsonschema",
            schema.to_string().into_bytes(),
        ))
        .build_raw()
        .map_err(|e| format!("cannot create the Foxglove channel {topic}: {e}"))
}

struct Shown {
    name: String,
    sub: iceoryx2::port::subscriber::Subscriber<iceoryx2::prelude::ipc::Service, Attitude, ()>,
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

/// Runs until SIGINT/SIGTERM.
pub fn run(cli: Cli) -> Result<(), String> {
    if !(cli.rate_hz > 0.0 && cli.rate_hz <= 100.0) {
        return Err(format!("--rate-hz {}: must be in (0, 100]", cli.rate_hz));
    }
    if cli.attitude.is_empty() || cli.attitude.iter().any(|n| n.is_empty() || n.len() > 16) {
        return Err(format!(
            "--attitude {}: estimator names of 1-16 bytes, comma-separated",
            cli.attitude.join(",")
        ));
    }
    let node = margbus_msg::node(&cli.domain, "margbus-viz").map_err(|e| e.to_string())?;
    let ctx = Context::new();
    let mut shown = Vec::new();
    let mut topics = Vec::new();
    for name in &cli.attitude {
        let t = margbus_msg::open_attitude(&node, name).map_err(|e| e.to_string())?;
        shown.push(Shown {
            name: name.clone(),
            sub: t.subscriber().map_err(|e| e.to_string())?,
            att: channel(&ctx, &fx::attitude_topic(name), fx::attitude_schema())?,
            tf: channel(&ctx, &fx::tf_topic(name), fx::frame_transform_schema())?,
            sent: 0,
        });
        topics.push(t);
    }
    let act_topic = margbus_msg::open_actuator(&node).map_err(|e| e.to_string())?;
    let act_sub = act_topic.subscriber().map_err(|e| e.to_string())?;
    let act_ch = channel(&ctx, margbus_msg::ACTUATOR_SERVICE, fx::actuator_schema())?;
    let server = WebSocketServer::new()
        .name("margbus")
        .bind(cli.bind.clone(), cli.port)
        .context(&ctx)
        .start_blocking()
        .map_err(|e| format!("cannot serve Foxglove on {}:{}: {e}", cli.bind, cli.port))?;
    println!("READY");
    eprintln!(
        "margbus-viz: Foxglove WebSocket on ws://{}:{} (open it in Foxglove: Open connection → Foxglove WebSocket)",
        cli.bind,
        server.port()
    );

    let period = (1e9 / cli.rate_hz).round() as u64;
    let start = now_ns();
    let mut tick = start;
    let mut act_sent = 0u64;
    let mut received = 0u64;
    while !termination_requested() {
        tick += period;
        sleep_until_ns(tick);
        let (wall, mono) = wall_and_mono();
        for s in shown.iter_mut() {
            let mut latest = None;
            while let Ok(Some(a)) = s.sub.receive() {
                latest = Some(*a.payload());
                received += 1;
            }
            if let Some(a) = latest {
                let t = wall.saturating_sub(mono.saturating_sub(a.t_sample_ns));
                s.att.log(fx::attitude(&a).to_string().as_bytes());
                s.tf.log(fx::frame_transform(&a, t).to_string().as_bytes());
                s.sent += 1;
            }
        }
        let mut latest: Option<ActuatorCommand> = None;
        while let Ok(Some(c)) = act_sub.receive() {
            latest = Some(*c.payload());
        }
        if let Some(c) = latest {
            act_ch.log(fx::actuator(&c).to_string().as_bytes());
            act_sent += 1;
        }
        let now = now_ns();
        if now > tick + 100 * period {
            tick = now; // a stall: no burst to catch up
        }
    }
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
    if let Some(dir) = &cli.out {
        summary.write(dir, "").map_err(|e| e.to_string())?;
    }
    drop((shown, topics, act_sub, act_topic, node));
    Ok(())
}
