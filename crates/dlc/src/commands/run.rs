//! `dlc run <experiment.toml>`: one config drives every stage (`dlc_experiment::run`): simulate (or a highD
//! folder) → ingest → label → features → train → report (`reports/<name>/`). The whole file is checked before
//! any work; each stage skips work whose lineage is unchanged; `--explain` prints, per stage, why it ran or
//! was skipped. It ends (unless `--quiet`) with one line per stage run: wall time, throughput, peak memory.

use std::path::Path;

use anyhow::Result;
use dlc_experiment::{Experiment, RunOptions};

use crate::progress::Bars;

/// Prints the plan, then (unless `dry_run`) runs the experiment and prints each report's summary.
pub fn run(path: &Path, dry_run: bool, explain: bool, wait: bool, quiet: bool) -> Result<()> {
    let exp = Experiment::load(path)?;
    let plan = dlc_experiment::plan(&exp);
    println!("experiment {} (seed {}):", exp.name, exp.seed);
    for (i, p) in plan.iter().enumerate() {
        println!("  {}. {p}", i + 1);
    }
    if dry_run {
        return Ok(());
    }
    let opts = RunOptions { build: super::build_info().clone(), lock: super::lock_policy(wait) };
    let display = Bars::run(plan.len() as u64, quiet, explain);
    let outcome = dlc_experiment::run(path, &exp, &opts, &display)?;
    for r in &outcome.reports {
        print!("{r}");
    }
    if exp.has_arms() {
        println!("comparison written to {}", outcome.report_dir.display());
    }
    if !quiet {
        print!("{}", dlc_experiment::StageTable(&outcome.stages));
    }
    Ok(())
}
