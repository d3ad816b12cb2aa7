//! `dlc sql`: a query over a store, its result streamed to stdout as it comes.

use anyhow::Result;
use dlc_sql::{OutputFormat, SqlOptions, write_query};

use crate::cli::{Format, SqlArgs};

/// The query's options from `--memory-limit`.
pub fn options(memory_limit: Option<&str>) -> Result<SqlOptions> {
    let mut opts = SqlOptions::default();
    if let Some(m) = memory_limit {
        opts.memory_limit =
            dlc_sql::parse_memory_size(m).map_err(|e| anyhow::anyhow!("--memory-limit: {e}"))?;
    }
    Ok(opts)
}

pub fn run(a: SqlArgs) -> Result<()> {
    let opts = options(a.memory_limit.as_deref())?;
    let format = match a.format {
        Format::Table => OutputFormat::Table,
        Format::Csv => OutputFormat::Csv,
        Format::Json => OutputFormat::Json,
    };
    // A closed pipe (`dlc sql … | head`) ends the output quietly and stops the query.
    let mut out = std::io::BufWriter::with_capacity(1 << 16, std::io::stdout().lock());
    write_query(&a.store, &a.query, format, &opts, &mut out)?;
    Ok(())
}
