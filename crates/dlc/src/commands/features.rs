//! `dlc features`.

use anyhow::Result;
use dlc_features::FeaturesConfig;

use crate::cli::FeaturesArgs;
use crate::progress;

pub fn run(a: FeaturesArgs, quiet: bool) -> Result<()> {
    let mut cfg = match &a.config {
        Some(p) => dlc_core::config_file::load_section::<FeaturesConfig>(p, "features")?,
        None => FeaturesConfig::default(),
    };
    if let Some(p) = a.protocol {
        cfg.protocol = p;
    }
    let cases = dlc_store::Store::open_read(&a.store)?
        .table(dlc_core::tables::CASES)
        .map_or(0, |t| t.partitions.values().map(|p| p.rows).sum());
    let pb = progress::count(cases, quiet, "features");
    let report = dlc_features::compute_features(&a.store, &cfg, a.force, &|n| pb.inc(n))?;
    pb.finish_and_clear();
    print!("{report}");
    Ok(())
}
