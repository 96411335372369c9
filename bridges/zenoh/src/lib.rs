//! margbus-bridge: margbus topics to and from Zenoh, so that a process on another machine
//! can consume this one's attitude, or be one of its estimators.
//!
//! * **Export** (`--export TOPIC[@HZ]`): a local topic (`marg`, `attitude/<name>`,
//!   `actuator`) is put on the Zenoh key `margbus/<host>/<topic>`. With `@HZ` it is
//!   decimated on the samples' own clock (`t_sample_ns`, `t_publish_ns` for the actuator),
//!   so the same samples go out on every run: from 2 kHz `@100` is every 20th.
//! * **Import** (`--import HOST/TOPIC[=LOCAL]`): `margbus/<HOST>/<TOPIC>` is republished
//!   on the local topic (the same name unless `=LOCAL`), with its event notified, so a local
//!   estimator or consumer takes it exactly as if its writer were here. The bridge is then
//!   that topic's one local writer.
//! * **The wire format** is the ABI's: a Zenoh sample's payload is the payload's bytes as
//!   `docs/ABI.md` lays them out (little-endian `#[repr(C)]`, no padding). The attachment
//!   carries the service attributes, one `key=value` per line:
//!   `margbus.payload_version=1`, `margbus.type=margbus::Attitude::v1` (the iceoryx2 type
//!   name) and `margbus.frame=…`. The encoding is `application/octet-stream;<type name>`.
//!   An import refuses (counts, and says once on stderr) a sample whose version, type,
//!   frame or size differ, as a local service refuses such a process.
//! * **Reliability.** Zenoh's reliable channel keeps the samples in order over one link.
//!   The bridge never blocks on the network: a full transmit queue drops (counted by
//!   Zenoh, not here), so a slow or absent peer cannot back up the local topic. A peer that
//!   goes away is reconnected by Zenoh (`connect` endpoints are retried every ≤ 1 s); the
//!   bridge's own ports stay open, so both sides resume without a restart.
//!
//! **Cost and the 2 kHz path.** The export side has no listener: it drains its
//! subscribers at `--poll-hz` (1 kHz), so the estimator's notify never has one more process
//! to wake (see `docs/latency.md`), at the price of ≤ 1 ms added latency. The import side
//! publishes as soon as Zenoh hands it a sample (a thread per import).
//!
//! **Clocks.** Payload times are the writer's CLOCK_MONOTONIC. Across machines they are not
//! this machine's clock, so an imported stream's latency figures (here and in the local
//! consumers) hold only when the two share a clock (loopback, or PTP-synchronised hosts).

use clap::Parser;
use iceoryx2::prelude::ZeroCopySend;
use margbus_msg::{ActuatorCommand, Attitude, MargSample, Topic};
use margbus_runtime::node::{Common, Every, Input, Node, Payload, Wake};
use margbus_runtime::now_ns;
use margbus_runtime::stats::Stage;
use margbus_runtime::summary;
use margbus_runtime::Error;
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::Duration;
use zenoh::bytes::{Encoding, ZBytes};
use zenoh::qos::CongestionControl;
use zenoh::Wait;

/// margbus topics to and from Zenoh (keys margbus/HOST/TOPIC), in the payload ABI
#[derive(Parser, Debug, Clone)]
#[command(name = "margbus-bridge")]
pub struct Cli {
    #[command(flatten)]
    pub common: Common,
    /// This machine's name in the Zenoh keys (`margbus/<host>/…`); default: the hostname.
    #[arg(long)]
    pub host: Option<String>,
    /// A local topic to put on Zenoh: `attitude/<name>`, `marg` or `actuator`, each with an
    /// optional rate limit `@HZ` (e.g. `attitude/afcf-plus@100`). Repeatable.
    #[arg(long = "export", value_name = "TOPIC[@HZ]")]
    pub exports: Vec<String>,
    /// A remote topic to republish here: `HOST/TOPIC`, or `HOST/TOPIC=LOCAL` to publish it
    /// under another local name (e.g. `board/attitude/afcf-plus=attitude/board`). Repeatable.
    #[arg(long = "import", value_name = "HOST/TOPIC[=LOCAL]")]
    pub imports: Vec<String>,
    /// Zenoh endpoints to listen on (e.g. `tcp/0.0.0.0:7447`; TCP is the one link built in).
    /// Repeatable.
    #[arg(long)]
    pub listen: Vec<String>,
    /// Zenoh TCP endpoints to connect to (e.g. `tcp/192.168.1.20:7447`), retried until they
    /// answer and after they go away. Repeatable.
    #[arg(long)]
    pub connect: Vec<String>,
    /// Zenoh mode: `peer` (no router needed) or `client` (through a router).
    #[arg(long, default_value = "peer")]
    pub mode: String,
    /// Do not look for peers by UDP multicast (only the `--connect` endpoints).
    #[arg(long)]
    pub no_multicast_scouting: bool,
    /// A Zenoh configuration file (JSON5); the options above are applied on top.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// How often the exports drain their local subscribers, Hz.
    #[arg(long, default_value_t = 1000.0)]
    pub poll_hz: f64,
}

