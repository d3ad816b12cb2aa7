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

/// `props` without min/max statistics on the float columns of `schema`: for tables whose rows are ordered by
/// ids and time (`tracks`: by track, then frame), where every row group spans nearly the whole range of a
/// position, speed or acceleration, so those statistics would cost a pass over every value (≈ 7 % of an
/// ingest's CPU time, measured) and prune next to nothing (estimated, not measured; across recordings a
/// file's extreme speed might still prune a little). Integer columns (ids, frames, lanes) keep theirs.
pub fn without_float_statistics(
    props: WriterProperties,
    schema: &arrow::datatypes::Schema,
) -> WriterProperties {
    use parquet::file::properties::EnabledStatistics;
    use parquet::schema::types::ColumnPath;
    let mut b = props.into_builder();
    for f in schema.fields().iter().filter(|f| f.data_type().is_floating()) {
        b = b.set_column_statistics_enabled(ColumnPath::from(f.name().as_str()), EnabledStatistics::None);
    }
    b.build()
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use arrow::array::{Float64Array, Int32Array};
    use arrow::datatypes::{DataType, Field, Schema};
    use parquet::file::reader::{FileReader, SerializedFileReader};

    #[test]
    fn float_columns_lose_their_statistics_and_integer_columns_keep_theirs() {
        let dir = tempfile::tempdir().unwrap();
        let schema = Arc::new(Schema::new(vec![
            Field::new("id", DataType::Int32, false),
            Field::new("x", DataType::Float64, false),
        ]));
        let batch = RecordBatch::try_new(
            Arc::clone(&schema),
            vec![
                Arc::new(Int32Array::from(vec![3, 1, 2])),
                Arc::new(Float64Array::from(vec![0.5, -1.0, 2.0])),
            ],
        )
        .unwrap();
        let stats = |props: WriterProperties| {
            let path = dir.path().join("t.parquet");
            let mut w = PartWriter::create(path.clone(), Arc::clone(&schema), props).unwrap();
            w.write(&batch).unwrap();
            w.finish().unwrap();
            let reader = SerializedFileReader::new(File::open(&path).unwrap()).unwrap();
            let rg = reader.metadata().row_group(0).clone();
            (rg.column(0).statistics().cloned(), rg.column(1).statistics().cloned())
        };
        let (id, x) = stats(writer_properties(1));
        assert!(id.is_some() && x.is_some(), "the default keeps both");
        let (id, x) = stats(without_float_statistics(writer_properties(1), &schema));
        assert!(x.is_none(), "float column: no statistics");
        let id = id.unwrap();
        assert_eq!(id.min_bytes_opt(), Some(&1i32.to_le_bytes()[..]), "integer column: min kept");
        assert_eq!(id.max_bytes_opt(), Some(&3i32.to_le_bytes()[..]), "integer column: max kept");
    }
}
