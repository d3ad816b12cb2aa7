//! `dlc features`.

use anyhow::Result;
use dlc_features::FeaturesConfig;

use crate::cli::FeaturesArgs;
use dlc_experiment::stages;

use crate::progress::Bars;

pub fn run(a: FeaturesArgs, quiet: bool) -> Result<()> {
    let mut cfg = match &a.config {
        Some(p) => dlc_core::config_file::load_section::<FeaturesConfig>(p, "features")?,
        None => FeaturesConfig::default(),
    };
    if let Some(p) = a.protocol {
        cfg.protocol = p;
    }
    let measured = super::Measured::start("features", quiet);
    let report =
        stages::features(&a.store, &cfg, a.truth.as_deref(), a.force, "features", &Bars::new(quiet))?;
    print!("{report}");
    measured.done(&report);
    Ok(())
}
