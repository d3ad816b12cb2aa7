//! Error type of the model crate: bad configs, shape mismatches, fitting failures and model-directory I/O.

use std::path::PathBuf;

/// Errors raised while fitting, predicting, saving or loading a model.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A configuration key has a bad value.
    #[error("model config: `{key}` {message}")]
    Config {
        /// The key, e.g. `dsa.epochs`.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// The input data are unusable (empty, wrong lengths, one class only, ...).
    #[error("model input: {0}")]
    Input(String),
    /// A model library failed to fit or predict.
    #[error("{model}: {message}")]
    Fit {
        /// The model.
        model: String,
        /// What the library said.
        message: String,
    },
    /// A filesystem operation failed.
    #[error("{op} {path}: {source}")]
    Io {
        /// What was being done.
        op: &'static str,
        /// The path involved.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A file or directory written atomically failed.
    #[error(transparent)]
    Atomic(#[from] dlc_core::IoError),
    /// A model directory is malformed (missing file, bad JSON, unknown kind).
    #[error("model directory {path}: {message}")]
    ModelDir {
        /// The directory.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The store failed.
    #[error(transparent)]
    Store(#[from] dlc_store::StoreError),
    /// Arrow failed while building the predictions batch.
    #[error("arrow: {0}")]
    Arrow(#[from] arrow::error::ArrowError),
}

/// Result with [`ModelError`].
pub type Result<T> = std::result::Result<T, ModelError>;

/// Shorthand to wrap an io error with its operation and path.
pub(crate) fn io(op: &'static str, path: &std::path::Path) -> impl FnOnce(std::io::Error) -> ModelError {
    let path = path.to_path_buf();
    move |source| ModelError::Io { op, path, source }
}