/// The payloads a bridge carries, and what it needs to know of each beyond [`Payload`].
pub trait Wire: Payload {
    /// The local topic `name` (`marg`, `attitude/<n>`, `actuator`) of this payload.
    fn open(node: &Node, name: &str) -> Result<Topic<Self>, Error>;
    /// The time decimation runs on.
    fn t_ns(&self) -> u64;
}

impl Wire for MargSample {
    fn open(node: &Node, _: &str) -> Result<Topic<Self>, Error> {
        node.marg()
    }
    fn t_ns(&self) -> u64 {
        self.t_sample_ns
    }
}

impl Wire for Attitude {
    fn open(node: &Node, name: &str) -> Result<Topic<Self>, Error> {
        node.attitude(name.strip_prefix("attitude/").unwrap_or(name))
    }
    fn t_ns(&self) -> u64 {
        self.t_sample_ns
    }
}

impl Wire for ActuatorCommand {
    fn open(node: &Node, _: &str) -> Result<Topic<Self>, Error> {
        node.actuator()
    }
    fn t_ns(&self) -> u64 {
        self.t_publish_ns
    }
}

/// The iceoryx2 type name of `T` (`margbus::Attitude::v1`), which names it on the wire too.
pub fn type_name<T: ZeroCopySend>() -> &'static str {
    // SAFETY: `type_name` is unsafe to implement (it must be unique per layout), not to call.
    unsafe { <T as ZeroCopySend>::type_name() }
}

/// `T`'s bytes as the ABI lays them out. margbus's payloads are `#[repr(C)]` with no
/// padding (sizes 144, 128, 56), so every byte is initialised.
pub fn to_bytes<T: Wire>(v: &T) -> &[u8] {
    // SAFETY: a plain-data `repr(C)` value without padding, read as bytes for its lifetime.
    unsafe { std::slice::from_raw_parts(v as *const T as *const u8, std::mem::size_of::<T>()) }
}

/// The attachment every sample carries: the service attributes, `key=value` per line.
pub fn attachment<T: Wire>() -> String {
    format!(
        "{}={}\nmargbus.type={}\n{}={}",
        margbus_msg::ATTR_PAYLOAD_VERSION,
        margbus_msg::PAYLOAD_VERSION,
        type_name::<T>(),
        margbus_msg::ATTR_FRAME,
        margbus_msg::FRAME
    )
}

/// Why an import refused a sample.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Refused {
    NoAttachment,
    PayloadVersion(String),
    Type(String),
    Frame(String),
    Size(usize),
}

/// The payload of a Zenoh sample, if it is a `T` of this build's ABI.
pub fn decode<T: Wire>(payload: &[u8], attachment: Option<&[u8]>) -> Result<T, Refused> {
    let att = attachment
        .and_then(|a| std::str::from_utf8(a).ok())
        .ok_or(Refused::NoAttachment)?;
    let get = |k: &str| {
        att.lines()
            .find_map(|l| {
                l.split_once('=')
                    .filter(|(key, _)| *key == k)
                    .map(|kv| kv.1)
            })
            .unwrap_or("")
    };
    let v = get(margbus_msg::ATTR_PAYLOAD_VERSION);
    if v != margbus_msg::PAYLOAD_VERSION.to_string() {
        return Err(Refused::PayloadVersion(v.into()));
    }
    let t = get("margbus.type");
    if t != type_name::<T>() {
        return Err(Refused::Type(t.into()));
    }
    let f = get(margbus_msg::ATTR_FRAME);
    if f != margbus_msg::FRAME {
        return Err(Refused::Frame(f.into()));
    }
    if payload.len() != std::mem::size_of::<T>() {
        return Err(Refused::Size(payload.len()));
    }
    // SAFETY: the length is T's; every bit pattern is a valid T (integers, floats, bytes).
    Ok(unsafe { std::ptr::read_unaligned(payload.as_ptr() as *const T) })
}

