//! The error of `ecc-controller`'s set-up: every variant is raised before any motor is enabled.

use std::path::PathBuf;

/// A configuration or set-up error: always before any motor is enabled. Each variant keeps the
/// typed error it came from ([`std::error::Error::source`]); `Display` is the one line printed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SetupError {
    /// A check of this program's own configuration (motor entries, duration, bus keys).
    #[error("{0}")]
    Config(String),
    /// The configuration file could not be read.
    #[error("{}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The configuration file is not valid TOML of this format (the message has the line).
    #[error("{}: {source}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's error.
        #[source]
        source: toml::de::Error,
    },
    /// The `[walker]` section.
    #[error(transparent)]
    Walker(#[from] crate::walker::WalkerConfigError),
    /// The walker's model parameters.
    #[error("walker.model: {0}")]
    Model(#[source] ecc_core::error::ParamError),
    /// The `[virtual_robot]` section.
    #[error("virtual_robot: {0}")]
    VirtualRobotConfig(#[from] crate::virtual_robot::ConfigError),
    /// The virtual robot could not start.
    #[error("virtual robot: {0}")]
    VirtualRobot(#[from] crate::virtual_robot::VirtualRobotError),
    /// The CAN bus could not be opened.
    #[error(transparent)]
    Transport(#[from] crate::transport::TransportError),
    /// The MIT-mode motors' driver.
    #[error(transparent)]
    Mit(#[from] crate::driver::mit::MitError<crate::transport::TransportError>),
    /// The DYNAMIXEL driver.
    #[error(transparent)]
    Dynamixel(#[from] crate::driver::dynamixel::DynamixelError),
    /// The log could not be started.
    #[error("log: {0}")]
    Log(#[from] ecc_sim::log::LogError),
    /// The live view's address could not be served.
    #[error(transparent)]
    Live(#[from] ecc_sim::log::live::LiveError),
}

pub(crate) fn err(msg: impl Into<String>) -> SetupError {
    SetupError::Config(msg.into())
}
