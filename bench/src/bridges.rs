//! `margbus-bench bridges`: margbus's Zenoh bridge against iceoryx2's own Zenoh tunnel
//! (`iox2-link-tunnel-zenoh`, iceoryx2 0.10), on the same attitude stream, in one run.
//!
//! One "board" domain runs the ingest (simulator, 2 kHz) and one estimator. Two "ground"
//! domains receive its attitudes: one through a pair of `margbus-bridge` processes, one
//! through a pair of tunnels; each pair talks Zenoh over its own loopback TCP port,
//! multicast scouting off. Both carry every sample (no decimation) and run at the same
//! time, so the VM's noise falls on both alike.
//!
//! **The tunnel cannot carry a margbus topic.** It needs a publisher and a notifier of its
//! own on each bridged service, and margbus's services admit one writer
//! (`MAX_PUBLISHERS = 1`): the tunnel logs `Failed to bridge margbus/attitude/afcf-plus:
//! OpenError::Ports` (its log is in `tunnel-board/tunnel.log`). So a relay thread of this
//! bench republishes each attitude on `bench/attitude`, a service with iceoryx2's default
//! settings, stamping `t_publish_ns` with its own publish time and notifying the event
//! `bench/attitude`, which wakes the tunnel (`--listener`). Each engine is then measured
//! from the publish on the service it bridges to the arrival in its ground domain.
//!
//! In each ground domain a receiver (a thread of this process, polling every 50 µs)
//! records that latency (one clock: loopback) and counts what arrives, gaps and
//! reorderings. Each bridge or tunnel process's CPU comes from `/proc/<pid>/stat` over the
//! measured window.

use crate::Error;
use margbus_msg::{config_for_domain, Attitude};
use margbus_runtime::child::{AfterReady, Child};
use margbus_runtime::now_ns;
use margbus_runtime::stats::{write_json, Stage};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::latency::sibling;

pub struct Opts {
    pub seconds: f64,
    /// How the tunnel wakes: its own options (`--reactive`, `--listener S`, `--poll MS`).
    pub tunnel_wake: Vec<String>,
    pub out: PathBuf,
}

const TUNNEL: &str = "iox2-link-tunnel-zenoh";
const TUNNEL_VERSION: &str = "0.10.0";

