//! `margbus-bench latency`: the real pipeline (`margbus demo`: ingest sim → estimator →
//! controller + logger) at 2 kHz in each estimator mode, and, in the same run, two baselines:
//! the machine's wake-up floor (a cyclictest-style clock_nanosleep probe on the estimator's
//! core and priority) and the same MargSample/Attitude stream over Unix datagram sockets
//! between three processes (`sock-ingest` → `sock-estimator` → `sock-consumer`), so the
//! iceoryx2 hop can be compared with what a user would otherwise write.
//!
//! Every figure is measured in this run; ratios are taken between runs of this one command
//! because the shared 2-core VM's absolute times drift from minute to minute.

use crate::Error;
use margbus_estimator::Processor;
use margbus_msg::{Attitude, MargSample};
use margbus_publisher::sim::{Scenario, SimConfig, Simulator};
use margbus_runtime::child::{AfterReady, Child};
use margbus_runtime::stats::{latencies, write_json, Stage};
use margbus_runtime::summary::{self, Summary};
use margbus_runtime::{now_ns, sleep_until_ns};
use serde_json::{json, Map, Value};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

/// What `margbus-bench latency` was asked for.
#[derive(Clone, Debug)]
pub struct Opts {
    /// Seconds per run (split over the rounds).
    pub seconds: f64,
    /// Interleaved rounds per run, merged.
    pub rounds: usize,
    /// Hold /dev/cpu_dma_latency at 0 during the run.
    pub pm_qos: bool,
    pub rate_hz: f64,
    pub modes: Vec<String>,
    pub estimator_cpu: Option<usize>,
    pub ingest_cpu: Option<usize>,
    /// The controller's (and the socket consumer's) CPU.
    pub controller_cpu: Option<usize>,
    pub rt_priority: Option<i32>,
    pub mlockall: bool,
    pub out: PathBuf,
}

/// The hidden `floor` and `sock-ingest` processes' arguments: how long, how fast, the
/// real-time request, where to write their summary and histograms.
#[derive(clap::Args, Clone, Debug)]
pub struct Paced {
    #[arg(long)]
    pub seconds: f64,
    #[arg(long)]
    pub rate_hz: f64,
    #[command(flatten)]
    pub rt: margbus_runtime::rt::Request,
    #[arg(long)]
    pub out: PathBuf,
}

/// The hidden socket stages' arguments: the socket they read, the real-time request, where
/// to write.
#[derive(clap::Args, Clone, Debug)]
pub struct SockStage {
    #[arg(long)]
    pub listen: PathBuf,
    #[command(flatten)]
    pub rt: margbus_runtime::rt::Request,
    #[arg(long)]
    pub out: PathBuf,
}

/// Percentiles every table row shows, with their JSON keys.
const QUANTILES: [(&str, &str); 5] = [
    ("p50", "p50"),
    ("p90", "p90"),
    ("p99", "p99"),
    ("p99.9", "p999"),
    ("max", "max"),
];

// ---------------------------------------------------------------- environment

fn read_trim(p: &str) -> Option<String> {
    std::fs::read_to_string(p)
        .ok()
        .map(|s| s.trim().to_string())
}

/// Kernel, PREEMPT_RT, RT throttling, cores and build: what the figures depend on.
pub fn environment(o: &Opts) -> Value {
    let version = read_trim("/proc/version").unwrap_or_default();
    let preempt_rt =
        read_trim("/sys/kernel/realtime").as_deref() == Some("1") || version.contains("PREEMPT_RT");
    json!({
        "kernel": read_trim("/proc/sys/kernel/osrelease"),
        "kernel_version": version,
        "preempt_rt": preempt_rt,
        "sched_rt_runtime_us": read_trim("/proc/sys/kernel/sched_rt_runtime_us"),
        "sched_rt_period_us": read_trim("/proc/sys/kernel/sched_rt_period_us"),
        "online_cpus": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
        "estimator_cpu": o.estimator_cpu,
        "ingest_cpu": o.ingest_cpu,
        "controller_cpu": o.controller_cpu,
        "rt_priority_requested": o.rt_priority,
        "mlockall_requested": o.mlockall,
        "iceoryx2_version": margbus_msg::ICEORYX2_VERSION,
        "build_profile": if cfg!(debug_assertions) { "debug" } else { "release" },
        "rate_hz": o.rate_hz,
        "seconds": o.seconds,
        "rounds": o.rounds.max(1),
        "pm_qos_cpu_dma_latency_0": o.pm_qos,
        "cpuidle_driver": read_trim("/sys/devices/system/cpu/cpuidle/current_driver"),
    })
}

/// Per-core busy fraction between two `/proc/stat` readings.
fn cpu_times() -> Vec<(u64, u64)> {
    let t = std::fs::read_to_string("/proc/stat").unwrap_or_default();
    t.lines()
        .filter(|l| l.starts_with("cpu") && l.as_bytes().get(3).is_some_and(u8::is_ascii_digit))
        .map(|l| {
            let v: Vec<u64> = l
                .split_whitespace()
                .skip(1)
                .filter_map(|x| x.parse().ok())
                .collect();
            let total: u64 = v.iter().take(8).sum();
            let idle = v.get(3).copied().unwrap_or(0) + v.get(4).copied().unwrap_or(0);
            (total, idle)
        })
        .collect()
}

