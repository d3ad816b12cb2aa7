//! `dlc ingest`.

use anyhow::{Context, Result};
use dlc_highd::{IngestOptions, discover, parse_selection};

use crate::cli::IngestArgs;
use crate::progress;

pub fn run(a: IngestArgs, quiet: bool) -> Result<()> {
    let selection = a.recordings.as_deref().map(parse_selection).transpose()?;
    let recs = discover(&a.data_dir, selection.as_ref())?;
    let _lock = super::lock_store(&a.store, a.wait, true)?;
    let total: u64 = recs.iter().map(|r| r.total_bytes()).sum();
    let pb = progress::bytes(total, quiet, "ingest");
    let opts = IngestOptions { lenient: a.lenient, force: a.force, zstd_level: a.zstd_level };
    let report = dlc_highd::ingest(&recs, &a.store, &opts, &|n| pb.inc(n))
        .with_context(|| format!("ingest {} into {}", a.data_dir.display(), a.store.display()))?;
    pb.finish_and_clear();
    print!("{report}");
    Ok(())
}