/// iceoryx2's tunnel CLI: on PATH, in `target/tools`, or installed there now.
fn tunnel_exe() -> Result<PathBuf, Error> {
    if let Some(p) = std::env::var_os("PATH").and_then(|path| {
        std::env::split_paths(&path)
            .map(|d| d.join(TUNNEL))
            .find(|p| p.exists())
    }) {
        return Ok(p);
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/tools");
    let p = root.join("bin").join(TUNNEL);
    if !p.exists() {
        eprintln!(
            "margbus-bench bridges: installing iceoryx2-integrations-zenoh-link-tunnel-cli \
             {TUNNEL_VERSION} into {} (once; several minutes)",
            root.display()
        );
        let st = Command::new("cargo")
            .args(["install", "--locked", "--root"])
            .arg(&root)
            .args([
                "iceoryx2-integrations-zenoh-link-tunnel-cli",
                "--version",
                TUNNEL_VERSION,
            ])
            .status()
            .map_err(Error::reading("cargo"))?;
        if !st.success() {
            return Err(Error::unfinished(format!(
                "cargo install of {TUNNEL} failed ({st})"
            )));
        }
    }
    Ok(p)
}

fn free_port() -> Result<u16, Error> {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .map_err(Error::creating("a TCP socket on 127.0.0.1"))
}

/// A child that is killed if the bench fails half-way.
struct Kid(Child);

impl Kid {
    fn start(name: &str, mut c: Command, ready_line: bool, err: Stdio) -> Result<Kid, Error> {
        c.stderr(err);
        let child = if ready_line {
            Child::start(
                name,
                &mut c,
                AfterReady::Discard,
                Duration::from_secs(10),
                &|| false,
            )
        } else {
            Child::spawn(name, c.stdout(Stdio::null()))
        };
        Ok(child.map(Kid)?)
    }

    fn pid(&self) -> u32 {
        self.0.pid() as u32
    }

    /// SIGTERM and wait; a non-zero exit is reported with its stderr.
    fn stop(mut self) -> Result<(), Error> {
        let r = self.0.terminate(Duration::from_secs(10));
        r.map_err(|e| Error::unfinished(format!("{e}: {}", self.0.stderr_text())))
    }
}

/// utime + stime of a process, ns.
fn proc_cpu_ns(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // fields after the `(comm)`; utime and stime are the 14th and 15th of the whole line
    let rest = s.rsplit_once(')').map(|r| r.1).unwrap_or("");
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = 1e9 / (unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64);
    let ticks: u64 = f.get(11).and_then(|v| v.parse().ok()).unwrap_or(0)
        + f.get(12).and_then(|v| v.parse().ok()).unwrap_or(0);
    (ticks as f64 * tick) as u64
}

/// What one ground receiver saw.
struct Seen {
    latency: Stage,
    received: u64,
    gaps: u64,
    reordered: u64,
    first_seq: Option<u64>,
    last_seq: Option<u64>,
}

/// Receives `margbus/attitude/afcf-plus` in `domain` until `stop`, as a plain iceoryx2
/// subscriber (no attribute requirements, as the tunnel may create the service without).
fn receive(domain: &str, service: &str, stop: &AtomicBool) -> Result<Seen, Error> {
    use iceoryx2::prelude::*;
    let cfg = config_for_domain(domain)?;
    let node = NodeBuilder::new()
        .config(&cfg)
        .create::<ipc::Service>()
        .map_err(Error::source)?;
    let name: ServiceName = service.try_into().map_err(Error::source)?;
    let t = Instant::now();
    let service = loop {
        match node
            .service_builder(&name)
            .publish_subscribe::<Attitude>()
            .open()
        {
            Ok(s) => break s,
            Err(e) if t.elapsed() > Duration::from_secs(20) || stop.load(Ordering::Relaxed) => {
                return Err(Error::unfinished(format!(
                    "{domain}: the bridged service never appeared: {e}"
                )))
            }
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    };
    let sub = service
        .subscriber_builder()
        .create()
        .map_err(Error::source)?;
    let mut seen = Seen {
        latency: Stage::new("estimator publish -> ground arrival"),
        received: 0,
        gaps: 0,
        reordered: 0,
        first_seq: None,
        last_seq: None,
    };
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_micros(50));
        while let Ok(Some(s)) = sub.receive() {
            let a: Attitude = *s.payload();
            drop(s);
            seen.latency.record(now_ns().saturating_sub(a.t_publish_ns));
            seen.received += 1;
            match seen.last_seq {
                Some(l) if a.seq > l => seen.gaps += a.seq - l - 1,
                Some(_) => seen.reordered += 1,
                None => seen.first_seq = Some(a.seq),
            }
            seen.last_seq = Some(a.seq.max(seen.last_seq.unwrap_or(0)));
        }
    }
    Ok(seen)
}

/// Republishes the board's attitudes on `bench/attitude` (default iceoryx2 settings, so the
/// tunnel can open it), restamped and notified, until `stop`.
fn relay(domain: &str, stop: &AtomicBool) -> Result<u64, Error> {
    use iceoryx2::prelude::*;
    let node = margbus_msg::node(domain, "bench-relay")?;
    let src = margbus_msg::open_attitude(&node, "afcf-plus")?;
    let sub = src.subscriber()?;
    let name: ServiceName = "bench/attitude".try_into().map_err(Error::source)?;
    let mirror = node
        .service_builder(&name)
        .publish_subscribe::<Attitude>()
        // margbus's buffering (a reader may lag 1 s), and writer slots for the tunnel
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(margbus_msg::SUBSCRIBER_BUFFER)
        .max_publishers(4)
        .open_or_create()
        .map_err(Error::source)?;
    let event = node
        .service_builder(&name)
        .event()
        .max_notifiers(4)
        .open_or_create()
        .map_err(Error::source)?;
    let publisher = mirror.publisher_builder().create().map_err(Error::source)?;
    let notifier = event.notifier_builder().create().map_err(Error::source)?;
    let mut n = 0;
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_micros(20));
        while let Ok(Some(s)) = sub.receive() {
            let mut a: Attitude = *s.payload();
            drop(s);
            a.t_publish_ns = now_ns();
            if let Ok(l) = publisher.loan_uninit() {
                if l.write_payload(a).send().is_ok() {
                    n += 1;
                    let _ = notifier.notify();
                }
            }
        }
    }
    Ok(n)
}

