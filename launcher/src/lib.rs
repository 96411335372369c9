//! `margbus demo`: starts the real processes (ingest sim, estimator(s), logger, controller) as
//! children, runs for `--seconds`, stops them with SIGTERM and merges their summaries into
//! `summary.json`. It holds no filter or transport logic of its own: the processes are the
//! graph of `graph.rs`, run by the supervisor of `supervisor.rs`.
//!
//! **No orphans.** SIGTERM, SIGINT or SIGHUP to the launcher ends the run early: the children
//! are stopped in the usual order and the domain is cleaned, as at the end of `--seconds`.
//! The children run in their own process group (a terminal's Ctrl-C reaches the launcher
//! only, which then stops them in order) with `PR_SET_PDEATHSIG` = SIGTERM, so a SIGKILLed
//! launcher takes them with it; the last of them to exit cleans the domain
//! (`margbus_runtime::process::leave_domain`).

pub mod graph;
mod supervisor;

pub mod error;
use clap::{Parser, Subcommand};
pub use error::Error;
use graph::demo_graph;
use margbus_runtime::child::ChildError;
use margbus_runtime::error::{Action, Error as Refused};
use margbus_runtime::summary::{self, Summary};
use margbus_runtime::wait::Mode;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use supervisor::{Policy, Supervisor};

#[derive(Parser, Debug)]
#[command(
    name = "margbus",
    version,
    about = "margbus: real-time attitude over shared memory"
)]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Cmd,
}

#[derive(Subcommand, Debug)]
pub enum Cmd {
    /// Run the pipeline on the simulator: ingest → estimator(s) → logger + controller.
    Demo(Demo),
    /// Run a flight log (or a CSV recording) through the pipeline again: its samples, bit
    /// for bit, into the estimator(s) you name, a new log in `--out`.
    Replay(Replay),
    /// Run the ingest process (`margbus ingest --help`).
    Ingest,
    /// Run an estimator process (`margbus estimator --help`).
    Estimator,
    /// Run the logger process (`margbus logger --help`).
    Logger,
    /// Run the controller process (`margbus controller --help`).
    Controller,
    /// Run the live comparison of several estimators (`margbus compare --help`).
    Compare,
    /// Calibrate the sensor from the live stream (`margbus calibrate --help`).
    Calibrate,
    /// Send an estimator's attitude and the IMU as MAVLink 2 (`margbus mavlink --help`; its
    /// own executable, margbus-mavlink, so no other process links MAVLink).
    Mavlink,
    /// Bridge topics to and from Zenoh, to other machines (`margbus bridge --help`; its own
    /// executable, margbus-bridge, so no other process links Zenoh).
    Bridge,
    /// A live Foxglove WebSocket server of the attitudes (`margbus viz --help`; its own
    /// executable, margbus-viz).
    Viz,
    /// The IIO devices of this machine (or of a tree): what to pass to `margbus ingest iio`.
    Iio {
        #[command(subcommand)]
        cmd: IioCmd,
    },
    /// Write the manual pages (`margbus.1`, `margbus-<command>.1`) and the bash, zsh and fish
    /// completions into DIR, from these same definitions (the packages ship them).
    #[command(hide = true)]
    GenerateDocs {
        #[arg(value_name = "DIR")]
        dir: std::path::PathBuf,
    },
}

/// `margbus` with each process's own options in place of the stubs above, as the manual
/// and the completions describe it.
pub fn full_command() -> clap::Command {
    use clap::CommandFactory;
    let real: [(&str, clap::Command); 6] = [
        ("ingest", margbus_publisher::ingest::Cli::command()),
        ("estimator", margbus_estimator::Cli::command()),
        ("logger", margbus_consumers::logger::Cli::command()),
        ("controller", margbus_consumers::controller::Cli::command()),
        ("compare", margbus_consumers::compare::Cli::command()),
        ("calibrate", margbus_consumers::calibrate::Cli::command()),
    ];
    let mut top = Cli::command();
    for (name, cmd) in real {
        let about = top
            .find_subcommand(name)
            .and_then(|c| c.get_about().cloned());
        top = top.mut_subcommand(name, |_| {
            let c = cmd.name(name).bin_name(format!("margbus {name}"));
            // the process's own description, else the stub's
            match about {
                Some(a) if c.get_about().is_none() => c.about(a),
                _ => c,
            }
        });
    }
    top
}

