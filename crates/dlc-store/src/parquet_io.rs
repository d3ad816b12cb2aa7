//! Parquet writing and reading helpers shared by every stage (zstd, one place for writer settings).

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::datatypes::SchemaRef;
use arrow::record_batch::RecordBatch;
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::WriterProperties;

use crate::error::{Result, StoreError, io};

/// Writer settings used for every store file: zstd at `level`, large row groups, no dictionary encoding
/// (the columns are mostly high-cardinality floats, where building dictionaries costs a quarter of the write
/// time and zstd compresses as well without them).
pub fn writer_properties(zstd_level: i32) -> WriterProperties {
    let level = ZstdLevel::try_new(zstd_level).unwrap_or_default();
    WriterProperties::builder()
        .set_compression(Compression::ZSTD(level))
        .set_dictionary_enabled(false)
        // Column-chunk statistics only: per-page min/max on wide float lists costs more than it saves here.
        .set_statistics_enabled(parquet::file::properties::EnabledStatistics::Chunk)
        .set_max_row_group_row_count(Some(1 << 20))
        .build()
}

/// One Parquet file being written under the store's tmp folder.
pub struct PartWriter {
    path: PathBuf,
    writer: ArrowWriter<File>,
    rows: u64,
}

impl PartWriter {
    /// Creates the file at `path` (normally from [`crate::Store::tmp_path`]).
    pub fn create(path: PathBuf, schema: SchemaRef, props: WriterProperties) -> Result<PartWriter> {
        let file = File::create(&path).map_err(io("create", &path))?;
        let writer = ArrowWriter::try_new(file, schema, Some(props))
            .map_err(|source| StoreError::Parquet { path: path.clone(), source })?;
        Ok(PartWriter { path, writer, rows: 0 })
    }

    /// Appends a batch.
    pub fn write(&mut self, batch: &RecordBatch) -> Result<()> {
        self.rows += batch.num_rows() as u64;
        self.writer.write(batch).map_err(|source| StoreError::Parquet { path: self.path.clone(), source })
    }

    /// Finishes the file (footer, fsync) and returns its path and row count.
    pub fn finish(self) -> Result<(PathBuf, u64)> {
        let path = self.path;
        let file =
            self.writer.into_inner().map_err(|source| StoreError::Parquet { path: path.clone(), source })?;
        file.sync_all().map_err(io("sync", &path))?;
        Ok((path, self.rows))
    }
}

/// Writes `batches` to a new file at `path` in one go.
pub fn write_parquet_file(
    path: PathBuf,
    schema: SchemaRef,
    batches: &[RecordBatch],
    zstd_level: i32,
) -> Result<(PathBuf, u64)> {
    let mut w = PartWriter::create(path, schema, writer_properties(zstd_level))?;
    for b in batches {
        w.write(b)?;
    }
    w.finish()
}

/// Reads a whole Parquet file into batches.
pub fn read_parquet_file(path: &Path) -> Result<Vec<RecordBatch>> {
    let file = File::open(path).map_err(io("open", path))?;
    let pq = |source| StoreError::Parquet { path: path.to_path_buf(), source };
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(pq)?
        .with_batch_size(65536)
        .build()
        .map_err(pq)?;
    reader.collect::<std::result::Result<Vec<_>, _>>().map_err(StoreError::Arrow)
}

/// Reads only the named columns of a Parquet file (all of them when `columns` is `None`).
pub fn read_parquet_columns(path: &Path, columns: Option<&[&str]>) -> Result<Vec<RecordBatch>> {
    use parquet::arrow::ProjectionMask;
    let file = File::open(path).map_err(io("open", path))?;
    let pq = |source| StoreError::Parquet { path: path.to_path_buf(), source };
    let mut b = ParquetRecordBatchReaderBuilder::try_new(file).map_err(pq)?.with_batch_size(65536);
    if let Some(cols) = columns {
        let mask = ProjectionMask::columns(b.parquet_schema(), cols.iter().copied());
        b = b.with_projection(mask);
    }
    let reader = b.build().map_err(pq)?;
    reader.collect::<std::result::Result<Vec<_>, _>>().map_err(StoreError::Arrow)
}

/// Schema of a Parquet file.
pub fn parquet_schema(path: &Path) -> Result<SchemaRef> {
    let file = File::open(path).map_err(io("open", path))?;
    let b = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|source| StoreError::Parquet { path: path.to_path_buf(), source })?;
    Ok(Arc::clone(b.schema()))
}
