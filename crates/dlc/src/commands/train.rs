//! `dlc train` and `dlc evaluate`: argument mapping and printing over `dlc-train`.

use std::path::Path;

use anyhow::Result;
use dlc_models::ModelSummary;
use dlc_train::{EvalCases, TrainConfig};

use crate::progress::TrainBars;

/// Prints the per-model table.
pub fn print(rows: &[ModelSummary]) {
    println!(
        "{:<24} {:>8} {:>9} {:>8} {:>8} {:>8} {:>8}  selection",
        "model", "params", "accuracy", "keep", "left", "right", "fit s"
    );
    for r in rows {
        println!(
            "{:<24} {:>8} {:>9.4} {:>8.4} {:>8.4} {:>8.4} {:>8.1}  {}",
            r.model,
            r.params,
            r.test_accuracy,
            r.test_recall[0],
            r.test_recall[1],
            r.test_recall[2],
            r.seconds,
            r.selection_label
        );
    }
}

/// `dlc train`: the `[train]` section of `config` (with an experiment file's top-level `seed` applied, as in
/// `dlc run`), or the defaults.
pub fn run(store: &Path, config: Option<&Path>, wait: bool, quiet: bool) -> Result<()> {
    let cfg = match config {
        Some(p) => {
            let cfg: TrainConfig = dlc_core::config_file::load_section(p, "train")?;
            match dlc_core::config_file::experiment_u64(p, "seed")? {
                Some(seed) => cfg.seeded(seed),
                None => cfg,
            }
        }
        None => TrainConfig::default(),
    };
    let _lock = super::lock_store(store, wait, false)?;
    let run = dlc_train::train(store, &cfg, &TrainBars::new(quiet), super::manifest::GIT_COMMIT)?;
    print(&run.summary.models);
    Ok(())
}

/// `dlc evaluate`.
pub fn run_evaluate(
    store: &Path,
    models: Option<&Path>,
    cases: EvalCases,
    only: &[String],
    quiet: bool,
) -> Result<()> {
    let default = store.join("models");
    let rows = dlc_train::evaluate(store, models.unwrap_or(&default), cases, only, &TrainBars::new(quiet))?;
    print(&rows);
    Ok(())
}
