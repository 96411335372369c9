//! Why `margbus demo`, `margbus replay` or a command of the launcher could not do what it
//! was asked: a flag or file it refused, a child process that could not start, died or would
//! not stop, or what the domain left behind. Each names the flag, file or process.

use margbus_runtime::child::ChildError;
use std::path::PathBuf;
use std::process::ExitStatus;

#[derive(Debug)]
pub enum Error {
    /// A flag, file or service refused (the runtime's error names which).
    Refused(margbus_runtime::Error),
    /// A child could not start, did not become ready, failed or would not stop.
    Child(ChildError),
    /// A signal stopped the demo while `process` was starting.
    Signalled { signal: i32, starting: String },
    /// `process` exited while the run went on, with `status` (and no `--restart`).
    Died { process: String, status: ExitStatus },
    /// `margbus-<name>` is not installed beside this executable.
    NotInstalled { path: PathBuf, beside: PathBuf },
    /// The manual pages or completions could not be written.
    Docs(margbus_runtime::docs::DocsError),
    /// The run ended, and these went wrong on the way: the first is the run's own error,
    /// if it had one, the others come from stopping the processes and cleaning the domain.
    Several(Vec<Error>),
    /// The domain's iceoryx2 resources that were still there after every process exited.
    LeftBehind(Vec<PathBuf>),
}

impl Error {
    /// The exit code for this error: 2 for a flag or a file's content refused (as every
    /// margbus process exits on bad input), 1 for a run that failed.
    pub fn exit_code(&self) -> u8 {
        use margbus_runtime::Error as E;
        match self {
            Error::Refused(E::Value { .. } | E::Content { .. }) => 2,
            _ => 1,
        }
    }
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::Refused(e) => write!(f, "{e}"),
            Error::Child(e) => write!(f, "{e}"),
            Error::Signalled { signal, starting } => {
                write!(f, "stopped by signal {signal} while starting {starting}")
            }
            Error::Died { process, status } => write!(f, "{process} exited early with {status}"),
            Error::NotInstalled { path, beside } => {
                let name = path.file_name().unwrap_or_default().to_string_lossy();
                write!(
                    f,
                    "{} is not installed beside {} (build it: cargo build --release -p {name})",
                    path.display(),
                    beside.display()
                )
            }
            Error::Docs(e) => write!(f, "{e}"),
            Error::Several(all) => {
                let all: Vec<String> = all.iter().map(Error::to_string).collect();
                write!(f, "{}", all.join("; "))
            }
            Error::LeftBehind(paths) => {
                let paths: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
                write!(f, "iceoryx2 resources left behind: {}", paths.join(", "))
            }
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Refused(e) => Some(e),
            Error::Child(e) => Some(e),
            Error::Docs(e) => Some(e),
            _ => None,
        }
    }
}

impl From<margbus_runtime::Error> for Error {
    fn from(e: margbus_runtime::Error) -> Error {
        Error::Refused(e)
    }
}

impl From<ChildError> for Error {
    fn from(e: ChildError) -> Error {
        Error::Child(e)
    }
}

impl From<margbus_runtime::summary::SummaryError> for Error {
    fn from(e: margbus_runtime::summary::SummaryError) -> Error {
        Error::Refused(e.into())
    }
}