fn cpu_busy(a: &[(u64, u64)], b: &[(u64, u64)]) -> Vec<f64> {
    a.iter()
        .zip(b)
        .map(|(&(t0, i0), &(t1, i1))| {
            let dt = t1.saturating_sub(t0).max(1) as f64;
            let di = i1.saturating_sub(i0) as f64;
            ((1.0 - di / dt) * 1000.0).round() / 10.0
        })
        .collect()
}

// ---------------------------------------------------------------- child processes

/// The workspace binary `name` beside this executable (`target/<profile>/`).
pub(crate) fn sibling(name: &str) -> Result<PathBuf, Error> {
    let exe = std::env::current_exe().map_err(Error::reading("/proc/self/exe"))?;
    let p = exe.with_file_name(name);
    if p.exists() {
        Ok(p)
    } else {
        Err(Error::unfinished(format!(
            "{} not found beside {}: build it first (`cargo build --release --workspace`)",
            p.display(),
            exe.display()
        )))
    }
}

/// Writes `st`'s histogram to `path`.
fn hgrm(st: &Stage, path: PathBuf) -> Result<(), Error> {
    st.write_hgrm(&path).map_err(Error::writing(path))
}

/// Waits up to `limit` for a child to end by itself, successfully.
fn finish(mut child: Child, limit: Duration) -> Result<(), Error> {
    Ok(child.finish(limit)?)
}

/// A JSON file, or why not.
pub(crate) fn read_json(p: &Path) -> Result<Value, Error> {
    let t = std::fs::read_to_string(p).map_err(Error::reading(p))?;
    serde_json::from_str(&t).map_err(|e| Error::content(p, e))
}

/// The ingest's or estimator's RT flags for a child process.
fn rt_args(cpu: Option<usize>, rt_priority: Option<i32>, mlockall: bool) -> Vec<String> {
    margbus_runtime::rt::Request {
        cpu,
        rt_priority,
        mlockall,
    }
    .to_args()
}

// ---------------------------------------------------------------- the floor probe

/// `margbus-bench floor`: clock_nanosleep(TIMER_ABSTIME) at `rate_hz` for `seconds`,
/// recording how late each wake-up is: the best a periodic loop can do on this kernel.
pub fn floor(a: &Paced) -> Result<(), Error> {
    let (seconds, rate_hz, rt, out) = (a.seconds, a.rate_hz, a.rt, a.out.as_path());
    let granted = margbus_runtime::rt::setup("margbus-bench floor", rt);
    let period = (1e9 / rate_hz) as u64;
    let mut late = Stage::new("timer wake lateness");
    let mut misses = 0u64;
    let start = now_ns() + 1_000_000;
    let n = (seconds * rate_hz) as u64;
    let mut next = start;
    for _ in 0..n {
        sleep_until_ns(next);
        let l = now_ns().saturating_sub(next);
        late.record(l);
        if l > period {
            misses += 1;
        }
        next += period;
    }
    std::fs::create_dir_all(out).map_err(Error::creating(out))?;
    hgrm(&late, out.join("timer_wake_lateness.hgrm"))?;
    let v = json!({
        "process": "floor",
        "deadline_misses": misses,
        "realtime": granted,
        "latency_ns": { "timer_wake_lateness": late.summary() },
    });
    let p = out.join("floor.json");
    write_json(&p, &v).map_err(Error::writing(p))
}

// ---------------------------------------------------------------- the socket transport

fn as_bytes<T: Copy>(v: &T) -> &[u8] {
    // SAFETY: T is a repr(C) payload of plain numbers without padding (checked by the
    // payload-size tests in margbus-msg), so every byte is initialised.
    unsafe { std::slice::from_raw_parts(v as *const T as *const u8, std::mem::size_of::<T>()) }
}

fn from_bytes<T: Copy>(b: &[u8]) -> Option<T> {
    if b.len() != std::mem::size_of::<T>() {
        return None;
    }
    // SAFETY: length checked; every bit pattern is a valid payload (numbers only).
    Some(unsafe { std::ptr::read_unaligned(b.as_ptr() as *const T) })
}

