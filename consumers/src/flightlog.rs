//! The logger's flight-log recorder: MCAP segments in the format of
//! [`margbus_runtime::flightlog`], bounded on disk, readable after a crash, and never a reason
//! for the pipeline to stall.
//!
//! * **Segments** `margbus-0001.mcap`, `margbus-0002.mcap`, …: a new one after `segment_mb`
//!   or `segment_s`, and at every start (a restarted logger never overwrites a file; it
//!   continues the numbering it finds).
//! * **Crash-safe:** the open chunk is closed and written every `chunk_ms`, so a SIGKILL or a
//!   power cut loses at most that much (plus what the kernel had not written back); the file
//!   reads up to its last whole chunk.
//! * **Bounded:** the segments in the directory stay within `budget_mb`: the oldest is removed
//!   first (`when_full = rotate`), or logging stops (`stop`). Checked whenever a chunk is
//!   written: the directory can exceed it by at most one chunk.
//! * **A full disk** (ENOSPC, or any write error) ends the segment where it is; messages are
//!   dropped and counted, and a new segment is tried every second, so logging resumes when
//!   space returns. Nothing here blocks: the logger's subscriptions overflow safely.

use margbus_msg::{Attitude, MargSample};
use margbus_runtime::error::Error;
use margbus_runtime::flightlog::{self as fl, AttitudeRecord, MargRecord};
use prost::Message;
use std::cell::Cell;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::rc::Rc;

/// What to do when the segments reach the budget.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum WhenFull {
    /// Remove the oldest segment (the newest flight time is kept).
    Rotate,
    /// Stop logging (the oldest flight time is kept); the drops are counted.
    Stop,
}

/// How the flight log is written (the logger's flags; see logger.toml).
#[derive(Clone, Debug)]
pub struct Config {
    pub dir: PathBuf,
    /// A new segment after this many bytes (0: only at start).
    pub segment_bytes: u64,
    /// A new segment after this many seconds (0: no time limit).
    pub segment_s: u64,
    /// The segments in `dir` stay within this many bytes (0: no bound).
    pub budget_bytes: u64,
    pub when_full: WhenFull,
    pub chunk_ms: u64,
    pub zstd_level: u32,
    /// The estimators whose attitudes are logged.
    pub names: Vec<String>,
}

/// What the recorder did, for the logger's summary.
pub use margbus_runtime::summary::FlightLog as Stats;

/// A file that stops at its first write error: the MCAP writer's later writes (its summary
/// at drop) then fail too, rather than landing after a hole.
struct Sink {
    f: File,
    broken: Rc<Cell<bool>>,
    bytes: Rc<Cell<u64>>,
}

impl Write for Sink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.broken.get() {
            return Err(std::io::Error::other("the segment had a write error"));
        }
        match self.f.write(buf) {
            Ok(n) => {
                self.bytes.set(self.bytes.get() + n as u64);
                Ok(n)
            }
            Err(e) => {
                self.broken.set(true);
                Err(e)
            }
        }
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.f.flush()
    }
}

impl Seek for Sink {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.f.seek(pos)
    }
}

struct Segment {
    w: mcap::Writer<BufWriter<Sink>>,
    path: PathBuf,
    bytes: Rc<Cell<u64>>,
    started_ns: u64,
    marg: u16,
    /// (attitude, transform) channel of each estimator
    att: BTreeMap<String, (u16, u16)>,
    /// Messages given to the writer since its last chunk reached the file.
    pending: u64,
}

pub struct Recorder {
    cfg: Config,
    seg: Option<Segment>,
    next_index: u32,
    /// Closed segments in the directory, oldest first, with their sizes.
    closed: Vec<(PathBuf, u64)>,
    retry_at_ns: u64,
    last_chunk_ns: u64,
    stopped: bool,
    buf: Vec<u8>,
    pub stats: Stats,
}

/// An MCAP error with what caused it (its I/O error says "No space left on device").
fn describe(path: &Path, e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::Io(io) => format!("{}: {io}", path.display()),
        e => format!("{}: {e}", path.display()),
    }
}

fn segment_index(p: &Path) -> Option<u32> {
    let n = p.file_name()?.to_str()?;
    n.strip_prefix("margbus-")?
        .strip_suffix(".mcap")?
        .parse()
        .ok()
}

