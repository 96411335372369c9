//! Manual pages and shell completions generated from a process's clap definition, so they
//! never drift from `--help`: `<name>.1`, `<name>-<subcommand>.1` for each visible
//! subcommand, and bash, zsh and fish completions. The packages ship what this writes
//! (`margbus generate-docs DIR`; a bridge's `margbus-<bridge> --generate-docs DIR`).

use clap::Command;
use clap_complete::Shell;
use std::path::{Path, PathBuf};

/// An error writing a page or a completion: the file and what went wrong.
#[derive(Debug)]
pub struct DocsError {
    /// The file being written.
    pub path: PathBuf,
    /// The underlying error.
    pub source: std::io::Error,
}

impl std::fmt::Display for DocsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.source)
    }
}

impl std::error::Error for DocsError {}

/// Writes the pages and completions of `cmd` into `dir`; subcommands for which `skip` is
/// true get no page of their own. Returns the files written.
pub fn write(
    cmd: Command,
    dir: &Path,
    skip: impl Fn(&Command) -> bool,
) -> Result<Vec<PathBuf>, DocsError> {
    let err = |path: &Path| {
        let path = path.to_path_buf();
        move |source| DocsError { path, source }
    };
    std::fs::create_dir_all(dir).map_err(err(dir))?;
    let mut top = cmd;
    top.build();
    let name = top.get_name().to_string();
    let mut written = Vec::new();
    let mut page = |cmd: Command, file: String| -> Result<(), DocsError> {
        let p = dir.join(file);
        let mut out = Vec::new();
        clap_mangen::Man::new(cmd)
            .render(&mut out)
            .map_err(err(&p))?;
        std::fs::write(&p, out).map_err(err(&p))?;
        written.push(p);
        Ok(())
    };
    page(top.clone(), format!("{name}.1"))?;
    let described = |c: &&Command| !c.is_hide_set() && c.get_name() != "help" && !skip(c);
    for sc in top.get_subcommands().filter(described) {
        let sub = format!("{name}-{}", sc.get_name());
        page(sc.clone().name(sub.clone()), format!("{sub}.1"))?;
    }
    for shell in [Shell::Bash, Shell::Zsh, Shell::Fish] {
        let p = clap_complete::generate_to(shell, &mut top, &name, dir).map_err(err(dir))?;
        written.push(p);
    }
    Ok(written)
}
