//! SQL over a store with DataFusion: every table in the manifest is registered under its name, reading exactly
//! the files the manifest names (never half-written or superseded ones).

use std::sync::Arc;

use arrow::record_batch::RecordBatch;
use datafusion::datasource::file_format::parquet::ParquetFormat;
use datafusion::datasource::listing::{ListingOptions, ListingTable, ListingTableConfig, ListingTableUrl};
use datafusion::prelude::{SessionConfig, SessionContext};

use crate::error::{Result, StoreError};
use crate::manifest::Store;

/// Output format of query results.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutputFormat {
    /// An aligned text table.
    Table,
    /// CSV with a header row.
    Csv,
    /// One JSON object per row, one per line.
    Json,
}

/// Builds a DataFusion session with every table of `store` registered. Identifiers are case-sensitive, so
/// highD's camelCase columns (`laneId`, `xVelocity`) can be written without quotes.
pub async fn session(store: &Store) -> Result<SessionContext> {
    let mut config = SessionConfig::new();
    config.options_mut().sql_parser.enable_ident_normalization = false;
    let ctx = SessionContext::new_with_config(config);
    for name in store.table_names() {
        let files = store.table_files(&name)?;
        let urls = files
            .iter()
            .map(|f| ListingTableUrl::parse(f.to_string_lossy()))
            .collect::<std::result::Result<Vec<_>, _>>()?;
        let options = ListingOptions::new(Arc::new(ParquetFormat::default())).with_file_extension(".parquet");
        let config = ListingTableConfig::new_with_multi_paths(urls)
            .with_listing_options(options)
            .infer_schema(&ctx.state())
            .await?;
        let table = ListingTable::try_new(config)?;
        ctx.register_table(name.as_str(), Arc::new(table))?;
    }
    Ok(ctx)
}

/// Runs one SQL statement over the store and collects the result.
pub async fn run_sql(store: &Store, query: &str) -> Result<Vec<RecordBatch>> {
    let ctx = session(store).await?;
    let df = ctx.sql(query).await?;
    Ok(df.collect().await?)
}

/// Renders batches in the chosen format.
pub fn format_batches(batches: &[RecordBatch], format: OutputFormat) -> Result<String> {
    match format {
        OutputFormat::Table => Ok(arrow::util::pretty::pretty_format_batches(batches)?.to_string()),
        OutputFormat::Csv => {
            let mut buf = Vec::new();
            {
                let mut w = arrow::csv::WriterBuilder::new().with_header(true).build(&mut buf);
                for b in batches {
                    w.write(b)?;
                }
            }
            String::from_utf8(buf)
                .map_err(|e| StoreError::Arrow(arrow::error::ArrowError::CsvError(e.to_string())))
        }
        OutputFormat::Json => {
            let mut buf = Vec::new();
            {
                let mut w = arrow::json::LineDelimitedWriter::new(&mut buf);
                for b in batches {
                    w.write(b)?;
                }
                w.finish()?;
            }
            String::from_utf8(buf)
                .map_err(|e| StoreError::Arrow(arrow::error::ArrowError::JsonError(e.to_string())))
        }
    }
}