impl Recorder {
    /// Opens the first segment of this run in `cfg.dir` (after any segments already there).
    pub fn open(cfg: Config, now_ns: u64) -> Result<Self, Error> {
        std::fs::create_dir_all(&cfg.dir).map_err(Error::creating(&cfg.dir))?;
        let mut closed: Vec<(u32, PathBuf, u64)> = std::fs::read_dir(&cfg.dir)
            .map_err(Error::reading(&cfg.dir))?
            .filter_map(|e| e.ok())
            .filter_map(|e| {
                let p = e.path();
                let i = segment_index(&p)?;
                Some((i, p, e.metadata().ok()?.len()))
            })
            .collect();
        closed.sort();
        let next_index = closed.last().map_or(1, |c| c.0 + 1);
        let mut r = Recorder {
            cfg,
            seg: None,
            next_index,
            closed: closed.into_iter().map(|(_, p, n)| (p, n)).collect(),
            retry_at_ns: 0,
            last_chunk_ns: now_ns,
            stopped: false,
            buf: Vec::with_capacity(512),
            stats: Stats::default(),
        };
        r.enforce_budget(0);
        if !r.stopped {
            // the first segment must open: a directory that cannot be written to is a
            // configuration error, not a full disk
            let seg = r
                .new_segment(now_ns)
                .map_err(|e| Error::content(&r.cfg.dir, format!("flight log: {e}")))?;
            r.seg = Some(seg);
        }
        Ok(r)
    }

    fn new_segment(&mut self, now_ns: u64) -> Result<Segment, String> {
        let path = self
            .cfg
            .dir
            .join(format!("margbus-{:04}.mcap", self.next_index));
        let made = self.make_segment(&path, now_ns);
        if made.is_err() {
            let _ = std::fs::remove_file(&path);
        } else {
            self.next_index += 1;
            self.stats.segments_opened += 1;
        }
        made
    }