fn write(p: &Path, text: &str) -> Result<(), Error> {
    if let Some(d) = p.parent() {
        std::fs::create_dir_all(d).map_err(Error::creating(d))?;
    }
    std::fs::write(p, text).map_err(Error::writing(p))
}

/// A tunnel in `domain`, in a directory of its own whose `config/iceoryx2.toml` names the
/// domain and whose `zenoh.json5` makes it a peer that does `role` ("listen" or "connect")
/// at 127.0.0.1:`port`, without multicast scouting.
fn tunnel(
    exe: &Path,
    dir: &Path,
    domain: &str,
    (role, port): (&str, u16),
    wake: &[String],
) -> Result<Kid, Error> {
    write(
        &dir.join("config/iceoryx2.toml"),
        &margbus_msg::iceoryx2_toml(domain)?,
    )?;
    let zenoh = json!({"mode": "peer", role: {"endpoints": [format!("tcp/127.0.0.1:{port}")]},
                       "scouting": {"multicast": {"enabled": false}}});
    write(&dir.join("zenoh.json5"), &zenoh.to_string())?;
    let log_path = dir.join("tunnel.log");
    let log = std::fs::File::create(&log_path).map_err(Error::creating(&log_path))?;
    let mut c = Command::new(exe);
    c.current_dir(dir)
        .env("IOX2_LOG_LEVEL", "Info")
        .args(["--zenoh-config", "zenoh.json5"])
        .args(["--allow", "margbus/attitude/*", "--allow", "bench/attitude"])
        .args(wake);
    // the log goes to a file, so a chatty tunnel never blocks on a full pipe
    Kid::start(&format!("{TUNNEL} ({domain})"), c, false, Stdio::from(log))
}