/// `margbus generate-docs DIR`: a manual page for `margbus` and one for each command it
/// ships (the bridges are separate executables with pages of their own), and completions.
pub fn generate_docs(dir: &std::path::Path) -> Result<Vec<std::path::PathBuf>, Error> {
    margbus_runtime::docs::write(full_command(), dir, |c| {
        OWN_EXECUTABLES.contains(&c.get_name())
    })
    .map_err(Error::Docs)
}

#[derive(clap::Subcommand, Debug)]
pub enum IioCmd {
    /// Every IIO device with its name, label, channels, scan types, scales and rates.
    List {
        /// The IIO devices' sysfs directory.
        #[arg(long, value_name = "DIR", default_value = "/sys/bus/iio/devices")]
        sysfs: std::path::PathBuf,
    },
}

/// `margbus replay LOG`: the demo's pipeline with the log's samples in place of the
/// simulator, until the log ends.
#[derive(clap::Args, Debug)]
pub struct Replay {
    /// The flight log (`margbus-NNNN.mcap`) or a CSV recording in the ../shared/data layout.
    #[arg(value_name = "LOG")]
    pub log: PathBuf,
    /// Output directory: the new flight log and the summaries.
    #[arg(long, default_value = "margbus-replay")]
    pub out: PathBuf,
    /// Estimators to run on it (comma separated), as `margbus demo --filters`.
    #[arg(long, value_delimiter = ',', default_value = "afcf-plus")]
    pub filters: Vec<String>,
    /// Replay speed (1 = the log's own pace).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    #[arg(long)]
    pub domain: Option<String>,
    /// The logger writes only the flight log, no CSV files.
    #[arg(long)]
    pub no_csv: bool,
}

impl Replay {
    /// The demo that runs it.
    pub fn demo(&self) -> Result<Demo, Error> {
        if !(self.speed > 0.0 && self.speed.is_finite()) {
            return Err(Refused::value("--speed", self.speed, "must be > 0").into());
        }
        if !self.log.is_file() {
            return Err(Refused::content(&self.log, "no such file").into());
        }
        // the demo's defaults, with the replay's own options
        let mut d = Demo::try_parse_from(["demo"]).expect("the demo parses without options");
        d.out.clone_from(&self.out);
        d.filters.clone_from(&self.filters);
        d.domain.clone_from(&self.domain);
        d.no_csv = self.no_csv;
        // until the log ends (the ingest's exit ends the run); a bound for Duration
        d.seconds = 1e9;
        d.replay = Some((self.log.clone(), self.speed));
        Ok(d)
    }
}

