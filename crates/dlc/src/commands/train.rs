//! `dlc train`, `dlc evaluate` and `dlc import-predictions`: argument mapping and printing over `dlc-train`.

use std::path::Path;

use anyhow::Result;
use dlc_train::{EvalCases, ModelTable};

use crate::progress::Bars;

/// `dlc train`: the `[train]` section of `config` (with an experiment file's top-level `seed` applied, as in
/// `dlc run`), or the defaults.
pub fn run(store: &Path, config: Option<&Path>, wait: bool, quiet: bool) -> Result<()> {
    let cfg = config.map(dlc_experiment::load_train_config).transpose()?.unwrap_or_default();
    let _lock = super::lock_store(store, wait, false)?;
    let measured = super::Measured::start("train", quiet);
    let run = dlc_train::train(store, &cfg, &Bars::new(quiet), &super::build_info().git_commit)?;
    print!("{}", ModelTable(&run.summary.models));
    if let Some(note) = run.dropped_imports_note() {
        println!("{note}");
    }
    measured.done(&run);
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
    let rows = dlc_train::evaluate(store, models.unwrap_or(&default), cases, only, &Bars::new(quiet))?;
    print!("{}", ModelTable(&rows));
    Ok(())
}

/// `dlc import-predictions`.
pub fn run_import(a: &crate::cli::ImportArgs) -> Result<()> {
    let models = a.models.clone().unwrap_or_else(|| a.store.join("models"));
    let row = dlc_train::import_predictions(&a.store, &models, &a.name, &a.file)?;
    print!("{}", ModelTable(std::slice::from_ref(&row)));
    println!(
        "imported as {} (selection imported): `dlc report` and `dlc run` score it beside the trained models",
        row.model
    );
    Ok(())
}