pub fn run(o: &Opts) -> Result<Value, Error> {
    let tunnel_bin = tunnel_exe()?;
    let pid = std::process::id();
    let (board, ground_m, ground_t) = (format!("bb{pid}"), format!("bm{pid}"), format!("bt{pid}"));
    let _ = std::fs::remove_dir_all(&o.out);
    std::fs::create_dir_all(&o.out).map_err(Error::creating(&o.out))?;
    // set on every way out, so no receiver or relay thread still holds a node when the
    // domains are cleaned
    let stop = Arc::new(AtomicBool::new(false));
    let result = (|| -> Result<Value, Error> {
        let dir = |d: &str| o.out.join(d).display().to_string();
        let est = {
            let mut c = Command::new(sibling("margbus-estimator")?);
            c.args(["--domain", &board, "--report-every-s", "0", "--out"])
                .arg(dir("board"));
            Kid::start("margbus-estimator", c, true, Stdio::piped())?
        };
        let (pm, pt) = (free_port()?, free_port()?);
        let bridge = |domain: &str, host: &str, args: &[String], out: &str| {
            let mut c = Command::new(sibling("margbus-bridge")?);
            c.args([
                "--domain",
                domain,
                "--host",
                host,
                "--no-multicast-scouting",
            ])
            .args(args)
            .args(["--out", out]);
            Kid::start(&format!("margbus-bridge ({host})"), c, true, Stdio::piped())
        };
        let m_board = bridge(
            &board,
            "board",
            &[
                "--listen".into(),
                format!("tcp/127.0.0.1:{pm}"),
                "--export".into(),
                "attitude/afcf-plus".into(),
            ],
            &dir("margbus-board"),
        )?;
        let m_ground = bridge(
            &ground_m,
            "ground",
            &[
                "--connect".into(),
                format!("tcp/127.0.0.1:{pm}"),
                "--import".into(),
                "board/attitude/afcf-plus".into(),
            ],
            &dir("margbus-ground"),
        )?;
        let tunnel_on = |side: &str, domain: &str, role: &str| {
            let dir = o.out.join(format!("tunnel-{side}"));
            tunnel(&tunnel_bin, &dir, domain, (role, pt), &o.tunnel_wake)
        };
        let t_board = tunnel_on("board", &board, "listen")?;
        let t_ground = tunnel_on("ground", &ground_t, "connect")?;
        let rx = |domain: String, service: &'static str| {
            let stop = stop.clone();
            std::thread::spawn(move || receive(&domain, service, &stop))
        };
        let relay_t = {
            let (stop, board) = (stop.clone(), board.clone());
            std::thread::spawn(move || relay(&board, &stop))
        };
        let rx_m = rx(ground_m.clone(), "margbus/attitude/afcf-plus");
        let rx_t = rx(ground_t.clone(), "bench/attitude");
        // the links are up and the tunnel has discovered the estimator's service
        std::thread::sleep(Duration::from_secs(2));
        let procs = [&m_board, &m_ground, &t_board, &t_ground];
        let cpu0: Vec<u64> = procs.iter().map(|k| proc_cpu_ns(k.pid())).collect();
        let t0 = now_ns();
        let ingest = {
            let mut c = Command::new(sibling("margbus-ingest")?);
            c.args(["--domain", &board, "--wait-subscribers", "1", "sim"]);
            Kid::start("margbus-ingest", c, true, Stdio::piped())?
        };
        std::thread::sleep(Duration::from_secs_f64(o.seconds));
        ingest.stop()?;
        // what is in flight arrives
        std::thread::sleep(Duration::from_millis(1000));
        let wall = (now_ns() - t0) as f64;
        let cpu: Vec<f64> = procs
            .iter()
            .zip(&cpu0)
            .map(|(k, c0)| ((proc_cpu_ns(k.pid()) - c0) as f64 / wall * 1000.0).round() / 10.0)
            .collect();
        stop.store(true, Ordering::Relaxed);
        let panicked = |_| Error::unfinished("a receiver or relay thread panicked");
        let seen_m = rx_m.join().map_err(panicked)??;
        let seen_t = rx_t.join().map_err(panicked)??;
        let relayed = relay_t.join().map_err(panicked)??;
        for k in [t_ground, t_board, m_ground, m_board, est] {
            k.stop()?;
        }
        use margbus_runtime::summary::{Estimator, Summary};
        let est = Estimator::read(&o.out.join("board"), "afcf-plus")?;
        // every attitude, the stale republications after the ingest stopped included
        let published = est.attitudes_published + est.stale_published;
        let row = |engine: &str, s: &Seen, published: u64, cpu_board: f64, cpu_ground: f64| {
            json!({
                "engine": engine,
                "published": published,
                "received": s.received,
                "gaps": s.gaps,
                "reordered": s.reordered,
                "first_seq": s.first_seq,
                "last_seq": s.last_seq,
                "latency_ns": s.latency.summary(),
                "cpu_pct": {"board": cpu_board, "ground": cpu_ground},
            })
        };
        for (st, file) in [
            (&seen_m.latency, "margbus_bridge.hgrm"),
            (&seen_t.latency, "iceoryx2_tunnel.hgrm"),
        ] {
            let p = o.out.join(file);
            st.write_hgrm(&p).map_err(Error::writing(p))?;
        }
        Ok(json!({
            "seconds": o.seconds,
            "tunnel_wake": o.tunnel_wake,
            "runs": [
                row("margbus-bridge", &seen_m, published, cpu[0], cpu[1]),
                row("iox2-link-tunnel-zenoh", &seen_t, relayed, cpu[2], cpu[3]),
            ],
            "tunnel_on_the_margbus_topic": tunnel_refusal(&o.out.join("tunnel-board/tunnel.log")),
        }))
    })();
    if !stop.swap(true, Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(200)); // the threads see it and let go
    }
    for d in [&board, &ground_m, &ground_t] {
        match margbus_runtime::cleanup_domain(d) {
            Ok(left) if !left.is_empty() => {
                eprintln!("margbus-bench bridges: left in domain {d}: {left:?}")
            }
            Err(e) => eprintln!("margbus-bench bridges: cleaning domain {d}: {e}"),
            _ => {}
        }
    }
    let r = result?;
    let p = o.out.join("results.json");
    write_json(&p, &r).map_err(Error::writing(p))?;
    Ok(r)
}

/// What the tunnel said about `margbus/attitude/afcf-plus` (it cannot open it).
fn tunnel_refusal(log: &Path) -> Value {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    text.lines()
        .find(|l| l.contains("margbus/attitude/afcf-plus"))
        .map_or(Value::Null, |l| {
            Value::from(l.trim_start_matches("| ").trim())
        })
}

