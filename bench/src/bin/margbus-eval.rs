//! `margbus-eval --filter afcf-plus|afcf|fcf|ekf|vqf|… --input FILE.csv [--output EST.csv] [--json]
//! [--start-at S | --start-after-motion S] [--restart-every S]`
//!
//! Runs a filter over a recording in the `../shared/data` layout and prints BROAD's metrics;
//! with a crop or restarts, how fast it converged after a start in motion.

use clap::Parser;
use margbus_bench::{accuracy, eval, FilterKind};
use margbus_filters::afcf;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "margbus-eval",
    about = "Evaluate an attitude filter on a MARG recording"
)]
struct Cli {
    /// Which filter: margbus's (afcf-plus, afcf, fcf, ekf) or a peer (madgwick, mahony,
    /// fusion, vqf; with their defaults, the profile options do not apply to them).
    #[arg(long)]
    filter: String,
    /// Recording in the ../shared/data CSV layout.
    #[arg(long)]
    input: PathBuf,
    /// Write the estimate as t_s,qw,qx,qy,qz (sensor → ENU), one row per input row.
    #[arg(long)]
    output: Option<PathBuf>,
    /// Print the figures as one JSON object.
    #[arg(long)]
    json: bool,
    /// AFCF/FCF parameter profile.
    #[arg(long, value_enum, default_value_t = Profile::Default)]
    profile: Profile,
    /// Override the AFCF/FCF accelerometer gain per sample at dt_ref (0 < mu <= 1).
    #[arg(long)]
    mu_a0: Option<f64>,
    /// Override the AFCF/FCF magnetometer gain per sample at dt_ref (0 < mu <= 1).
    #[arg(long)]
    mu_m0: Option<f64>,
    #[command(flatten)]
    start: eval::StartArgs,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum Profile {
    /// margbus's defaults, chosen on real data (rate-independent).
    Default,
    /// SPEC §7: 0.01/0.01 at 100 Hz, scaled with dt.
    Spec,
    /// The paper literally: per-sample 0.01/0.01 at any rate.
    Paper,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let mut ap = match cli.profile {
        Profile::Default => afcf::Params::default(),
        Profile::Spec => afcf::Params::spec(),
        Profile::Paper => afcf::Params::paper(),
    };
    if let Some(v) = cli.mu_a0 {
        ap.mu_a0 = v;
    }
    if let Some(v) = cli.mu_m0 {
        ap.mu_m0 = v;
    }
    let start = eval::Start::from(cli.start);
    if let Err(e) = start.validate() {
        eprintln!("margbus-eval: {e}");
        return ExitCode::from(2);
    }
    let rec = match margbus_publisher::read_recording(&cli.input) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("margbus-eval: {e}");
            return ExitCode::from(2);
        }
    };
    // the profile and the gain options are AFCF's (and FCF's) parameters
    let built = match FilterKind::named(&cli.filter) {
        Some(kind) if kind.entry().table == "afcf" => {
            kind.build_with(&ap).map_err(margbus_bench::Error::source)
        }
        Some(kind) => Ok(kind.build()),
        None => accuracy::build(&cli.filter, accuracy::period(&rec)),
    };
    let mut filter = match built {
        Ok(f) => f,
        Err(e) => {
            eprintln!("margbus-eval: {e}");
            return ExitCode::from(2);
        }
    };
    let (report, q, rec) = match eval::evaluate_from(filter.as_mut(), &rec, &start) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("margbus-eval: {e}");
            return ExitCode::from(2);
        }
    };
    if let Some(path) = &cli.output {
        if let Err(e) = eval::write_estimates(path, &rec, &q) {
            eprintln!("margbus-eval: cannot write {}: {e}", path.display());
            return ExitCode::from(1);
        }
    }
    if cli.json {
        let mut v = serde_json::to_value(&report).expect("report serialises");
        v["filter"] = cli.filter.clone().into();
        v["input"] = cli.input.display().to_string().into();
        println!("{v}");
    } else {
        let f = |x: f64| {
            if x.is_nan() {
                "n/a".to_string()
            } else {
                format!("{x:.3}°")
            }
        };
        println!("filter        {}", cli.filter);
        println!(
            "input         {} ({} samples)",
            cli.input.display(),
            report.samples
        );
        println!(
            "total RMSE    {}  (over {} samples with movement = 1)",
            f(report.total_rmse_deg),
            report.rmse_samples
        );
        println!("heading RMSE  {}", f(report.heading_rmse_deg));
        println!("incl. RMSE    {}", f(report.inclination_rmse_deg));
        println!(
            "first error   {}  (first sample with truth, t = {:.3} s)",
            f(report.first_error_deg),
            report.first_truth_s
        );
        match report.convergence_s {
            Some(t) => println!("convergence   {t:.3} s (< 3° until movement starts)"),
            None => println!("convergence   n/c"),
        }
        if start.is_in_flight() {
            let c = |x: Option<f64>| x.map_or("never".to_string(), |t| format!("{t:.2} s"));
            println!(
                "heading       within {}° after {} (and for {} s)",
                eval::HEADING_CONVERGED_DEG,
                c(report.heading_converged_s),
                eval::CONVERGED_HOLD_S
            );
            println!(
                "inclination   within {}° after {}",
                eval::INCLINATION_CONVERGED_DEG,
                c(report.inclination_converged_s)
            );
            let at: Vec<String> = eval::ERROR_AT_S
                .iter()
                .map(|t| {
                    let e = report.error_at_s.get(&format!("{t}")).copied().flatten();
                    format!("{t} s {}", e.map_or("n/a".into(), f))
                })
                .collect();
            println!("error at      {}", at.join(", "));
            if report.restarts > 0 {
                println!("restarts      {}", report.restarts);
            }
        }
    }
    if report.bad_outputs > 0 {
        eprintln!(
            "margbus-eval: {} non-finite or non-unit estimates",
            report.bad_outputs
        );
        return ExitCode::from(1);
    }
    ExitCode::SUCCESS
}
