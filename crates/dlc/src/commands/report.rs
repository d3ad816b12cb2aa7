//! `dlc report`: the report of a trained store outside `dlc run` (same files, without the run manifest).

use anyhow::Result;

use crate::cli::ReportArgs;

/// Builds and writes the report.
pub fn run(a: ReportArgs) -> Result<()> {
    let models = a.models.clone().unwrap_or_else(|| a.store.join("models"));
    let name = a.name.clone().unwrap_or_else(|| {
        a.out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "report".into())
    });
    let protocol = dlc_store::Store::open_read(&a.store)
        .ok()
        .and_then(|s| {
            s.table(dlc_core::tables::FEATURES)?
                .partitions
                .values()
                .next()?
                .info
                .get("protocol")?
                .as_str()
                .map(str::to_string)
        })
        .unwrap_or_else(|| "unknown".into());
    let defaults = dlc_train::ReportSection::default();
    let opts = dlc_report::ReportOptions {
        experiment: name,
        data_source: format!("store {}", a.store.display()),
        protocol,
        reference: a.reference.clone().unwrap_or(defaults.reference),
        bootstrap_resamples: a.resamples.unwrap_or(defaults.bootstrap_resamples),
        seed: a.seed,
        figures: !a.no_figures,
    };
    let built = dlc_report::build_report(&a.store, &models, &opts)?;
    dlc_report::write_report(&a.out, &a.store, &built, !a.no_figures, &[])?;
    println!("report written to {}", a.out.display());
    Ok(())
}