#[derive(Parser, Debug)]
pub struct Demo {
    /// Set by `margbus replay`: the log and the speed the ingest replays in place of the
    /// simulator.
    #[arg(skip)]
    pub replay: Option<(PathBuf, f64)>,
    #[arg(long, default_value_t = 10.0, allow_negative_numbers = true)]
    pub seconds: f64,
    #[arg(long, default_value = "margbus-out")]
    pub out: PathBuf,
    /// The logger writes only the flight log (`margbus-NNNN.mcap`), as deployed: no
    /// `marg.csv` and `attitude_<name>.csv`.
    #[arg(long)]
    pub no_csv: bool,
    /// Without `margbus compare` and its accuracy table: the pipeline as deployed, one 2 kHz
    /// reader fewer (the latency benchmarks measure it so).
    #[arg(long)]
    pub no_accuracy: bool,
    /// Estimators to run side by side (the controller follows the first): afcf-plus (the
    /// default), afcf, fcf, ekf, or a Python plug-in, `vqf-py` (plugins/python, set up on
    /// first use). With more than one, `margbus compare` reports them side by side.
    #[arg(long, value_delimiter = ',', default_value = "afcf-plus")]
    pub filters: Vec<String>,
    /// iceoryx2 domain (default: one of this process's own, so demos never collide).
    #[arg(long)]
    pub domain: Option<String>,
    /// How the estimator(s) wait for a sample (`docs/latency.md` says which to use:
    /// `hybrid` pays on pinned RT cores, as in `deploy/` and `margbus-bench latency`; this
    /// unpinned demo keeps `event`).
    #[arg(long, value_enum, default_value_t = Mode::Event)]
    pub mode: Mode,
    /// How the controller waits for an attitude (default: `hybrid` when `--mode` is, else
    /// `event`; a spinning or own-timer controller on a shared core only slows the rest).
    #[arg(long, value_enum)]
    pub controller_mode: Option<Mode>,
    /// Sample rate of the simulator.
    #[arg(long, default_value_t = 2000.0)]
    pub rate_hz: f64,
    /// Pin the estimator(s) to this CPU id.
    #[arg(long)]
    pub estimator_cpu: Option<usize>,
    /// Pin the ingest to this CPU id.
    #[arg(long)]
    pub ingest_cpu: Option<usize>,
    /// Pin the controller to this CPU id (it stays SCHED_OTHER).
    #[arg(long)]
    pub controller_cpu: Option<usize>,
    /// SCHED_FIFO priority for the ingest and estimator(s) (the hot path); consumers stay
    /// SCHED_OTHER.
    #[arg(long)]
    pub rt_priority: Option<i32>,
    /// mlockall in the ingest and estimator(s).
    #[arg(long)]
    pub mlockall: bool,
    /// Respawn a child that dies (back-off 100 ms, doubling to 2 s; reset after 5 s up).
    #[arg(long)]
    pub restart: bool,
    /// Also run `margbus mavlink --target TARGET` (e.g. `udpout:127.0.0.1:14550`), following
    /// the first estimator.
    #[arg(long, value_name = "TARGET")]
    pub mavlink: Option<String>,
    /// Also run `margbus bridge`, listening for Zenoh peers on this endpoint (default
    /// `tcp/127.0.0.1:7447`) and exporting every estimator's attitude at 100 Hz as
    /// `margbus/<host>/attitude/<name>`.
    #[arg(long, value_name = "ENDPOINT", num_args = 0..=1, default_missing_value = "tcp/127.0.0.1:7447")]
    pub bridge: Option<String>,
    /// Also run `margbus viz`, a Foxglove WebSocket server on this port (default 8765) of
    /// every estimator and the controller.
    #[arg(long, value_name = "PORT", num_args = 0..=1, default_missing_value = "8765")]
    pub viz: Option<u16>,
    /// Fault injection: SIGKILL a process at a time, `NAME@SECONDS` (NAME: ingest,
    /// estimator, logger, controller; repeatable, comma-separated). With `--restart` the
    /// demo shows the recovery.
    #[arg(long, value_delimiter = ',')]
    pub kill: Vec<String>,
}

/// One `--kill NAME@SECONDS`.
fn parse_kill(s: &str) -> Result<(String, f64), Refused> {
    let bad = |why: String| Refused::value("--kill", format!("`{s}`"), why);
    let (name, t) = s
        .split_once('@')
        .ok_or_else(|| bad("expected NAME@SECONDS, e.g. estimator@3".into()))?;
    let t: f64 = t
        .parse()
        .map_err(|_| bad(format!("`{t}` is not a number of seconds")))?;
    if !["ingest", "estimator", "logger", "controller"].contains(&name) {
        let why = format!("`{name}` is not one of ingest, estimator, logger, controller");
        return Err(bad(why));
    }
    if !(t >= 0.0 && t.is_finite()) {
        return Err(bad("the time must be >= 0".into()));
    }
    Ok((format!("margbus-{name}"), t))
}

/// The controller's wait: `--controller-mode`, else hybrid with a hybrid estimator, else
/// event.
fn controller_mode(d: &Demo) -> Mode {
    d.controller_mode.unwrap_or(match d.mode {
        Mode::Hybrid => Mode::Hybrid,
        _ => Mode::Event,
    })
}

/// The processes that are executables of their own (their dependencies stay out of the
/// `margbus` binary): `margbus <name>` runs `margbus-<name>` from beside it.
pub const OWN_EXECUTABLES: [&str; 3] = ["mavlink", "bridge", "viz"];

/// `margbus-<name>` beside this executable, or why not.
pub fn own_executable(name: &str) -> Result<PathBuf, Error> {
    let exe = this_executable()?;
    let path = exe.with_file_name(format!("margbus-{name}"));
    if path.exists() {
        Ok(path)
    } else {
        Err(Error::NotInstalled { path, beside: exe })
    }
}

/// The executable of this process.
fn this_executable() -> Result<PathBuf, Refused> {
    std::env::current_exe().map_err(|e| Refused::file("/proc/self/exe", Action::Read, e))
}

/// `--cpu N --rt-priority P --mlockall` for a hot-path process.
fn rt_args(cpu: Option<usize>, d: &Demo) -> Vec<String> {
    margbus_runtime::rt::Request {
        cpu,
        rt_priority: d.rt_priority,
        mlockall: d.mlockall,
    }
    .to_args()
}

