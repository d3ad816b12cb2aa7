//! `dlc export`: exactly the committed rows of one table (optionally filtered) in one file for other tools —
//! Parquet, CSV (list columns flattened to `x_0 … x_{n-1}`) or NumPy `.npz` (one array per column, fixed-size
//! list columns as 2-D arrays) — written to a temporary sibling and renamed into place.

use std::fs::{self, File};
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{Array, ArrayRef, BooleanArray, FixedSizeListArray, Float32Array, Float64Array};
use arrow::datatypes::{DataType, SchemaRef};
use arrow::record_batch::RecordBatch;
use dlc_store::Store;

use crate::error::{Result, SqlError, io};
use crate::npz::{ZipWriter, byte_order, npy_header};
use crate::output::{FormatSink, OutputFormat};
use crate::query::{BatchSink, SqlOptions, stream_query};

/// File format of an export.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExportFormat {
    /// One Parquet file (zstd), the table's own schema.
    Parquet,
    /// CSV with a header; fixed-size list columns flattened, other nested columns as text.
    Csv,
    /// NumPy `.npz`: `<column>.npy` per column (fixed-size lists 2-D), plus `<column>_null.npy` (true where
    /// null) for a column holding nulls that its dtype cannot show (floats show them as NaN).
    Npz,
}

impl ExportFormat {
    /// The format's name (`parquet`, `csv`, `npz`).
    pub fn name(self) -> &'static str {
        match self {
            ExportFormat::Parquet => "parquet",
            ExportFormat::Csv => "csv",
            ExportFormat::Npz => "npz",
        }
    }
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ExportSummary {
    /// Rows written.
    pub rows: u64,
    /// The output file.
    pub path: PathBuf,
}

