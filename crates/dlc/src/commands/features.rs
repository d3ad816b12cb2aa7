//! `dlc features`.

use anyhow::{Context, Result};
use dlc_features::{FeaturesConfig, Protocol};

use crate::cli::{FeaturesArgs, ProtocolArg};
use crate::progress;

pub fn run(a: FeaturesArgs, quiet: bool) -> Result<()> {
    let mut cfg = match &a.config {
        Some(p) => {
            let cfg: FeaturesConfig = super::read_section(p, "features")?;
            cfg.validate().with_context(|| format!("config {}", p.display()))?;
            cfg
        }
        None => FeaturesConfig::default(),
    };
    if let Some(p) = a.protocol {
        cfg.protocol = match p {
            ProtocolArg::Paper => Protocol::Paper,
            ProtocolArg::Authors => Protocol::Authors,
        };
    }
    cfg.force |= a.force;
    let cases = dlc_store::Store::open_read(&a.store)?
        .table("cases")
        .map_or(0, |t| t.partitions.values().map(|p| p.rows).sum());
    let pb = progress::count(cases, quiet, "features");
    let report = dlc_features::compute_features(&a.store, &cfg, &|n| pb.inc(n))?;
    pb.finish_and_clear();
    print!("{report}");
    Ok(())
}
