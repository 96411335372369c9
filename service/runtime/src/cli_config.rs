//! One TOML file per process, with the command line on top.
//!
//! `--config FILE` reads a TOML table whose keys are the process's own long flags (`rate_hz`
//! or `rate-hz`); a table named after a subcommand (`[sim]`, `[replay]`) holds that
//! subcommand's flags. A key the process does not know is refused, with the keys it does know.
//! Values go through the same parser as the command line, so a bad one is refused naming the
//! flag and the accepted values. Flags given on the command line win. `--print-config` prints
//! the effective configuration as TOML and exits.

use clap::parser::ValueSource;
use clap::{ArgMatches, Command, FromArgMatches};
use std::ffi::OsString;

const OWN: [&str; 3] = ["config", "print_config", "generate_docs"];

fn add_own_args(cmd: Command) -> Command {
    // `--rate-hz -5` reaches the flag's own check, which names the flag, rather than
    // clap's "unexpected argument '-5'"
    cmd.mut_args(|a| {
        if a.get_action().takes_values() {
            a.allow_negative_numbers(true)
        } else {
            a
        }
    })
    .arg(
        clap::Arg::new("config")
            .long("config")
            .value_name("FILE")
            .global(true)
            .help("Read settings from this TOML file (command-line flags override it)"),
    )
    .arg(
        clap::Arg::new("print_config")
            .long("print-config")
            .action(clap::ArgAction::SetTrue)
            .global(true)
            .help("Print the effective configuration as TOML and exit"),
    )
    .arg(
        // what the packages' manual pages and completions are made from (docs.rs)
        clap::Arg::new("generate_docs")
            .long("generate-docs")
            .value_name("DIR")
            .hide(true),
    )
}

fn long_names(cmd: &Command) -> Vec<String> {
    // (global own flags are propagated into subcommands; they are filtered out below)
    cmd.get_arguments()
        .filter_map(|a| a.get_long().map(str::to_string))
        .filter(|l| {
            l != "help"
                && l != "version"
                && !["config", "print-config", "generate-docs"].contains(&l.as_str())
        })
        .collect()
}

fn toml_value_args(key: &str, v: &toml::Value) -> Result<Vec<OsString>, String> {
    let flag = format!("--{key}");
    let scalar = |v: &toml::Value| -> Result<String, String> {
        match v {
            toml::Value::String(s) => Ok(s.clone()),
            toml::Value::Integer(i) => Ok(i.to_string()),
            toml::Value::Float(f) => Ok(f.to_string()),
            toml::Value::Boolean(b) => Ok(b.to_string()),
            other => Err(format!("key `{key}`: unsupported value {other}")),
        }
    };
    Ok(match v {
        toml::Value::Boolean(true) => vec![flag.into()],
        toml::Value::Boolean(false) => vec![],
        toml::Value::Array(a) => {
            let parts = a.iter().map(scalar).collect::<Result<Vec<_>, _>>()?;
            vec![format!("{flag}={}", parts.join(",")).into()]
        }
        // `--key=value`, so a negative number is a value, not a flag
        other => vec![format!("{flag}={}", scalar(other)?).into()],
    })
}

/// The flags a table adds, and the subcommand table it holds, if any.
type TableArgs = (Vec<OsString>, Option<(String, toml::Table)>);

/// Arguments from one TOML table for `cmd`, skipping the flags the command line already set.
fn table_args(
    cmd: &Command,
    table: &toml::Table,
    given: &[String],
    section: &str,
) -> Result<TableArgs, String> {
    let known = long_names(cmd);
    let subs: Vec<String> = cmd
        .get_subcommands()
        .map(|s| s.get_name().to_string())
        .collect();
    let mut args = Vec::new();
    let mut sub = None;
    for (k, v) in table {
        let key = k.replace('_', "-");
        if let (Some(name), toml::Value::Table(t)) = (subs.iter().find(|s| *s == k), v) {
            sub = Some((name.clone(), t.clone()));
            continue;
        }
        if !known.contains(&key) {
            return Err(format!(
                "unknown key `{k}`{section}; accepted keys: {}{}",
                known
                    .iter()
                    .map(|n| n.replace('-', "_"))
                    .collect::<Vec<_>>()
                    .join(", "),
                if subs.is_empty() {
                    String::new()
                } else {
                    format!(", and the tables [{}]", subs.join("], ["))
                }
            ));
        }
        if given.contains(&key) {
            continue;
        }
        args.extend(toml_value_args(&key, v)?);
    }
    Ok((args, sub))
}

fn given_on_cli(cmd: &Command, m: &ArgMatches) -> Vec<String> {
    cmd.get_arguments()
        .filter(|a| m.value_source(a.get_id().as_str()) == Some(ValueSource::CommandLine))
        .filter_map(|a| a.get_long().map(str::to_string))
        .collect()
}

