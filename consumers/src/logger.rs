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
use margbus_msg::{validity, Attitude, MargSample, Validator, WriterCheck};
use margbus_runtime::summary::{self, Summary};
use margbus_runtime::{now_ns, termination_requested};
use std::fs::File;
use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

#[derive(Parser, Debug)]
#[command(
    name = "margbus-logger",
    about = "Log margbus samples and attitudes to CSV and MCAP"
)]
pub struct Cli {
    #[arg(long, default_value = "margbus")]
    pub domain: String,
    /// Attitude services to record (estimator names, comma separated).
    #[arg(long, value_delimiter = ',', default_value = "afcf-plus")]
    pub attitude: Vec<String>,
    /// Output directory.
    #[arg(long, default_value = "margbus-out")]
    pub out: PathBuf,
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
    /// Log every Nth attitude of each estimator (10 at 2 kHz is 200 Hz: `margbus replay`
    /// recomputes all of them, bit for bit, from the samples).
    #[arg(long, default_value_t = 10)]
    pub attitude_every: u64,
    /// Log every Nth frame transform (the 3D panel's; 20 at 2 kHz is 100 Hz).
    #[arg(long, default_value_t = 20)]
    pub tf_every: u64,
}

impl margbus_runtime::process::ProcessArgs for Cli {
    fn domain(&self) -> &str {
        &self.domain
    }
}

