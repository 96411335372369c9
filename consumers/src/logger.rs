//! margbus-logger: records `margbus/marg` and any set of attitude services.
//!
//! * The flight log (default): `margbus-NNNN.mcap` segments, protobuf in zstd chunks,
//!   bounded on disk and readable after a crash ([`crate::flightlog`]); what is logged at
//!   which rate is `--marg-every`, `--attitude-every` and `--tf-every` (every Nth message).
//! * With `--csv`: `marg.csv` in the `../shared/data` layout (`t_s,gx,…,movement`), so a log
//!   replays with `margbus-ingest replay` or `margbus-eval` (`t_s` is the sensor time from
//!   the first sample, printed exactly, so replayed intervals are the same ns; truth is
//!   written sensor → ENU like the shared recordings), and `attitude_<name>.csv`:
//!   `seq,source_seq,t_s,qw,qx,qy,qz,flags` (q body → NED as published).
//!
//! The logger never blocks a publisher (safe overflow): a reader that falls behind loses the
//! oldest samples, and the sequence numbers count every gap. A full disk drops log messages
//! (counted), never samples upstream. CSV files are flushed every `--flush-ms` in whole lines.

use crate::flightlog::{self, Recorder, WhenFull};
use clap::Parser;
use margbus_filters::quat::{Quat, Q_NED_TO_ENU};
use margbus_msg::{attitude_flags, validity, Attitude, MargSample};
use margbus_runtime::error::{Action, Error};
use margbus_runtime::node::{Common, Node, Wake};
use margbus_runtime::now_ns;
use margbus_runtime::summary::{self, Summary};
use std::fs::File;
use std::io::Write;
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::Duration;

/// Log margbus samples and attitudes to CSV and MCAP
#[derive(Parser, Debug)]
#[command(name = "margbus-logger")]
pub struct Cli {
    /// (`--out` is where the logs go; default `margbus-out`.)
    #[command(flatten)]
    pub common: Common,
    /// Attitude services to record (estimator names, comma separated).
    #[arg(long, value_delimiter = ',', default_value = "afcf-plus")]
    pub attitude: Vec<String>,
    /// Flush the CSV files at least this often, ms.
    #[arg(long, default_value_t = 100)]
    pub flush_ms: u64,
    /// Also write the CSV files (`marg.csv`, `attitude_<name>.csv`).
    #[arg(long)]
    pub csv: bool,
    /// Do not write the flight log (MCAP).
    #[arg(long)]
    pub no_mcap: bool,
    /// A new MCAP segment after this many MiB (0: only at start).
    #[arg(long, default_value_t = 256.0)]
    pub segment_mb: f64,
    /// A new MCAP segment after this many seconds (0: no time limit).
    #[arg(long, default_value_t = 0)]
    pub segment_s: u64,
    /// The segments in `--out` stay within this many MiB (0: no bound).
    #[arg(long, default_value_t = 4096.0)]
    pub budget_mb: f64,
    /// At the budget: remove the oldest segment, or stop logging.
    #[arg(long, value_enum, default_value_t = WhenFull::Rotate)]
    pub when_full: WhenFull,
    /// Close and write the open chunk at least this often, ms: what a crash can lose.
    #[arg(long, default_value_t = 1000)]
    pub chunk_ms: u64,
    /// zstd level of the chunks (1 fastest … 19; 0: zstd's default, 3).
    #[arg(long, default_value_t = 0)]
    pub zstd_level: u32,
    /// Log every Nth sample (1: all, which a bit-exact replay needs).
    #[arg(long, default_value_t = 1)]
    pub marg_every: u64,
    /// Log each estimator's attitude of every Nth sample (by its `source_seq`: 10 at 2 kHz
    /// is 200 Hz; `margbus replay` recomputes all of them, bit for bit, from the samples),
    /// and every `INPUT_STALE` republish (each marks a stalled input).
    #[arg(long, default_value_t = 10)]
    pub attitude_every: u64,
    /// Log the frame transform (the 3D panel's) of every Nth sample (20 at 2 kHz is 100 Hz).
    #[arg(long, default_value_t = 20)]
    pub tf_every: u64,
}

impl Cli {
    /// Where the logs go: `--out`, or `margbus-out`.
    pub fn out(&self) -> PathBuf {
        self.common
            .out
            .clone()
            .unwrap_or_else(|| "margbus-out".into())
    }

