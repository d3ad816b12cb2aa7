//! `dlc label`.

use anyhow::Result;
use dlc_label::LabelConfig;

use crate::cli::LabelArgs;
use dlc_experiment::stages;

use crate::progress::Bars;

pub fn run(a: LabelArgs, quiet: bool) -> Result<()> {
    let mut cfg = match &a.config {
        Some(p) => dlc_core::config_file::load_section::<LabelConfig>(p, "labelling")?,
        None => LabelConfig::default(),
    };
    if let Some(p) = a.protocol {
        cfg.protocol = p;
    }
    let bars = Bars::new(quiet);
    let measured = super::Measured::start("label", quiet);
    let report = stages::label(&a.store, &cfg, a.truth.as_deref(), a.force, "label", &bars)?;
    print!("{report}");
    println!("report saved to {}", a.store.join("labelling.json").display());
    measured.done(&report);
    Ok(())
}
