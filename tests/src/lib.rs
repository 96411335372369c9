//! Helpers for whole-system tests: find the built binaries, run them as separate processes
//! on a test's own iceoryx2 domain, stop them with SIGTERM, read what they wrote.

use margbus_runtime::child::{AfterReady, Child};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

/// `target/<profile>/<name>`: the workspace's binaries sit next to the test executable's
/// `deps/` folder.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("test executable");
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>");
    let p = dir.join(name);
    assert!(
        p.exists(),
        "{} is not built (run cargo test --workspace)",
        p.display()
    );
    p
}

/// A domain name of this test's own, so tests run in parallel without seeing each other.
pub fn domain(test: &str) -> String {
    format!("t{}{}", std::process::id(), test)
}

/// `../shared/data` beside the project root (or `MARGBUS_DATA`).
pub fn data_dir() -> PathBuf {
    std::env::var("MARGBUS_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|_| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"))
}

/// A fresh scratch directory for one test, removed when the guard is dropped if the test
/// passed and kept (its path printed) if it failed, so a run of the suite leaves nothing in
/// the temporary directory but what a failure needs looked at.
pub fn scratch(test: &str) -> Scratch {
    let d = std::env::temp_dir().join(format!("margbus-test-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    Scratch(d)
}

/// See [`scratch`]; derefs to the directory's path.
#[derive(Debug)]
pub struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<std::ffi::OsStr> for Scratch {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.0.as_os_str()
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept the failed test's files in {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A TCP port of 127.0.0.1 that is free now (for a test's server to listen on).
pub fn free_tcp_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// A running process that printed `READY`; killed if still alive when dropped (a test that
/// fails half-way leaves no process behind).
pub struct Proc {
    pub name: String,
    pub child: Child,
}

/// Starts `name args…` and waits for its `READY` line (15 s at most).
pub fn start(name: &str, args: &[&str]) -> Proc {
    let mut c = Command::new(bin(name));
    c.args(args);
    start_cmd(name, c)
}

/// [`start`] with `--domain dom` first.
pub fn start_on(dom: &str, name: &str, args: &[&str]) -> Proc {
    let mut c = Command::new(bin(name));
    c.args(["--domain", dom]).args(args);
    start_cmd(name, c)
}

/// [`start_on`] with a command line, `name args…`, split at whitespace: the tests' paths
/// have no spaces (a path that might goes through [`start_on`]).
pub fn start_line(dom: &str, line: &str) -> Proc {
    let mut words = line.split_whitespace();
    let name = words
        .next()
        .expect("a command line starts with the executable's name");
    start_on(dom, name, &words.collect::<Vec<_>>())
}

/// A test's graph: each `name args…` line started on `dom` as [`start_line`], in order (a
/// line starts once the one before it is READY). A panic half-way kills those started.
pub fn start_lines<const N: usize>(dom: &str, lines: [&str; N]) -> [Proc; N] {
    lines.map(|l| start_line(dom, l))
}

/// [`Proc::stop`] on each, in order.
pub fn stop_all<const N: usize>(procs: [Proc; N]) {
    procs.into_iter().for_each(|p| drop(p.stop()));
}

/// The end of a run whose source ends by itself: `source` (an ingest or a replay) exits
/// cleanly within `limit_s` seconds, the readers get `drain_ms` to take its last samples,
/// then they are stopped in order and the domain is checked clean. Returns the source's
/// stderr.
pub fn run_to_its_end<const N: usize>(
    dom: &str,
    source: Proc,
    limit_s: u64,
    drain_ms: u64,
    readers: [Proc; N],
) -> String {
    let said = source.wait_clean(Duration::from_secs(limit_s));
    std::thread::sleep(Duration::from_millis(drain_ms));
    stop_all(readers);
    assert_domain_clean(dom);
    said
}

/// Runs `c` to its end and returns its output; panics with its stderr unless it succeeded.
pub fn run_ok(c: &mut Command) -> std::process::Output {
    let o = c
        .output()
        .unwrap_or_else(|e| panic!("{:?}: {e}", c.get_program()));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success(),
        "{:?} {}: {err}",
        c.get_program(),
        o.status
    );
    o
}

/// Runs a set-up script (relative to this crate) that installs what a test needs on first
/// use and prints its path: this is how `cargo test` sets up a test's Python side (a pinned
/// venv's python) and iceoryx2's tools.
pub fn set_up(setup: &str) -> PathBuf {
    let setup = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(setup);
    let out = Command::new(&setup)
        .stderr(Stdio::inherit())
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", setup.display()));
    assert!(out.status.success(), "{} failed", setup.display());
    PathBuf::from(String::from_utf8_lossy(&out.stdout).trim())
}

/// The plug-ins' Python (plugins/python/setup.sh).
pub fn plugin_python() -> PathBuf {
    set_up("../plugins/python/setup.sh")
}

/// The foreign clients' Python: pymavlink and the like (tests/clients/setup.sh).
pub fn clients_python() -> PathBuf {
    set_up("clients/setup.sh")
}

/// iceoryx2's `iox2` 0.10.0 (tests/clients/iox2.sh: the one on PATH, or installed into
/// target/tools).
pub fn iox2() -> PathBuf {
    set_up("clients/iox2.sh")
}

/// `plugins/python/<script>`.
pub fn plugin_script(script: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../plugins/python")
        .join(script)
}

/// How long a process may take to say `READY`: a guard against a hang, not a timing. A
/// healthy start takes well under a second here, but under qemu-user, beside the other test
/// thread's emulated processes, a logger once needed more than 15 s.
pub const READY_LIMIT: Duration = Duration::from_secs(60);

/// Starts a prepared command and waits for its `READY` line ([`READY_LIMIT`] at most); its
/// stderr is kept for [`Proc::stop`] and [`Proc::wait_clean`].
pub fn start_cmd(name: &str, mut c: Command) -> Proc {
    c.stderr(Stdio::piped());
    let child = Child::start(name, &mut c, AfterReady::Discard, READY_LIMIT, &|| false)
        .unwrap_or_else(|e| panic!("{e}"));
    Proc {
        name: name.into(),
        child,
    }
}

impl Proc {
    /// SIGKILL (a crash: no clean-up of any kind) and reap.
    pub fn kill9(mut self) {
        self.child.kill();
    }

    /// The pid, for signals.
    pub fn pid(&self) -> i32 {
        self.child.pid()
    }

    /// SIGTERM, then wait (10 s at most); the exit must be clean. Returns its stderr.
    pub fn stop(self) -> String {
        self.child.signal(libc::SIGTERM);
        self.wait_clean(Duration::from_secs(10))
    }

    /// Waits for the process to end by itself; the exit must be clean. Returns its stderr.
    pub fn wait_clean(mut self, limit: Duration) -> String {
        let r = self.child.finish(limit);
        let err = self.child.stderr_text();
        if let Err(e) = r {
            panic!("{e}: {err}");
        }
        err
    }
}

/// A logger of the samples and afcf-plus's attitude, and an afcf-plus estimator (with
/// `estimator_args` too), on `dom`, both writing into `out`.
pub fn logger_and_afcf_plus(dom: &str, out: &str, estimator_args: &[&str]) -> (Proc, Proc) {
    let logger_args = [
        "--csv",
        "--attitude",
        "afcf-plus",
        "--out",
        out,
        "--no-mcap",
    ];
    let logger = start_on(dom, "margbus-logger", &logger_args);
    let mut args = vec![
        "--filter",
        "afcf-plus",
        "--out",
        out,
        "--report-every-s",
        "0",
    ];
    args.extend(estimator_args);
    (logger, start_on(dom, "margbus-estimator", &args))
}

/// The name of the estimator's default filter (its service, log and summary names).
pub const DEFAULT_FILTER: &str = "afcf-plus";

/// A process's summary in `dir` (`name`: the estimator's, for `estimator_<name>.json`).
pub fn summary<S: margbus_runtime::summary::Summary>(dir: &Path, name: &str) -> S {
    S::read(dir, name).unwrap_or_else(|e| panic!("{e}"))
}

pub fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())),
    )
    .unwrap()
}