    fn check(&self) -> Result<(), Error> {
        for (k, v) in [
            ("--marg-every", self.marg_every),
            ("--attitude-every", self.attitude_every),
            ("--tf-every", self.tf_every),
        ] {
            if v == 0 {
                return Err(Error::value(k, 0, "must be at least 1 (every message)"));
            }
        }
        if self.chunk_ms < 10 {
            return Err(Error::value(
                "--chunk-ms",
                self.chunk_ms,
                "must be at least 10",
            ));
        }
        if self.zstd_level > 19 {
            let why = "zstd's levels are 1 to 19";
            return Err(Error::value("--zstd-level", self.zstd_level, why));
        }
        for (k, v) in [
            ("--segment-mb", self.segment_mb),
            ("--budget-mb", self.budget_mb),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(Error::value(k, v, "must be a size >= 0"));
            }
        }
        if self.budget_mb > 0.0
            && (self.segment_mb == 0.0 || 2.0 * self.segment_mb > self.budget_mb)
        {
            let v = format!("{} with --budget-mb {}", self.segment_mb, self.budget_mb);
            let why = "a segment must be at most half the budget, so that rotation can keep it";
            return Err(Error::value("--segment-mb", v, why));
        }
        Ok(())
    }
}

/// A CSV file written in whole lines only: rows go into a buffer, and each flush hands the
/// kernel one `write()` of complete lines, so a SIGKILL between flushes loses at most the
/// rows of the last flush interval and leaves no half line behind. (A kill that lands
/// *inside* that write() can, on Linux, still end a file at a page boundary: the kernel
/// checks for fatal signals between the pages of one write. The window is the syscall's
/// few microseconds per flush.)
pub struct LineFile {
    f: File,
    /// Complete lines not yet written.
    pub buf: Vec<u8>,
}

impl LineFile {
    pub fn create(path: &std::path::Path) -> Result<Self, Error> {
        Ok(LineFile {
            f: File::create(path).map_err(Error::creating(path))?,
            buf: Vec::with_capacity(1 << 16),
        })
    }

    /// Writes the buffered lines.
    pub fn commit(&mut self) -> std::io::Result<()> {
        if !self.buf.is_empty() {
            self.f.write_all(&self.buf)?;
            self.buf.clear();
        }
        Ok(())
    }
}

/// A CSV file, or none (`--csv` not given): rows are formatted only when it exists.
fn csv_file(on: bool, path: PathBuf, header: &str) -> Result<Option<LineFile>, Error> {
    if !on {
        return Ok(None);
    }
    let mut w = LineFile::create(&path)?;
    w.buf.extend_from_slice(header.as_bytes());
    w.buf.push(b'\n');
    Ok(Some(w))
}

