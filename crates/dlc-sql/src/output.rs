//! Query output written as it streams: CSV and JSON lines batch by batch, the aligned table over a bounded
//! prefix with a note of the rows cut; list columns flattened for CSV (`dop_0 … dop_447`).

use std::io::Write;
use std::path::Path;
use std::sync::Arc;

use arrow::array::{Array, ArrayRef, FixedSizeListArray, StringArray, UInt64Array};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef};
use arrow::record_batch::RecordBatch;
use arrow::util::display::{ArrayFormatter, FormatOptions};

use crate::error::{Result, SqlError};
use crate::query::{BatchSink, SqlOptions, stream_query};

/// Rows the table format shows at most; the rest are counted and reported in a note.
pub const TABLE_ROWS: usize = 1000;

/// Output format of query results.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputFormat {
    /// An aligned text table (the first [`TABLE_ROWS`] rows, then a note of how many were cut).
    Table,
    /// CSV with a header row; list columns flattened.
    Csv,
    /// One JSON object per row, one per line.
    Json,
}

/// What a query wrote.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct QueryOutput {
    /// Rows of the result (counted up to where the output stopped).
    pub rows: u64,
    /// Rows written (fewer than `rows` for a cut table).
    pub written: u64,
    /// The reader closed the output (a `| head`): the query stopped early.
    pub closed: bool,
    /// The CSV header is out.
    header_written: bool,
}

/// Runs `query` over the store at `root` and writes the result to `out` as it streams. A closed pipe ends the
/// output quietly (`closed` is set); memory stays bounded by about one batch (the table format: its prefix).
pub fn write_query(
    root: &Path,
    query: &str,
    format: OutputFormat,
    opts: &SqlOptions,
    out: &mut dyn Write,
) -> Result<QueryOutput> {
    let mut sink = FormatSink::new(format, out);
    stream_query(root, query, opts, &mut sink)?;
    Ok(sink.summary)
}

/// Formats batches into an output stream: each batch is encoded into a buffer, then written and flushed, so
/// rows leave as they come and a closed pipe is seen at once.
pub(crate) struct FormatSink<'a> {
    format: OutputFormat,
    out: &'a mut dyn Write,
    /// The table format's prefix.
    prefix: Vec<RecordBatch>,
    buf: Vec<u8>,
    pub(crate) summary: QueryOutput,
}

impl<'a> FormatSink<'a> {
    pub(crate) fn new(format: OutputFormat, out: &'a mut dyn Write) -> Self {
        Self { format, out, prefix: Vec::new(), buf: Vec::new(), summary: QueryOutput::default() }
    }

    /// Writes the buffer out; a closed pipe stops quietly (`Ok(false)`).
    fn emit(&mut self) -> Result<bool> {
        let r = self.out.write_all(&self.buf).and_then(|()| self.out.flush());
        self.buf.clear();
        match r {
            Ok(()) => Ok(true),
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {
                self.summary.closed = true;
                Ok(false)
            }
            Err(e) => Err(SqlError::Output(e)),
        }
    }

    fn encode(&mut self, batch: &RecordBatch) -> Result<()> {
        match self.format {
            OutputFormat::Csv => {
                let header = !self.summary.header_written;
                let flat = flatten_for_csv(batch)?;
                let mut w = arrow::csv::WriterBuilder::new().with_header(header).build(&mut self.buf);
                w.write(&flat)?;
                self.summary.header_written = true;
            }
            OutputFormat::Json => {
                let mut w = arrow::json::LineDelimitedWriter::new(&mut self.buf);
                w.write(batch)?;
                w.finish()?;
            }
            OutputFormat::Table => {}
        }
        Ok(())
    }
}