impl Cli {
    fn check(&self) -> Result<(), String> {
        for (k, v) in [
            ("--marg-every", self.marg_every),
            ("--attitude-every", self.attitude_every),
            ("--tf-every", self.tf_every),
        ] {
            if v == 0 {
                return Err(format!("{k} 0: must be at least 1 (every message)"));
            }
        }
        if self.chunk_ms < 10 {
            return Err(format!("--chunk-ms {}: must be at least 10", self.chunk_ms));
        }
        if self.zstd_level > 19 {
            return Err(format!(
                "--zstd-level {}: zstd's levels are 1 to 19",
                self.zstd_level
            ));
        }
        for (k, v) in [
            ("--segment-mb", self.segment_mb),
            ("--budget-mb", self.budget_mb),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(format!("{k} {v}: must be a size >= 0"));
            }
        }
        if self.budget_mb > 0.0
            && (self.segment_mb == 0.0 || 2.0 * self.segment_mb > self.budget_mb)
        {
            return Err(format!(
                "--segment-mb {} with --budget-mb {}: a segment must be at most half the budget, \
                 so that rotation can keep it",
                self.segment_mb, self.budget_mb
            ));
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
    pub fn create(path: &std::path::Path) -> Result<Self, margbus_runtime::Error> {
        use margbus_runtime::error::{Action, Error};
        Ok(LineFile {
            f: File::create(path).map_err(|e| Error::file(path, Action::Create, e))?,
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
fn csv_file(on: bool, path: std::path::PathBuf, header: &str) -> Result<Option<LineFile>, String> {
    if !on {
        return Ok(None);
    }
    let mut w = LineFile::create(&path)?;
    writeln!(w.buf, "{header}").map_err(|e| e.to_string())?;
    Ok(Some(w))
}

/// Runs the logger until SIGINT/SIGTERM.
pub fn run(cli: Cli) -> Result<(), String> {
    cli.check()?;
    std::fs::create_dir_all(&cli.out)
        .map_err(|e| format!("cannot create {}: {e}", cli.out.display()))?;
    let node = margbus_msg::node(&cli.domain, "margbus-logger").map_err(|e| e.to_string())?;
    let marg = margbus_msg::open_marg(&node).map_err(|e| e.to_string())?;
    let marg_sub = marg.subscriber().map_err(|e| e.to_string())?;
    let mut atts = Vec::new();
    for n in &cli.attitude {
        let t = margbus_msg::open_attitude(&node, n).map_err(|e| e.to_string())?;
        let sub = t.subscriber().map_err(|e| e.to_string())?;
        let w = csv_file(
            cli.csv,
            cli.out.join(format!("attitude_{n}.csv")),
            "seq,source_seq,t_s,qw,qx,qy,qz,flags",
        )?;
        atts.push((
            n.clone(),
            t,
            sub,
            w,
            Validator::default(),
            0u64,
            WriterCheck::default(),
        ));
    }
    let mut marg_csv = csv_file(
        cli.csv,
        cli.out.join("marg.csv"),
        "t_s,gx,gy,gz,ax,ay,az,mx,my,mz,qw,qx,qy,qz,movement",
    )?;
    let mut log = if cli.no_mcap {
        None
    } else {
        Some(Recorder::open(
            flightlog::Config {
                dir: cli.out.clone(),
                segment_bytes: (cli.segment_mb * 1048576.0) as u64,
                segment_s: cli.segment_s,
                budget_bytes: (cli.budget_mb * 1048576.0) as u64,
                when_full: cli.when_full,
                chunk_ms: cli.chunk_ms,
                zstd_level: cli.zstd_level,
                names: cli.attitude.clone(),
            },
            now_ns(),
        )?)
    };
    println!("READY");

    let (cpu0, wall0) = (margbus_runtime::process_cpu_ns(), now_ns());
    let mut marg_v = Validator::default();
    let mut marg_w = WriterCheck::default();
    let mut marg_rows = 0u64;
    let mut t0: Option<u64> = None;
    let mut last_flush = now_ns();
    let io = |e: std::io::Error| format!("write failed: {e}");
    loop {
        let stop = termination_requested();
        // in batches: the logger's latency does not matter, and without a listener of its
        // own it neither wakes 2000 times a second nor costs the ingest a notification
        std::thread::sleep(Duration::from_millis(5));
        let now = now_ns();
        while let Ok(Some(sample)) = marg_sub.receive() {
            let s: MargSample = *sample.payload();
            let start = s.validity & validity::STREAM_START != 0;
            let writer = sample.header().publisher_id();
            drop(sample);
            if !marg_w.check("margbus-logger", &marg, writer, start) {
                continue;
            }
            if marg_v.marg(&s).is_err() {
                continue;
            }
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
                .map_err(io)?;
            }
            if let Some(log) = &mut log {
                if marg_rows.is_multiple_of(cli.marg_every) {
                    log.marg(&s, now);
                }
            }
            marg_rows += 1;
        }
        for (name, topic, sub, w, v, rows, wc) in atts.iter_mut() {
            while let Ok(Some(sample)) = sub.receive() {
                let a: Attitude = *sample.payload();
                let writer = sample.header().publisher_id();
                drop(sample);
                if !wc.check("margbus-logger", topic, writer, false) {
                    continue;
                }
                if v.attitude(&a).is_err() {
                    continue;
                }
                if let Some(w) = w {
                    let base = t0.unwrap_or(a.t_sample_ns);
                    let t_s = a.t_sample_ns.saturating_sub(base) as f64 * 1e-9;
                    let q = a.q_body_to_ned;
                    writeln!(
                        w.buf,
                        "{},{},{t_s},{},{},{},{},{}",
                        a.seq, a.source_seq, q[0], q[1], q[2], q[3], a.flags
                    )
                    .map_err(io)?;
                }
                if let Some(log) = &mut log {
                    if rows.is_multiple_of(cli.attitude_every) {
                        log.attitude(name, &a, now);
                    }
                    if rows.is_multiple_of(cli.tf_every) {
                        log.transform(name, &a, now);
                    }
                }
                *rows += 1;
            }
        }
        if let Some(log) = &mut log {
            log.tick(now);
        }
        if stop || now - last_flush >= cli.flush_ms * 1_000_000 {
            if let Some(csv) = &mut marg_csv {
                csv.commit().map_err(io)?;
            }
            for (_, _, _, w, _, _, _) in atts.iter_mut() {
                if let Some(w) = w {
                    w.commit().map_err(io)?;
                }
            }
            last_flush = now;
        }
        if stop {
            break;
        }
    }
    let flight_log = log.map(|l| l.finish());
    let mut attitude = std::collections::BTreeMap::new();
    let mut gaps = marg_v.gaps;
    for (name, _, _, _, v, rows, wc) in &atts {
        attitude.insert(
            name.clone(),
            summary::LoggedAttitude {
                rows: *rows,
                sequence_gaps: v.gaps,
                rejected: v.rejected(),
                restarts: v.restarts,
                foreign_writer_samples: wc.foreign,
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
        marg_sequence_gaps: marg_v.gaps,
        marg_restarts: marg_v.restarts,
        marg_foreign_writer_samples: marg_w.foreign,
        attitude,
        sequence_gaps: gaps,
        flight_log,
        cpu: margbus_runtime::cpu_since(cpu0, wall0),
    };
    summary.write(&cli.out, "").map_err(|e| e.to_string())
}