/// Exports `table` of the store at `root` (rows matching `filter`, an SQL condition, when given) to `out`.
/// Rows come in store order (partitions by key, files in row order). Nothing is left at `out` on failure.
pub fn export(
    root: &Path,
    table: &str,
    filter: Option<&str>,
    format: ExportFormat,
    out: &Path,
    opts: &SqlOptions,
) -> Result<ExportSummary> {
    let store = Store::open_read(root)?;
    // Names the tables present when `table` is not one of them.
    store.table_files(table)?;
    let mut query = format!("SELECT * FROM \"{}\"", table.replace('"', "\"\""));
    if let Some(f) = filter.map(str::trim).filter(|f| !f.is_empty()) {
        query.push_str(&format!(" WHERE {f}"));
    }
    let opts = SqlOptions { ordered: true, ..opts.clone() };
    let dir = match out.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    fs::create_dir_all(&dir).map_err(io("create directory", &dir))?;
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| SqlError::Argument(format!("--out {}: not a file name", out.display())))?;
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let parts = dir.join(format!(".{name}.{}.parts", std::process::id()));
    let result = write_export(root, &query, format, &tmp, &parts, &opts);
    let _ = fs::remove_dir_all(&parts);
    match result {
        Ok(rows) => {
            fs::rename(&tmp, out).map_err(io("rename", &tmp))?;
            Ok(ExportSummary { rows, path: out.to_path_buf() })
        }
        Err(e) => {
            let _ = fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// Flushes a buffered writer of the temporary file `tmp` and syncs it to disk.
fn sync_buffered(w: BufWriter<File>, tmp: &Path) -> Result<()> {
    let file =
        w.into_inner().map_err(|e| SqlError::Io { op: "write", path: tmp.into(), source: e.into_error() })?;
    file.sync_all().map_err(io("sync", tmp))?;
    Ok(())
}

fn write_export(
    root: &Path,
    query: &str,
    format: ExportFormat,
    tmp: &Path,
    parts: &Path,
    opts: &SqlOptions,
) -> Result<u64> {
    let file = File::create(tmp).map_err(io("create", tmp))?;
    match format {
        ExportFormat::Parquet => {
            let mut sink = ParquetSink { path: tmp.to_path_buf(), file: Some(file), writer: None, rows: 0 };
            stream_query(root, query, opts, &mut sink)?;
            Ok(sink.rows)
        }
        ExportFormat::Csv => {
            let mut w = BufWriter::new(file);
            let rows = {
                let mut sink = FormatSink::new(OutputFormat::Csv, &mut w);
                stream_query(root, query, opts, &mut sink)?;
                sink.summary.written
            };
            sync_buffered(w, tmp)?;
            Ok(rows)
        }
        ExportFormat::Npz => {
            fs::create_dir_all(parts).map_err(io("create", parts))?;
            let mut sink = NpzSink { dir: parts.to_path_buf(), columns: Vec::new(), rows: 0 };
            stream_query(root, query, opts, &mut sink)?;
            let rows = sink.rows;
            let mut zip = ZipWriter::new(BufWriter::new(file));
            for c in sink.columns {
                c.write_into(&mut zip, rows)?;
            }
            sync_buffered(zip.finish().map_err(io("write", tmp))?, tmp)?;
            Ok(rows)
        }
    }
}

struct ParquetSink {
    path: PathBuf,
    file: Option<File>,
    writer: Option<parquet::arrow::ArrowWriter<File>>,
    rows: u64,
}

impl ParquetSink {
    fn writer(&mut self, schema: SchemaRef) -> Result<&mut parquet::arrow::ArrowWriter<File>> {
        if self.writer.is_none() {
            let file = self.file.take().ok_or_else(|| SqlError::Argument("parquet writer reused".into()))?;
            let w = parquet::arrow::ArrowWriter::try_new(file, schema, Some(dlc_store::writer_properties(3)))
                .map_err(|source| SqlError::Parquet { path: self.path.clone(), source })?;
            self.writer = Some(w);
        }
        self.writer.as_mut().ok_or_else(|| SqlError::Argument("parquet writer missing".into()))
    }
}

impl BatchSink for ParquetSink {
    fn batch(&mut self, batch: &RecordBatch) -> Result<bool> {
        let path = self.path.clone();
        self.writer(batch.schema())?.write(batch).map_err(|source| SqlError::Parquet { path, source })?;
        self.rows += batch.num_rows() as u64;
        Ok(true)
    }

    fn finish(&mut self, schema: &SchemaRef) -> Result<()> {
        self.writer(Arc::clone(schema))?;
        let Some(w) = self.writer.take() else { return Ok(()) };
        let file = w.into_inner().map_err(|source| SqlError::Parquet { path: self.path.clone(), source })?;
        file.sync_all().map_err(io("sync", &self.path))
    }
}

/// How a column's values are laid out in its `.npy` array.
#[derive(Debug, Clone, PartialEq)]
enum Kind {
    /// Fixed-width numbers or booleans: `descr` and bytes per value.
    Fixed { descr: String, width: usize, float: bool },
    /// Text, written as `<U{longest}`.
    Text,
}

fn kind_of(t: &DataType) -> Option<Kind> {
    let o = byte_order();
    let fixed = |code: &str, width: usize, float: bool| {
        let descr = if width == 1 { format!("|{code}1") } else { format!("{o}{code}{width}") };
        Some(Kind::Fixed { descr, width, float })
    };
    match t {
        DataType::Boolean => fixed("b", 1, false),
        DataType::Int8 => fixed("i", 1, false),
        DataType::Int16 => fixed("i", 2, false),
        DataType::Int32 => fixed("i", 4, false),
        DataType::Int64 => fixed("i", 8, false),
        DataType::UInt8 => fixed("u", 1, false),
        DataType::UInt16 => fixed("u", 2, false),
        DataType::UInt32 => fixed("u", 4, false),
        DataType::UInt64 => fixed("u", 8, false),
        DataType::Float32 => fixed("f", 4, true),
        DataType::Float64 => fixed("f", 8, true),
        DataType::Utf8 | DataType::LargeUtf8 | DataType::Utf8View => Some(Kind::Text),
        _ => None,
    }
}

/// One column of an npz export, spooled to a part file until the row count is known.
struct NpzColumn {
    name: String,
    kind: Kind,
    /// Values per row (fixed-size lists), `None` for scalars.
    per_row: Option<usize>,
    data_path: PathBuf,
    data: BufWriter<File>,
    /// One byte per row, 1 where the row is null.
    nulls_path: PathBuf,
    nulls: BufWriter<File>,
    any_null: bool,
    /// Longest text, in characters.
    longest: usize,
}

struct NpzSink {
    dir: PathBuf,
    columns: Vec<NpzColumn>,
    rows: u64,
}

impl NpzSink {
    fn init(&mut self, schema: &SchemaRef) -> Result<()> {
        if !self.columns.is_empty() || schema.fields().is_empty() {
            return Ok(());
        }
        for (i, f) in schema.fields().iter().enumerate() {
            let unsupported = |reason: &str| SqlError::Unsupported {
                column: f.name().clone(),
                data_type: f.data_type().to_string(),
                format: "npz",
                reason: reason.to_string(),
            };
            let (kind, per_row) = match f.data_type() {
                DataType::FixedSizeList(item, n) => match kind_of(item.data_type()) {
                    Some(k @ Kind::Fixed { .. }) => (k, Some(*n as usize)),
                    _ => return Err(unsupported("only lists of numbers or booleans become 2-D arrays")),
                },
                t => match kind_of(t) {
                    Some(k) => (k, None),
                    None if t.is_nested() => {
                        return Err(unsupported(
                            "a variable-length or nested column has no fixed-width array (export it as parquet)",
                        ));
                    }
                    None => {
                        return Err(unsupported("no NumPy dtype for it here (export it as parquet or csv)"));
                    }
                },
            };
            let create = |suffix: &str| -> Result<(PathBuf, BufWriter<File>)> {
                let p = self.dir.join(format!("{i}.{suffix}"));
                let f = File::create(&p).map_err(io("create", &p))?;
                Ok((p, BufWriter::new(f)))
            };
            let (data_path, data) = create("data")?;
            let (nulls_path, nulls) = create("nulls")?;
            self.columns.push(NpzColumn {
                name: f.name().clone(),
                kind,
                per_row,
                data_path,
                data,
                nulls_path,
                nulls,
                any_null: false,
                longest: 0,
            });
        }
        Ok(())
    }
}

impl BatchSink for NpzSink {
    fn batch(&mut self, batch: &RecordBatch) -> Result<bool> {
        self.init(&batch.schema())?;
        for (c, col) in self.columns.iter_mut().zip(batch.columns()) {
            c.append(col)?;
        }
        self.rows += batch.num_rows() as u64;
        Ok(true)
    }

    fn finish(&mut self, schema: &SchemaRef) -> Result<()> {
        self.init(schema)?;
        for c in &mut self.columns {
            c.data.flush().map_err(io("write", &c.data_path))?;
            c.nulls.flush().map_err(io("write", &c.nulls_path))?;
        }
        Ok(())
    }
}

/// Native-order bytes of a number or boolean array (nulls: NaN for floats, zero or false otherwise).
fn fixed_bytes(a: &dyn Array, name: &str) -> Result<Vec<u8>> {
    if let Some(b) = a.as_any().downcast_ref::<BooleanArray>() {
        return Ok((0..b.len()).map(|i| u8::from(b.is_valid(i) && b.value(i))).collect());
    }
    if a.null_count() > 0 {
        if let Some(f) = a.as_any().downcast_ref::<Float32Array>() {
            return Ok(f.iter().flat_map(|v| v.unwrap_or(f32::NAN).to_ne_bytes()).collect());
        }
        if let Some(f) = a.as_any().downcast_ref::<Float64Array>() {
            return Ok(f.iter().flat_map(|v| v.unwrap_or(f64::NAN).to_ne_bytes()).collect());
        }
    }
    let data = a.to_data();
    let width = data.data_type().primitive_width().ok_or_else(|| SqlError::Unsupported {
        column: name.to_string(),
        data_type: data.data_type().to_string(),
        format: "npz",
        reason: "not a fixed-width type".into(),
    })?;
    let buf = data.buffers().first().ok_or_else(|| SqlError::Argument(format!("column {name}: no data")))?;
    let start = data.offset() * width;
    let mut bytes = buf.as_slice()[start..start + data.len() * width].to_vec();
    // What lies under a null is unspecified: write zeros (the `_null` array says which rows they are).
    if a.null_count() > 0 {
        for (i, cell) in bytes.chunks_exact_mut(width).enumerate() {
            if a.is_null(i) {
                cell.fill(0);
            }
        }
    }
    Ok(bytes)
}

impl NpzColumn {
    fn append(&mut self, col: &ArrayRef) -> Result<()> {
        let name = self.name.clone();
        let bytes: Vec<u8> = match (&self.kind, self.per_row) {
            (Kind::Fixed { float, .. }, Some(n)) => {
                let list = col.as_any().downcast_ref::<FixedSizeListArray>().ok_or_else(|| {
                    SqlError::Argument(format!("column {name}: expected a fixed-size list"))
                })?;
                let start = if list.is_empty() { 0 } else { list.value_offset_at(0) };
                let values = list.values().slice(start, list.len() * n);
                if values.null_count() > 0 && !float {
                    return Err(SqlError::Unsupported {
                        column: name,
                        data_type: col.data_type().to_string(),
                        format: "npz",
                        reason: "null values inside an integer list".into(),
                    });
                }
                fixed_bytes(values.as_ref(), &self.name)?
            }
            (Kind::Fixed { .. }, None) => fixed_bytes(col.as_ref(), &self.name)?,
            (Kind::Text, _) => {
                let text = arrow::compute::cast(col, &DataType::Utf8)?;
                let text = text
                    .as_any()
                    .downcast_ref::<arrow::array::StringArray>()
                    .ok_or_else(|| SqlError::Argument(format!("column {name}: expected text")))?;
                let mut out = Vec::new();
                for v in text.iter() {
                    let v = v.unwrap_or("");
                    self.longest = self.longest.max(v.chars().count());
                    out.extend((v.len() as u32).to_le_bytes());
                    out.extend(v.as_bytes());
                }
                out
            }
        };
        self.data.write_all(&bytes).map_err(io("write", &self.data_path))?;
        if col.null_count() > 0 {
            self.any_null = true;
        }
        let nulls: Vec<u8> = (0..col.len()).map(|i| u8::from(col.is_null(i))).collect();
        self.nulls.write_all(&nulls).map_err(io("write", &self.nulls_path))?;
        Ok(())
    }

    /// Adds `<name>.npy` (and `<name>_null.npy` when needed) to the archive.
    fn write_into<W: Write + std::io::Seek>(self, zip: &mut ZipWriter<W>, rows: u64) -> Result<()> {
        let zerr = |e| SqlError::Io { op: "write npz entry", path: self.data_path.clone(), source: e };
        let open = |p: &Path| -> Result<BufReader<File>> {
            Ok(BufReader::with_capacity(1 << 20, File::open(p).map_err(io("open", p))?))
        };
        let mut shape = vec![rows];
        shape.extend(self.per_row.map(|n| n as u64));
        let values = rows * self.per_row.unwrap_or(1) as u64;
        match &self.kind {
            Kind::Fixed { descr, width, float } => {
                let header = npy_header(descr, &shape);
                let size = header.len() as u64 + values * *width as u64;
                let mut data = open(&self.data_path)?;
                zip.add(&format!("{}.npy", self.name), size, |w| {
                    w.write_all(&header)?;
                    std::io::copy(&mut data, w).map(|_| ())
                })
                .map_err(zerr)?;
                if self.any_null && !float {
                    self.write_nulls(zip, rows)?;
                }
            }
            Kind::Text => {
                let chars = self.longest.max(1);
                let header = npy_header(&format!("{}U{chars}", byte_order()), &shape);
                let size = header.len() as u64 + values * 4 * chars as u64;
                let mut data = open(&self.data_path)?;
                zip.add(&format!("{}.npy", self.name), size, |w| {
                    w.write_all(&header)?;
                    let mut cell = vec![0u8; 4 * chars];
                    for _ in 0..values {
                        let mut len = [0u8; 4];
                        data.read_exact(&mut len)?;
                        let mut bytes = vec![0u8; u32::from_le_bytes(len) as usize];
                        data.read_exact(&mut bytes)?;
                        let s = String::from_utf8_lossy(&bytes);
                        cell.fill(0);
                        for (k, ch) in s.chars().enumerate() {
                            cell[4 * k..4 * k + 4].copy_from_slice(&(ch as u32).to_ne_bytes());
                        }
                        w.write_all(&cell)?;
                    }
                    Ok(())
                })
                .map_err(zerr)?;
                if self.any_null {
                    self.write_nulls(zip, rows)?;
                }
            }
        }
        Ok(())
    }

    fn write_nulls<W: Write + std::io::Seek>(&self, zip: &mut ZipWriter<W>, rows: u64) -> Result<()> {
        let header = npy_header("|b1", &[rows]);
        let mut nulls = BufReader::new(File::open(&self.nulls_path).map_err(io("open", &self.nulls_path))?);
        zip.add(&format!("{}_null.npy", self.name), header.len() as u64 + rows, |w| {
            w.write_all(&header)?;
            std::io::copy(&mut nulls, w).map(|_| ())
        })
        .map_err(|e| SqlError::Io {
            op: "write npz entry",
            path: self.nulls_path.clone(),
            source: e,
        })
    }
}
