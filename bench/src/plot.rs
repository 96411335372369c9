//! The percentile plot of `margbus-bench latency` (`latency.svg`): HdrHistogram's classic
//! view, latency against `1/(1-percentile)` on log axes, one curve per stage and run, read
//! back from the `.hgrm` files the processes wrote. SVG: the viewer renders the labels, so
//! no font is read (plotters' own estimate lays them out) and no image codec is built.

use crate::Error;
use plotters::prelude::*;
use serde_json::Value;
use std::path::Path;

/// `(1/(1-p), µs)` points of an `.hgrm` file (HdrHistogram percentile-distribution text).
pub fn read_hgrm(path: &Path) -> std::io::Result<Vec<(f64, f64)>> {
    let t = std::fs::read_to_string(path)?;
    Ok(t.lines()
        .filter_map(|l| {
            let c: Vec<&str> = l.split_whitespace().collect();
            if c.len() != 4 {
                return None;
            }
            let v: f64 = c[0].parse().ok()?;
            let p: f64 = c[1].parse().ok()?;
            (p < 1.0).then(|| (1.0 / (1.0 - p), v))
        })
        .collect())
}

/// For `map_err`: drawing into `svg` failed.
fn drawing<E: std::fmt::Display>(svg: &Path) -> impl Fn(E) -> Error + '_ {
    move |e| Error::writing(svg)(std::io::Error::other(e.to_string()))
}

/// Draws every run's hop, wake and end-to-end curves into `svg`.
pub fn percentile_plot(dir: &Path, results: &Value, svg: &Path) -> Result<(), Error> {
    let mut series: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for run in results["runs"].as_array().into_iter().flatten() {
        let d = dir.join(run["dir"].as_str().unwrap_or(""));
        let label = format!(
            "{} {}",
            run["transport"].as_str().unwrap_or(""),
            run["mode"].as_str().unwrap_or("")
        );
        // the estimator's files carry its filter's name (every run uses the default)
        let est = margbus_estimator::FilterKind::default().name();
        for (file, what) in [
            (
                "timer_wake_lateness.hgrm".to_string(),
                "wake lateness (floor)",
            ),
            (
                format!("{est}_timer_wake_lateness.hgrm"),
                "estimator wake lateness",
            ),
            (
                format!("{est}_hybrid_wake_lateness.hgrm"),
                "estimator wake lateness",
            ),
            (format!("{est}_publish_to_estimator_receive.hgrm"), "hop"),
            ("end_to_end.hgrm".to_string(), "end to end"),
        ] {
            if let Ok(pts) = read_hgrm(&d.join(&file)) {
                if !pts.is_empty() {
                    let name = if run["mode"] == "floor" {
                        "floor: clock_nanosleep wake lateness".to_string()
                    } else {
                        format!("{label}: {what}")
                    };
                    series.push((name, pts));
                }
            }
        }
    }
    if series.is_empty() {
        return Err(Error::content(dir, "no .hgrm files to plot"));
    }
    let xmax = series
        .iter()
        .flat_map(|(_, p)| p.iter().map(|q| q.0))
        .fold(10.0, f64::max);
    let ymax = series
        .iter()
        .flat_map(|(_, p)| p.iter().map(|q| q.1))
        .fold(1.0, f64::max);
    let root = SVGBackend::new(svg, (1400, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(drawing(svg))?;
    let mut chart = ChartBuilder::on(&root)
        .caption("margbus latency by percentile (2 kHz)", ("sans-serif", 28))
        .margin(20)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d((1.0..xmax * 1.5).log_scale(), (0.1..ymax * 2.0).log_scale())
        .map_err(drawing(svg))?;
    chart
        .configure_mesh()
        .x_desc("1/(1-percentile)   (10 = p90, 100 = p99, 1000 = p99.9)")
        .y_desc("latency, µs")
        .label_style(("sans-serif", 16))
        .draw()
        .map_err(drawing(svg))?;
    for (i, (name, pts)) in series.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))
            .map_err(drawing(svg))?
            .label(name.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(3))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(drawing(svg))?;
    root.present().map_err(drawing(svg))
}