/// A local topic as the bridge names it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Kind {
    Marg,
    Attitude,
    Actuator,
}

/// `marg`, `actuator` or `attitude/<name>` (the estimator name as the ABI allows it: 1–16
/// bytes of letters, digits, `-` and `_`).
pub fn topic_kind(t: &str) -> Result<Kind, Error> {
    match t {
        "marg" => Ok(Kind::Marg),
        "actuator" => Ok(Kind::Actuator),
        _ => match t.strip_prefix("attitude/") {
            Some(n)
                if (1..=16).contains(&n.len())
                    && n.bytes()
                        .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_') =>
            {
                Ok(Kind::Attitude)
            }
            _ => Err(Error::value(
                "topic",
                format!("`{t}`"),
                "expected `marg`, `actuator` or `attitude/<name>` (name: 1-16 letters, digits, \
                 - or _)",
            )),
        },
    }
}

fn host_ok(h: &str) -> Result<(), String> {
    if !h.is_empty()
        && h.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_' || b == b'.')
    {
        Ok(())
    } else {
        Err(format!(
            "host `{h}`: letters, digits, `-`, `_` and `.` only (it is one Zenoh key chunk)"
        ))
    }
}

/// One `--export`.
#[derive(Clone, Debug, PartialEq)]
pub struct Export {
    pub topic: String,
    pub kind: Kind,
    pub hz: Option<f64>,
}

/// `TOPIC[@HZ]`.
pub fn parse_export(s: &str) -> Result<Export, Error> {
    let bad = |why: String| Error::value("--export", s, why);
    let (topic, hz) = match s.split_once('@') {
        Some((t, r)) => {
            let hz: f64 = r
                .parse()
                .map_err(|_| bad(format!("`{r}` is not a rate in Hz")))?;
            if !(hz > 0.0 && hz <= 10_000.0) {
                return Err(bad("the rate must be in (0, 10000] Hz".into()));
            }
            (t, Some(hz))
        }
        None => (s, None),
    };
    let kind = topic_kind(topic).map_err(|e| bad(e.to_string()))?;
    Ok(Export {
        topic: topic.into(),
        kind,
        hz,
    })
}

/// One `--import`.
#[derive(Clone, Debug, PartialEq)]
pub struct Import {
    pub host: String,
    pub topic: String,
    pub local: String,
    pub kind: Kind,
}

/// `HOST/TOPIC[=LOCAL]`.
pub fn parse_import(s: &str) -> Result<Import, Error> {
    let bad = |why: String| Error::value("--import", s, why);
    let (remote, local) = match s.split_once('=') {
        Some((r, l)) => (r, Some(l)),
        None => (s, None),
    };
    let (host, topic) = remote
        .split_once('/')
        .ok_or_else(|| bad("expected HOST/TOPIC[=LOCAL]".into()))?;
    host_ok(host).map_err(bad)?;
    let kind = topic_kind(topic).map_err(|e| bad(e.to_string()))?;
    let local = local.unwrap_or(topic);
    let lkind = topic_kind(local).map_err(|e| bad(e.to_string()))?;
    if lkind != kind {
        return Err(bad(format!(
            "`{topic}` and `{local}` carry different payloads"
        )));
    }
    Ok(Import {
        host: host.into(),
        topic: topic.into(),
        local: local.into(),
        kind,
    })
}

/// The Zenoh key of `topic` on `host`.
pub fn key(host: &str, topic: &str) -> String {
    format!("margbus/{host}/{topic}")
}