fn print_toml(cmd: &Command, m: &ArgMatches, section: Option<&str>) {
    if let Some(s) = section {
        println!("\n[{s}]");
    }
    for a in cmd.get_arguments() {
        let id = a.get_id().as_str();
        if OWN.contains(&id) || id == "help" || id == "version" {
            continue;
        }
        if a.is_positional() {
            if let Some(v) = m.get_raw(id).and_then(|mut v| v.next()) {
                println!(
                    "# {id} = {:?}  (positional: give it on the command line)",
                    v.to_string_lossy()
                );
            }
            continue;
        }
        let key = a.get_long().unwrap_or(id).replace('-', "_");
        if matches!(a.get_action(), clap::ArgAction::SetTrue) {
            println!("{key} = {}", m.get_flag(id));
            continue;
        }
        let Some(vals) = m.get_raw(id) else { continue };
        let vals: Vec<String> = vals.map(|v| v.to_string_lossy().to_string()).collect();
        let fmt = |v: &String| {
            if v.parse::<f64>().is_ok() {
                v.clone()
            } else {
                format!("{v:?}")
            }
        };
        if vals.len() == 1
            && !matches!(a.get_num_args(), Some(r) if r.max_values() > 1)
            && a.get_value_delimiter().is_none()
        {
            println!("{key} = {}", fmt(&vals[0]));
        } else {
            println!(
                "{key} = [{}]",
                vals.iter().map(fmt).collect::<Vec<_>>().join(", ")
            );
        }
    }
    if let Some((name, sm)) = m.subcommand() {
        if let Some(sc) = cmd.find_subcommand(name) {
            print_toml(sc, sm, Some(name));
        }
    }
}

/// Parses the process's arguments with `--config` and `--print-config` handled. Exits with
/// code 2 (and a message naming the key) on a bad file, like clap does for a bad flag.
pub fn parse<T: clap::CommandFactory + FromArgMatches>() -> T {
    parse_from(std::env::args_os().collect())
}

/// [`parse`] on the given arguments (`argv[0]` is the program name).
///
/// It first installs the termination handlers ([`crate::catch_termination`]), so that a
/// SIGTERM during the set-up is seen by the loop rather than killing the process.
pub fn parse_from<T: clap::CommandFactory + FromArgMatches>(argv: Vec<OsString>) -> T {
    parse_with_matches(argv).0
}

/// [`parse_from`], with the matches the value was read from (the common flags by id).
pub(crate) fn parse_with_matches<T: clap::CommandFactory + FromArgMatches>(
    argv: Vec<OsString>,
) -> (T, clap::ArgMatches) {
    crate::catch_termination();
    match matches_of::<T>(argv) {
        Ok(t) => t,
        Err(e) => {
            let name = T::command().get_name().to_string();
            eprintln!("{name}: {e}");
            std::process::exit(2);
        }
    }
}

/// [`parse`] on explicit arguments (tests). `Err` carries the message.
pub fn try_parse<T: clap::CommandFactory + FromArgMatches>(
    argv: Vec<OsString>,
) -> Result<T, crate::Error> {
    matches_of(argv).map(|(t, _)| t)
}

fn matches_of<T: clap::CommandFactory + FromArgMatches>(
    argv: Vec<OsString>,
) -> Result<(T, clap::ArgMatches), crate::Error> {
    use crate::error::Error;
    let cmd = add_own_args(T::command());
    // first pass: only to find --config and what the command line sets; the subcommand may
    // still come from the file
    let first = cmd
        .clone()
        .subcommand_required(false)
        .arg_required_else_help(false)
        .try_get_matches_from(&argv)
        .unwrap_or_else(|e| e.exit());
    if let Some(dir) = first.get_one::<String>("generate_docs") {
        let cmd = T::command();
        let skip = |_: &Command| false;
        match crate::docs::write(cmd, std::path::Path::new(dir), skip) {
            Ok(files) => files.iter().for_each(|f| println!("{}", f.display())),
            Err(e) => return Err(Error::value("--generate-docs", dir, e)),
        }
        std::process::exit(0);
    }
    let mut argv = argv;
    if let Some(file) = first.get_one::<String>("config") {
        let text = std::fs::read_to_string(file).map_err(Error::reading(file))?;
        let table: toml::Table = text.parse().map_err(|e| Error::content(file, e))?;
        let given = given_on_cli(&cmd, &first);
        let (top, sub) =
            table_args(&cmd, &table, &given, "").map_err(|e| Error::content(file, e))?;
        // top-level flags go right after the program name, subcommand flags after its name
        let mut new: Vec<OsString> = vec![argv[0].clone()];
        new.extend(top);
        let cli_sub = first.subcommand_name().map(str::to_string);
        let rest: Vec<OsString> = argv[1..].to_vec();
        match (sub, cli_sub) {
            (Some((name, t)), None) => {
                new.extend(rest);
                new.push(name.clone().into());
                let sc = cmd.find_subcommand(&name).expect("listed");
                let (args, _) = table_args(sc, &t, &[], &format!(" in [{name}]"))
                    .map_err(|e| Error::content(file, e))?;
                new.extend(args);
            }
            (Some((name, t)), Some(cli)) if name == cli => {
                let sc = cmd.find_subcommand(&name).expect("listed");
                let sm = first.subcommand_matches(&name).expect("present");
                let given = given_on_cli(sc, sm);
                let pos = rest
                    .iter()
                    .position(|a| a.to_str() == Some(name.as_str()))
                    .expect("subcommand in argv");
                new.extend(rest[..=pos].iter().cloned());
                let (args, _) = table_args(sc, &t, &given, &format!(" in [{name}]"))
                    .map_err(|e| Error::content(file, e))?;
                new.extend(args);
                new.extend(rest[pos + 1..].iter().cloned());
            }
            _ => new.extend(rest),
        }
        argv = new;
    }
    let m = cmd
        .clone()
        .try_get_matches_from(&argv)
        .unwrap_or_else(|e| e.exit());
    if m.get_flag("print_config") {
        print_toml(&cmd, &m, None);
        std::process::exit(0);
    }
    let t = T::from_arg_matches(&m).map_err(|e| Error::value("the command line", "", e))?;
    Ok((t, m))
}
