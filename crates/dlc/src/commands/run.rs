//! `dlc run <experiment.toml>`: one config drives the stages. Today the stages are simulate (or a highD
//! folder) → ingest → label → features → a summary over SQL; later stages (train, report) plug in here. Each
//! stage skips work whose inputs and config section are unchanged (simulation stamp, ingest content hashes,
//! labelling config hash).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use crate::progress;

/// Where the recordings come from.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// The built-in simulator writes them into `data.dir`.
    Simulate,
    /// A highD folder (`data.dir`, e.g. `datasets/highd/data`).
    Highd,
}

/// `[data]`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct DataSection {
    /// Source of the recordings.
    pub source: Source,
    /// Folder of `NN_*.csv` files.
    pub dir: PathBuf,
    /// Recording selection, e.g. `"1-57"`.
    #[serde(default)]
    pub recordings: Option<String>,
}

/// `[ingest]`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct IngestSection {
    /// Store directory.
    pub store: PathBuf,
    /// Consistency errors as warnings.
    #[serde(default)]
    pub lenient: bool,
    /// zstd level.
    #[serde(default = "default_level")]
    pub zstd_level: i32,
}

fn default_level() -> i32 {
    1
}

/// A whole experiment file.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    /// Name (report folder).
    pub name: String,
    /// Seed of every random choice (overrides `simulate.seed`).
    pub seed: u64,
    /// Input data.
    pub data: DataSection,
    /// Simulator settings (used when `data.source = "simulate"`).
    #[serde(default)]
    pub simulate: Option<dlc_sim::SimConfig>,
    /// Ingest settings.
    pub ingest: IngestSection,
    /// Labelling settings (SPEC defaults when absent).
    #[serde(default)]
    pub labelling: dlc_label::LabelConfig,
    /// Feature settings (SPEC defaults when absent).
    #[serde(default)]
    pub features: dlc_features::FeaturesConfig,
}

impl Experiment {
    /// Parses and validates an experiment file; paths are relative to the current directory.
    pub fn load(path: &Path) -> Result<Experiment> {
        let text = std::fs::read_to_string(path).with_context(|| format!("read {}", path.display()))?;
        let exp: Experiment =
            toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        if let Some(sim) = &exp.simulate {
            sim.validate().with_context(|| format!("{}: [simulate]", path.display()))?;
        }
        if exp.data.source == Source::Simulate && exp.simulate.is_none() {
            bail!("{}: data.source = \"simulate\" needs a [simulate] section", path.display());
        }
        if let Some(sel) = &exp.data.recordings {
            dlc_highd::parse_selection(sel)?;
        }
        exp.labelling.validate().with_context(|| format!("{}: [labelling]", path.display()))?;
        exp.features.validate().with_context(|| format!("{}: [features]", path.display()))?;
        Ok(exp)
    }
}

/// True when `dir/simulation.json` records exactly `cfg` (the output of an earlier, completed run).
fn simulation_unchanged(dir: &Path, cfg: &dlc_sim::SimConfig) -> bool {
    let Ok(bytes) = std::fs::read(dir.join("simulation.json")) else { return false };
    let Ok(v) = serde_json::from_slice::<serde_json::Value>(&bytes) else { return false };
    // Compare the JSON itself, so a key added to the simulator since (with its default) counts as a change.
    serde_json::to_value(cfg).is_ok_and(|now| v["config"] == now)
}

pub fn run(path: &Path, dry_run: bool, quiet: bool) -> Result<()> {
    let exp = Experiment::load(path)?;
    let plan = match exp.data.source {
        Source::Simulate => format!("simulate → {}", exp.data.dir.display()),
        Source::Highd => format!("read highD from {}", exp.data.dir.display()),
    };
    println!(
        "experiment {}: {plan}; ingest → {}; label; features; summary",
        exp.name,
        exp.ingest.store.display()
    );
    if dry_run {
        return Ok(());
    }
    if let (Source::Simulate, Some(sim)) = (exp.data.source, &exp.simulate) {
        let cfg = dlc_sim::SimConfig { seed: exp.seed, ..sim.clone() };
        if simulation_unchanged(&exp.data.dir, &cfg) {
            println!("simulate: unchanged ({} has this config's output)", exp.data.dir.display());
        } else {
            // A stale stamp must not survive a run that is interrupted half-way.
            let _ = std::fs::remove_file(exp.data.dir.join("simulation.json"));
            let pb = progress::count(cfg.recordings as u64, quiet, "simulate");
            let summary = dlc_sim::simulate(&cfg, &exp.data.dir, &|_| pb.inc(1))?;
            pb.finish_and_clear();
            println!(
                "simulated {} recordings: {} vehicles, {} lane changes",
                summary.recordings.len(),
                summary.total.vehicles,
                summary.total.lane_changes
            );
        }
    }
    let selection = exp.data.recordings.as_deref().map(dlc_highd::parse_selection).transpose()?;
    let recs = dlc_highd::discover(&exp.data.dir, selection.as_ref())?;
    let total: u64 = recs.iter().map(|r| r.total_bytes()).sum();
    let pb = progress::bytes(total, quiet, "ingest");
    let opts = dlc_highd::IngestOptions {
        lenient: exp.ingest.lenient,
        force: false,
        zstd_level: exp.ingest.zstd_level,
    };
    let report = dlc_highd::ingest(&recs, &exp.ingest.store, &opts, &|n| pb.inc(n))?;
    pb.finish_and_clear();
    print!("{report}");
    let truth = (exp.data.source == Source::Simulate).then_some(exp.data.dir.as_path());
    let pb = progress::count(recs.len() as u64, quiet, "label");
    let labels = dlc_label::label_store(&exp.ingest.store, &exp.labelling, truth, false, &|_| pb.inc(1))?;
    pb.finish_and_clear();
    print!("{labels}");
    let n_cases: u64 = labels.totals.cases.values().sum();
    let pb = progress::count(n_cases, quiet, "features");
    let features = dlc_features::compute_features(&exp.ingest.store, &exp.features, &|n| pb.inc(n))?;
    pb.finish_and_clear();
    print!("{features}");
    let store = dlc_store::Store::open_read(&exp.ingest.store)?;
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    for q in [
        "SELECT recording_id, COUNT(*) AS vehicles, SUM(numLaneChanges) AS lane_changes FROM tracks_meta GROUP BY recording_id ORDER BY recording_id",
        "SELECT m.drivingDirection AS direction, t.lane_from_right, ROUND(AVG(t.v_lon) * 3.6, 1) AS mean_kmh, COUNT(*) AS rows \
         FROM tracks t JOIN tracks_meta m ON t.recording_id = m.recording_id AND t.id = m.id \
         GROUP BY m.drivingDirection, t.lane_from_right ORDER BY direction, t.lane_from_right",
    ] {
        let batches = rt.block_on(dlc_store::run_sql(&store, q))?;
        println!("{}", dlc_store::format_batches(&batches, dlc_store::OutputFormat::Table)?);
    }
    Ok(())
}
