//! `dlc export`: one table's committed rows to one Parquet, CSV or npz file.

use anyhow::{Context, Result};
use dlc_sql::ExportFormat;

use crate::cli::{ExportArgs, ExportFormatArg};

pub fn run(a: ExportArgs) -> Result<()> {
    let opts = super::sql::options(a.memory_limit.as_deref())?;
    let format = match a.format {
        ExportFormatArg::Parquet => ExportFormat::Parquet,
        ExportFormatArg::Csv => ExportFormat::Csv,
        ExportFormatArg::Npz => ExportFormat::Npz,
    };
    let summary = dlc_sql::export(&a.store, &a.table, a.filter.as_deref(), format, &a.out, &opts)
        .with_context(|| format!("export `{}` of {}", a.table, a.store.display()))?;
    println!("{} rows of `{}` written to {}", summary.rows, a.table, summary.path.display());
    Ok(())
}
