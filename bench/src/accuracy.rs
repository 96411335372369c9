//! `margbus-bench accuracy`: every BROAD recording through margbus's filters and the peer
//! crates, with BROAD's metrics, beside the dataset authors' published Madgwick figures.

use crate::Error;
use crate::{eval, peers, FilterKind};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// One filter on one recording.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Row {
    pub trial: String,
    pub filter: String,
    #[serde(flatten)]
    pub report: eval::Report,
}

/// Every filter name this harness runs: margbus's own first, then the peers.
pub fn all_filters() -> Vec<String> {
    FilterKind::all()
        .map(|k| k.name().to_string())
        .chain(peers::PEERS.iter().map(|p| p.to_string()))
        .collect()
}

/// The BROAD recordings in `dir` (`NN_*.csv`), sorted, whose stem contains one of `select`
/// (all when `select` is empty).
pub fn recordings(dir: &Path, select: &[String]) -> Result<Vec<PathBuf>, Error> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(Error::reading(dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .filter(|p| {
            let stem = p.file_stem().unwrap_or_default().to_string_lossy();
            select.is_empty() || select.iter().any(|s| stem.contains(s.as_str()))
        })
        .collect();
    v.sort();
    if v.is_empty() {
        return Err(Error::content(
            dir,
            format!("no recording matches {select:?}"),
        ));
    }
    Ok(v)
}

/// A margbus filter (in f32 with the suffix `@f32`) or a peer, by name, for sample period `dt`.
pub fn build(
    filter: &str,
    dt: f64,
) -> Result<Box<dyn margbus_filters::AttitudeFilter + Send>, Error> {
    if let Some(name) = filter.strip_suffix(crate::single::SUFFIX) {
        return crate::single::build(name).ok_or_else(|| {
            Error::value(
                "--filters",
                filter,
                "only afcf-plus, afcf, fcf and ekf run in f32",
            )
        });
    }
    match FilterKind::named(filter) {
        Some(k) => Ok(k.build()),
        None => peers::build(filter, dt).ok_or_else(|| {
            let known = all_filters().join(", ");
            Error::value(
                "--filters",
                filter,
                format!("unknown filter; known: {known}"),
            )
        }),
    }
}

/// The recording's sample period: its second row's interval (0.01 s with fewer rows).
pub fn period(rec: &margbus_publisher::Recording) -> f64 {
    if rec.rows.len() > 1 {
        rec.rows[1].t_s - rec.rows[0].t_s
    } else {
        0.01
    }
}

/// Runs `filter` (a margbus filter or a peer name) over `rec`.
pub fn run_one(filter: &str, rec: &margbus_publisher::Recording) -> Result<eval::Report, Error> {
    run_from(filter, rec, &eval::Start::default())
}

/// Runs `filter` over `rec` as `start` crops and restarts it. A peer's `reset` re-creates it.
pub fn run_from(
    filter: &str,
    rec: &margbus_publisher::Recording,
    start: &eval::Start,
) -> Result<eval::Report, Error> {
    let mut f = build(filter, period(rec))?;
    Ok(eval::evaluate_from(f.as_mut(), rec, start)?.0)
}

/// `margbus-bench loop`: `updates` updates of `filter` over BROAD trial 07 (looped), the
/// same samples as the criterion bench; prints a checksum so nothing is optimised away.
pub fn run_loop(filter: &str, updates: usize) -> Result<(), Error> {
    let path = crate::data_dir().join("broad/07_undisturbed_fast_rotation_B.csv");
    let rec = margbus_publisher::read_recording(&path).map_err(Error::source)?;
    let rows = &rec.rows[..20_000.min(rec.rows.len())];
    let dt = period(&rec);
    let mut f = build(filter, dt)?;
    let mut sum = 0.0;
    for k in 0..updates {
        let r = &rows[k % rows.len()];
        sum += std::hint::black_box(f.update(&r.gyro_rad_s, &r.accel_m_s2, &r.mag_ut, dt))
            .q
            .w;
    }
    println!("{filter}: {updates} updates, checksum {sum:.6}");
    Ok(())
}

/// The published Madgwick figures (`tagp_parameters`) per trial stem, if the file is there.
pub fn published_madgwick(dir: &Path) -> Value {
    std::fs::read_to_string(dir.join("published_madgwick_rmse.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<Value>(&t).ok())
        .map(|v| v["trials"].clone())
        .unwrap_or(Value::Null)
}

fn cell(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.2}")
    } else {
        "n/a".into()
    }
}

/// The markdown table: one row per trial and filter, then the mean total RMSE per filter.
pub fn markdown(rows: &[Row], filters: &[String], published: &Value) -> String {
    markdown_for(rows, filters, published, &eval::Start::default())
}

/// The median (NaN of none).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// The median of convergence times where a never-converged run counts as the longest (so a
/// filter cannot look faster by never converging on half the trials); `None` if the median
/// itself never converged.
pub fn median_converged(v: &[Option<f64>]) -> Option<f64> {
    let m = median(v.iter().map(|x| x.unwrap_or(f64::INFINITY)).collect());
    m.is_finite().then_some(m)
}

/// The in-flight table: total RMSE per trial and filter, the mean and the worst trial, and
/// the median convergence times after the filter's first sample.
pub fn in_flight_markdown(rows: &[Row], filters: &[String], start: &eval::Start) -> String {
    let mut trials: Vec<&str> = rows.iter().map(|r| r.trial.as_str()).collect();
    trials.dedup();
    let mut s = format!("In flight: {}\n\n| filter |", describe(start));
    for t in &trials {
        s += &format!(" {} |", &t[..t.len().min(2)]);
    }
    s += " mean ° | worst ° | median heading conv. s | median incl. conv. s |\n|---|";
    s += &"---:|".repeat(trials.len() + 4);
    s += "\n";
    // with restarts the time to converge after the first sample says nothing of them
    let restarts = start.restart_every_s.is_some();
    let conv = |c: Option<f64>| match c {
        _ if restarts => "–".to_string(),
        Some(c) => format!("{c:.1}"),
        None => "never".to_string(),
    };
    for f in filters {
        let mine: Vec<&Row> = rows.iter().filter(|r| &r.filter == f).collect();
        let tot: Vec<f64> = mine.iter().map(|r| r.report.total_rmse_deg).collect();
        s += &format!("| {f} |");
        for v in &tot {
            s += &format!(" {} |", cell(*v));
        }
        let h: Vec<Option<f64>> = mine.iter().map(|r| r.report.heading_converged_s).collect();
        let i: Vec<Option<f64>> = mine
            .iter()
            .map(|r| r.report.inclination_converged_s)
            .collect();
        s += &format!(
            " {} | {} | {} | {} |\n",
            cell(tot.iter().sum::<f64>() / tot.len() as f64),
            cell(tot.iter().cloned().fold(f64::NAN, f64::max)),
            conv(median_converged(&h)),
            conv(median_converged(&i)),
        );
    }
    s
}

/// How the runs started, in words.
pub fn describe(start: &eval::Start) -> String {
    let mut v = Vec::new();
    if let Some(a) = start.at_s {
        v.push(format!("start at {a} s"));
    }
    if let Some(a) = start.after_motion_s {
        v.push(format!("start {a} s after the first moving sample"));
    }
    if let Some(r) = start.restart_every_s {
        v.push(format!("reset every {r} s"));
    }
    if v.is_empty() {
        "whole recording".into()
    } else {
        v.join(", ")
    }
}

fn markdown_for(
    rows: &[Row],
    filters: &[String],
    published: &Value,
    start: &eval::Start,
) -> String {
    let mut s = String::new();
    s += "| trial | filter | total ° | heading ° | inclination ° | first-sample ° | convergence s |\n";
    s += "|---|---|---:|---:|---:|---:|---:|\n";
    let mut trials: Vec<&str> = rows.iter().map(|r| r.trial.as_str()).collect();
    trials.dedup();
    for t in &trials {
        for r in rows.iter().filter(|r| r.trial == *t) {
            s += &format!(
                "| {} | {} | {} | {} | {} | {} | {} |\n",
                r.trial,
                r.filter,
                cell(r.report.total_rmse_deg),
                cell(r.report.heading_rmse_deg),
                cell(r.report.inclination_rmse_deg),
                cell(r.report.first_error_deg),
                r.report
                    .convergence_s
                    .map(|c| format!("{c:.2}"))
                    .unwrap_or_else(|| "n/c".into()),
            );
        }
        let p = &published[*t]["tagp_parameters"];
        if p.is_object() && !start.is_in_flight() {
            let g = |k: &str| cell(p[k].as_f64().unwrap_or(f64::NAN));
            s += &format!(
                "| {t} | *Madgwick, published* | {} | {} | {} | | |\n",
                g("total_rmse_deg"),
                g("heading_rmse_deg"),
                g("inclination_rmse_deg")
            );
        }
    }
    s += "\n| filter | mean total RMSE ° | worst trial ° |\n|---|---:|---:|\n";
    for f in filters {
        let v: Vec<f64> = rows
            .iter()
            .filter(|r| &r.filter == f)
            .map(|r| r.report.total_rmse_deg)
            .collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let worst = v.iter().cloned().fold(f64::NAN, f64::max);
        s += &format!("| {f} | {} | {} |\n", cell(mean), cell(worst));
    }
    let pubs: Vec<f64> = trials
        .iter()
        .filter_map(|t| published[*t]["tagp_parameters"]["total_rmse_deg"].as_f64())
        .collect();
    if pubs.len() == trials.len() && !start.is_in_flight() {
        s += &format!(
            "| *Madgwick, published* | {} | {} |\n",
            cell(pubs.iter().sum::<f64>() / pubs.len() as f64),
            cell(pubs.iter().cloned().fold(f64::NAN, f64::max))
        );
    }
    if start.is_in_flight() {
        s += "\n";
        s += &in_flight_markdown(rows, filters, start);
    }
    s
}

/// Runs every filter over every selected recording; writes `accuracy.json` (and
/// `accuracy.md`) into `out`. Returns the markdown table.
pub fn run(
    data: &Path,
    select: &[String],
    filters: &[String],
    out: &Path,
    start: &eval::Start,
) -> Result<String, Error> {
    start.validate()?;
    let files = recordings(data, select)?;
    let published = published_madgwick(data);
    let mut rows = Vec::new();
    for path in &files {
        let trial = path
            .file_stem()
            .unwrap_or_default()
            .to_string_lossy()
            .to_string();
        let rec = margbus_publisher::read_recording(path).map_err(Error::source)?;
        for f in filters {
            let report = run_from(f, &rec, start)?;
            if report.bad_outputs > 0 {
                return Err(Error::unfinished(format!(
                    "{f} on {trial}: {} non-finite or non-unit estimates",
                    report.bad_outputs
                )));
            }
            rows.push(Row {
                trial: trial.clone(),
                filter: f.clone(),
                report,
            });
        }
    }
    let md = markdown_for(&rows, filters, &published, start);
    std::fs::create_dir_all(out).map_err(Error::creating(out))?;
    let j = json!({
        "data": data.display().to_string(),
        "metrics": "BROAD: total / heading / inclination RMSE over movement == 1, sensor -> ENU",
        "start": describe(start),
        "rows": rows,
        "published_madgwick": published,
    });
    let write = |name: &str, text: String| {
        let p = out.join(name);
        std::fs::write(&p, text).map_err(Error::writing(&p))
    };
    write(
        "accuracy.json",
        serde_json::to_string_pretty(&j).expect("json") + "\n",
    )?;
    write("accuracy.md", md.clone())?;
    Ok(md)
}
