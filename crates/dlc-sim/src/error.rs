//! The crate's error type: every failure names the file, path or config key it concerns.

use std::path::PathBuf;

/// Errors of the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The TOML text could not be parsed or does not match the config schema.
    #[error("invalid simulator config: {message}")]
    ConfigParse {
        /// What the parser said (it names the key or line).
        message: String,
    },
    /// A config value is out of range or not finite.
    #[error("invalid simulator config value `{key}`: {message}")]
    ConfigValue {
        /// Dotted path of the offending key, e.g. `car.time_gap_s.sd`.
        key: String,
        /// What is wrong with it.
        message: String,
    },
    /// Reading or writing a file failed.
    #[error("I/O error on {}: {source}", path.display())]
    Io {
        /// The file or directory concerned.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Writing a file atomically failed.
    #[error(transparent)]
    Atomic(#[from] dlc_core::IoError),
    /// Serialising `simulation.json` failed.
    #[error("cannot serialise {}: {source}", path.display())]
    Json {
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        source: serde_json::Error,
    },
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, SimError>;

impl SimError {
    /// Shorthand for a [`SimError::ConfigValue`].
    pub(crate) fn value(key: impl Into<String>, message: impl Into<String>) -> Self {
        SimError::ConfigValue { key: key.into(), message: message.into() }
    }

    /// Shorthand for a [`SimError::Io`].
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        SimError::Io { path: path.into(), source }
    }
}