    fn make_segment(&self, path: &Path, now_ns: u64) -> Result<Segment, String> {
        let err = |e: mcap::McapError| describe(path, &e);
        let f =
            File::create_new(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
        let bytes = Rc::new(Cell::new(0));
        let sink = Sink {
            f,
            broken: Rc::new(Cell::new(false)),
            bytes: bytes.clone(),
        };
        let opts = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(self.cfg.zstd_level)
            // in this thread: no compression workers beside the pinned real-time processes
            .compression_threads(0)
            // a bound on the chunk held in memory; chunk_ms closes it sooner
            .chunk_size(Some(8 << 20))
            .profile("margbus");
        let mut w = opts
            .create(BufWriter::with_capacity(1 << 16, sink))
            .map_err(err)?;
        let pb = fl::file_descriptor_set();
        let ms = w
            .add_schema(fl::MARG_SCHEMA, fl::PROTOBUF, &pb)
            .map_err(err)?;
        let asch = w
            .add_schema(fl::ATTITUDE_SCHEMA, fl::PROTOBUF, &pb)
            .map_err(err)?;
        let tfs = w
            .add_schema(fl::TF_SCHEMA, fl::PROTOBUF, &fl::tf_descriptor_set())
            .map_err(err)?;
        let none = BTreeMap::new();
        let marg = w
            .add_channel(ms, margbus_msg::MARG_SERVICE, fl::PROTOBUF, &none)
            .map_err(err)?;
        let mut att = BTreeMap::new();
        for n in &self.cfg.names {
            let a = w
                .add_channel(
                    asch,
                    &crate::foxglove::attitude_topic(n),
                    fl::PROTOBUF,
                    &none,
                )
                .map_err(err)?;
            let t = w
                .add_channel(tfs, &crate::foxglove::tf_topic(n), fl::PROTOBUF, &none)
                .map_err(err)?;
            att.insert(n.clone(), (a, t));
        }
        // the header, schemas and channels on disk now: a full disk shows here
        w.flush().map_err(err)?;
        Ok(Segment {
            w,
            path: path.to_path_buf(),
            bytes,
            started_ns: now_ns,
            marg,
            att,
            pending: 0,
        })
    }

    /// A write error: the segment ends here (its last chunk is lost), and a new one is tried
    /// in a second.
    fn fail(&mut self, e: String, now_ns: u64) {
        self.stats.write_errors += 1;
        self.stats.last_error = Some(e);
        if let Some(seg) = self.seg.take() {
            self.stats.dropped += seg.pending;
            let n = seg.bytes.get();
            self.stats.bytes += n;
            let path = seg.path.clone();
            drop(seg); // its summary's writes fail at once (Sink); nothing lands after the hole
            let len = std::fs::metadata(&path).map_or(n, |m| m.len());
            self.closed.push((path, len));
        }
        self.retry_at_ns = now_ns + 1_000_000_000;
    }

    /// Writes `self.buf` on `channel` of the open segment; dropped (and counted) when no
    /// segment is open or the segment has no such channel (an estimator not configured).
    fn write(
        &mut self,
        channel: impl Fn(&Segment) -> Option<u16>,
        log_ns: u64,
        pub_ns: u64,
        now_ns: u64,
    ) {
        let Some((seg, channel_id)) = self.seg.as_mut().and_then(|g| channel(g).map(|c| (g, c)))
        else {
            self.stats.dropped += 1;
            return;
        };
        let h = mcap::records::MessageHeader {
            channel_id,
            sequence: (self.stats.messages & 0xffff_ffff) as u32,
            log_time: log_ns,
            publish_time: pub_ns,
        };
        match seg.w.write_to_known_channel(&h, &self.buf) {
            Ok(()) => {
                seg.pending += 1;
                self.stats.messages += 1;
            }
            Err(e) => {
                self.stats.dropped += 1;
                let e = describe(&seg.path, &e);
                self.fail(e, now_ns);
            }
        }
    }

    pub fn marg(&mut self, s: &MargSample, now_ns: u64) {
        self.buf.clear();
        MargRecord::from_sample(s)
            .encode(&mut self.buf)
            .expect("a Vec grows");
        self.write(|g| Some(g.marg), s.t_sample_ns, s.t_publish_ns, now_ns);
    }

    pub fn attitude(&mut self, name: &str, a: &Attitude, now_ns: u64) {
        self.buf.clear();
        AttitudeRecord::from_attitude(a)
            .encode(&mut self.buf)
            .expect("a Vec grows");
        let ch = |g: &Segment| g.att.get(name).map(|c| c.0);
        self.write(ch, a.t_sample_ns, a.t_publish_ns, now_ns);
    }

    pub fn transform(&mut self, name: &str, a: &Attitude, now_ns: u64) {
        self.buf.clear();
        crate::foxglove::frame_transform_pb(a)
            .encode(&mut self.buf)
            .expect("a Vec grows");
        let ch = |g: &Segment| g.att.get(name).map(|c| c.1);
        self.write(ch, a.t_sample_ns, a.t_publish_ns, now_ns);
    }

    /// Bytes of every segment in the directory, the open one included.
    fn total_bytes(&self) -> u64 {
        self.closed.iter().map(|c| c.1).sum::<u64>()
            + self.seg.as_ref().map_or(0, |s| s.bytes.get())
    }

    /// Removes the oldest closed segments (rotate) or stops logging (stop) while the
    /// directory is over budget with `extra` more bytes.
    fn enforce_budget(&mut self, extra: u64) {
        let budget = self.cfg.budget_bytes;
        if budget == 0 {
            return;
        }
        while self.total_bytes() + extra > budget {
            match self.cfg.when_full {
                WhenFull::Rotate if !self.closed.is_empty() => {
                    let (p, _) = self.closed.remove(0);
                    if std::fs::remove_file(&p).is_ok() {
                        self.stats.segments_removed += 1;
                    }
                }
                _ => {
                    if self.cfg.when_full == WhenFull::Stop {
                        self.stopped = true;
                        self.stats.stopped_at_budget = true;
                    }
                    return;
                }
            }
        }
    }

    fn close_segment(&mut self) -> Result<(), String> {
        let Some(Segment {
            mut w, path, bytes, ..
        }) = self.seg.take()
        else {
            return Ok(());
        };
        let r = w.finish().map_err(|e| describe(&path, &e)).and_then(|_| {
            w.into_inner()
                .flush()
                .map_err(|e| format!("{}: {e}", path.display()))
        });
        self.stats.bytes += bytes.get();
        let len = std::fs::metadata(&path).map_or(bytes.get(), |m| m.len());
        self.closed.push((path.clone(), len));
        r
    }

    /// Once per loop: the chunk written every `chunk_ms`, rotation, the budget, and a retry
    /// after a write error.
    pub fn tick(&mut self, now_ns: u64) {
        if self.stopped {
            if let Err(e) = self.close_segment() {
                self.fail(e, now_ns);
            }
            return;
        }
        if self.seg.is_none() {
            if now_ns >= self.retry_at_ns {
                match self.new_segment(now_ns) {
                    Ok(s) => self.seg = Some(s),
                    Err(e) => self.fail(e, now_ns),
                }
            }
            return;
        }
        if now_ns - self.last_chunk_ns >= self.cfg.chunk_ms * 1_000_000 {
            self.last_chunk_ns = now_ns;
            let seg = self.seg.as_mut().expect("checked");
            match seg.w.flush() {
                Ok(()) => seg.pending = 0,
                Err(e) => {
                    let e = describe(&seg.path, &e);
                    self.fail(e, now_ns);
                    return;
                }
            }
            let seg = self.seg.as_ref().expect("checked");
            let by_size = self.cfg.segment_bytes > 0 && seg.bytes.get() >= self.cfg.segment_bytes;
            let by_time = self.cfg.segment_s > 0
                && now_ns - seg.started_ns >= self.cfg.segment_s * 1_000_000_000;
            if by_size || by_time {
                if let Err(e) = self.close_segment() {
                    self.fail(e, now_ns);
                    return;
                }
                self.enforce_budget(0);
                if !self.stopped {
                    match self.new_segment(now_ns) {
                        Ok(s) => self.seg = Some(s),
                        Err(e) => self.fail(e, now_ns),
                    }
                }
            } else {
                self.enforce_budget(0);
            }
        }
    }

    /// Closes the open segment with its summary and footer.
    pub fn finish(mut self) -> Stats {
        if let Err(e) = self.close_segment() {
            self.stats.write_errors += 1;
            self.stats.last_error = Some(e);
        }
        self.stats
    }
}
