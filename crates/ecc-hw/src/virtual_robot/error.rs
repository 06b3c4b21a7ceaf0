//! Why a virtual-robot configuration was refused, and why the robot could not start. A leaf
//! module: every part that checks its own section (the faults, the servos, the plant) names its
//! errors here without importing the configuration that contains it.

use std::io;
use std::path::PathBuf;

use ecc_core::error::ParamError;

/// Why a configuration was refused. Each variant keeps its cause ([`std::error::Error::source`]).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// The file could not be read.
    #[error("virtual robot config {}: {source}", path.display())]
    Io {
        /// The path.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: io::Error,
    },
    /// TOML syntax, an unknown key, a wrong type or length (the message names the key and, read
    /// from a file, its line).
    #[error("virtual robot config: {0}")]
    Parse(#[from] toml::de::Error),
    /// A value out of range.
    #[error("virtual robot config `{field}`: {message}")]
    Invalid {
        /// The dotted key, e.g. `feet.inertia`.
        field: String,
        /// What is wrong.
        message: String,
    },
    /// The machine the settings make is not a valid compass biped (after mismatch and feet).
    #[error("virtual robot config `{field}`: {source}")]
    Param {
        /// The dotted key, e.g. `plant.a`.
        field: String,
        /// The parameter check that failed.
        #[source]
        source: ParamError,
    },
}

impl ConfigError {
    pub(crate) fn invalid(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self::Invalid {
            field: field.into(),
            message: message.into(),
        }
    }

    /// A failed check of the derived plant's parameters, named `plant.<field>`.
    pub(crate) fn plant(source: ParamError) -> Self {
        Self::Param {
            field: format!("plant.{}", source.field),
            source,
        }
    }

    /// The dotted key of an [`ConfigError::Invalid`] or [`ConfigError::Param`] error.
    pub fn field(&self) -> Option<&str> {
        match self {
            Self::Invalid { field, .. } | Self::Param { field, .. } => Some(field),
            _ => None,
        }
    }
}

/// Why the robot could not start.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum VirtualRobotError {
    /// The configuration was refused.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The pty or a thread could not be had.
    #[error("virtual robot: {what}: {source}")]
    Io {
        /// What was being done.
        what: &'static str,
        /// The OS error.
        #[source]
        source: io::Error,
    },
}
