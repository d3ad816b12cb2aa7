//! `dlc label`.

use anyhow::{Context, Result};
use dlc_label::{LabelConfig, Protocol};

use crate::cli::{LabelArgs, ProtocolArg};
use crate::progress;

/// Reads a labelling config: the `[labelling]` table of the file, or its top-level keys.
pub fn read_config(path: &std::path::Path) -> Result<LabelConfig> {
    let text = std::fs::read_to_string(path).with_context(|| format!("read {}", path.display()))?;
    let value: toml::Table = toml::from_str(&text).with_context(|| format!("parse {}", path.display()))?;
    let table = match value.get("labelling") {
        Some(toml::Value::Table(t)) => t.clone(),
        _ => value,
    };
    let cfg = LabelConfig::from_toml_str(&toml::to_string(&table)?)
        .with_context(|| format!("config {}", path.display()))?;
    Ok(cfg)
}

pub fn run(a: LabelArgs, quiet: bool) -> Result<()> {
    let mut cfg = match &a.config {
        Some(p) => read_config(p)?,
        None => LabelConfig::default(),
    };
    if let Some(p) = a.protocol {
        cfg.protocol = match p {
            ProtocolArg::Paper => Protocol::Paper,
            ProtocolArg::Authors => Protocol::Authors,
        };
    }
    let n = dlc_store::Store::open_read(&a.store)?.table("tracks").map_or(0, |t| t.partitions.len());
    let pb = progress::count(n as u64, quiet, "label");
    let report = dlc_label::label_store(&a.store, &cfg, a.truth.as_deref(), a.force, &|_| pb.inc(1))?;
    pb.finish_and_clear();
    print!("{report}");
    println!("report saved to {}", a.store.join("labelling.json").display());
    Ok(())
}
