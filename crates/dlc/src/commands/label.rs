//! `dlc label`.

use anyhow::Result;
use dlc_label::LabelConfig;

use crate::cli::LabelArgs;
use crate::progress;

pub fn run(a: LabelArgs, quiet: bool) -> Result<()> {
    let mut cfg = match &a.config {
        Some(p) => dlc_core::config_file::load_section::<LabelConfig>(p, "labelling")?,
        None => LabelConfig::default(),
    };
    if let Some(p) = a.protocol {
        cfg.protocol = p;
    }
    let n = dlc_store::Store::open_read(&a.store)?
        .table(dlc_core::tables::TRACKS)
        .map_or(0, |t| t.partitions.len());
    let pb = progress::count(n as u64, quiet, "label");
    let report = dlc_label::label_store(&a.store, &cfg, a.truth.as_deref(), a.force, &|_| pb.inc(1))?;
    pb.finish_and_clear();
    print!("{report}");
    println!("report saved to {}", a.store.join("labelling.json").display());
    Ok(())
}
