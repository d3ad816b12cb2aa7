//! `dlc simulate`.

use anyhow::{Context, Result};
use dlc_sim::SimConfig;

use crate::cli::SimulateArgs;
use crate::progress;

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
    let pb = progress::count(cfg.recordings as u64, quiet, "simulate");
    let summary = dlc_sim::simulate(&cfg, &a.out, &|_| pb.inc(1))?;
    pb.finish_and_clear();
    if a.summary {
        print!("{summary}");
    } else {
        println!("wrote {} recordings to {}", cfg.recordings, a.out.display());
    }
    Ok(())
}
