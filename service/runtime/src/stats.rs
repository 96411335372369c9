//! Latency recording shared by the margbus processes: one HdrHistogram per stage (ns, 3
//! significant digits), written as HdrHistogram's percentile-distribution text (`.hgrm`,
//! values in µs) and summarised as JSON (`p50, p90, p99, p999, max, count`, ns).

use crate::summary::{Latencies, Latency};
use hdrhistogram::Histogram;
use serde_json::Value;
use std::io::Write;
use std::path::Path;

/// One latency stage.
pub struct Stage {
    pub name: &'static str,
    hist: Histogram<u64>,
    /// Values above the histogram's range (1 h), counted, not recorded.
    pub clipped: u64,
}

impl Stage {
    pub fn new(name: &'static str) -> Self {
        Stage {
            name,
            hist: Histogram::new_with_bounds(1, 3_600_000_000_000, 3).expect("valid bounds"),
            clipped: 0,
        }
    }

    /// Records `ns` (no allocation: the histogram's buckets exist from construction).
    #[inline]
    pub fn record(&mut self, ns: u64) {
        if self.hist.record(ns.max(1)).is_err() {
            self.clipped += 1;
        }
    }

    /// The stage's key in JSON summaries and `.hgrm` file names:
    /// `"publish -> estimator receive"` → `publish_to_estimator_receive`.
    pub fn key(&self) -> String {
        self.name
            .replace(" -> ", "_to_")
            .replace([' ', '-'], "_")
            .to_lowercase()
    }

    pub fn count(&self) -> u64 {
        self.hist.len()
    }

    pub fn quantile(&self, q: f64) -> u64 {
        self.hist.value_at_quantile(q)
    }

    pub fn summary(&self) -> Latency {
        let h = &self.hist;
        Latency {
            p50: h.value_at_quantile(0.50),
            p90: h.value_at_quantile(0.90),
            p99: h.value_at_quantile(0.99),
            p999: h.value_at_quantile(0.999),
            max: h.max(),
            count: h.len(),
        }
    }

    /// One line of a table: `name p50 p99 p99.9 max count` in µs.
    pub fn table_row(&self) -> String {
        let us = |v: u64| v as f64 / 1000.0;
        format!(
            "{:<28} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9}",
            self.name,
            us(self.quantile(0.5)),
            us(self.quantile(0.99)),
            us(self.quantile(0.999)),
            us(self.hist.max()),
            self.count()
        )
    }

    /// Adds another stage's values (e.g. the same stage of another run).
    pub fn merge(&mut self, other: &Stage) {
        let _ = self.hist.add(&other.hist);
        self.clipped += other.clipped;
    }

    /// The recorded values as `value count` lines (ns): what [`Stage::read_counts`] reads
    /// back, so runs can be merged exactly. [`Stage::write_hgrm`] writes it beside the
    /// `.hgrm` file, as `<name>.counts`.
    pub fn write_counts(&self, path: &Path) -> std::io::Result<()> {
        let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
        for v in self.hist.iter_recorded() {
            writeln!(w, "{} {}", v.value_iterated_to(), v.count_at_value())?;
        }
        w.flush()
    }

    /// A stage from a file [`Stage::write_counts`] wrote.
    pub fn read_counts(name: &'static str, path: &Path) -> std::io::Result<Stage> {
        let mut s = Stage::new(name);
        let bad = |l: &str| {
            std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("{}: `{l}` is not `value count`", path.display()),
            )
        };
        for l in std::fs::read_to_string(path)?.lines() {
            let (v, c) = l.split_once(' ').ok_or_else(|| bad(l))?;
            let v: u64 = v.parse().map_err(|_| bad(l))?;
            let c: u64 = c.parse().map_err(|_| bad(l))?;
            if s.hist.record_n(v.max(1), c).is_err() {
                s.clipped += c;
            }
        }
        Ok(s)
    }

    /// HdrHistogram percentile-distribution text, values in µs, and the exact counts beside
    /// it (`.counts`, see [`Stage::write_counts`]).
    pub fn write_hgrm(&self, path: &Path) -> std::io::Result<()> {
        self.write_counts(&path.with_extension("counts"))?;
        let h = &self.hist;
        let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
        writeln!(
            w,
            "{:>12} {:>14} {:>10} {:>14}\n",
            "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
        )?;
        if !h.is_empty() {
            let mut total = 0;
            for v in h.iter_quantiles(5) {
                total += v.count_since_last_iteration();
                let q = v.quantile_iterated_to();
                let inv = if q < 1.0 {
                    format!("{:14.2}", 1.0 / (1.0 - q))
                } else {
                    format!("{:>14}", "inf")
                };
                writeln!(
                    w,
                    "{:12.3} {:14.12} {:10} {}",
                    v.value_iterated_to() as f64 / 1000.0,
                    q,
                    total,
                    inv
                )?;
            }
        }
        writeln!(
            w,
            "#[Mean    = {:12.3}, StdDeviation   = {:12.3}]",
            h.mean() / 1000.0,
            h.stdev() / 1000.0
        )?;
        writeln!(
            w,
            "#[Max     = {:12.3}, Total count    = {:12}]",
            h.max() as f64 / 1000.0,
            h.len()
        )?;
        writeln!(
            w,
            "#[Buckets = {:12}, SubBuckets     = {:12}]",
            h.buckets(),
            h.distinct_values()
        )?;
        w.flush()
    }
}

/// Header of [`Stage::table_row`].
pub fn table_header() -> String {
    format!(
        "{:<28} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "stage (µs)", "p50", "p99", "p99.9", "max", "count"
    )
}

/// The stages that recorded anything, by key: a summary's `latency_ns`.
pub fn latencies<'a>(stages: impl IntoIterator<Item = &'a Stage>) -> Latencies {
    stages
        .into_iter()
        .filter(|s| s.count() > 0)
        .map(|s| (s.key(), s.summary()))
        .collect()
}

/// Writes `value` as pretty JSON to `path` (the per-process summary the launcher merges).
pub fn write_json(path: &Path, value: &Value) -> std::io::Result<()> {
    std::fs::write(
        path,
        serde_json::to_string_pretty(value).expect("json") + "\n",
    )
}