/// One JSON value per line of `p` (what the Python clients in the tests write), of type `T`.
pub fn read_json_lines<T: serde::de::DeserializeOwned>(p: &Path) -> Vec<T> {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{}: {e}: {l}", p.display())))
        .collect()
}

/// Rows of a numeric CSV with a header (NaN allowed).
pub fn read_csv(p: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .filter(|l| !l.is_empty())
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

/// A test's own domain, its scratch directory, that directory as an `--out` argument, and
/// the domain's clean-up guard. Bind all four, the guard as `_clean` (never `_`): the guard
/// is then dropped after the test's [`Proc`]s.
pub fn case(test: &str) -> (String, Scratch, String, DomainGuard) {
    let (dom, out) = (domain(test), scratch(test));
    let o = out
        .to_str()
        .expect("a UTF-8 temporary directory")
        .to_string();
    (dom.clone(), out, o, DomainGuard(dom))
}

/// Cleans a test's domain when dropped, also when the test fails half-way. Declare it before
/// the test's [`Proc`]s: it is then dropped after them, once they are killed.
pub struct DomainGuard(pub String);

impl Drop for DomainGuard {
    fn drop(&mut self) {
        let _ = margbus_runtime::cleanup_domain(&self.0);
    }
}

/// Once every process of `dom` has exited: runs margbus's domain clean-up (what the launcher
/// does after its children) and asserts nothing of the domain is left in `/dev/shm` or the
/// iceoryx2 root path.
pub fn assert_domain_clean(dom: &str) {
    let left = margbus_runtime::cleanup_domain(dom).expect("cleanup");
    assert!(left.is_empty(), "left behind by domain {dom}: {left:#?}");
}

/// `margbus/marg` as a foreign process would create it on `node`: margbus's settings, but
/// `attributes` as its attributes and room for `publishers` writers (a misbehaving plug-in,
/// an old payload version).
pub fn foreign_marg_service(
    node: &iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
    attributes: &[(&str, &str)],
    publishers: usize,
) -> iceoryx2::service::port_factory::publish_subscribe::PortFactory<
    iceoryx2::service::ipc::Service,
    margbus_msg::MargSample,
    (),
> {
    use iceoryx2::prelude::ServiceName;
    use iceoryx2::service::attribute::{AttributeKey, AttributeSpecifier, AttributeValue};
    let mut spec = AttributeSpecifier::new();
    for (k, v) in attributes {
        let (k, v) = (AttributeKey::try_from(*k), AttributeValue::try_from(*v));
        spec = spec.define(&k.unwrap(), &v.unwrap()).unwrap();
    }
    let name: ServiceName = margbus_msg::MARG_SERVICE.try_into().unwrap();
    node.service_builder(&name)
        .publish_subscribe::<margbus_msg::MargSample>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(margbus_msg::SUBSCRIBER_BUFFER)
        .history_size(margbus_msg::MARG_HISTORY)
        .max_subscribers(margbus_msg::MAX_SUBSCRIBERS)
        .max_publishers(publishers)
        .max_nodes(margbus_msg::MAX_NODES)
        .create_with_attributes(&spec)
        .unwrap()
}

/// [`read_csv_strict`] for a CSV whose writer was SIGKILLed. Its lines are whole, with one
/// exception the kernel makes: a kill that lands inside a `write()` that spans pages ends
/// the file at a page boundary (Linux checks for fatal signals between the pages of one
/// write). A file cut so is a multiple of 4096 bytes long (every page size is), and its
/// cut last line is left out; a file cut anywhere else fails.
pub fn read_csv_after_kill(p: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    if text.is_empty() || text.ends_with('\n') {
        return read_csv_strict(p);
    }
    assert_eq!(
        text.len() % 4096,
        0,
        "{}: the last line is torn, and not at a page boundary: {:?}",
        p.display(),
        text.lines().last()
    );
    eprintln!(
        "{}: cut at a page boundary by the kill, at {} bytes",
        p.display(),
        text.len()
    );
    let whole = p.with_extension("whole.csv");
    std::fs::write(&whole, &text[..text.rfind('\n').map_or(0, |i| i + 1)]).unwrap();
    read_csv_strict(&whole)
}

/// Numeric CSV that must be whole: every line has the header's column count and parses.
pub fn read_csv_strict(p: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    assert!(
        text.is_empty() || text.ends_with('\n'),
        "{}: the last line is torn: {:?}",
        p.display(),
        text.lines().last()
    );
    let (h, rows) = read_csv(p);
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(
            r.len(),
            h.len(),
            "{} line {}: {} columns",
            p.display(),
            i + 2,
            r.len()
        );
    }
    (h, rows)
}