/// A socket stage's receive side, bound at `listen` (a stale socket file replaced): 10 s
/// without a datagram is an error, an empty one ends the stream, one of the wrong size is
/// counted in `malformed`.
struct SockRx {
    rx: UnixDatagram,
    buf: [u8; 512],
    malformed: u64,
    /// What comes and from whom, for the error: ("sample", "ingest").
    what: [&'static str; 2],
}

impl SockRx {
    fn bind(listen: &Path, what: [&'static str; 2]) -> Result<SockRx, Error> {
        let _ = std::fs::remove_file(listen);
        let rx = UnixDatagram::bind(listen).map_err(Error::creating(listen))?;
        rx.set_read_timeout(Some(Duration::from_secs(10)))
            .map_err(Error::creating(listen))?;
        Ok(SockRx {
            rx,
            buf: [0; 512],
            malformed: 0,
            what,
        })
    }

    /// The next payload and when it came; `None` at the end of the stream.
    fn next<T: Copy>(&mut self) -> Result<Option<(T, u64)>, Error> {
        loop {
            let n = self.rx.recv(&mut self.buf).map_err(|e| {
                let [what, from] = self.what;
                Error::unfinished(format!("no {what} for 10 s ({e}); the {from} died?"))
            })?;
            let t = now_ns();
            if n == 0 {
                return Ok(None);
            }
            match from_bytes::<T>(&self.buf[..n]) {
                Some(v) => return Ok(Some((v, t))),
                None => self.malformed += 1,
            }
        }
    }
}

/// `margbus-bench sock-ingest`: the simulator at `rate_hz`, each sample sent as one datagram
/// to `socket`; an empty datagram ends the stream.
pub fn sock_ingest(socket: &Path, a: &Paced) -> Result<(), Error> {
    let (seconds, rate_hz, rt, out) = (a.seconds, a.rate_hz, a.rt, a.out.as_path());
    let granted = margbus_runtime::rt::setup("margbus-bench sock-ingest", rt);
    let (cpu0, wall0) = (margbus_runtime::process_cpu_ns(), now_ns());
    let tx = UnixDatagram::unbound().map_err(Error::creating(socket))?;
    tx.connect(socket).map_err(Error::writing(socket))?;
    let mut sim = Simulator::new(SimConfig {
        rate_hz,
        scenario: Scenario::Swing,
        ..SimConfig::default()
    });
    margbus_runtime::node::ready();
    let period = (1e9 / rate_hz).round() as u64;
    let mut late = Stage::new("ingest deadline -> publish");
    let (mut published, mut misses, mut send_errors) = (0u64, 0u64, 0u64);
    let t0 = now_ns() + 2_000_000;
    let n = (seconds * rate_hz) as u64;
    for k in 0..n {
        let d = t0 + k * period;
        let mut s = margbus_publisher::source::sim_sample(&mut sim, k, d, period);
        if k == 0 {
            s.validity |= margbus_msg::validity::STREAM_START;
        }
        let now = now_ns();
        if now < d {
            sleep_until_ns(d);
        } else if now > d + period {
            misses += 1;
        }
        let t_pub = now_ns();
        s.t_publish_ns = t_pub;
        if tx.send(as_bytes(&s)).is_err() {
            send_errors += 1;
            continue;
        }
        late.record(t_pub.saturating_sub(d));
        published += 1;
    }
    let _ = tx.send(&[]);
    std::fs::create_dir_all(out).map_err(Error::creating(out))?;
    hgrm(&late, out.join("ingest_deadline_to_publish.hgrm"))?;
    summary::Ingest {
        source: "sim".into(),
        samples_published: published,
        deadline_misses: misses,
        send_errors,
        cpu: Some(margbus_runtime::cpu_since(cpu0, wall0)),
        realtime: granted,
        latency_ns: latencies([&late]),
        ..Default::default()
    }
    .write(out, "")
    .map_err(Error::from)
}

/// `margbus-bench sock-estimator`: blocks on `listen`, runs AFCF on each sample (the same
/// [`Processor`] as the iceoryx2 estimator) and sends the Attitude to `forward`.
pub fn sock_estimator(forward: &Path, a: &SockStage) -> Result<(), Error> {
    let (listen, rt, out) = (a.listen.as_path(), a.rt, a.out.as_path());
    let granted = margbus_runtime::rt::setup("margbus-bench sock-estimator", rt);
    let (cpu0, wall0) = (margbus_runtime::process_cpu_ns(), now_ns());
    let mut rx = SockRx::bind(listen, ["sample", "ingest"])?;
    let tx = UnixDatagram::unbound().map_err(Error::creating(forward))?;
    tx.connect(forward).map_err(Error::writing(forward))?;
    // the estimator's default filter, as in the iceoryx2 runs
    let kind = margbus_estimator::FilterKind::default();
    let mut proc = Processor::new(kind.build(), &format!("{}-sock", kind.name()));
    let mut hop = Stage::new("publish -> estimator receive");
    let mut compute = Stage::new("filter compute");
    let mut to_pub = Stage::new("ingest publish -> attitude");
    let mut sample_to_pub = Stage::new("sample -> attitude publish");
    let (mut received, mut published, mut send_errors) = (0u64, 0u64, 0u64);
    let mut v = margbus_msg::Validator::default();
    margbus_runtime::node::ready();
    while let Some((s, t_recv)) = rx.next::<MargSample>()? {
        received += 1;
        let Ok(restart) = v.marg(&s) else {
            continue;
        };
        let Some((mut a, c)) = proc.process(&s, restart, t_recv) else {
            continue;
        };
        let t_pub = now_ns();
        a.t_publish_ns = t_pub;
        if tx.send(as_bytes(&a)).is_err() {
            send_errors += 1;
            continue;
        }
        published += 1;
        hop.record(t_recv.saturating_sub(s.t_publish_ns));
        compute.record(c);
        to_pub.record(t_pub.saturating_sub(s.t_publish_ns));
        sample_to_pub.record(t_pub.saturating_sub(s.t_sample_ns));
    }
    let _ = tx.send(&[]);
    std::fs::create_dir_all(out).map_err(Error::creating(out))?;
    let stages = [&hop, &compute, &to_pub, &sample_to_pub];
    for st in stages {
        hgrm(st, out.join(format!("{}_{}.hgrm", kind.name(), st.key())))?;
    }
    summary::Estimator {
        name: kind.name().into(),
        filter: kind.name().into(),
        mode: "blocking".into(),
        samples_received: received,
        attitudes_published: published,
        sequence_gaps: v.gaps,
        rejected_samples: rx.malformed,
        send_errors,
        cpu: Some(margbus_runtime::cpu_since(cpu0, wall0)),
        realtime: granted,
        latency_ns: latencies(stages),
        ..Default::default()
    }
    .write(out, kind.name())
    .map_err(Error::from)
}

/// `margbus-bench sock-consumer`: the controller's receive side over a socket.
pub fn sock_consumer(a: &SockStage) -> Result<(), Error> {
    let (listen, rt, out) = (a.listen.as_path(), a.rt, a.out.as_path());
    margbus_runtime::rt::setup("margbus-bench sock-consumer", rt);
    let (cpu0, wall0) = (margbus_runtime::process_cpu_ns(), now_ns());
    let mut rx = SockRx::bind(listen, ["attitude", "estimator"])?;
    let mut hop = Stage::new("attitude publish -> controller");
    let mut e2e = Stage::new("end to end");
    let (mut received, mut gaps) = (0u64, 0u64);
    let mut last: Option<u64> = None;
    margbus_runtime::node::ready();
    while let Some((a, t)) = rx.next::<Attitude>()? {
        received += 1;
        if let Some(l) = last {
            gaps += a.seq.saturating_sub(l + 1);
        }
        last = Some(a.seq);
        hop.record(t.saturating_sub(a.t_publish_ns));
        e2e.record(t.saturating_sub(a.t_sample_ns));
    }
    std::fs::create_dir_all(out).map_err(Error::creating(out))?;
    for st in [&hop, &e2e] {
        hgrm(st, out.join(format!("{}.hgrm", st.key())))?;
    }
    summary::Controller {
        attitudes_received: received,
        sequence_gaps: gaps,
        rejected: rx.malformed,
        mode: "blocking".into(),
        cpu: margbus_runtime::cpu_since(cpu0, wall0),
        latency_ns: latencies([&hop, &e2e]),
        ..Default::default()
    }
    .write(out, "")
    .map_err(Error::from)
}

// ---------------------------------------------------------------- the harness

/// The three hot-path processes' summaries of one run.
struct Run {
    ingest: summary::Ingest,
    est: summary::Estimator,
    ctl: summary::Controller,
}

impl Run {
    fn read(dir: &Path) -> Result<Run, Error> {
        Ok(Run {
            ingest: summary::Ingest::read(dir, "")?,
            est: summary::Estimator::read(dir, margbus_estimator::FilterKind::default().name())?,
            ctl: summary::Controller::read(dir, "")?,
        })
    }