fn hostname() -> String {
    let h = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
    let h: String = h
        .trim()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    if h.is_empty() {
        "localhost".into()
    } else {
        h
    }
}

fn zenoh_config(cli: &Cli) -> Result<zenoh::Config, Error> {
    let mut c = match &cli.zenoh_config {
        Some(p) => zenoh::Config::from_file(p)
            .map_err(|e| Error::value("--zenoh-config", p.display(), e))?,
        None => zenoh::Config::default(),
    };
    if !["peer", "client"].contains(&cli.mode.as_str()) {
        return Err(Error::value("--mode", &cli.mode, "expected peer or client"));
    }
    let list = |v: &[String]| serde_json::to_string(v).unwrap_or_default();
    let set = |c: &mut zenoh::Config, k: &str, v: &str| {
        c.insert_json5(k, v)
            .map_err(|e| Error::value(format!("the Zenoh configuration's {k}"), v, e))
    };
    set(&mut c, "mode", &format!("\"{}\"", cli.mode))?;
    // TCP is the one link this build carries (the workspace's Cargo.toml says why)
    for (flag, eps) in [("--listen", &cli.listen), ("--connect", &cli.connect)] {
        if let Some(e) = eps.iter().find(|e| !e.starts_with("tcp/")) {
            return Err(Error::value(flag, e, "expected a tcp/HOST:PORT endpoint"));
        }
    }
    if !cli.listen.is_empty() {
        set(&mut c, "listen/endpoints", &list(&cli.listen))?;
    }
    if !cli.connect.is_empty() {
        // a peer that went away is looked for again within a second (Zenoh's per-endpoint
        // retry settings; the default backs off to 4 s)
        let eps: Vec<String> = cli
            .connect
            .iter()
            .map(|e| {
                let sep = if e.contains('#') { ';' } else { '#' };
                format!("{e}{sep}retry_period_init_ms=250;retry_period_max_ms=1000")
            })
            .collect();
        set(&mut c, "connect/endpoints", &list(&eps))?;
    }
    if cli.no_multicast_scouting {
        set(&mut c, "scouting/multicast/enabled", "false")?;
    }
    Ok(c)
}

/// One export's state: its subscriber, its Zenoh publisher, its decimation.
struct Out<T: Wire> {
    spec: Export,
    input: Input<T>,
    publisher: zenoh::pubsub::Publisher<'static>,
    attachment: ZBytes,
    period_ns: Option<u64>,
    next_ns: Option<u64>,
    last_seq: Option<u64>,
    received: u64,
    sent: u64,
    send_errors: u64,
    latency: Stage,
}

impl<T: Wire> Out<T> {
    fn new(node: &Node, session: &zenoh::Session, host: &str, spec: Export) -> Result<Self, Error> {
        // no listener: drained at --poll-hz
        let input = node.input(T::open(node, &spec.topic)?, Wake::Never, 0)?;
        let k = key(host, &spec.topic);
        let publisher = session
            .declare_publisher(k.clone())
            .encoding(Encoding::APPLICATION_OCTET_STREAM.with_schema(type_name::<T>()))
            .congestion_control(CongestionControl::Drop)
            .wait()
            .map_err(|e| Error::value("the Zenoh publisher", k, e))?;
        Ok(Out {
            period_ns: spec.hz.map(|hz| (1e9 / hz).round() as u64),
            spec,
            input,
            publisher,
            attachment: ZBytes::from(attachment::<T>()),
            next_ns: None,
            last_seq: None,
            received: 0,
            sent: 0,
            send_errors: 0,
            latency: Stage::new("publish -> bridge export"),
        })
    }

    /// Everything the local topic has: each sample the rate limit lets through goes out.
    fn drain(&mut self) {
        let Out {
            input,
            publisher,
            attachment,
            period_ns,
            next_ns,
            last_seq,
            received,
            sent,
            send_errors,
            latency,
            ..
        } = self;
        input.drain(|r| {
            let v = r.sample;
            *received += 1;
            // a restarted writer starts the decimation again
            if r.restart {
                *next_ns = None;
            }
            *last_seq = Some(v.seq());
            if let Some(p) = *period_ns {
                let t = v.t_ns();
                if next_ns.is_some_and(|n| t < n) {
                    return;
                }
                let mut n = next_ns.unwrap_or(t) + p;
                if n <= t {
                    n = t + p; // after a gap, not a burst
                }
                *next_ns = Some(n);
            }
            match publisher
                .put(to_bytes(&v))
                .attachment(attachment.clone())
                .wait()
            {
                Ok(()) => {
                    *sent += 1;
                    latency.record(now_ns().saturating_sub(v.t_publish_ns()));
                }
                Err(_) => *send_errors += 1,
            }
        });
    }

