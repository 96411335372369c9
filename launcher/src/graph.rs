//! The demo's process graph, declared as data: which processes run, with which arguments,
//! which of them the ingest waits for, and the order they stop in. The supervisor
//! (`supervisor.rs`) starts what this returns; nothing else knows the topology.

use crate::{controller_mode, python_plugin, rt_args, Demo};

/// One process of the graph.
#[derive(Clone, Debug)]
pub struct Spec {
    /// The process (`margbus-<role>`, or a Python plug-in's name).
    pub name: String,
    pub args: Vec<String>,
    /// What it gets when restarted, if that differs (a restarted ingest does not wait for
    /// subscribers that are already there).
    pub restart_args: Option<Vec<String>>,
    /// The ingest waits for it to subscribe to the samples before it starts publishing.
    pub waited_for: bool,
    /// What it prints on stdout after `READY` is the demo's output too (not for a process
    /// whose summary the demo prints itself).
    pub forward_stdout: bool,
    /// Stopped in ascending rank: the controller first (its failsafe clock must not count
    /// the shutdown), then the ingest, the estimators once the pipeline drained, the
    /// observers, and the logger last so that it has every row.
    pub stop_rank: u8,
}

impl Spec {
    fn new(name: &str, stop_rank: u8) -> Spec {
        Spec {
            name: name.into(),
            args: Vec::new(),
            restart_args: None,
            waited_for: false,
            forward_stdout: true,
            stop_rank,
        }
    }

    fn arg(mut self, key: &str, value: impl ToString) -> Spec {
        self.args.extend([key.to_string(), value.to_string()]);
        self
    }

    fn args(mut self, more: impl IntoIterator<Item = String>) -> Spec {
        self.args.extend(more);
        self
    }

    fn waited(mut self) -> Spec {
        self.waited_for = true;
        self
    }
}

/// The processes of `margbus demo` (and `margbus replay`) on `domain`, writing into `out`,
/// in the order they start: every reader before the ingest, which starts last.
pub fn demo_graph(d: &Demo, domain: &str, out: &str) -> Vec<Spec> {
    let node = |name: &str, rank| Spec::new(name, rank).arg("--domain", domain);
    let (first, all) = (&d.filters[0], d.filters.join(","));
    // afcf-plus says when its tilt is settled; the other filters never do
    let engage = if first == "afcf-plus" {
        "tilt-settled"
    } else {
        "valid"
    };
    let mut g = vec![node("margbus-controller", 0)
        .arg("--attitude", first)
        .arg("--engage", engage)
        .arg("--mode", controller_mode(d).name())
        .arg("--rate-hz", d.rate_hz)
        .args(
            d.controller_cpu
                .map(|c| ["--cpu".into(), c.to_string()])
                .into_iter()
                .flatten(),
        )];
    let logger = node("margbus-logger", 7).arg("--attitude", &all).waited();
    g.push(logger.args((!d.no_csv).then(|| "--csv".to_string())));
    if let Some(target) = &d.mavlink {
        g.push(
            node("margbus-mavlink", 4)
                .arg("--attitude", first)
                .arg("--target", target),
        );
    }
    if let Some(listen) = &d.bridge {
        let exports = d
            .filters
            .iter()
            .flat_map(|f| ["--export".into(), format!("attitude/{f}@100")]);
        g.push(
            node("margbus-bridge", 5)
                .arg("--listen", listen)
                .args(exports),
        );
    }
    if let Some(port) = d.viz {
        g.push(
            node("margbus-viz", 6)
                .arg("--attitude", &all)
                .arg("--port", port),
        );
    }
    // the accuracy table, against the simulator's truth (a replay's, if its samples have
    // it), and with several filters their agreement: the demo prints it from compare.json
    if !d.no_accuracy {
        let mut compare = node("margbus-compare", 3)
            .arg("--estimators", &all)
            .waited();
        compare.forward_stdout = false;
        g.push(compare);
    }
    for f in &d.filters {
        g.push(match python_plugin(f) {
            Some(_) => node(f, 2).arg("--name", f).waited(),
            None => node("margbus-estimator", 2)
                .args(rt_args(d.estimator_cpu, d))
                .arg("--filter", f)
                .arg("--mode", d.mode.name())
                .arg("--report-every-s", 0)
                .waited(),
        });
    }
    for s in &mut g {
        s.args.extend(["--out".into(), out.into()]);
    }
    let source = match &d.replay {
        Some((log, speed)) => vec![
            "replay".into(),
            log.display().to_string(),
            "--speed".into(),
            speed.to_string(),
        ],
        None => vec!["sim".into(), "--rate-hz".into(), d.rate_hz.to_string()],
    };
    let ingest = |wait: usize| {
        node("margbus-ingest", 1)
            .args(rt_args(d.ingest_cpu, d))
            .arg("--wait-subscribers", wait)
            .arg("--out", out)
            .args(source.clone())
    };
    let mut ingest_spec = ingest(g.iter().filter(|s| s.waited_for).count());
    ingest_spec.restart_args = Some(ingest(0).args);
    g.push(ingest_spec);
    g
}
