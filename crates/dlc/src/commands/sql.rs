//! `dlc sql`.

use anyhow::Result;
use dlc_store::{OutputFormat, Store, format_batches, run_sql};

use crate::cli::{Format, SqlArgs};

pub fn run(a: SqlArgs) -> Result<()> {
    let store = Store::open_read(&a.store)?;
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    let batches = rt.block_on(run_sql(&store, &a.query))?;
    let format = match a.format {
        Format::Table => OutputFormat::Table,
        Format::Csv => OutputFormat::Csv,
        Format::Json => OutputFormat::Json,
    };
    let text = format_batches(&batches, format)?;
    // A closed pipe (`dlc sql … | head`) ends the output quietly instead of panicking in `println!`.
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{}", text.trim_end()).and_then(|_| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}
