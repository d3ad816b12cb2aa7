//! `dlc features`.

use anyhow::{Context, Result};
use dlc_features::{FeaturesConfig, Protocol};

use crate::cli::{FeaturesArgs, ProtocolArg};
use crate::progress;

/// Reads a features config: the `[features]` table of the file, or its top-level keys.
pub fn read_config(path: &std::path::Path) -> Result<FeaturesConfig> {
    let text = std::fs::read_to_string(path).with_context(|| format!("read {}", path.display()))?;
    let value: toml::Table = toml::from_str(&text).with_context(|| format!("parse {}", path.display()))?;
    let table = match value.get("features") {
        Some(toml::Value::Table(t)) => t.clone(),
        _ => value,
    };
    let cfg: FeaturesConfig = toml::from_str(&toml::to_string(&table)?)
        .with_context(|| format!("config {}: [features]", path.display()))?;
    cfg.validate().with_context(|| format!("config {}", path.display()))?;
    Ok(cfg)
}

pub fn run(a: FeaturesArgs, quiet: bool) -> Result<()> {
    let mut cfg = match &a.config {
        Some(p) => read_config(p)?,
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