    fn summary(&self) -> summary::BridgeExport {
        summary::BridgeExport {
            topic: self.input.topic.name.clone(),
            key: self.publisher.key_expr().as_str().into(),
            rate_hz: self.spec.hz,
            received: self.received,
            sent: self.sent,
            send_errors: self.send_errors,
            last_seq: self.last_seq,
            latency_ns: self.latency.summary(),
        }
    }
}

enum AnyOut {
    Marg(Out<MargSample>),
    Attitude(Out<Attitude>),
    Actuator(Out<ActuatorCommand>),
}

impl AnyOut {
    fn drain(&mut self) {
        match self {
            AnyOut::Marg(o) => o.drain(),
            AnyOut::Attitude(o) => o.drain(),
            AnyOut::Actuator(o) => o.drain(),
        }
    }
    fn summary(&self) -> summary::BridgeExport {
        match self {
            AnyOut::Marg(o) => o.summary(),
            AnyOut::Attitude(o) => o.summary(),
            AnyOut::Actuator(o) => o.summary(),
        }
    }
    fn latency(&self) -> &Stage {
        match self {
            AnyOut::Marg(o) => &o.latency,
            AnyOut::Attitude(o) => &o.latency,
            AnyOut::Actuator(o) => &o.latency,
        }
    }
}

/// What an import thread hands back.
struct InReport {
    /// `None`: the import could not be set up (and said why).
    summary: Option<summary::BridgeImport>,
    latency: Stage,
}

/// One import, on its own thread with its own node: Zenoh sample in, local sample out.
fn import<T: Wire>(
    common: &Common,
    session: &zenoh::Session,
    spec: &Import,
    ready: &std::sync::mpsc::Sender<Result<(), Error>>,
) -> InReport {
    let setup = || -> Result<_, Error> {
        let node = Node::open("margbus-bridge", common)?;
        let output = node.output(T::open(&node, &spec.local)?)?;
        let k = key(&spec.host, &spec.topic);
        let sub = session
            .declare_subscriber(k.clone())
            .wait()
            .map_err(|e| Error::value("the Zenoh key", k, e))?;
        Ok((node, output, sub))
    };
    let (node, mut output, sub) = match setup() {
        Ok(v) => {
            let _ = ready.send(Ok(()));
            v
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return InReport {
                summary: None,
                latency: Stage::new("publish -> bridge import"),
            };
        }
    };
    let mut latency = Stage::new("publish -> bridge import");
    let (mut received, mut published) = (0u64, 0u64);
    let mut refused: std::collections::BTreeMap<String, u64> = Default::default();
    let (mut gaps, mut restarts, mut last_seq) = (0u64, 0u64, None::<u64>);
    while node.running() {
        let Ok(Some(sample)) = sub.recv_timeout(Duration::from_millis(100)) else {
            continue;
        };
        received += 1;
        let payload = sample.payload().to_bytes();
        let att = sample.attachment().map(|a| a.to_bytes());
        let v: T = match decode::<T>(&payload, att.as_deref()) {
            Ok(v) => v,
            Err(why) => {
                let k = format!("{why:?}");
                let n = refused.entry(k.clone()).or_insert(0);
                if *n == 0 {
                    eprintln!(
                        "margbus-bridge: refused a sample on {}: {k} (this build speaks {} \
                         {}); counted, and said once",
                        sample.key_expr(),
                        type_name::<T>(),
                        attachment::<T>().replace('\n', " ")
                    );
                }
                *n += 1;
                continue;
            }
        };
        match last_seq {
            Some(l) if v.seq() > l => gaps += v.seq() - l - 1,
            Some(_) => restarts += 1,
            None => {}
        }
        last_seq = Some(v.seq());
        // the writer's publish time stays in the payload: the latency is from it
        if output.send(|_| v).is_some() {
            published += 1;
            latency.record(now_ns().saturating_sub(v.t_publish_ns()));
        }
    }
    let summary = Some(summary::BridgeImport {
        key: sub.key_expr().as_str().into(),
        local: output.topic.name.clone(),
        received,
        published,
        publish_errors: output.send_errors,
        refused,
        seq_gaps: gaps,
        seq_restarts: restarts,
        last_seq,
        latency_ns: latency.summary(),
    });
    drop((output, node));
    InReport { summary, latency }
}

