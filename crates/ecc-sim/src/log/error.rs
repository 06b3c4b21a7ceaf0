//! The one error type of MCAP logging.

use std::fmt;
use std::io;
use std::path::PathBuf;

/// What went wrong while writing a log. Lower errors are wrapped (see
/// [`std::error::Error::source`]) and also summarized in the message.
#[derive(Debug)]
#[non_exhaustive]
pub enum LogError {
    /// A file-system operation failed.
    Io {
        /// What was being done (`"create temporary file"`, `"rename"`, …).
        op: &'static str,
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        source: io::Error,
    },
    /// The MCAP writer failed (this includes I/O errors of the underlying writer).
    Mcap {
        /// The file, when writing to one.
        path: Option<PathBuf>,
        /// The underlying error.
        source: mcap::McapError,
    },
    /// A message could not be serialized to JSON.
    Json {
        /// The topic.
        topic: String,
        /// The underlying error.
        source: serde_json::Error,
    },
    /// The destination path cannot name a file.
    InvalidPath {
        /// The path.
        path: PathBuf,
        /// Why.
        reason: &'static str,
    },
    /// The input is inconsistent (for example time-series columns of different lengths).
    InvalidInput(&'static str),
    /// [`crate::log::McapLogger::log_json`] on one of the fixed topics.
    ReservedTopic(String),
    /// Two outputs of one run name the same file ([`crate::output::check_distinct`]).
    Output(crate::output::OutputError),
}

impl From<crate::output::OutputError> for LogError {
    /// A path without a file name is [`LogError::InvalidPath`], a refused path or a failed
    /// write [`LogError::Io`] (with the I/O error kind), two outputs on one file
    /// [`LogError::Output`].
    fn from(e: crate::output::OutputError) -> Self {
        use crate::output::OutputError as O;
        match e {
            O::NoFileName { path } => LogError::InvalidPath {
                path,
                reason: "it does not end in a file name",
            },
            O::Refused { path, reason, kind } => LogError::Io {
                op: "write",
                path,
                source: io::Error::new(kind, reason),
            },
            O::Io { op, path, source } => LogError::Io { op, path, source },
            other @ O::SameFile { .. } => LogError::Output(other),
        }
    }
}

impl LogError {
    /// Attaches the file path to an MCAP error that has none.
    pub(crate) fn with_path(self, p: &std::path::Path) -> Self {
        match self {
            LogError::Mcap { path: None, source } => LogError::Mcap {
                path: Some(p.to_path_buf()),
                source,
            },
            other => other,
        }
    }
}

impl fmt::Display for LogError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LogError::Io { op, path, source } => {
                write!(f, "cannot {op} `{}`: {source}", path.display())
            }
            LogError::Mcap { path, source } => {
                match path {
                    Some(p) => write!(f, "writing MCAP file `{}` failed: {source}", p.display())?,
                    None => write!(f, "writing MCAP failed: {source}")?,
                }
                // mcap's I/O variant does not print its cause.
                if let mcap::McapError::Io(e) = source {
                    write!(f, ": {e}")?;
                }
                Ok(())
            }
            LogError::Json { topic, source } => {
                write!(f, "cannot serialize a message on `{topic}` to JSON: {source}")
            }
            LogError::InvalidPath { path, reason } => {
                write!(f, "invalid log path `{}`: {reason}", path.display())
            }
            LogError::InvalidInput(what) => write!(f, "invalid log input: {what}"),
            LogError::ReservedTopic(t) => {
                write!(f, "topic `{t}` is one of the fixed channels; use another name")
            }
            LogError::Output(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for LogError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            LogError::Io { source, .. } => Some(source),
            LogError::Mcap { source, .. } => Some(source),
            LogError::Json { source, .. } => Some(source),
            LogError::Output(e) => e.source(),
            _ => None,
        }
    }
}

impl From<mcap::McapError> for LogError {
    fn from(source: mcap::McapError) -> Self {
        LogError::Mcap { path: None, source }
    }
}
