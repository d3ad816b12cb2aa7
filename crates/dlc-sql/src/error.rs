//! Error type of the SQL crate.

use std::path::PathBuf;

use datafusion::error::DataFusionError;

/// Errors raised while querying or exporting a store.
#[derive(Debug, thiserror::Error)]
pub enum SqlError {
    /// The store could not be opened or read.
    #[error(transparent)]
    Store(#[from] dlc_store::StoreError),
    /// DataFusion failed to plan or run the query.
    #[error("sql: {0}")]
    Sql(DataFusionError),
    /// The query needed more memory than the pool allows (sorts and aggregations spill to disk first).
    #[error(
        "the query needs more memory than the limit of {limit} (--memory-limit): {message}; raise the limit \
         or narrow the query (fewer columns, a WHERE clause, LIMIT)"
    )]
    MemoryLimit {
        /// The limit, human-readable.
        limit: String,
        /// DataFusion's message.
        message: String,
    },
    /// Arrow failed (formatting, schema mismatch).
    #[error("arrow: {0}")]
    Arrow(#[from] arrow::error::ArrowError),
    /// Parquet encoding failed.
    #[error("parquet {path}: {source}")]
    Parquet {
        /// The file involved.
        path: PathBuf,
        /// The underlying error.
        source: parquet::errors::ParquetError,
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
    /// Writing the query output failed.
    #[error("write output: {0}")]
    Output(std::io::Error),
    /// The async runtime could not be started.
    #[error("start the query runtime: {0}")]
    Runtime(std::io::Error),
    /// A column cannot be written in the chosen export format.
    #[error("column `{column}` ({data_type}) cannot be exported as {format}: {reason}")]
    Unsupported {
        /// Column name.
        column: String,
        /// Its Arrow type.
        data_type: String,
        /// The export format.
        format: &'static str,
        /// Why, and what to do instead.
        reason: String,
    },
    /// A bad argument (table name, memory size).
    #[error("{0}")]
    Argument(String),
}

/// Result with [`SqlError`].
pub type Result<T> = std::result::Result<T, SqlError>;

impl From<DataFusionError> for SqlError {
    fn from(e: DataFusionError) -> Self {
        SqlError::Sql(e)
    }
}

/// Shorthand to wrap an io error with its operation and path.
pub(crate) fn io(op: &'static str, path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> SqlError {
    let path = path.into();
    move |source| SqlError::Io { op, path, source }
}