static STOP: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    STOP.store(sig, std::sync::atomic::Ordering::Relaxed);
}

/// SIGTERM, SIGINT and SIGHUP set a flag the demo loop reads (the default would end the
/// launcher at once and leave its children running).
fn catch_stop_signals() {
    for sig in [libc::SIGTERM, libc::SIGINT, libc::SIGHUP] {
        // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
        unsafe {
            libc::signal(
                sig,
                on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t,
            );
        }
    }
}

/// The signal that asked the demo to stop, if any.
fn stop_signal() -> Option<i32> {
    match STOP.load(std::sync::atomic::Ordering::Relaxed) {
        0 => None,
        s => Some(s),
    }
}

/// A child of the launcher: its own process group, SIGTERM when the launcher dies, and the
/// launcher's pid in its environment.
fn supervise(c: &mut Command) {
    use std::os::unix::process::CommandExt;
    let parent = std::process::id() as libc::pid_t;
    c.env(margbus_runtime::process::SUPERVISOR_PID, parent.to_string());
    // SAFETY: between fork and exec only async-signal-safe calls: setpgid, prctl, getppid,
    // _exit.
    unsafe {
        c.pre_exec(move || {
            libc::setpgid(0, 0);
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // the launcher may have died before the prctl: then no signal would ever come
            if libc::getppid() != parent {
                libc::_exit(1);
            }
            Ok(())
        });
    }
}

/// The Python plug-ins `margbus demo` can start, by estimator name: (script in
/// plugins/python, estimator name it publishes as).
const PYTHON_PLUGINS: [(&str, &str); 1] = [("vqf-py", "vqf_plugin.py")];

/// The script of a Python plug-in estimator, if `name` is one.
fn python_plugin(name: &str) -> Option<&'static str> {
    PYTHON_PLUGINS.iter().find(|p| p.0 == name).map(|p| p.1)
}

/// Every name is a registered filter or a Python plug-in, checked before anything starts:
/// the error lists the names there are.
fn check_filters(names: &[String]) -> Result<(), Refused> {
    for f in names {
        if python_plugin(f).is_none() && margbus_estimator::FilterKind::named(f).is_none() {
            let known: Vec<&str> = margbus_estimator::FilterKind::all()
                .map(|k| k.name())
                .chain(PYTHON_PLUGINS.iter().map(|p| p.0))
                .collect();
            let why = format!(
                "no estimator `{f}`; the estimators are {}",
                known.join(", ")
            );
            return Err(Refused::value("--filters", "", why));
        }
    }
    Ok(())
}

/// plugins/python: `MARGBUS_PLUGINS` or the source tree's.
fn plugins_dir() -> PathBuf {
    std::env::var("MARGBUS_PLUGINS")
        .map(PathBuf::from)
        .unwrap_or_else(|_| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../plugins/python"))
}

/// The plug-ins' Python (plugins/python/setup.sh creates the pinned venv once).
pub fn plugin_python() -> Result<PathBuf, Error> {
    let setup = plugins_dir().join("setup.sh");
    let name = setup.display().to_string();
    let out = Command::new(&setup)
        .stderr(Stdio::inherit())
        .output()
        .map_err(|source| ChildError::Spawn {
            name: name.clone(),
            source,
        })?;
    if !out.status.success() {
        let status = out.status;
        return Err(ChildError::Failed { name, status }.into());
    }
    Ok(PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()))
}

/// `margbus <process>`: this executable runs every process (see main.rs); a Python plug-in
/// name runs its script with the plug-ins' venv.
fn command(name: &str) -> Result<Command, Error> {
    if let Some(script) = python_plugin(name) {
        let mut c = Command::new(plugin_python()?);
        c.arg(plugins_dir().join(script));
        return Ok(c);
    }
    let short = name.trim_start_matches("margbus-");
    if OWN_EXECUTABLES.contains(&short) {
        return Ok(Command::new(own_executable(short)?));
    }
    let mut c = Command::new(this_executable()?);
    c.arg(short);
    Ok(c)
}

