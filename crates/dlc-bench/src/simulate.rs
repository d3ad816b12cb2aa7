//! `dlc bench simulate`: time to simulate and write a highD-scale set (default 60 recordings × 17 min).

use std::fmt;
use std::path::Path;
use std::time::Instant;

use crate::Result;

/// Result of the simulation benchmark.
#[derive(Debug, Clone)]
pub struct SimulateResult {
    /// Recordings written.
    pub recordings: usize,
    /// Vehicles over all recordings.
    pub vehicles: u64,
    /// Rows of the tracks files.
    pub rows: u64,
    /// Bytes written.
    pub bytes: u64,
    /// Seconds.
    pub seconds: f64,
}

impl fmt::Display for SimulateResult {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "simulate benchmark: {} recordings, {} vehicles, {} rows, {:.0} MB in {:.1} s ({:.0} k rows/s); target < 120 s on 2 cores",
            self.recordings,
            self.vehicles,
            self.rows,
            self.bytes as f64 / 1e6,
            self.seconds,
            self.rows as f64 / self.seconds / 1e3
        )
    }
}

/// Runs the benchmark into `work/sim`.
pub fn run(recordings: usize, work: &Path) -> Result<SimulateResult> {
    let out = work.join("sim");
    let _ = std::fs::remove_dir_all(&out);
    let cfg = dlc_sim::SimConfig { recordings, ..dlc_sim::SimConfig::default() };
    let start = Instant::now();
    let summary = dlc_sim::simulate(&cfg, &out, &|_| {})?;
    let seconds = start.elapsed().as_secs_f64();
    let bytes = std::fs::read_dir(&out)
        .map_err(crate::io("read sim output"))?
        .flatten()
        .map(|e| e.metadata().map(|m| m.len()).unwrap_or(0))
        .sum();
    Ok(SimulateResult {
        recordings,
        vehicles: summary.total.vehicles,
        rows: summary.total.rows,
        bytes,
        seconds,
    })
}
