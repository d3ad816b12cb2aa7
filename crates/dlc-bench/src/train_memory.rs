//! `dlc bench train-memory`: the peak resident memory of `dlc train` (a child process, one epoch, no test
//! tracking) per model and for the models together, beside the size of the store's features as f32.

use std::fmt;
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::measure::{Measured, run as measure};
use crate::{Result, io};

/// The models `dlc train` must fit at highD scale within about twice the f32 features: the four DSA
/// variants, logistic regression and MOBIL.
pub const DEFAULT_MODELS: [&str; 6] =
    ["dsa_dlc", "dsa_dlc_no_ego_ds", "dsa_dlc_no_surround_ds", "dsa_dlc_no_ds", "logistic", "mobil"];

/// What to measure.
#[derive(Debug, Clone)]
pub struct TrainMemoryBench {
    /// A featurised store (its splits, predictions and stage record are rewritten by each run).
    pub store: PathBuf,
    /// Models, each measured alone and then all together.
    pub models: Vec<String>,
    /// DSA epochs per run.
    pub epochs: usize,
    /// Working folder (train configs, model folders).
    pub work: PathBuf,
    /// The dlc executable.
    pub dlc_exe: PathBuf,
}

/// One measured `dlc train`.
#[derive(Debug, Clone)]
pub struct TrainMemoryRow {
    /// The models of the run (comma-separated).
    pub models: String,
    /// Wall seconds (loading the features included).
    pub wall_s: f64,
    /// Peak resident set size in bytes.
    pub peak_rss: u64,
}

/// The table of runs.
#[derive(Debug, Clone)]
pub struct TrainMemoryResult {
    /// Cases in the store's features.
    pub cases: u64,
    /// Bytes of those cases' model input as f32 ([`dlc_models::FLAT_LEN`] values each).
    pub f32_bytes: u64,
    /// One row per run.
    pub rows: Vec<TrainMemoryRow>,
}

impl fmt::Display for TrainMemoryResult {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mb = |b: u64| b as f64 / 1e6;
        writeln!(
            f,
            "dlc train peak memory: {} cases, f32 features {:.0} MB (1 epoch, no test tracking; child-process peak RSS)",
            self.cases,
            mb(self.f32_bytes)
        )?;
        writeln!(f, "{:<72} {:>8} {:>13} {:>10}", "models", "wall s", "peak RSS MB", "× features")?;
        for r in &self.rows {
            writeln!(
                f,
                "{:<72} {:>8.1} {:>13.0} {:>10.2}",
                r.models,
                r.wall_s,
                mb(r.peak_rss),
                r.peak_rss as f64 / self.f32_bytes.max(1) as f64
            )?;
        }
        Ok(())
    }
}

/// Cases in the `features` table of `store` (0 when it has none).
fn feature_cases(store: &Path) -> u64 {
    dlc_store::Store::open_read(store)
        .ok()
        .and_then(|s| {
            s.table(dlc_core::tables::FEATURES).map(|t| t.partitions.values().map(|p| p.rows).sum())
        })
        .unwrap_or(0)
}

/// Runs `dlc train` on `models` with the bench's settings and measures it.
fn train_run(b: &TrainMemoryBench, models: &[String], tag: &str) -> Result<Measured> {
    let list: Vec<String> = models.iter().map(|m| format!("{m:?}")).collect();
    let config = format!(
        "models = [{}]\nmodel_dir = {:?}\n[dsa]\nepochs = {}\nalso_max_test_over_steps = false\n",
        list.join(", "),
        b.work.join(format!("models-{tag}")).display().to_string(),
        b.epochs.max(1)
    );
    let path = b.work.join(format!("train-memory-{tag}.toml"));
    std::fs::write(&path, config).map_err(io(format!("write {}", path.display())))?;
    let mut cmd = Command::new(&b.dlc_exe);
    cmd.args(["--quiet", "train", "--store"]).arg(&b.store).arg("--config").arg(&path);
    measure(&format!("dlc train {}", models.join(",")), cmd)
}

/// Measures each model alone, then all of them together (when more than one).
pub fn run(b: &TrainMemoryBench) -> Result<TrainMemoryResult> {
    std::fs::create_dir_all(&b.work).map_err(io(format!("create {}", b.work.display())))?;
    let cases = feature_cases(&b.store);
    let mut groups: Vec<Vec<String>> = b.models.iter().map(|m| vec![m.clone()]).collect();
    if b.models.len() > 1 {
        groups.push(b.models.clone());
    }
    let mut rows = Vec::new();
    for (k, g) in groups.iter().enumerate() {
        let m = train_run(b, g, &k.to_string())?;
        rows.push(TrainMemoryRow { models: g.join(","), wall_s: m.wall_s, peak_rss: m.peak_rss });
    }
    Ok(TrainMemoryResult { cases, f32_bytes: cases * dlc_models::FLAT_LEN as u64 * 4, rows })
}
