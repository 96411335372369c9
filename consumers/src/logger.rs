//! margbus-logger: records `margbus/marg` and any set of attitude services.
//!
//! * `marg.csv` in the `../shared/data` layout (`t_s,gx,…,movement`), so a log replays with
//!   `margbus-ingest replay` or `margbus-eval`. `t_s` is the sensor time relative to the first
//!   sample, printed exactly (shortest round trip), so replayed intervals are the same ns.
//!   Truth, when the source has it, is written sensor → ENU like the shared recordings.
//! * `attitude_<name>.csv`: `seq,source_seq,t_s,qw,qx,qy,qz,flags` (q body → NED as published).
//! * `margbus.mcap`: one channel per service, JSON messages with a JSON schema; finished on
//!   SIGTERM/SIGINT so Foxglove and PlotJuggler open it.
//!
//! The logger never blocks a publisher (safe overflow): a reader that falls behind loses the
//! oldest samples, and the sequence numbers count every gap. Files are flushed every
//! `--flush-ms`; a SIGKILL loses at most that much.

use clap::Parser;
use margbus_filters::quat::{Quat, Q_NED_TO_ENU};
use margbus_msg::{validity, Attitude, MargSample, Validator, WriterCheck};
use margbus_runtime::stats::write_json;
use margbus_runtime::{now_ns, termination_requested};
use serde_json::json;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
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
    /// Flush the files at least this often, ms.
    #[arg(long, default_value_t = 100)]
    pub flush_ms: u64,
    /// Do not write the MCAP file.
    #[arg(long)]
    pub no_mcap: bool,
}

struct Mcap {
    w: mcap::Writer<BufWriter<File>>,
    marg: u16,
    /// (attitude, transform) channels of each estimator
    att: BTreeMap<String, (u16, u16)>,
    seq: u32,
}

