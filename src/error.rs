//! One error type for the whole crate: every message is one line that names the
//! file and the line, column, parameter or key at fault.

use std::path::{Path, PathBuf};

/// Result alias used throughout gaitlab.
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Everything that can go wrong, with enough context to fix it.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be opened, read or written.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A file was read but its content is not what was expected.
    #[error("{}{}: {message}", path.display(), at_suffix(at))]
    Format {
        path: PathBuf,
        /// Where in the file: "line 7, column 3", "parameter FORCE_PLATFORM:TYPE", "key subject.mass_kg".
        at: String,
        message: String,
    },
    /// A setting or argument is out of range.
    #[error("invalid setting {name}: {message}")]
    Setting { name: String, message: String },
    /// A signal-processing step cannot be applied to the data given.
    #[error("signal: {0}")]
    Signal(String),
    /// The trial cannot be analysed (missing data, no cycle, ...).
    #[error("{0}")]
    Trial(String),
    /// A numerical method failed (no convergence, singular system).
    #[error("numerical: {0}")]
    Numerical(String),
    /// The run was cancelled by the user.
    #[error("cancelled")]
    Cancelled,
}

fn at_suffix(at: &str) -> String {
    if at.is_empty() {
        String::new()
    } else {
        format!(": {at}")
    }
}

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    /// A format error in `path` at a location such as "line 4, column 2".
    pub fn format(path: &Path, at: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Format {
            path: path.to_path_buf(),
            at: at.into(),
            message: message.into(),
        }
    }

    /// A setting error.
    pub fn setting(name: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Setting {
            name: name.into(),
            message: message.into(),
        }
    }
}
