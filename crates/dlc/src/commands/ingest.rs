//! `dlc ingest`.

use anyhow::{Context, Result};
use dlc_experiment::stages;
use dlc_highd::{HighdError, IngestOptions};

use crate::cli::IngestArgs;
use crate::progress::Bars;

pub fn run(a: IngestArgs, quiet: bool) -> Result<()> {
    let opts = IngestOptions {
        lenient: a.lenient,
        force: a.force,
        zstd_level: a.zstd_level.unwrap_or(IngestOptions::default().zstd_level),
        max_warnings: a.max_warnings,
    };
    // A bad value is named by its flag (`--zstd-level`).
    opts.check().map_err(|e| match e {
        HighdError::Option { key, message } => anyhow::anyhow!("--{}: {message}", key.replace('_', "-")),
        e => e.into(),
    })?;
    // The inputs are checked before the store is locked or created.
    let recs = stages::find_recordings(&a.data_dir, a.recordings.as_deref())?;
    let created = !a.store.exists();
    let lock = super::lock_store(&a.store, a.wait, true)?;
    let bars = Bars::new(quiet);
    let measured = super::Measured::start("ingest", quiet);
    let result = stages::ingest_found(&recs, &a.store, &opts, &bars);
    if result.is_err() && created {
        dlc_experiment::remove_created_store(&a.store, lock);
    }
    let report =
        result.with_context(|| format!("ingest {} into {}", a.data_dir.display(), a.store.display()))?;
    print!("{report}");
    measured.done(&report);
    Ok(())
}
