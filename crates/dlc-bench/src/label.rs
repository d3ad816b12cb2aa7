//! `dlc bench label`: time to label an ingested store (forced), e.g. a highD-scale simulated one (≈45 M rows);
//! target ≤ 20 s on 2 cores.

use std::fmt;
use std::path::Path;
use std::time::Instant;

use crate::Result;

/// Result of the labelling benchmark.
#[derive(Debug, Clone)]
pub struct LabelResult {
    /// Recordings.
    pub recordings: usize,
    /// Rows of the tracks store.
    pub rows: u64,
    /// Events found.
    pub events: u64,
    /// Cases built.
    pub cases: u64,
    /// Seconds.
    pub seconds: f64,
}

impl fmt::Display for LabelResult {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "label benchmark: {} recordings, {} rows → {} events, {} cases in {:.2} s ({:.1} M rows/s); target ≤ 20 s for 45 M rows on 2 cores",
            self.recordings,
            self.rows,
            self.events,
            self.cases,
            self.seconds,
            self.rows as f64 / self.seconds / 1e6
        )
    }
}

/// Labels `store` with the default (paper) config, forcing recomputation.
pub fn run(store: &Path) -> Result<LabelResult> {
    let rows = dlc_store::Store::open_read(store)
        .ok()
        .and_then(|s| s.table("tracks").map(|t| t.partitions.values().map(|p| p.rows).sum()))
        .unwrap_or(0);
    let start = Instant::now();
    let r = dlc_label::label_store(store, &dlc_label::LabelConfig::default(), None, true, &|_| {})?;
    let seconds = start.elapsed().as_secs_f64();
    Ok(LabelResult {
        recordings: r.recordings.len(),
        rows,
        events: r.totals.events.values().sum(),
        cases: r.totals.cases.values().sum(),
        seconds,
    })
}