/// Runs until SIGINT/SIGTERM (or `--seconds`).
pub fn run(cli: Cli) -> Result<(), Error> {
    let host = cli.host.clone().unwrap_or_else(hostname);
    host_ok(&host).map_err(|why| Error::value("--host", &host, why))?;
    let exports = cli
        .exports
        .iter()
        .map(|s| parse_export(s))
        .collect::<Result<Vec<_>, _>>()?;
    let imports = cli
        .imports
        .iter()
        .map(|s| parse_import(s))
        .collect::<Result<Vec<_>, _>>()?;
    if exports.is_empty() && imports.is_empty() {
        let why = "nothing to bridge: give at least one --export or --import";
        return Err(Error::value("--export/--import", "", why));
    }
    if !(cli.poll_hz > 0.0 && cli.poll_hz <= 10_000.0) {
        return Err(Error::value(
            "--poll-hz",
            cli.poll_hz,
            "must be in (0, 10000]",
        ));
    }
    let session = zenoh::open(zenoh_config(&cli)?)
        .wait()
        .map_err(|e| Error::value("the Zenoh session", "", format!("cannot open it: {e}")))?;

    // imports first: each takes its local topic's one writer slot, or the bridge fails here
    let mut threads = Vec::new();
    let (tx, rx) = std::sync::mpsc::channel();
    for spec in imports.clone() {
        let (session, tx, common) = (session.clone(), tx.clone(), cli.common.clone());
        threads.push(std::thread::spawn(move || match spec.kind {
            Kind::Marg => import::<MargSample>(&common, &session, &spec, &tx),
            Kind::Attitude => import::<Attitude>(&common, &session, &spec, &tx),
            Kind::Actuator => import::<ActuatorCommand>(&common, &session, &spec, &tx),
        }));
    }
    drop(tx);
    let mut failed = None;
    for _ in 0..imports.len() {
        if let Ok(Err(e)) = rx.recv() {
            failed.get_or_insert(e);
        }
    }
    let node = Node::open("margbus-bridge", &cli.common)?;
    let mut outs = Vec::new();
    if failed.is_none() {
        for spec in exports {
            let o = match spec.kind {
                Kind::Marg => Out::new(&node, &session, &host, spec).map(AnyOut::Marg),
                Kind::Attitude => Out::new(&node, &session, &host, spec).map(AnyOut::Attitude),
                Kind::Actuator => Out::new(&node, &session, &host, spec).map(AnyOut::Actuator),
            };
            match o {
                Ok(o) => outs.push(o),
                Err(e) => {
                    failed = Some(e);
                    break;
                }
            }
        }
    }
    if let Some(e) = failed {
        margbus_runtime::request_stop();
        for t in threads {
            let _ = t.join();
        }
        return Err(e);
    }
    eprintln!(
        "margbus-bridge: host `{host}`, zenoh id {}; exporting {}; importing {}",
        session.zid(),
        cli.exports.join(", "),
        cli.imports.join(", ")
    );

    let start = now_ns();
    let mut clock = Every::new(Duration::from_secs_f64(1.0 / cli.poll_hz));
    node.run(&mut clock, |_, _| {
        outs.iter_mut().for_each(AnyOut::drain);
        Ok::<_, Error>(ControlFlow::Continue(()))
    })?;
    // (an import thread ends on SIGINT/SIGTERM or --seconds, as this loop did)
    margbus_runtime::request_stop();
    let ins: Vec<InReport> = threads.into_iter().filter_map(|t| t.join().ok()).collect();
    let summary = summary::Bridge {
        host: host.clone(),
        zenoh_id: session.zid().to_string(),
        exports: outs.iter().map(AnyOut::summary).collect(),
        imports: ins.iter().filter_map(|r| r.summary.clone()).collect(),
        seconds: (now_ns() - start) as f64 / 1e9,
    };
    for o in &summary.exports {
        eprintln!(
            "margbus-bridge: export {}: {} received, {} sent",
            o.key, o.received, o.sent
        );
    }
    for i in &summary.imports {
        eprintln!(
            "margbus-bridge: import {}: {} received, {} published, refused {:?}",
            i.key, i.received, i.published, i.refused
        );
    }
    node.summary(&summary, "")?;
    for (i, o) in outs.iter().enumerate() {
        node.histogram(&format!("bridge_export_{i}"), o.latency())?;
    }
    for (i, r) in ins.iter().enumerate() {
        node.histogram(&format!("bridge_import_{i}"), &r.latency)?;
    }
    drop(outs);
    drop(node);
    session
        .close()
        .wait()
        .map_err(|e| Error::value("the Zenoh session", "", format!("cannot close it: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Attitude {
        Attitude {
            seq: 7,
            source_seq: 140,
            t_sample_ns: 1,
            t_sample_publish_ns: 2,
            t_receive_ns: 3,
            t_publish_ns: 4,
            q_body_to_ned: [0.5, 0.5, -0.5, 0.5],
            rate_rad_s: [0.1, -0.2, 0.3],
            flags: 1 << 18,
            compute_ns: 900,
            estimator: margbus_msg::estimator_field("afcf-plus"),
        }
    }

    #[test]
    fn a_payload_round_trips_through_the_wire_format_bit_for_bit() {
        let a = sample();
        let bytes = to_bytes(&a).to_vec();
        assert_eq!(bytes.len(), 128);
        let att = attachment::<Attitude>();
        assert_eq!(decode::<Attitude>(&bytes, Some(att.as_bytes())), Ok(a));
    }

    #[test]
    fn a_sample_of_another_version_type_frame_or_size_is_refused() {
        let a = sample();
        let bytes = to_bytes(&a).to_vec();
        let att = attachment::<Attitude>();
        let v2 = att.replace("payload_version=1", "payload_version=2");
        assert_eq!(
            decode::<Attitude>(&bytes, Some(v2.as_bytes())),
            Err(Refused::PayloadVersion("2".into()))
        );
        let marg = attachment::<MargSample>();
        assert!(matches!(
            decode::<Attitude>(&bytes, Some(marg.as_bytes())),
            Err(Refused::Type(_))
        ));
        let enu = att.replace("nav=NED", "nav=ENU");
        assert!(matches!(
            decode::<Attitude>(&bytes, Some(enu.as_bytes())),
            Err(Refused::Frame(_))
        ));
        assert_eq!(
            decode::<Attitude>(&bytes[..120], Some(att.as_bytes())),
            Err(Refused::Size(120))
        );
        assert_eq!(decode::<Attitude>(&bytes, None), Err(Refused::NoAttachment));
    }

    #[test]
    fn topics_and_imports_are_parsed_and_bad_ones_named() {
        assert_eq!(
            parse_export("attitude/afcf-plus@100").unwrap(),
            Export {
                topic: "attitude/afcf-plus".into(),
                kind: Kind::Attitude,
                hz: Some(100.0)
            }
        );
        assert_eq!(parse_export("marg").unwrap().hz, None);
        assert!(parse_export("attitude/").is_err());
        assert!(parse_export("attitude/a*b").is_err());
        assert!(parse_export("marg@0").is_err());
        assert!(parse_export("gps").is_err());
        let i = parse_import("board/attitude/ekf=attitude/board-ekf").unwrap();
        assert_eq!(
            (i.host.as_str(), i.topic.as_str(), i.local.as_str()),
            ("board", "attitude/ekf", "attitude/board-ekf")
        );
        assert_eq!(parse_import("board/marg").unwrap().local, "marg");
        assert!(parse_import("board/marg=attitude/x").is_err());
        assert!(parse_import("marg").is_err());
        assert!(parse_import("bo*rd/marg").is_err());
    }
}