impl Mcap {
    /// The topics and JSON forms of [`crate::foxglove`], so the live view's layout opens
    /// the file too.
    fn new(path: &std::path::Path, names: &[String]) -> Result<Self, String> {
        use crate::foxglove as fx;
        let f = File::create(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
        let mut w = mcap::Writer::new(BufWriter::new(f)).map_err(|e| format!("mcap: {e}"))?;
        let err = |e: mcap::McapError| format!("mcap: {e}");
        let schema = |w: &mut mcap::Writer<_>, (name, s): (&str, serde_json::Value)| {
            w.add_schema(name, "jsonschema", s.to_string().as_bytes())
                .map_err(err)
        };
        let ms = schema(&mut w, fx::marg_schema())?;
        let asch = schema(&mut w, fx::attitude_schema())?;
        let tfs = schema(&mut w, fx::frame_transform_schema())?;
        let none = BTreeMap::new();
        let marg = w
            .add_channel(ms, margbus_msg::MARG_SERVICE, "json", &none)
            .map_err(err)?;
        let mut att = BTreeMap::new();
        for n in names {
            let a = w
                .add_channel(asch, &fx::attitude_topic(n), "json", &none)
                .map_err(err)?;
            let t = w
                .add_channel(tfs, &fx::tf_topic(n), "json", &none)
                .map_err(err)?;
            att.insert(n.clone(), (a, t));
        }
        Ok(Mcap {
            w,
            marg,
            att,
            seq: 0,
        })
    }

    fn write(
        &mut self,
        channel: u16,
        t_ns: u64,
        t_pub: u64,
        v: &serde_json::Value,
    ) -> Result<(), String> {
        self.seq = self.seq.wrapping_add(1);
        let h = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: self.seq,
            log_time: t_ns,
            publish_time: t_pub,
        };
        self.w
            .write_to_known_channel(&h, v.to_string().as_bytes())
            .map_err(|e| format!("mcap: {e}"))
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
    pub fn create(path: &std::path::Path) -> Result<Self, String> {
        Ok(LineFile {
            f: File::create(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?,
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

/// Runs the logger until SIGINT/SIGTERM.
pub fn run(cli: Cli) -> Result<(), String> {
    std::fs::create_dir_all(&cli.out)
        .map_err(|e| format!("cannot create {}: {e}", cli.out.display()))?;
    let node = margbus_msg::node(&cli.domain, "margbus-logger").map_err(|e| e.to_string())?;
    let marg = margbus_msg::open_marg(&node).map_err(|e| e.to_string())?;
    let marg_sub = marg.subscriber().map_err(|e| e.to_string())?;
    let mut atts = Vec::new();
    for n in &cli.attitude {
        let t = margbus_msg::open_attitude(&node, n).map_err(|e| e.to_string())?;
        let sub = t.subscriber().map_err(|e| e.to_string())?;
        let path = cli.out.join(format!("attitude_{n}.csv"));
        let mut w = LineFile::create(&path)?;
        writeln!(w.buf, "seq,source_seq,t_s,qw,qx,qy,qz,flags").map_err(|e| e.to_string())?;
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
    let marg_path = cli.out.join("marg.csv");
    let mut marg_csv = LineFile::create(&marg_path)?;
    writeln!(
        marg_csv.buf,
        "t_s,gx,gy,gz,ax,ay,az,mx,my,mz,qw,qx,qy,qz,movement"
    )
    .map_err(|e| e.to_string())?;
    let mut mcap = if cli.no_mcap {
        None
    } else {
        Some(Mcap::new(&cli.out.join("margbus.mcap"), &cli.attitude)?)
    };
    println!("READY");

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
                marg_csv.buf,
                "{t_s},{},{},{},{},{},{},{},{},{},{},{},{},{},0",
                g[0], g[1], g[2], f[0], f[1], f[2], m[0], m[1], m[2], q[0], q[1], q[2], q[3]
            )
            .map_err(io)?;
            marg_rows += 1;
            if let Some(mc) = &mut mcap {
                mc.write(
                    mc.marg,
                    s.t_sample_ns,
                    s.t_publish_ns,
                    &crate::foxglove::marg(&s),
                )?;
            }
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
                let base = t0.unwrap_or(a.t_sample_ns);
                let t_s = a.t_sample_ns.saturating_sub(base) as f64 * 1e-9;
                let q = a.q_body_to_ned;
                writeln!(
                    w.buf,
                    "{},{},{t_s},{},{},{},{},{}",
                    a.seq, a.source_seq, q[0], q[1], q[2], q[3], a.flags
                )
                .map_err(io)?;
                *rows += 1;
                if let Some(mc) = &mut mcap {
                    let (ch, tf) = mc.att[name.as_str()];
                    mc.write(
                        ch,
                        a.t_sample_ns,
                        a.t_publish_ns,
                        &crate::foxglove::attitude(&a),
                    )?;
                    let t = crate::foxglove::frame_transform(&a, a.t_sample_ns);
                    mc.write(tf, a.t_sample_ns, a.t_publish_ns, &t)?;
                }
            }
        }
        let now = now_ns();
        if stop || now - last_flush >= cli.flush_ms * 1_000_000 {
            marg_csv.commit().map_err(io)?;
            for (_, _, _, w, _, _, _) in atts.iter_mut() {
                w.commit().map_err(io)?;
            }
            last_flush = now;
        }
        if stop {
            break;
        }
    }
    if let Some(mut mc) = mcap {
        mc.w.finish().map_err(|e| format!("mcap finish: {e}"))?;
    }
    let mut per = serde_json::Map::new();
    let mut gaps = marg_v.gaps;
    for (name, _, _, _, v, rows, wc) in &atts {
        per.insert(name.clone(), json!({ "rows": rows, "sequence_gaps": v.gaps, "rejected": v.rejected(), "restarts": v.restarts, "foreign_writer_samples": wc.foreign }));
        gaps += v.gaps;
    }
    let summary = json!({
        "process": "logger",
        "marg_rows": marg_rows,
        "marg_sequence_gaps": marg_v.gaps,
        "marg_restarts": marg_v.restarts,
        "marg_foreign_writer_samples": marg_w.foreign,
        "attitude": per,
        "sequence_gaps": gaps,
    });
    eprintln!("margbus-logger: {marg_rows} sample rows, {gaps} sequence gaps");
    write_json(&cli.out.join("logger.json"), &summary).map_err(|e| e.to_string())
}