pub fn table(r: &Value) -> String {
    let mut s = format!(
        "{:<24} {:>9} {:>9} {:>6} {:>6} {:>9} {:>9} {:>9} {:>9} {:>11} {:>11}\n",
        "engine",
        "published",
        "received",
        "gaps",
        "reord",
        "p50 µs",
        "p90 µs",
        "p99 µs",
        "max µs",
        "CPU board%",
        "CPU ground%"
    );
    for run in r["runs"].as_array().into_iter().flatten() {
        let l = |q: &str| run["latency_ns"][q].as_f64().unwrap_or(f64::NAN) / 1000.0;
        s += &format!(
            "{:<24} {:>9} {:>9} {:>6} {:>6} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>11} {:>11}\n",
            run["engine"].as_str().unwrap_or("?"),
            run["published"],
            run["received"],
            run["gaps"],
            run["reordered"],
            l("p50"),
            l("p90"),
            l("p99"),
            l("max"),
            run["cpu_pct"]["board"],
            run["cpu_pct"]["ground"],
        );
    }
    s += &format!(
        "the tunnel on margbus/attitude/afcf-plus itself: {}\n",
        r["tunnel_on_the_margbus_topic"]
    );
    s
}

// ------------------------------------------------- the estimator under the network processes

/// `margbus-bench network-load`: does running the bridge, the Foxglove server and MAVLink
/// (each with a client taking its data) change the estimator's latency? Pinned demos
/// (ingest CPU 0, estimator CPU 1 at FIFO 80, hybrid wait, controller CPU 0) with and
/// without `--bridge --viz --mavlink`, interleaved `rounds` times, stages merged exactly.
pub struct LoadOpts {
    pub seconds: f64,
    pub rounds: usize,
    pub out: PathBuf,
}

/// The stages compared: the estimator's own and the pipeline's end to end.
const LOAD_STAGES: [(&str, &str); 4] = [
    (
        "afcf-plus_publish_to_estimator_receive",
        "publish -> estimator receive",
    ),
    ("afcf-plus_filter_compute", "filter compute"),
    (
        "afcf-plus_ingest_publish_to_attitude",
        "ingest publish -> attitude",
    ),
    ("end_to_end", "end to end"),
];

fn clients_python() -> Result<PathBuf, Error> {
    let setup = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../tests/clients/setup.sh");
    let o = Command::new(&setup)
        .stderr(Stdio::inherit())
        .output()
        .map_err(Error::reading(&setup))?;
    if !o.status.success() {
        return Err(Error::unfinished(format!("{} failed", setup.display())));
    }
    Ok(PathBuf::from(String::from_utf8_lossy(&o.stdout).trim()))
}

fn one_demo(dir: &Path, seconds: f64, network: bool, python: &Path) -> Result<Value, Error> {
    let margbus = sibling("margbus")?;
    let _ = std::fs::remove_dir_all(dir);
    let domain = format!(
        "nl{}{}",
        std::process::id(),
        if network { "n" } else { "b" }
    );
    let mut c = Command::new(&margbus);
    c.args([
        "demo",
        "--no-accuracy",
        "--mode",
        "hybrid",
        "--seconds",
        &seconds.to_string(),
    ])
    .args([
        "--ingest-cpu",
        "0",
        "--estimator-cpu",
        "1",
        "--controller-cpu",
        "0",
    ])
    .args(["--rt-priority", "80", "--domain", &domain])
    .arg("--out")
    .arg(dir);
    let clients_dir = dir.with_extension("clients");
    std::fs::create_dir_all(&clients_dir).map_err(Error::creating(&clients_dir))?;
    let (zp, wp, mp) = (free_port()?, free_port()?, free_port()?);
    if network {
        c.args(["--bridge", &format!("tcp/127.0.0.1:{zp}")])
            .args(["--viz", &wp.to_string()])
            .args(["--mavlink", &format!("udpout:127.0.0.1:{mp}")]);
    }
    let demo = Kid::start("margbus demo", c, false, Stdio::null())?;
    let clients = |script: &str, args: Vec<String>| -> Result<Kid, Error> {
        let mut c = Command::new(python);
        c.arg(
            PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("../tests/clients")
                .join(script),
        )
        .args(args)
        .arg("--out")
        .arg(clients_dir.join(format!("{script}.jsonl")));
        Kid::start(script, c, true, Stdio::null())
    };
    let mut kids = Vec::new();
    if network {
        // what a ground station, a remote subscriber and an engineer's Foxglove take
        std::thread::sleep(Duration::from_millis(500));
        kids.push(clients(
            "zenoh_rx.py",
            vec![
                "--connect".into(),
                format!("tcp/127.0.0.1:{zp}"),
                "--key".into(),
                "margbus/**".into(),
                "--seconds".into(),
                (seconds + 5.0).to_string(),
            ],
        )?);
        kids.push(clients(
            "foxglove_rx.py",
            vec![
                "--url".into(),
                format!("ws://127.0.0.1:{wp}"),
                "--seconds".into(),
                (seconds + 5.0).to_string(),
            ],
        )?);
        kids.push(clients(
            "mavlink_rx.py",
            vec![
                "--listen".into(),
                format!("udpin:127.0.0.1:{mp}"),
                "--seconds".into(),
                (seconds + 5.0).to_string(),
            ],
        )?);
    }
    let mut demo = demo;
    let demo_done = demo.0.finish(Duration::from_secs_f64(seconds + 60.0));
    for k in kids {
        k.stop()?;
    }
    demo_done?;
    let lines = |f: &str| {
        std::fs::read_to_string(clients_dir.join(f))
            .map(|t| t.lines().count())
            .unwrap_or(0)
    };
    Ok(json!({
        "zenoh_samples": lines("zenoh_rx.py.jsonl"),
        "foxglove_lines": lines("foxglove_rx.py.jsonl"),
        "mavlink_messages": lines("mavlink_rx.py.jsonl"),
    }))
}

