//! `dlc ingest`.

use anyhow::{Context, Result};
use dlc_highd::{HighdError, IngestOptions, discover, parse_selection};

use crate::cli::IngestArgs;
use crate::progress;

pub fn run(a: IngestArgs, quiet: bool) -> Result<()> {
    let opts = IngestOptions {
        lenient: a.lenient,
        force: a.force,
        zstd_level: a.zstd_level.unwrap_or(IngestOptions::default().zstd_level),
        max_warnings: a.max_warnings,
    };
    check_options(&opts, |key| format!("--{}", key.replace('_', "-")))?;
    let selection = a.recordings.as_deref().map(parse_selection).transpose()?;
    let recs = discover(&a.data_dir, selection.as_ref())?;
    let created = !a.store.exists();
    let lock = super::lock_store(&a.store, a.wait, true)?;
    let total: u64 = recs.iter().map(|r| r.total_bytes()).sum();
    let pb = progress::bytes(total, quiet, "ingest");
    let result = dlc_highd::ingest(&recs, &a.store, &opts, &|n| pb.inc(n));
    pb.finish_and_clear();
    if result.is_err() && created {
        super::remove_created_store(&a.store, lock);
    }
    let report =
        result.with_context(|| format!("ingest {} into {}", a.data_dir.display(), a.store.display()))?;
    print!("{report}");
    Ok(())
}

/// Range-checks ingest options; a bad value is reported under the name `name(key)` gives it (a flag such as
/// `--zstd-level`, or a config key such as `ingest.zstd_level`).
pub fn check_options(opts: &IngestOptions, name: impl Fn(&str) -> String) -> Result<()> {
    match opts.check() {
        Err(HighdError::Option { key, message }) => anyhow::bail!("{}: {message}", name(key)),
        other => Ok(other?),
    }
}
