//! One TOML file per process, the command line on top.

use clap::{Parser, Subcommand};
use margbus_runtime::cli_config::try_parse;
use std::ffi::OsString;

#[derive(Parser, Debug, PartialEq)]
#[command(name = "proc")]
struct Cli {
    #[arg(long, default_value = "margbus")]
    domain: String,
    #[arg(long, default_value_t = 2000.0)]
    rate_hz: f64,
    #[arg(long)]
    mlockall: bool,
    #[arg(long, value_delimiter = ',', default_value = "afcf")]
    attitude: Vec<String>,
    #[command(subcommand)]
    source: Option<Source>,
}

#[derive(Subcommand, Debug, PartialEq)]
enum Source {
    Sim {
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
}

/// A config file in the temporary directory, removed when dropped; derefs to its path.
struct File(String);

impl std::ops::Deref for File {
    type Target = str;
    fn deref(&self) -> &str {
        &self.0
    }
}

impl Drop for File {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn file(name: &str, text: &str) -> File {
    let p = std::env::temp_dir().join(format!("margbus-cfg-{}-{name}.toml", std::process::id()));
    std::fs::write(&p, text).unwrap();
    File(p.display().to_string())
}

fn args(a: &[&str]) -> Vec<OsString> {
    std::iter::once("proc")
        .chain(a.iter().copied())
        .map(OsString::from)
        .collect()
}

#[test]
fn the_file_sets_values_and_the_command_line_wins() {
    let f = file(
        "a",
        "rate_hz = 500\nmlockall = true\nattitude = [\"afcf\", \"ekf\"]\ndomain = \"fromfile\"\n",
    );
    let c: Cli = try_parse(args(&["--config", &f, "--domain", "cli"])).unwrap();
    assert_eq!(c.rate_hz, 500.0);
    assert!(c.mlockall);
    assert_eq!(c.attitude, ["afcf", "ekf"]);
    assert_eq!(c.domain, "cli");
}

#[test]
fn an_unknown_key_is_refused_by_name() {
    let f = file("b", "rate = 5\n");
    let e = try_parse::<Cli>(args(&["--config", &f]))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("unknown key `rate`") && e.contains("rate_hz"),
        "{e}"
    );
}

#[test]
fn a_subcommand_table_supplies_the_subcommand_and_its_flags() {
    let f = file("c", "[sim]\nseed = 7\n");
    let c: Cli = try_parse(args(&["--config", &f])).unwrap();
    assert_eq!(c.source, Some(Source::Sim { seed: 7 }));
    let c: Cli = try_parse(args(&["--config", &f, "sim", "--seed", "9"])).unwrap();
    assert_eq!(c.source, Some(Source::Sim { seed: 9 }));
    let f = file("d", "[sim]\nsed = 7\n");
    let e = try_parse::<Cli>(args(&["--config", &f]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown key `sed` in [sim]"), "{e}");
}

#[test]
fn a_missing_or_malformed_file_says_so() {
    let e = try_parse::<Cli>(args(&["--config", "/nonexistent.toml"]))
        .unwrap_err()
        .to_string();
    assert!(e.contains("cannot read /nonexistent.toml"), "{e}");
    let f = file("e", "rate_hz = \n");
    assert!(try_parse::<Cli>(args(&["--config", &f])).is_err());
}