pub fn demo(d: Demo) -> Result<summary::Demo, Error> {
    if !(d.seconds > 0.0 && d.seconds.is_finite()) {
        return Err(Refused::value("--seconds", d.seconds, "must be > 0").into());
    }
    if d.filters.is_empty() {
        return Err(Refused::value("--filters", "", "name at least one estimator").into());
    }
    check_filters(&d.filters)?;
    let mut kills: Vec<(String, f64)> = d
        .kill
        .iter()
        .map(|k| parse_kill(k))
        .collect::<Result<_, _>>()?;
    kills.sort_by(|a, b| a.1.total_cmp(&b.1));
    std::fs::create_dir_all(&d.out).map_err(|e| Refused::file(&d.out, Action::Create, e))?;
    let out = d.out.display().to_string();
    let domain = d
        .domain
        .clone()
        .unwrap_or_else(|| format!("demo{}", std::process::id()));
    // iceoryx2's own tools see this demo from its output directory:
    // `cd OUT && iox2 service list`
    let cfg = d.out.join("config").join("iceoryx2.toml");
    std::fs::create_dir_all(d.out.join("config"))
        .and_then(|_| {
            let toml = margbus_msg::iceoryx2_toml(&domain).map_err(std::io::Error::other)?;
            std::fs::write(&cfg, toml)
        })
        .map_err(|e| Refused::file(&cfg, Action::Write, e))?;
    eprintln!(
        "margbus demo: domain `{domain}`; its services: cd {} && iox2 service list",
        d.out.display()
    );
    catch_stop_signals();
    let mut sup = Supervisor::default();
    let mut stopped_by: Option<(i32, f64)> = None;
    let policy = Policy {
        restart: d.restart,
        ingest_may_finish: d.replay.is_some(),
    };
    let result = sup.start(demo_graph(&d, &domain, &out)).and_then(|()| {
        // run for the requested time: inject the requested kills, watch for children that
        // die, and respawn them with --restart
        let t = Instant::now();
        let mut kills = kills.into_iter().peekable();
        while t.elapsed() < Duration::from_secs_f64(d.seconds) {
            if let Some(sig) = stop_signal() {
                eprintln!(
                    "margbus demo: signal {sig} after {:.1} s: stopping the processes",
                    t.elapsed().as_secs_f64()
                );
                stopped_by = Some((sig, t.elapsed().as_secs_f64()));
                break;
            }
            while let Some((name, at)) = kills.next_if(|k| t.elapsed().as_secs_f64() >= k.1) {
                sup.kill(&name, at);
            }
            if sup.watch(&policy)? {
                break; // the replayed log has ended: so has the run
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(())
    });
    let mut errors: Vec<Error> = result.err().into_iter().collect();
    errors.extend(sup.stop().into_iter().map(Error::Child));
    let restarts = sup.restarts();
    // every child has exited: remove what the killed ones left and the domain's persistent
    // segment, so the demo leaves nothing in /dev/shm
    match margbus_runtime::cleanup_domain(&domain) {
        Ok(left) if left.is_empty() => {}
        Ok(left) => errors.push(Error::LeftBehind(left)),
        Err(e) => errors.push(Refused::from(e).into()),
    }
    if errors.len() > 1 {
        return Err(Error::Several(errors));
    }
    if let Some(e) = errors.pop() {
        return Err(e);
    }
    let s = demo_summary(&d, restarts, stopped_by)?;
    s.write(&d.out, "")?;
    Ok(s)
}

/// The run's account, from the summaries its processes wrote into `d.out`.
fn demo_summary(
    d: &Demo,
    restarts: std::collections::BTreeMap<String, u32>,
    stopped_by: Option<(i32, f64)>,
) -> Result<summary::Demo, summary::SummaryError> {
    let dir = &d.out;
    let ingest = summary::Ingest::read(dir, "")?;
    let logger = summary::Logger::read(dir, "")?;
    let controller = summary::Controller::read(dir, "")?;
    let mut latency = ingest.latency_ns.clone();
    let mut estimators = std::collections::BTreeMap::new();
    for f in &d.filters {
        let e = summary::Estimator::read(dir, f)?;
        for (k, v) in &e.latency_ns {
            let key = if d.filters.len() == 1 {
                k.clone()
            } else {
                format!("{f}/{k}")
            };
            latency.insert(key, *v);
        }
        estimators.insert(f.clone(), e);
    }
    latency.extend(controller.latency_ns.clone());
    Ok(summary::Demo {
        samples_published: ingest.samples_published,
        attitudes_published: estimators.values().map(|e| e.attitudes_published).sum(),
        logger_rows: d
            .filters
            .iter()
            .filter_map(|f| logger.attitude.get(f))
            .map(|a| a.rows)
            .sum(),
        logger_sample_rows: logger.marg_rows,
        sequence_gaps: logger.sequence_gaps
            + estimators.values().map(|e| e.sequence_gaps).sum::<u64>()
            + controller.sequence_gaps,
        failsafe_ms: controller.failsafe_ms,
        controller_attitudes_received: controller.attitudes_received,
        controller_engage: controller.engage,
        controller_waited_unsettled: controller.waited_unsettled,
        controller_commands: controller.commands_published,
        controller_final_state: controller.final_state,
        ingest_deadline_misses: ingest.deadline_misses,
        ingest_realtime: ingest.realtime,
        restarts,
        compare: match d.no_accuracy {
            true => None,
            false => Some(summary::Compare::read(dir, "")?),
        },
        mavlink: match d.mavlink {
            Some(_) => Some(summary::Mavlink::read(dir, "")?),
            None => None,
        },
        kills: d.kill.clone(),
        stopped_by_signal: stopped_by
            .map(|(signal, after_s)| summary::StoppedBy { signal, after_s }),
        filters: d.filters.clone(),
        mode: d.mode.name().into(),
        controller_mode: controller_mode(d).name().into(),
        seconds: d.seconds,
        latency_ns: latency,
        estimators,
    })
}

/// Each estimator's error against the samples' truth (RMSE, degrees), the samples it
/// answered, and with several estimators how far each is from the first (p99, degrees).
fn print_accuracy(s: &summary::Demo) {
    let Some(c) = &s.compare else {
        return;
    };
    let several = s.filters.len() > 1;
    let deg = |x: Option<f64>| x.map_or("-".into(), |x| format!("{x:.3}"));
    println!(
        "\n{:<20} {:>9} {:>9} {:>9} {:>9} {:>9}{}",
        "estimator (RMSE °)",
        "total",
        "heading",
        "incl.",
        "answers",
        "missing",
        if several {
            format!(" {:>12}", format!("p99 ° vs {}", c.reference))
        } else {
            String::new()
        }
    );
    for f in &s.filters {
        let Some(e) = c.estimators.get(f) else {
            continue;
        };
        println!(
            "{:<20} {:>9} {:>9} {:>9} {:>9} {:>9}{}",
            f,
            deg(e.truth.total_rmse_deg),
            deg(e.truth.heading_rmse_deg),
            deg(e.truth.inclination_rmse_deg),
            e.answers,
            e.missing,
            if several {
                format!(" {:>12}", deg(e.angle_to_reference_deg.p99))
            } else {
                String::new()
            }
        );
    }
    if c.samples_with_truth == 0 {
        println!("(the samples carry no truth: no error to show)");
    } else {
        println!("against the truth of {} samples", c.samples_with_truth);
    }
}

/// The human-readable summary.
pub fn print_summary(s: &summary::Demo, out: &Path) {
    println!("samples published    {}", s.samples_published);
    println!("attitudes published  {}", s.attitudes_published);
    let stale: u64 = s.estimators.values().map(|e| e.stale_published).sum();
    println!(
        "logger rows          {} attitude ({stale} of them INPUT_STALE republishes while the pipeline shut down), {} sample",
        s.logger_rows, s.logger_sample_rows
    );
    println!("sequence gaps        {}", s.sequence_gaps);
    println!("controller failsafe  {} ms", s.failsafe_ms);
    println!(
        "controller           {} commands, {} valid attitudes waited through before it engaged ({}), ended {}",
        s.controller_commands,
        s.controller_waited_unsettled,
        s.controller_engage,
        s.controller_final_state
    );
    if !s.restarts.is_empty() {
        println!(
            "restarts             {} (counts above are the last instance's of each process)",
            s.restarts
                .iter()
                .map(|(k, v)| format!("{k} x{v}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    print_accuracy(s);
    println!();
    println!(
        "{:<36} {:>9} {:>9} {:>9} {:>9} {:>8}",
        "latency stage (µs)", "p50", "p99", "p99.9", "max", "count"
    );
    for (k, v) in &s.latency_ns {
        let us = |x: u64| x as f64 / 1000.0;
        println!(
            "{:<36} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>8}",
            k,
            us(v.p50),
            us(v.p99),
            us(v.p999),
            us(v.max),
            v.count
        );
    }
    println!("\nlogs, .hgrm files and summary.json in {}", out.display());
}
