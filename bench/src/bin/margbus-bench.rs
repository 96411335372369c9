//! `margbus-bench latency | bridges | accuracy | iio`: the pipeline-latency and accuracy benchmarks (the
//! per-update cost is `cargo bench -p margbus-cost`). The `floor` and
//! `sock-*` subcommands are the processes `latency` starts.

use clap::{Parser, Subcommand};
use margbus_bench::{accuracy, data_dir, latency, Error};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "margbus-bench",
    about = "margbus benchmarks: pipeline latency, accuracy on BROAD"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Pipeline latency per stage: iceoryx2 in each estimator mode, the machine's wake-up
    /// floor and a Unix-socket baseline, side by side in one run.
    Latency {
        /// Seconds per run (floor, each mode, socket).
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// 3 s per run, for CI.
        #[arg(long)]
        smoke: bool,
        #[arg(long, default_value_t = 2000.0)]
        rate_hz: f64,
        /// Estimator modes to run.
        #[arg(long, value_delimiter = ',', default_value = "event,timer,poll,hybrid")]
        modes: Vec<String>,
        /// CPU pinning: `--cpus INGEST,ESTIMATOR[,CONTROLLER]`; the controller (and the
        /// socket consumer) is pinned only when named, off the estimator's core by
        /// default; `none` leaves all unpinned.
        #[arg(long, default_value = "0,1,0")]
        cpus: String,
        /// SCHED_FIFO priority of the ingest and estimator (not in poll mode); `0` for none.
        #[arg(long, default_value_t = 80)]
        rt_priority: i32,
        /// mlockall in the hot-path processes.
        #[arg(long)]
        mlockall: bool,
        /// Split each run into this many rounds, interleaved (floor, each mode, socket,
        /// then again), and merge them: the VM's minute-to-minute drift then falls on
        /// every run alike.
        #[arg(long, default_value_t = 6)]
        rounds: usize,
        /// Hold /dev/cpu_dma_latency at 0 for the whole run, as cyclictest does: idle CPUs
        /// poll instead of halting (on a VM, a halted vCPU wakes tens of µs late).
        #[arg(long)]
        pm_qos: bool,
        #[arg(long, default_value = "target/bench-latency")]
        out: PathBuf,
    },
    /// The IIO ingest on a fake ICM-42688 tree at a flight computer's rate: every scan
    /// published once, and the ingest's added latency (scan written → published).
    Iio {
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        #[arg(long, default_value_t = 2000.0)]
        rate_hz: f64,
        #[arg(long, default_value = "target/bench-iio")]
        out: PathBuf,
    },
    /// Every BROAD recording through margbus's filters and the peer crates.
    Accuracy {
        /// Directory with the BROAD CSV files (default ../shared/data/broad).
        #[arg(long)]
        data: Option<PathBuf>,
        /// Only recordings whose name contains one of these (e.g. `01,24`).
        #[arg(long, value_delimiter = ',')]
        trials: Vec<String>,
        /// Filters to run (default: all).
        #[arg(long, value_delimiter = ',')]
        filters: Vec<String>,
        /// Where every filter starts: the whole recording, or in flight.
        #[command(flatten)]
        start: margbus_bench::eval::StartArgs,
        /// Cross-validate afcf-plus by trial in K folds over the 15 trials instead: its
        /// parameters chosen on the other folds, its held-out figures beside VQF's at every
        /// start (rest, +2, +5, +10 s, reset every 4 s). The other options do not apply.
        #[arg(long, value_name = "K", value_parser = clap::value_parser!(u8).range(2..=15))]
        cv: Option<u8>,
        #[arg(long, default_value = "target/bench-accuracy")]
        out: PathBuf,
    },
    /// margbus's Zenoh bridge against iceoryx2's own Zenoh tunnel on the same attitude
    /// stream, at the same time: latency, what arrives, CPU (installs the tunnel CLI into
    /// target/tools if it is not on PATH).
    Bridges {
        #[arg(long, default_value_t = 30.0)]
        seconds: f64,
        /// 3 s, for CI.
        #[arg(long)]
        smoke: bool,
        /// How the tunnel wakes, in its own options, comma-separated (default: on the
        /// relayed service's event and its peers' data; e.g. `--poll,1` to poll every ms).
        #[arg(
            long,
            value_delimiter = ',',
            allow_hyphen_values = true,
            default_value = "--reactive,--listener,bench/attitude"
        )]
        tunnel_wake: Vec<String>,
        #[arg(long, default_value = "target/bench-bridges")]
        out: PathBuf,
    },
    /// The estimator's latency with and without `margbus demo --bridge --viz --mavlink`
    /// (each with a Python client), pinned as deployed, interleaved rounds.
    NetworkLoad {
        #[arg(long, default_value_t = 20.0)]
        seconds: f64,
        #[arg(long, default_value_t = 3)]
        rounds: usize,
        #[arg(long, default_value = "target/bench-network-load")]
        out: PathBuf,
    },
    /// The whole pipeline for a long time, then the sequence accounting end to end
    /// (samples published = attitudes = logger rows); exit 1 if it does not close.
    Soak {
        /// Seconds (600 = the 10-minute soak; CI runs 30).
        #[arg(long, default_value_t = 600.0)]
        seconds: f64,
        /// Inject crashes, `NAME@SECONDS` (see `margbus demo --kill`); turns on `--restart`.
        #[arg(long, value_delimiter = ',')]
        kill: Vec<String>,
        #[arg(long, default_value = "target/bench-soak")]
        out: PathBuf,
    },
    /// Run one filter over a BROAD trial, looped, `--updates` times (for callgrind:
    /// `bench/callgrind.sh` turns two runs into instructions per update).
    Loop {
        /// margbus filter or peer name.
        #[arg(long)]
        filter: String,
        #[arg(long, default_value_t = 100_000)]
        updates: usize,
    },
    /// The filters in f32 beside themselves in f64 over a long run of the simulator at 2 kHz
    /// (30 minutes: does rounding accumulate?); exits 1 if an error grew.
    Drift {
        #[arg(long, default_value_t = 30)]
        minutes: usize,
        #[arg(long, default_value = "target/bench-drift")]
        out: PathBuf,
    },
    #[command(hide = true)]
    Floor(latency::Paced),
    #[command(hide = true)]
    SockIngest {
        #[arg(long)]
        socket: PathBuf,
        #[command(flatten)]
        paced: latency::Paced,
    },
    #[command(hide = true)]
    SockEstimator {
        #[arg(long)]
        forward: PathBuf,
        #[command(flatten)]
        stage: latency::SockStage,
    },
    #[command(hide = true)]
    SockConsumer(latency::SockStage),
}

