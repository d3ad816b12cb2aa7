//! Error type of the store crate.

use std::path::PathBuf;

/// Errors raised while reading or writing a store.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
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
    /// A file written atomically failed.
    #[error(transparent)]
    Atomic(#[from] dlc_core::IoError),
    /// The manifest could not be read or written.
    #[error("manifest {path}: {message}")]
    Manifest {
        /// Path of the manifest.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Parquet encoding or decoding failed.
    #[error("parquet {path}: {source}")]
    Parquet {
        /// The file involved.
        path: PathBuf,
        /// The underlying error.
        source: parquet::errors::ParquetError,
    },
    /// Arrow failed (formatting, schema mismatch).
    #[error("arrow: {0}")]
    Arrow(#[from] arrow::error::ArrowError),
    /// Another process holds the store's write lock.
    #[error("store {} is being written by {holder}; wait for it to finish, or pass --wait", store.display())]
    Busy {
        /// The store directory.
        store: PathBuf,
        /// Who holds the lock (`process N (started T: command)`).
        holder: String,
    },
    /// The store holds no table of that name.
    #[error("store {store} has no table `{table}` (tables present: {present})")]
    NoSuchTable {
        /// The store directory.
        store: PathBuf,
        /// The table asked for.
        table: String,
        /// The tables that exist.
        present: String,
    },
    /// A commit of this run has failed, and later ones are not made ([`crate::OrderedCommits`]); that
    /// commit's own error is reported by [`crate::OrderedCommits::finish`].
    #[error("a commit of this run failed; later ones are not made")]
    EarlierCommitFailed,
    /// Another worker panicked while it held the store, so its state is unknown and nothing more is committed.
    #[error("the store was left unusable by a panic in another worker; nothing more is committed")]
    Poisoned,
}

impl StoreError {
    /// True when a file the manifest named is gone (a writer deleted it after a later commit): a reader
    /// should re-read the manifest and try once more.
    pub fn is_vanished_file(&self) -> bool {
        matches!(self, StoreError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound)
    }
}

/// Result with [`StoreError`].
pub type Result<T> = std::result::Result<T, StoreError>;

/// Shorthand to wrap an io error with its operation and path.
pub(crate) fn io(op: &'static str, path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> StoreError {
    let path = path.into();
    move |source| StoreError::Io { op, path, source }
}
