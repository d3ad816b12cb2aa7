//! `dlc simulate`.

use anyhow::{Context, Result};
use dlc_sim::SimConfig;

use crate::cli::SimulateArgs;
use dlc_experiment::stages;

use crate::progress::Bars;

pub fn run(a: SimulateArgs, quiet: bool) -> Result<()> {
    let mut cfg = match &a.config {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("read {}", p.display()))?;
            SimConfig::from_toml_str(&text).with_context(|| format!("config {}", p.display()))?
        }
        None => SimConfig::default(),
    };
    if let Some(n) = a.recordings {
        cfg.recordings = n;
    }
    if let Some(s) = a.seed {
        cfg.seed = s;
    }
    if let Some(d) = a.duration {
        cfg.duration_s = d;
    }
    cfg.validate()?;
    let measured = super::Measured::start("simulate", quiet);
    let summary = stages::simulate(&cfg, &a.out, &Bars::new(quiet))?;
    if a.summary {
        print!("{summary}");
    } else {
        println!("wrote {} recordings to {}", cfg.recordings, a.out.display());
    }
    measured.done(&summary);
    Ok(())
}