/// `--cpus INGEST,ESTIMATOR[,CONTROLLER]` or `none`.
fn parse_cpus(s: &str) -> Result<[Option<usize>; 3], Error> {
    if s == "none" {
        return Ok([None; 3]);
    }
    let err = || {
        Error::value(
            "--cpus",
            s,
            "expected INGEST,ESTIMATOR[,CONTROLLER] CPU ids or `none`",
        )
    };
    let v: Vec<usize> = s
        .split(',')
        .map(|x| x.trim().parse::<usize>().map_err(|_| err()))
        .collect::<Result<_, _>>()?;
    match v.as_slice() {
        [i, e] => Ok([Some(*i), Some(*e), None]),
        [i, e, c] => Ok([Some(*i), Some(*e), Some(*c)]),
        _ => Err(err()),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Latency {
            seconds,
            smoke,
            rate_hz,
            modes,
            cpus,
            rt_priority,
            mlockall,
            rounds,
            pm_qos,
            out,
        } => parse_cpus(&cpus).and_then(|[ingest_cpu, estimator_cpu, controller_cpu]| {
            if !(0..=99).contains(&rt_priority) {
                return Err(Error::value(
                    "--rt-priority",
                    rt_priority,
                    "must be in 0..=99",
                ));
            }
            let o = latency::Opts {
                seconds: if smoke { 3.0 } else { seconds },
                rounds: if smoke { 1 } else { rounds },
                pm_qos,
                rate_hz,
                modes,
                estimator_cpu,
                ingest_cpu,
                controller_cpu,
                rt_priority: (rt_priority > 0).then_some(rt_priority),
                mlockall,
                out: out.clone(),
            };
            let res = latency::run(&o)?;
            println!("{}", latency::table(&res));
            println!(
                "results.json, latency.svg and .hgrm files in {}",
                out.display()
            );
            Ok(())
        }),
        Cmd::Accuracy {
            data,
            cv: Some(k),
            out,
            ..
        } => {
            let data = data.unwrap_or_else(|| data_dir().join("broad"));
            margbus_bench::cv::load_trials(&data).and_then(|trials| {
                let (md, json) = margbus_bench::cv::report(&trials, usize::from(k));
                std::fs::create_dir_all(&out)
                    .and_then(|_| std::fs::write(out.join("cv.md"), &md))
                    .and_then(|_| {
                        std::fs::write(
                            out.join("cv.json"),
                            serde_json::to_string_pretty(&json).expect("json"),
                        )
                    })
                    .map_err(Error::writing(&out))?;
                println!("{md}");
                println!("cv.md and cv.json in {}", out.display());
                Ok(())
            })
        }
        Cmd::Accuracy {
            data,
            trials,
            filters,
            start,
            out,
            cv: None,
        } => {
            let start = margbus_bench::eval::Start::from(start);
            let data = data.unwrap_or_else(|| data_dir().join("broad"));
            let filters = if filters.is_empty() {
                accuracy::all_filters()
            } else {
                filters
            };
            accuracy::run(&data, &trials, &filters, &out, &start).map(|md| {
                println!("{md}");
                println!("accuracy.json in {}", out.display());
            })
        }
        Cmd::Iio {
            seconds,
            rate_hz,
            out,
        } => margbus_bench::iio::run(seconds, rate_hz, &out).and_then(|r| {
            println!("{}", serde_json::to_string_pretty(&r).expect("json"));
            if r["exactly_once"] == true {
                Ok(())
            } else {
                Err(Error::unfinished(
                    "not every scan was published exactly once",
                ))
            }
        }),
        Cmd::Bridges {
            seconds,
            smoke,
            tunnel_wake,
            out,
        } => margbus_bench::bridges::run(&margbus_bench::bridges::Opts {
            seconds: if smoke { 3.0 } else { seconds },
            tunnel_wake,
            out: out.clone(),
        })
        .map(|r| {
            println!("{}", margbus_bench::bridges::table(&r));
            println!("results.json and .hgrm files in {}", out.display());
        }),
        Cmd::NetworkLoad {
            seconds,
            rounds,
            out,
        } => margbus_bench::bridges::network_load(&margbus_bench::bridges::LoadOpts {
            seconds,
            rounds,
            out: out.clone(),
        })
        .map(|r| {
            println!("{}", margbus_bench::bridges::network_load_table(&r));
            println!("results.json in {}", out.display());
        }),
        Cmd::Soak { seconds, kill, out } => match margbus_bench::soak::run(seconds, &kill, &out) {
            Ok((report, closed)) => {
                println!("{}", serde_json::to_string_pretty(&report).expect("json"));
                if !closed {
                    eprintln!("margbus-bench soak: the sequence accounting does not close");
                    return ExitCode::from(1);
                }
                Ok(())
            }
            Err(e) => Err(e),
        },
        Cmd::Loop { filter, updates } => margbus_bench::accuracy::run_loop(&filter, updates),
        Cmd::Drift { minutes, out } => {
            let rows = margbus_bench::single::drift(minutes);
            let (md, ok) = margbus_bench::single::drift_markdown(&rows);
            println!("{md}");
            let json = serde_json::to_string_pretty(&rows).expect("json");
            let written = std::fs::create_dir_all(&out)
                .and_then(|_| std::fs::write(out.join("drift.json"), json))
                .and_then(|_| std::fs::write(out.join("drift.md"), &md));
            match (written, ok) {
                (Err(e), _) => Err(Error::writing(&out)(e)),
                (Ok(()), false) => Err(Error::unfinished(
                    "an error grew over the run (see the table)",
                )),
                (Ok(()), true) => Ok(()),
            }
        }
        Cmd::Floor(a) => latency::floor(&a),
        Cmd::SockIngest { socket, paced } => latency::sock_ingest(&socket, &paced),
        Cmd::SockEstimator { forward, stage } => latency::sock_estimator(&forward, &stage),
        Cmd::SockConsumer(a) => latency::sock_consumer(&a),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("margbus-bench: {e}");
            ExitCode::from(2)
        }
    }
}