/// Runs the logger until SIGINT/SIGTERM (or `--seconds`).
pub fn run(cli: Cli) -> Result<(), Error> {
    cli.check()?;
    let out = cli.out();
    std::fs::create_dir_all(&out).map_err(Error::creating(&out))?;
    let node = Node::open("margbus-logger", &cli.common)?;
    // the attitude readers first: an ingest that waits for its readers then starts only once
    // these are there too, so no estimator can publish its first attitudes before them
    let mut atts = Vec::new();
    for n in &cli.attitude {
        let input = node.input(node.attitude(n)?, Wake::Never, 0)?;
        let path = out.join(format!("attitude_{n}.csv"));
        let w = csv_file(cli.csv, path, "seq,source_seq,t_s,qw,qx,qy,qz,flags")?;
        atts.push((n.clone(), input, w, 0u64, None::<u64>));
    }
    // in batches: the logger's latency does not matter, and without a listener of its own
    // it neither wakes 2000 times a second nor costs the ingest a notification
    let mut marg = node.input(node.marg()?, Wake::Sleep(Duration::from_millis(5)), 0)?;
    let header = "t_s,gx,gy,gz,ax,ay,az,mx,my,mz,qw,qx,qy,qz,movement";
    let mut marg_csv = csv_file(cli.csv, out.join("marg.csv"), header)?;
    let mut log = if cli.no_mcap {
        None
    } else {
        let cfg = flightlog::Config {
            dir: out.clone(),
            segment_bytes: (cli.segment_mb * 1048576.0) as u64,
            segment_s: cli.segment_s,
            budget_bytes: (cli.budget_mb * 1048576.0) as u64,
            when_full: cli.when_full,
            chunk_ms: cli.chunk_ms,
            zstd_level: cli.zstd_level,
            names: cli.attitude.clone(),
        };
        Some(Recorder::open(cfg, now_ns())?)
    };

    let mut marg_rows = 0u64;
    let mut t0: Option<u64> = None;
    let mut last_flush = now_ns();
    let io = |file: &str, e| Error::file(out.join(file), Action::Write, e);
    node.run(&mut marg, |marg, tick| {
        let now = tick.now_ns;
        marg.try_drain(|r| {
            let s: MargSample = r.sample;
            let base = *t0.get_or_insert(s.t_sample_ns);
            if let Some(csv) = &mut marg_csv {
                let t_s = s.t_sample_ns.saturating_sub(base) as f64 * 1e-9;
                let q = if s.validity & validity::TRUTH != 0 {
                    Q_NED_TO_ENU
                        .mul(&Quat::from_array(s.truth_q_body_to_ned))
                        .to_array()
                } else {
                    [f64::NAN; 4]
                };
                let (g, f, m) = (s.gyro_rad_s, s.specific_force_m_s2, s.mag_ut);
                writeln!(
                    csv.buf,
                    "{t_s},{},{},{},{},{},{},{},{},{},{},{},{},{},0",
                    g[0], g[1], g[2], f[0], f[1], f[2], m[0], m[1], m[2], q[0], q[1], q[2], q[3]
                )
                .map_err(|e| io("marg.csv", e))?;
            }
            if let Some(log) = &mut log {
                if marg_rows.is_multiple_of(cli.marg_every) {
                    log.marg(&s, now);
                }
            }
            marg_rows += 1;
            Ok::<_, Error>(())
        })?;
        for (name, input, w, rows, first_seq) in atts.iter_mut() {
            input.try_drain(|r| {
                let a: Attitude = r.sample;
                first_seq.get_or_insert(a.seq);
                if let Some(w) = w {
                    let base = t0.unwrap_or(a.t_sample_ns);
                    let t_s = a.t_sample_ns.saturating_sub(base) as f64 * 1e-9;
                    let q = a.q_body_to_ned;
                    writeln!(
                        w.buf,
                        "{},{},{t_s},{},{},{},{},{}",
                        a.seq, a.source_seq, q[0], q[1], q[2], q[3], a.flags
                    )
                    .map_err(|e| io(&format!("attitude_{name}.csv"), e))?;
                }
                if let Some(log) = &mut log {
                    // on the sample clock, not by count: a stall's republishes leave the
                    // decimation in phase with the samples, and a replay logs the same ones
                    let stale = a.flags & attitude_flags::INPUT_STALE != 0;
                    if stale || a.source_seq.is_multiple_of(cli.attitude_every) {
                        log.attitude(name, &a, now);
                    }
                    if !stale && a.source_seq.is_multiple_of(cli.tf_every) {
                        log.transform(name, &a, now);
                    }
                }
                *rows += 1;
                Ok::<_, Error>(())
            })?;
        }
        if let Some(log) = &mut log {
            log.tick(now);
        }
        if tick.last || now - last_flush >= cli.flush_ms * 1_000_000 {
            if let Some(csv) = &mut marg_csv {
                csv.commit().map_err(|e| io("marg.csv", e))?;
            }
            for (name, _, w, _, _) in atts.iter_mut() {
                if let Some(w) = w {
                    w.commit()
                        .map_err(|e| io(&format!("attitude_{name}.csv"), e))?;
                }
            }
            last_flush = now;
        }
        Ok::<_, Error>(ControlFlow::Continue(()))
    })?;
    let flight_log = log.map(|l| l.finish());
    let mut attitude = std::collections::BTreeMap::new();
    let mut gaps = marg.validator.gaps;
    for (name, input, _, rows, first_seq) in &atts {
        let v = &input.validator;
        attitude.insert(
            name.clone(),
            summary::LoggedAttitude {
                rows: *rows,
                first_seq: *first_seq,
                sequence_gaps: v.gaps,
                rejected: v.rejected(),
                restarts: v.restarts,
                foreign_writer_samples: input.foreign_writer_samples(),
            },
        );
        gaps += v.gaps;
    }
    match &flight_log {
        Some(f) if f.dropped > 0 => eprintln!(
            "margbus-logger: {marg_rows} sample rows, {gaps} sequence gaps; the flight log dropped \
             {} messages ({})",
            f.dropped,
            f.last_error.as_deref().unwrap_or("at its budget")
        ),
        _ => eprintln!("margbus-logger: {marg_rows} sample rows, {gaps} sequence gaps"),
    }
    let summary = summary::Logger {
        marg_rows,
        marg_sequence_gaps: marg.validator.gaps,
        marg_restarts: marg.validator.restarts,
        marg_foreign_writer_samples: marg.foreign_writer_samples(),
        attitude,
        sequence_gaps: gaps,
        flight_log,
        cpu: node.cpu(),
    };
    Ok(summary.write(&out, "")?)
}