/// Runs `name --domain DOM ARGS…` to its end: (exit code, -1 if killed by a signal; stderr).
pub fn run_to_end<S: AsRef<std::ffi::OsStr>>(name: &str, dom: &str, args: &[S]) -> (i32, String) {
    let o = Command::new(bin(name))
        .args(["--domain", dom])
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    (
        o.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&o.stderr).to_string(),
    )
}

/// The largest component difference of two quaternions, taken as the same rotation
/// (`q` and `−q`).
pub fn same_rotation(a: &margbus_filters::Quat, b: &margbus_filters::Quat) -> f64 {
    let s = if a.dot(b) < 0.0 { -1.0 } else { 1.0 };
    let (a, b) = (a.to_array(), b.scale(s).to_array());
    (0..4).map(|i| (a[i] - b[i]).abs()).fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `a,b` rows up to exactly `len` bytes, the last one cut where `len` ends.
    fn cut_csv(name: &str, len: usize) -> (Scratch, PathBuf) {
        let mut text = String::from("a,b\n");
        let mut k = 0;
        while text.len() < len {
            text.push_str(&format!("{k},{}\n", k * 7));
            k += 1;
        }
        text.truncate(len);
        assert!(!text.ends_with('\n'), "a cut inside a line");
        let dir = scratch(name);
        let p = dir.join("cut.csv");
        std::fs::write(&p, &text).unwrap();
        (dir, p)
    }

    #[test]
    fn a_csv_cut_at_a_page_boundary_by_a_kill_reads_without_its_cut_line() {
        let (_dir, csv) = cut_csv("cutpage", 8192);
        let (_, rows) = read_csv_after_kill(&csv);
        assert!(rows.len() > 500, "{} rows", rows.len());
        assert!(rows.iter().all(|r| r.len() == 2 && r[1] == r[0] * 7.0));
    }

    #[test]
    fn a_csv_cut_anywhere_else_is_refused() {
        let (_dir, csv) = cut_csv("cutother", 8190);
        let e = std::panic::catch_unwind(|| read_csv_after_kill(&csv)).unwrap_err();
        let msg = e
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default();
        assert!(msg.contains("not at a page boundary"), "{msg}");
    }
}