pub fn network_load(o: &LoadOpts) -> Result<Value, Error> {
    let python = clients_python()?;
    let _ = std::fs::remove_dir_all(&o.out);
    std::fs::create_dir_all(&o.out).map_err(Error::creating(&o.out))?;
    let mut merged: Vec<[Stage; 2]> = LOAD_STAGES
        .iter()
        .map(|(_, n)| [Stage::new(n), Stage::new(n)])
        .collect();
    let mut per_round = Vec::new();
    for r in 0..o.rounds {
        for (i, network) in [false, true].into_iter().enumerate() {
            let dir = o.out.join(format!("{}-{r}", ["base", "network"][i]));
            let clients = one_demo(&dir, o.seconds, network, &python)?;
            let mut row = json!({"round": r, "network": network, "clients": clients});
            for (k, (file, _)) in LOAD_STAGES.iter().enumerate() {
                let p = dir.join(format!("{file}.counts"));
                let s = Stage::read_counts("stage", &p).map_err(Error::reading(p))?;
                row[file] = json!({"p50": s.quantile(0.5), "p99": s.quantile(0.99)});
                merged[k][i].merge(&s);
            }
            eprintln!("margbus-bench network-load: {row}");
            per_round.push(row);
        }
    }
    let stages: Vec<Value> = LOAD_STAGES
        .iter()
        .zip(&merged)
        .map(|((file, name), [b, n])| {
            json!({"stage": name, "file": file, "base": b.summary(), "network": n.summary()})
        })
        .collect();
    let r = json!({"seconds_per_run": o.seconds, "rounds": o.rounds, "stages": stages, "runs": per_round});
    let p = o.out.join("results.json");
    write_json(&p, &r).map_err(Error::writing(p))?;
    Ok(r)
}

pub fn network_load_table(r: &Value) -> String {
    let mut s = format!(
        "{:<32} {:>10} {:>10} {:>10} {:>10}\n",
        "stage (µs)", "base p50", "net p50", "base p99", "net p99"
    );
    for st in r["stages"].as_array().into_iter().flatten() {
        let v = |w: &str, q: &str| st[w][q].as_f64().unwrap_or(f64::NAN) / 1000.0;
        s += &format!(
            "{:<32} {:>10.1} {:>10.1} {:>10.1} {:>10.1}\n",
            st["stage"].as_str().unwrap_or("?"),
            v("base", "p50"),
            v("network", "p50"),
            v("base", "p99"),
            v("network", "p99")
        );
    }
    s += "per round (p50/p99 µs of publish -> estimator receive, end to end):\n";
    for run in r["runs"].as_array().into_iter().flatten() {
        let v = |f: &str, q: &str| run[f][q].as_f64().unwrap_or(f64::NAN) / 1000.0;
        s += &format!(
            "  round {} {:<8} {:>7.1}/{:<8.1} {:>7.1}/{:<8.1} clients {}\n",
            run["round"],
            if run["network"] == true {
                "network"
            } else {
                "base"
            },
            v("afcf-plus_publish_to_estimator_receive", "p50"),
            v("afcf-plus_publish_to_estimator_receive", "p99"),
            v("end_to_end", "p50"),
            v("end_to_end", "p99"),
            run["clients"]
        );
    }
    s
}
