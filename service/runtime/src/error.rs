//! The errors of margbus's library functions as values a caller can match on. Each one names
//! what it is about: the file (and whether reading, writing or creating it failed), or the
//! argument, key or field and the value refused. `Display` is the one line a process prints
//! before it exits 2.
//!
//! A process's `run` returns this type too ([`crate::process::main`] prints it);
//! `From<Error> for String` is for the callers that still report a `String`.

use std::path::{Path, PathBuf};

/// What was being done to a file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    Read,
    Write,
    Create,
}

/// A refused file, content or value.
#[derive(Debug)]
pub enum Error {
    /// `path` could not be read, written or created.
    File {
        path: PathBuf,
        action: Action,
        error: std::io::Error,
    },
    /// `path` was read, but what it holds is refused: `why`.
    Content { path: PathBuf, why: String },
    /// `what` (an argument, a configuration key, a record's field) `value` is refused: `why`.
    Value {
        what: String,
        value: String,
        why: String,
    },
    /// A topic or the domain could not be opened (the message names which, and why).
    Service(margbus_msg::OpenError),
    /// A summary file could not be read or written (it names the file).
    Summary(crate::summary::SummaryError),
    /// The process's work ended before it was done: `why` (interrupted, timed out, and
    /// what was missing).
    Unfinished(String),
    /// A child process could not start, did not get ready, failed or would not stop.
    Child(crate::child::ChildError),
    /// The error of a layer below (a recording's reader, the flight log's), which names
    /// its file itself.
    Source(Box<dyn std::error::Error + Send + Sync>),
}

impl From<crate::child::ChildError> for Error {
    fn from(e: crate::child::ChildError) -> Error {
        Error::Child(e)
    }
}

impl From<margbus_msg::OpenError> for Error {
    fn from(e: margbus_msg::OpenError) -> Error {
        Error::Service(e)
    }
}

impl From<crate::summary::SummaryError> for Error {
    fn from(e: crate::summary::SummaryError) -> Error {
        Error::Summary(e)
    }
}

impl Error {
    pub fn file(path: impl Into<PathBuf>, action: Action, error: std::io::Error) -> Error {
        Error::File {
            path: path.into(),
            action,
            error,
        }
    }

    pub fn content(path: impl Into<PathBuf>, why: impl ToString) -> Error {
        Error::Content {
            path: path.into(),
            why: why.to_string(),
        }
    }

    /// For `map_err`: reading `path` failed (the path is copied only when it did).
    pub fn reading<P: AsRef<Path>>(path: P) -> impl FnOnce(std::io::Error) -> Error {
        move |e| Error::file(path.as_ref(), Action::Read, e)
    }

    /// For `map_err`: writing `path` failed.
    pub fn writing<P: AsRef<Path>>(path: P) -> impl FnOnce(std::io::Error) -> Error {
        move |e| Error::file(path.as_ref(), Action::Write, e)
    }

    /// For `map_err`: creating `path` (a directory, a socket, a file) failed.
    pub fn creating<P: AsRef<Path>>(path: P) -> impl FnOnce(std::io::Error) -> Error {
        move |e| Error::file(path.as_ref(), Action::Create, e)
    }

    /// The work ended before it was done: `why`.
    pub fn unfinished(why: impl ToString) -> Error {
        Error::Unfinished(why.to_string())
    }

    /// A layer below's error, which names what it is about itself.
    pub fn source(e: impl std::error::Error + Send + Sync + 'static) -> Error {
        Error::Source(Box::new(e))
    }

    pub fn value(what: impl ToString, value: impl ToString, why: impl ToString) -> Error {
        Error::Value {
            what: what.to_string(),
            value: value.to_string(),
            why: why.to_string(),
        }
    }
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::File {
                path,
                action,
                error,
            } => {
                let verb = match action {
                    Action::Read => "read",
                    Action::Write => "write",
                    Action::Create => "create",
                };
                write!(f, "cannot {verb} {}: {error}", path.display())
            }
            Error::Content { path, why } => write!(f, "{}: {why}", path.display()),
            Error::Value { what, value, why } if value.is_empty() => write!(f, "{what}: {why}"),
            Error::Value { what, value, why } => write!(f, "{what} {value}: {why}"),
            Error::Service(e) => write!(f, "{e}"),
            Error::Summary(e) => write!(f, "{e}"),
            Error::Unfinished(why) => write!(f, "{why}"),
            Error::Child(e) => write!(f, "{e}"),
            Error::Source(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::File { error, .. } => Some(error),
            Error::Service(e) => Some(e),
            Error::Summary(e) => Some(e),
            Error::Child(e) => Some(e),
            Error::Source(e) => Some(&**e),
            _ => None,
        }
    }
}

impl From<Error> for String {
    fn from(e: Error) -> String {
        e.to_string()
    }
}
