//! `margbus demo` never leaves orphans: SIGTERM, SIGINT and SIGKILL of the launcher each end
//! every child and leave no file of the domain.

use margbus_runtime::domain_resources;
use margbus_tests::*;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// `(pid, parent pid, state)` of every process.
fn processes() -> Vec<(i32, i32, char)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(e.path().join("stat")) else {
            continue;
        };
        // `pid (comm) state ppid …`; comm may hold spaces, so split after the last ')'
        let Some(rest) = stat.rsplit_once(')').map(|x| x.1) else {
            continue;
        };
        let f: Vec<&str> = rest.split_whitespace().collect();
        if let (Some(st), Some(pp)) = (f.first(), f.get(1).and_then(|p| p.parse().ok())) {
            out.push((pid, pp, st.chars().next().unwrap_or('?')));
        }
    }
    out
}

/// Running (not zombie) processes among `pids`.
fn running(pids: &[i32]) -> Vec<i32> {
    processes()
        .into_iter()
        .filter(|(p, _, st)| pids.contains(p) && *st != 'Z')
        .map(|(p, ..)| p)
        .collect()
}

fn demo_then(signal: i32, tag: &str) {
    let (dom, out) = (domain(tag), scratch(tag));
    let mut launcher = Command::new(bin("margbus"))
        .args(["demo", "--seconds", "60", "--domain", &dom, "--out"])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let lpid = launcher.id() as i32;
    // the five children (controller, logger, compare, estimator, ingest) are up
    let t = Instant::now();
    let children = loop {
        let c: Vec<i32> = processes()
            .into_iter()
            .filter(|(_, pp, _)| *pp == lpid)
            .map(|(p, ..)| p)
            .collect();
        // every child has its node (so the last, the ingest, is past its start-up: under
        // emulation that takes longer than the 500 ms below, and a signal while a child
        // starts is a failed start, not this test's stop mid-run)
        let nodes = margbus_runtime::alive_nodes(&dom).unwrap_or(0);
        if c.len() == 5 && nodes >= 5 && !domain_resources(&dom).is_empty() {
            break c;
        }
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "the demo did not start: {c:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    std::thread::sleep(Duration::from_millis(500));
    // SAFETY: signalling our own child.
    unsafe { libc::kill(lpid, signal) };
    let t = Instant::now();
    let status = loop {
        if let Some(st) = launcher.try_wait().unwrap() {
            break st;
        }
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "the launcher did not exit"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    // every child ends, and the last one out (or the launcher) cleans the domain
    let t = Instant::now();
    while !(running(&children).is_empty() && domain_resources(&dom).is_empty()) {
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "signal {signal}: still running {:?}, left {:?}",
            running(&children),
            domain_resources(&dom)
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let mut err = String::new();
    if let Some(mut e) = launcher.stderr.take() {
        use std::io::Read;
        let _ = e.read_to_string(&mut err);
    }
    if signal != libc::SIGKILL {
        assert!(status.success(), "signal {signal}: {status}: {err}");
        let s: margbus_runtime::summary::Demo = summary(&out, "");
        assert_eq!(s.stopped_by_signal.map(|b| b.signal), Some(signal), "{s:?}");
        assert_eq!(s.sequence_gaps, 0, "{s:?}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn sigterm_to_the_demo_stops_every_child_and_cleans_the_domain() {
    demo_then(libc::SIGTERM, "sigterm");
}

#[test]
fn sigint_to_the_demo_stops_every_child_and_cleans_the_domain() {
    demo_then(libc::SIGINT, "sigint");
}

#[test]
fn sigkill_of_the_demo_takes_its_children_with_it_and_leaves_no_file() {
    demo_then(libc::SIGKILL, "sigkill");
}