    /// Every stage of the run, keyed like the processes' summaries.
    fn stages(&self) -> summary::Latencies {
        let mut m = self.ingest.latency_ns.clone();
        m.extend(self.est.latency_ns.clone());
        m.extend(self.ctl.latency_ns.clone());
        m
    }

    /// Each process's own CPU, % of one core (its exact run time over its wall time).
    fn process_cpu(&self) -> Value {
        json!({
            "ingest": self.ingest.cpu.map(|c| c.pct),
            "estimator": self.est.cpu.map(|c| c.pct),
            "controller": self.ctl.cpu.pct,
        })
    }
}

fn run_floor(o: &Opts, exe: &Path, seconds: f64, rel: &str) -> Result<Value, Error> {
    let dir = o.out.join(rel);
    let mut c = Command::new(exe);
    c.arg("floor")
        .args(["--seconds", &seconds.to_string()])
        .args(["--rate-hz", &o.rate_hz.to_string()])
        .args(rt_args(o.estimator_cpu, o.rt_priority, o.mlockall))
        .arg("--out")
        .arg(&dir);
    let t0 = cpu_times();
    let child = Child::spawn("the floor probe", c.stdout(Stdio::null()))?;
    finish(child, Duration::from_secs_f64(seconds + 30.0))?;
    let busy = cpu_busy(&t0, &cpu_times());
    let v = read_json(&dir.join("floor.json"))?;
    Ok(json!({
        "transport": "none",
        "mode": "floor",
        "stages": v["latency_ns"],
        "deadline_misses": { "estimator": v["deadline_misses"] },
        "realtime": { "estimator": v["realtime"] },
        "cpu_busy_pct": busy,
        "dir": rel,
    }))
}

fn run_iceoryx2(o: &Opts, mode: &str, seconds: f64, rel: &str) -> Result<Value, Error> {
    let margbus = sibling("margbus")?;
    let dir = o.out.join(rel);
    let _ = std::fs::remove_dir_all(&dir);
    let mut c = Command::new(&margbus);
    // the pipeline as deployed: no accuracy comparison beside it
    c.args(["demo", "--no-accuracy"])
        .args(["--mode", mode])
        .args(["--seconds", &seconds.to_string()])
        .args(["--rate-hz", &o.rate_hz.to_string()])
        .args([
            "--domain",
            &format!("lat{}{}", std::process::id(), &mode[..1]),
        ])
        .arg("--out")
        .arg(&dir);
    if let Some(cpu) = o.estimator_cpu {
        c.args(["--estimator-cpu", &cpu.to_string()]);
    }
    if let Some(cpu) = o.ingest_cpu {
        c.args(["--ingest-cpu", &cpu.to_string()]);
    }
    if let Some(cpu) = o.controller_cpu {
        c.args(["--controller-cpu", &cpu.to_string()]);
    }
    // poll mode spins: at SCHED_FIFO on a non-isolated core RT throttling stalls it for
    // tens of ms every second, so it runs SCHED_OTHER (recorded in the results)
    if let Some(p) = o.rt_priority.filter(|_| mode != "poll") {
        c.args(["--rt-priority", &p.to_string()]);
    }
    if o.mlockall {
        c.arg("--mlockall");
    }
    let t0 = cpu_times();
    let what = format!("margbus demo --mode {mode}");
    let child = Child::spawn(&what, c.stdout(Stdio::null()))?;
    finish(child, Duration::from_secs_f64(seconds + 60.0))?;
    let busy = cpu_busy(&t0, &cpu_times());
    let summary = summary::Demo::read(&dir, "")?;
    let r = Run::read(&dir)?;
    Ok(json!({
        "transport": "iceoryx2",
        "mode": mode,
        "stages": r.stages(),
        "samples_published": summary.samples_published,
        "attitudes_published": summary.attitudes_published,
        "consumer_received": r.ctl.attitudes_received,
        "logger_rows": summary.logger_rows,
        "sequence_gaps": summary.sequence_gaps,
        "deadline_misses": {
            "ingest": r.ingest.deadline_misses,
            "estimator": r.est.deadline_misses,
        },
        "realtime": { "ingest": r.ingest.realtime, "estimator": r.est.realtime },
        "cpu_busy_pct": busy,
        "process_cpu_pct": r.process_cpu(),
        "wait": { "estimator": r.est.wait, "controller": r.ctl.wait },
        "dir": rel,
    }))
}

fn run_socket(o: &Opts, exe: &Path, seconds: f64, rel: &str) -> Result<Value, Error> {
    let dir = o.out.join(rel);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).map_err(Error::creating(&dir))?;
    let sock_dir = std::env::temp_dir().join(format!("margbus-bench-{}", std::process::id()));
    std::fs::create_dir_all(&sock_dir).map_err(Error::creating(&sock_dir))?;
    let (marg, att) = (sock_dir.join("marg.sock"), sock_dir.join("att.sock"));
    let spawn = |args: Vec<String>, what: &str| -> Result<Child, Error> {
        let limit = Duration::from_secs(10);
        Child::start(
            what,
            Command::new(exe).args(&args),
            AfterReady::Discard,
            limit,
            &|| false,
        )
        .map_err(Error::from)
    };
    let s = |v: &Path| v.display().to_string();
    let t0 = cpu_times();
    let consumer = spawn(
        [
            vec![
                "sock-consumer".into(),
                "--listen".into(),
                s(&att),
                "--out".into(),
                s(&dir),
            ],
            rt_args(o.controller_cpu, None, false),
        ]
        .concat(),
        "sock-consumer",
    )?;
    let estimator = spawn(
        [
            vec![
                "sock-estimator".into(),
                "--listen".into(),
                s(&marg),
                "--forward".into(),
                s(&att),
                "--out".into(),
                s(&dir),
            ],
            rt_args(o.estimator_cpu, o.rt_priority, o.mlockall),
        ]
        .concat(),
        "sock-estimator",
    )?;
    let ingest = spawn(
        [
            vec![
                "sock-ingest".into(),
                "--socket".into(),
                s(&marg),
                "--seconds".into(),
                seconds.to_string(),
                "--rate-hz".into(),
                o.rate_hz.to_string(),
                "--out".into(),
                s(&dir),
            ],
            rt_args(o.ingest_cpu, o.rt_priority, o.mlockall),
        ]
        .concat(),
        "sock-ingest",
    )?;
    let limit = Duration::from_secs_f64(seconds + 30.0);
    let r = finish(ingest, limit)
        .and(finish(estimator, limit))
        .and(finish(consumer, limit));
    let _ = std::fs::remove_dir_all(&sock_dir);
    r?;
    let busy = cpu_busy(&t0, &cpu_times());
    let r = Run::read(&dir)?;
    Ok(json!({
        "transport": "unix-dgram",
        "mode": "blocking",
        "stages": r.stages(),
        "samples_published": r.ingest.samples_published,
        "attitudes_published": r.est.attitudes_published,
        "consumer_received": r.ctl.attitudes_received,
        "sequence_gaps": r.est.sequence_gaps + r.ctl.sequence_gaps,
        "deadline_misses": { "ingest": r.ingest.deadline_misses, "estimator": 0 },
        "realtime": { "ingest": r.ingest.realtime, "estimator": r.est.realtime },
        "cpu_busy_pct": busy,
        "process_cpu_pct": r.process_cpu(),
        "dir": rel,
    }))
}

/// Asks for a CPU wake-up latency of 0 (PM QoS, /dev/cpu_dma_latency), as cyclictest
/// does; the request lasts while the returned file is open.
fn hold_pm_qos() -> Result<std::fs::File, Error> {
    use std::io::Write;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")
        .map_err(Error::writing("/dev/cpu_dma_latency (--pm-qos: root?)"))?;
    f.write_all(&0i32.to_ne_bytes())
        .map_err(Error::writing("/dev/cpu_dma_latency (--pm-qos)"))?;
    Ok(f)
}

/// The stage key of a `.counts` file: its stem without the default estimator's prefix.
fn stage_key(stem: &str) -> String {
    let est = format!("{}_", margbus_estimator::FilterKind::default().name());
    stem.strip_prefix(&est).unwrap_or(stem).to_string()
}

/// One run from its rounds: every stage merged exactly from the rounds' `.counts` files
/// (and written as `.hgrm` into the run's own directory, for the plot), counts summed,
/// CPU averaged.
fn merge_rounds(out: &Path, kind: &str, rounds: Vec<Value>) -> Result<Value, Error> {
    let dir = out.join(kind);
    let mut merged: std::collections::BTreeMap<String, Stage> = Default::default();
    for r in &rounds {
        let rd = out.join(r["dir"].as_str().unwrap_or(""));
        let entries = std::fs::read_dir(&rd).map_err(Error::reading(&rd))?;
        for e in entries.flatten() {
            let p = e.path();
            if p.extension().and_then(|x| x.to_str()) != Some("counts") {
                continue;
            }
            let stem = p
                .file_stem()
                .and_then(|x| x.to_str())
                .unwrap_or("")
                .to_string();
            let st = Stage::read_counts("merged", &p).map_err(Error::reading(&p))?;
            merged
                .entry(stem)
                .or_insert_with(|| Stage::new("merged"))
                .merge(&st);
        }
    }
    let mut stages = Map::new();
    for (stem, st) in &merged {
        hgrm(st, dir.join(format!("{stem}.hgrm")))?;
        stages.insert(stage_key(stem), json!(st.summary()));
    }
    let first = &rounds[0];
    let sum = |path: &[&str]| -> Value {
        let mut t = 0u64;
        for r in &rounds {
            let mut v = r;
            for k in path {
                v = &v[*k];
            }
            match v.as_u64() {
                Some(x) => t += x,
                None => return Value::Null,
            }
        }
        json!(t)
    };
    let cores = first["cpu_busy_pct"].as_array().map_or(0, |a| a.len());
    let cpu: Vec<f64> = (0..cores)
        .map(|c| {
            let m = rounds
                .iter()
                .map(|r| r["cpu_busy_pct"][c].as_f64().unwrap_or(0.0))
                .sum::<f64>()
                / rounds.len() as f64;
            (m * 10.0).round() / 10.0
        })
        .collect();
    let mut pcpu = Map::new();
    for who in ["ingest", "estimator", "controller"] {
        let v: Vec<f64> = rounds
            .iter()
            .filter_map(|r| r["process_cpu_pct"][who].as_f64())
            .collect();
        if !v.is_empty() {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            pcpu.insert(who.into(), json!((m * 10.0).round() / 10.0));
        }
    }
    let mut wait = Map::new();
    for who in ["estimator", "controller"] {
        let ws: Vec<&Value> = rounds.iter().map(|r| &r["wait"][who]).collect();
        if ws.iter().any(|w| w.is_null()) {
            continue;
        }
        let mut w = ws
            .last()
            .expect("rounds")
            .as_object()
            .cloned()
            .unwrap_or_default();
        for k in [
            "arrivals",
            "acquisitions",
            "missing",
            "timed_wakes",
            "on_time",
            "late",
            "fallbacks",
            "event_waits",
            "backoffs",
        ] {
            w.insert(
                k.into(),
                json!(ws.iter().map(|x| x[k].as_u64().unwrap_or(0)).sum::<u64>()),
            );
        }
        let prefix = if who == "controller" {
            "controller_"
        } else {
            ""
        };
        let mut dist = Map::new();
        for (k, v) in &stages {
            if let Some(rest) = k.strip_prefix(prefix).filter(|r| r.starts_with("hybrid_")) {
                dist.insert(rest.to_string(), v.clone());
            }
        }
        w.insert("distributions_ns".into(), Value::Object(dist));
        w.insert("rounds".into(), json!(ws.len()));
        wait.insert(who.into(), Value::Object(w));
    }
    Ok(json!({
        "transport": first["transport"],
        "mode": first["mode"],
        "stages": stages,
        "samples_published": sum(&["samples_published"]),
        "attitudes_published": sum(&["attitudes_published"]),
        "consumer_received": sum(&["consumer_received"]),
        "logger_rows": sum(&["logger_rows"]),
        "sequence_gaps": sum(&["sequence_gaps"]),
        "deadline_misses": {
            "ingest": sum(&["deadline_misses", "ingest"]),
            "estimator": sum(&["deadline_misses", "estimator"]),
        },
        "realtime": first["realtime"],
        "cpu_busy_pct": cpu,
        "cpu_busy_pct_rounds": rounds.iter().map(|r| r["cpu_busy_pct"].clone()).collect::<Vec<_>>(),
        "process_cpu_pct": pcpu,
        "wait": wait,
        "rounds": rounds.len(),
        "dir": kind,
    }))
}

fn get(run: &Value, stage: &str, q: &str) -> Option<f64> {
    run["stages"][stage][q].as_f64()
}

fn ratio(a: Option<f64>, b: Option<f64>) -> Value {
    match (a, b) {
        (Some(a), Some(b)) if b > 0.0 => json!((a / b * 100.0).round() / 100.0),
        _ => Value::Null,
    }
}

/// The stages a table shows, in pipeline order.
pub const STAGES: [&str; 12] = [
    "ingest_deadline_to_publish",
    "publish_loan",
    "publish_write_and_send",
    "publish_notify",
    "publish_to_estimator_receive",
    "filter_compute",
    "ingest_publish_to_attitude",
    "sample_to_attitude_publish",
    "attitude_publish_to_controller",
    "end_to_end",
    "loop_period",
    "timer_wake_lateness",
];

/// The human-readable report: one block per run, then the ratios.
pub fn table(results: &Value) -> String {
    let mut s = String::new();
    let env = &results["environment"];
    s += &format!(
        "kernel {} (PREEMPT_RT: {}), sched_rt_runtime_us {}, iceoryx2 {}, {} build, {} s at {} Hz\n\n",
        env["kernel"].as_str().unwrap_or("?"),
        env["preempt_rt"],
        env["sched_rt_runtime_us"].as_str().unwrap_or("?"),
        env["iceoryx2_version"].as_str().unwrap_or("?"),
        env["build_profile"].as_str().unwrap_or("?"),
        env["seconds"],
        env["rate_hz"],
    );
    for run in results["runs"].as_array().into_iter().flatten() {
        s += &format!(
            "## {} / {}   published {} · attitudes {} · consumer {} · gaps {} · missed deadlines ingest {} estimator {} · CPU busy % per core (/proc/stat, tick-sampled) {} · process CPU % {}\n",
            run["transport"].as_str().unwrap_or(""),
            run["mode"].as_str().unwrap_or(""),
            run["samples_published"],
            run["attitudes_published"],
            run["consumer_received"],
            run["sequence_gaps"],
            run["deadline_misses"]["ingest"],
            run["deadline_misses"]["estimator"],
            run["cpu_busy_pct"],
            run.get("process_cpu_pct").unwrap_or(&Value::Null),
        );
        s += &format!("{:<32}", "stage (µs)");
        for (label, _) in QUANTILES {
            s += &format!(" {label:>9}");
        }
        s += &format!(" {:>8}\n", "count");
        for st in STAGES {
            let Some(v) = run["stages"].get(st) else {
                continue;
            };
            s += &format!("{st:<32}");
            for (_, key) in QUANTILES {
                s += &format!(" {:>9.1}", v[key].as_f64().unwrap_or(f64::NAN) / 1000.0);
            }
            s += &format!(" {:>8}\n", v["count"]);
        }
        for (who, w) in run["wait"].as_object().into_iter().flatten() {
            if w.is_null() {
                continue;
            }
            let d = &w["distributions_ns"];
            let us = |k: &str, q: &str| d[k][q].as_f64().unwrap_or(f64::NAN) / 1000.0;
            s += &format!(
                "hybrid {who}: period {:.1} µs, lead {:.1} µs, {} timed wakes: {} polled until arrival (poll p50/p99 {:.1}/{:.1} µs), {} found it waiting, {} fell back to the event, {} back-offs; wake lateness p50/p99 {:.1}/{:.1} µs; arrival phase late p99 {:.1} µs, early p99 {:.1} µs; {} acquisitions\n",
                w["period_ns"].as_f64().unwrap_or(f64::NAN) / 1000.0,
                w["lead_ns"].as_f64().unwrap_or(f64::NAN) / 1000.0,
                w["timed_wakes"],
                w["on_time"],
                us("hybrid_poll_before_arrival", "p50"),
                us("hybrid_poll_before_arrival", "p99"),
                w["late"],
                w["fallbacks"],
                w["backoffs"],
                us("hybrid_wake_lateness", "p50"),
                us("hybrid_wake_lateness", "p99"),
                us("hybrid_arrival_late", "p99"),
                us("hybrid_arrival_early", "p99"),
                w["acquisitions"],
            );
        }
        s += "\n";
    }
    s += "ratios (p99 unless named):\n";
    for (k, v) in results["ratios"].as_object().into_iter().flatten() {
        s += &format!("  {k:<44} {v}\n");
    }
    s
}

/// Runs everything `o` asks for, writes `results.json`, `latency.svg` and the `.hgrm` files
/// into `o.out`, and returns the results.
pub fn run(o: &Opts) -> Result<Value, Error> {
    if !(o.seconds > 0.0 && o.seconds.is_finite()) {
        return Err(Error::value("--seconds", o.seconds, "must be > 0"));
    }
    for m in &o.modes {
        if !["event", "timer", "poll", "hybrid"].contains(&m.as_str()) {
            return Err(Error::value(
                "--modes",
                m,
                "not one of event, timer, poll, hybrid",
            ));
        }
    }
    std::fs::create_dir_all(&o.out).map_err(Error::creating(&o.out))?;
    let exe = std::env::current_exe().map_err(Error::reading("/proc/self/exe"))?;
    let _qos = if o.pm_qos { Some(hold_pm_qos()?) } else { None };
    let rounds = o.rounds.max(1);
    let seg = o.seconds / rounds as f64;
    let kinds: Vec<String> = std::iter::once("floor".to_string())
        .chain(o.modes.iter().map(|m| format!("iceoryx2-{m}")))
        .chain(std::iter::once("socket".to_string()))
        .collect();
    let mut per_kind: Vec<Vec<Value>> = vec![Vec::new(); kinds.len()];
    for r in 0..rounds {
        for (i, kind) in kinds.iter().enumerate() {
            let rel = if rounds == 1 {
                kind.clone()
            } else {
                format!("{kind}/round{r}")
            };
            eprintln!(
                "margbus-bench latency: round {}/{rounds}: {kind}, {seg} s",
                r + 1
            );
            let v = match kind.strip_prefix("iceoryx2-") {
                _ if kind == "floor" => run_floor(o, &exe, seg, &rel)?,
                _ if kind == "socket" => run_socket(o, &exe, seg, &rel)?,
                Some(mode) => run_iceoryx2(o, mode, seg, &rel)?,
                None => unreachable!("the kinds above"),
            };
            per_kind[i].push(v);
        }
    }
    let mut runs = Vec::new();
    for (kind, vs) in kinds.iter().zip(per_kind) {
        runs.push(if rounds == 1 {
            vs.into_iter().next().expect("one round")
        } else {
            merge_rounds(&o.out, kind, vs)?
        });
    }

    let find = |t: &str, m: &str| {
        runs.iter()
            .find(|r| r["transport"] == t && r["mode"] == m)
            .cloned()
    };
    let sock = find("unix-dgram", "blocking");
    let floor = find("none", "floor");
    let hop = "publish_to_estimator_receive";
    let mut ratios = Map::new();
    // the like-for-like hops: both wake on arrival (event) or iceoryx2 spinning (poll); a
    // timer-mode hop includes the wait for the next tick, so it has no socket counterpart
    for m in o.modes.iter().filter(|m| *m != "timer") {
        if let (Some(r), Some(sk)) = (find("iceoryx2", m), &sock) {
            ratios.insert(
                format!("socket hop / iceoryx2 {m} hop"),
                ratio(get(sk, hop, "p99"), get(&r, hop, "p99")),
            );
        }
    }
    // hybrid mode's acceptance, each against a run of this same command
    if let Some(h) = find("iceoryx2", "hybrid") {
        let e2e = "end_to_end";
        if let Some(sk) = &sock {
            ratios.insert(
                "iceoryx2 hybrid e2e / socket e2e (p99)".into(),
                ratio(get(&h, e2e, "p99"), get(sk, e2e, "p99")),
            );
        }
        if let Some(ev) = find("iceoryx2", "event") {
            ratios.insert(
                "iceoryx2 hybrid e2e / event e2e (p99)".into(),
                ratio(get(&h, e2e, "p99"), get(&ev, e2e, "p99")),
            );
        }
        if let Some(po) = find("iceoryx2", "poll") {
            ratios.insert(
                "iceoryx2 hybrid hop / poll hop (p99)".into(),
                ratio(get(&h, hop, "p99"), get(&po, hop, "p99")),
            );
        }
        if let Some(f) = &floor {
            ratios.insert(
                "iceoryx2 hybrid e2e / floor wake lateness (p50)".into(),
                ratio(get(&h, e2e, "p50"), get(f, "timer_wake_lateness", "p50")),
            );
        }
    }
    if let (Some(t), Some(f)) = (find("iceoryx2", "timer"), &floor) {
        ratios.insert(
            "estimator timer wake / floor".into(),
            ratio(
                get(&t, "timer_wake_lateness", "p99"),
                get(f, "timer_wake_lateness", "p99"),
            ),
        );
    }
    let results = json!({
        "environment": environment(o),
        "runs": runs,
        "ratios": ratios,
        "goals": {
            "socket hop / iceoryx2 hop (p99)": ">= 5",
            "estimator timer wake / floor (p99)": "<= 1.2",
            "timer-mode missed deadlines over 60 s, pinned": "0",
            "iceoryx2 hybrid e2e / socket e2e and / event e2e (p99)": "<= 0.5",
            "iceoryx2 hybrid hop / poll hop (p99)": "<= 2",
            "iceoryx2 hybrid e2e / floor wake lateness (p50)": "<= 1.5",
            "hybrid CPU busy per core": "<= 25 %",
        },
    });
    let p = o.out.join("results.json");
    write_json(&p, &results).map_err(Error::writing(p))?;
    if let Err(e) = crate::plot::percentile_plot(&o.out, &results, &o.out.join("latency.svg")) {
        eprintln!("margbus-bench latency: no plot: {e}");
    }
    Ok(results)
}
