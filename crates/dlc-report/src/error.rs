//! The crate's error type: everything that can go wrong when computing metrics or writing figures.

use std::path::PathBuf;

/// Errors of the report crate. Each variant carries the context needed to find the bad input.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// Two slices that must pair up element by element have different lengths.
    #[error("length mismatch: {left_name} has {left} entries but {right_name} has {right}")]
    LengthMismatch {
        /// Name of the first slice.
        left_name: &'static str,
        /// Its length.
        left: usize,
        /// Name of the second slice.
        right_name: &'static str,
        /// Its length.
        right: usize,
    },
    /// A label is not one of the classes 0 keep, 1 left, 2 right.
    #[error("invalid class {value} at index {index} of {what} (classes are 0 keep, 1 left, 2 right)")]
    InvalidClass {
        /// Which slice (`truth`, `pred`, ...).
        what: &'static str,
        /// Position of the bad label.
        index: usize,
        /// The label found.
        value: u8,
    },
    /// The input holds no cases where at least one is needed.
    #[error("no data: {0}")]
    Empty(String),
    /// An argument is out of range.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// Drawing a figure failed (font, backend or encoder).
    #[error("figure {}: {message}", path.display())]
    Plot {
        /// The file being written.
        path: PathBuf,
        /// What the plotting backend reported.
        message: String,
    },
    /// A store, model folder or labelling report could not be read (the message names it).
    #[error("{0}")]
    Source(String),
    /// Metrics could not be computed (labels that do not pair up, no cases).
    #[error(transparent)]
    Metrics(#[from] dlc_core::metrics::MetricsError),
    /// A file or directory written atomically failed.
    #[error(transparent)]
    Atomic(#[from] dlc_core::IoError),
    /// A file-system operation failed.
    #[error("{action} {}: {source}", path.display())]
    Io {
        /// What was being done (`creating directory`, `renaming`, ...).
        action: &'static str,
        /// The path involved.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
}

/// Result with [`ReportError`].
pub type Result<T> = std::result::Result<T, ReportError>;
