//! The filters a margbus estimator can run: the registry, made from the filter crate's list
//! (`margbus_filters::with_filters!`). Adding a filter is its module in `margbus-filters`
//! and one line in that list; the estimator's `--filter`, the parameters file,
//! `margbus-eval` and the benchmarks all take their names from here.
//!
//! The parameters file has one table per filter (`[<table>]`, keys as the filter's
//! `Params`, missing keys at their defaults); each table is checked by building its filter,
//! so a filter validates its own parameters, and a table no filter reads is refused.

use margbus_filters::{AttitudeFilter, ParamError};
use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// A running filter.
pub type BoxedFilter = Box<dyn AttitudeFilter + Send>;

/// One filter margbus can run.
pub struct Entry {
    /// Its `--filter` name, and its service's (`margbus/attitude/<name>`) by default.
    pub name: &'static str,
    /// What it is (`--help`).
    pub about: &'static str,
    /// Its table in the parameters file (several filters may share one).
    pub table: &'static str,
    /// The filter from its table (`None`: every parameter at its default).
    pub build: fn(Option<&toml::Value>) -> Result<BoxedFilter, TableError>,
}

/// One [`Entry`] per filter of `margbus_filters::with_filters!`.
macro_rules! entries {
    ($($name:literal, $about:literal, $table:literal, $params:ty, $build:expr;)*) => {
        &[$(Entry {
            name: $name,
            about: $about,
            table: $table,
            build: |t| boxed(($build)(params::<$params>(t)?)),
        },)*]
    };
}

/// Every filter, the default first (the filter crate's list).
pub static REGISTRY: &[Entry] = margbus_filters::with_filters!(entries);

/// A table's keys as the filter's parameters (defaults without a table).
fn params<P: DeserializeOwned + Default>(table: Option<&toml::Value>) -> Result<P, TableError> {
    match table {
        None => Ok(P::default()),
        Some(t) => t
            .clone()
            .try_into()
            .map_err(|e| TableError::Keys(Box::new(e))),
    }
}

fn boxed<F: AttitudeFilter + Send + 'static>(
    f: Result<F, ParamError>,
) -> Result<BoxedFilter, TableError> {
    Ok(Box::new(f.map_err(TableError::Value)?))
}

/// Why a table does not build its filter.
#[derive(Debug)]
pub enum TableError {
    /// A key the filter does not have, or a value of the wrong type.
    Keys(Box<toml::de::Error>),
    /// A value out of its range.
    Value(ParamError),
}

impl std::error::Error for TableError {}

impl std::fmt::Display for TableError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TableError::Keys(e) => write!(f, "{e}"),
            TableError::Value(e) => write!(f, "{e}"),
        }
    }
}

/// Why a parameters file was refused; each names the file and the table.
#[derive(Debug)]
pub enum ParamsError {
    Read {
        path: PathBuf,
        error: std::io::Error,
    },
    Toml {
        path: PathBuf,
        error: Box<toml::de::Error>,
    },
    /// A table no registered filter reads.
    UnknownTable { path: PathBuf, table: String },
    Table {
        path: Option<PathBuf>,
        table: &'static str,
        error: TableError,
    },
}

impl std::fmt::Display for ParamsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ParamsError::Read { path, error } => {
                write!(f, "cannot read {}: {error}", path.display())
            }
            ParamsError::Toml { path, error } => write!(f, "{}: {error}", path.display()),
            ParamsError::UnknownTable { path, table } => write!(
                f,
                "{}: [{table}] is no filter's table; the tables are {}",
                path.display(),
                tables().collect::<Vec<_>>().join(", ")
            ),
            ParamsError::Table { path, table, error } => {
                if let Some(p) = path {
                    write!(f, "{}: ", p.display())?;
                }
                match error {
                    TableError::Keys(e) => write!(f, "[{table}]: {e}"),
                    TableError::Value(e) => write!(f, "[{table}] {e}"),
                }
            }
        }
    }
}

impl std::error::Error for ParamsError {}

/// The tables of the parameters file, each once.
fn tables() -> impl Iterator<Item = &'static str> {
    REGISTRY
        .iter()
        .enumerate()
        .filter(|(i, e)| REGISTRY[..*i].iter().all(|o| o.table != e.table))
        .map(|(_, e)| e.table)
}

/// A registered filter, by name.
#[derive(Clone, Copy)]
pub struct FilterKind(&'static Entry);

impl Default for FilterKind {
    /// `afcf-plus`: on real data (BROAD) it is 4× more accurate than `afcf` (README).
    fn default() -> Self {
        FilterKind(&REGISTRY[0])
    }
}

impl PartialEq for FilterKind {
    fn eq(&self, other: &Self) -> bool {
        self.0.name == other.0.name
    }
}

impl Eq for FilterKind {}

impl std::fmt::Debug for FilterKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.0.name)
    }
}

impl FilterKind {
    /// Every registered filter.
    pub fn all() -> impl Iterator<Item = FilterKind> {
        REGISTRY.iter().map(FilterKind)
    }

    /// The filter registered as `name`.
    pub fn named(name: &str) -> Option<FilterKind> {
        FilterKind::all().find(|k| k.name() == name)
    }

    pub fn name(self) -> &'static str {
        self.0.name
    }

    pub fn entry(self) -> &'static Entry {
        self.0
    }

    /// The filter with its default parameters.
    pub fn build(self) -> BoxedFilter {
        (self.0.build)(None).expect("default parameters are valid")
    }

    /// The filter with `params` as its table (a filter's `Params`, or any struct with its
    /// keys), for the tools that set parameters in code.
    pub fn build_with(self, params: &impl serde::Serialize) -> Result<BoxedFilter, TableError> {
        let table = toml::Value::try_from(params)
            .map_err(|e| TableError::Keys(Box::new(serde::de::Error::custom(e))))?;
        (self.0.build)(Some(&table))
    }

    /// The filter with the parameters of `file`'s table (defaults without one).
    pub fn build_from(self, file: &ParamsFile) -> Result<BoxedFilter, ParamsError> {
        let table = self.0.table;
        (self.0.build)(file.tables.get(table)).map_err(|error| ParamsError::Table {
            path: file.path.clone(),
            table,
            error,
        })
    }

    /// clap's parser for `--filter`: the registered names, each with its description.
    pub fn parser() -> impl clap::builder::TypedValueParser<Value = FilterKind> {
        use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
        PossibleValuesParser::new(
            REGISTRY
                .iter()
                .map(|e| PossibleValue::new(e.name).help(e.about)),
        )
        .map(|name| FilterKind::named(&name).expect("a registered name"))
    }
}

/// A parameters file, every table checked.
#[derive(Default)]
pub struct ParamsFile {
    path: Option<PathBuf>,
    tables: toml::Table,
}

impl ParamsFile {
    /// Reads `path` and checks every table by building its filters: a bad value is an error
    /// whichever filter runs today.
    pub fn load(path: &Path) -> Result<ParamsFile, ParamsError> {
        let text = std::fs::read_to_string(path).map_err(|error| ParamsError::Read {
            path: path.into(),
            error,
        })?;
        let file = ParamsFile {
            path: Some(path.into()),
            tables: toml::from_str(&text).map_err(|error| ParamsError::Toml {
                path: path.into(),
                error: Box::new(error),
            })?,
        };
        if let Some(t) = file
            .tables
            .keys()
            .find(|t| !tables().any(|k| k == t.as_str()))
        {
            return Err(ParamsError::UnknownTable {
                path: path.into(),
                table: t.clone(),
            });
        }
        for k in FilterKind::all() {
            k.build_from(&file)?;
        }
        Ok(file)
    }
}