impl BatchSink for FormatSink<'_> {
    fn batch(&mut self, batch: &RecordBatch) -> Result<bool> {
        let n = batch.num_rows();
        self.summary.rows += n as u64;
        if self.format == OutputFormat::Table {
            let kept = self.summary.written as usize;
            let take = TABLE_ROWS.saturating_sub(kept).min(n);
            if take > 0 {
                self.prefix.push(batch.slice(0, take));
                self.summary.written += take as u64;
            }
            // Keep counting the rest (one batch in memory at a time).
            return Ok(true);
        }
        if n == 0 {
            return Ok(true);
        }
        self.encode(batch)?;
        let go = self.emit()?;
        if go {
            self.summary.written += n as u64;
        }
        Ok(go)
    }

    fn finish(&mut self, schema: &SchemaRef) -> Result<()> {
        if self.summary.closed {
            return Ok(());
        }
        match self.format {
            OutputFormat::Table => {
                if self.prefix.is_empty() {
                    self.prefix.push(RecordBatch::new_empty(Arc::clone(schema)));
                }
                let text = arrow::util::pretty::pretty_format_batches(&self.prefix)?.to_string();
                let (rows, kept) = (self.summary.rows, self.summary.written);
                self.buf.extend(text.as_bytes());
                self.buf.push(b'\n');
                if rows > kept {
                    self.buf.extend(
                        format!(
                            "({rows} rows; the first {kept} shown, {} cut: use --format csv or json, or LIMIT, \
                             for the rest)\n",
                            rows - kept
                        )
                        .as_bytes(),
                    );
                }
                self.emit().map(|_| ())
            }
            OutputFormat::Csv if !self.summary.header_written => {
                // No rows: the header alone.
                self.encode(&RecordBatch::new_empty(Arc::clone(schema)))?;
                self.emit().map(|_| ())
            }
            _ => Ok(()),
        }
    }
}

/// Formats collected batches in one go (one CSV or JSON writer over all of them): the reference that
/// [`write_query`]'s streamed output must equal, and a convenience for small results.
pub fn format_batches(batches: &[RecordBatch], format: OutputFormat) -> Result<String> {
    let mut buf = Vec::new();
    match format {
        OutputFormat::Table => {
            buf.extend(arrow::util::pretty::pretty_format_batches(batches)?.to_string().bytes())
        }
        OutputFormat::Csv => {
            let mut w = arrow::csv::WriterBuilder::new().with_header(true).build(&mut buf);
            for b in batches {
                w.write(&flatten_for_csv(b)?)?;
            }
        }
        OutputFormat::Json => {
            let mut w = arrow::json::LineDelimitedWriter::new(&mut buf);
            for b in batches {
                w.write(b)?;
            }
            w.finish()?;
        }
    }
    String::from_utf8(buf).map_err(|e| SqlError::Argument(format!("query output is not UTF-8: {e}")))
}

/// The batch with every list column made CSV-writable: a fixed-size list `x` of `n` values becomes the
/// columns `x_0 … x_{n-1}`; other nested columns (variable-length lists, structs) become their text form
/// (`[2, 3]`).
pub fn flatten_for_csv(batch: &RecordBatch) -> Result<RecordBatch> {
    let schema = batch.schema();
    if !schema.fields().iter().any(|f| f.data_type().is_nested()) {
        return Ok(batch.clone());
    }
    let mut fields = Vec::new();
    let mut columns: Vec<ArrayRef> = Vec::new();
    for (field, col) in schema.fields().iter().zip(batch.columns()) {
        match field.data_type() {
            DataType::FixedSizeList(item, n) if !item.data_type().is_nested() => {
                let list = col
                    .as_any()
                    .downcast_ref::<FixedSizeListArray>()
                    .ok_or_else(|| SqlError::Argument(format!("column {} is not a list", field.name())))?;
                let n = *n as usize;
                let start = if list.is_empty() { 0 } else { list.value_offset_at(0) };
                let values = list.values();
                for j in 0..n {
                    let idx =
                        UInt64Array::from_iter_values((0..list.len()).map(|r| (start + r * n + j) as u64));
                    let mut c = arrow::compute::take(values.as_ref(), &idx, None)?;
                    if list.null_count() > 0 {
                        c = arrow::compute::nullif(&c, &arrow::compute::is_null(col)?)?;
                    }
                    fields.push(Field::new(format!("{}_{j}", field.name()), item.data_type().clone(), true));
                    columns.push(c);
                }
            }
            t if t.is_nested() => {
                let fmt = ArrayFormatter::try_new(col.as_ref(), &FormatOptions::default())?;
                let text: StringArray =
                    (0..col.len()).map(|i| (!col.is_null(i)).then(|| fmt.value(i).to_string())).collect();
                fields.push(Field::new(field.name(), DataType::Utf8, true));
                columns.push(Arc::new(text));
            }
            _ => {
                fields.push(field.as_ref().clone());
                columns.push(Arc::clone(col));
            }
        }
    }
    Ok(RecordBatch::try_new(Arc::new(Schema::new(fields)), columns)?)
}
