//! `dlc label`.

use anyhow::{Context, Result};
use dlc_label::{LabelConfig, Protocol};

use crate::cli::{LabelArgs, ProtocolArg};
use crate::progress;

pub fn run(a: LabelArgs, quiet: bool) -> Result<()> {
    let mut cfg = match &a.config {
        Some(p) => {
            let cfg: LabelConfig = super::read_section(p, "labelling")?;
            cfg.validate().with_context(|| format!("config {}", p.display()))?;
            cfg
        }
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
