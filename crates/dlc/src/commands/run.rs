//! `dlc run <experiment.toml>`: one config drives every stage: simulate (or a highD folder) → ingest →
//! label → features → train (every model, test predictions) → report (`reports/<name>/`: report.md,
//! tables.tex, figures, metrics.json, manifest.json). The whole file is validated before any work. Each stage
//! skips work whose inputs and config section are unchanged (simulation stamp, ingest content hashes,
//! labelling/features config hashes and store generations, the train stage's key in `<store>/stages.json`),
//! so a changed `[train]` retrains without relabelling, and a killed run resumes at the unfinished stage.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use crate::commands::train::{TrainConfig, TrainedModel, train, train_is_current};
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
    /// Seed of every random choice: overrides `simulate.seed`, `train.seed`, `train.dsa.seed`,
    /// `train.random_forest.seed` and seeds the report's bootstrap.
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
    /// Models and protocol (defaults when absent: every model, recording split, 50 epochs).
    #[serde(default)]
    pub train: TrainConfig,
    /// Report settings.
    #[serde(default)]
    pub report: ReportSection,
}

/// `[report]`.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReportSection {
    /// Output folder (default `reports/<name>`).
    pub dir: Option<PathBuf>,
    /// Bootstrap resamples of the 95 % intervals (0 = none).
    pub bootstrap_resamples: usize,
    /// Draw the figures (PNG and SVG).
    pub figures: bool,
    /// Reference model of the McNemar tests and the impact analysis.
    pub reference: String,
}

impl Default for ReportSection {
    fn default() -> Self {
        Self { dir: None, bootstrap_resamples: 1000, figures: true, reference: "dsa_dlc".into() }
    }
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
        exp.train.validate().with_context(|| format!("{}: [train]", path.display()))?;
        let cfg = exp.train_config();
        cfg.dsa.check().with_context(|| format!("{}: [train.dsa]", path.display()))?;
        cfg.logistic.check().with_context(|| format!("{}: [train.logistic]", path.display()))?;
        cfg.random_forest.check().with_context(|| format!("{}: [train.random_forest]", path.display()))?;
        if !cfg.models.contains(&exp.report.reference) && !cfg.models.is_empty() {
            bail!(
                "{}: report.reference = \"{}\" is not among train.models ({})",
                path.display(),
                exp.report.reference,
                cfg.models.join(", ")
            );
        }
        Ok(exp)
    }

    /// The `[train]` section with the experiment seed applied.
    pub fn train_config(&self) -> TrainConfig {
        self.train.clone().seeded(self.seed)
    }

    /// The config as run: the experiment seed applied everywhere it overrides a section's own seed.
    pub fn effective(&self) -> Experiment {
        let mut e = self.clone();
        e.train = self.train_config();
        if let Some(sim) = e.simulate.as_mut() {
            sim.seed = self.seed;
        }
        e
    }

    /// The report folder.
    pub fn report_dir(&self) -> PathBuf {
        self.report.dir.clone().unwrap_or_else(|| PathBuf::from("reports").join(&self.name))
    }
}

/// True when `dir/simulation.json` records exactly `cfg` (the output of an earlier, completed run).
fn simulation_unchanged(dir: &Path, cfg: &dlc_sim::SimConfig) -> bool {
    let Ok(bytes) = std::fs::read(dir.join("simulation.json")) else { return false };
    let Ok(v) = serde_json::from_slice::<serde_json::Value>(&bytes) else { return false };
    // Compare the JSON itself, so a key added to the simulator since (with its default) counts as a change.
    serde_json::to_value(cfg).is_ok_and(|now| v["config"] == now)
}

/// Wall seconds per stage, for the manifest.
#[derive(Debug, Default, Serialize)]
struct Timings(Vec<(String, f64)>);

impl Timings {
    fn time<T>(&mut self, stage: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
        let t0 = std::time::Instant::now();
        let out = f()?;
        self.0.push((stage.to_string(), t0.elapsed().as_secs_f64()));
        Ok(out)
    }
}

pub fn run(path: &Path, dry_run: bool, wait: bool, quiet: bool) -> Result<()> {
    let exp = Experiment::load(path)?;
    let train_cfg = exp.train_config();
    let source = match exp.data.source {
        Source::Simulate => format!("simulate → {}", exp.data.dir.display()),
        Source::Highd => format!("read highD from {}", exp.data.dir.display()),
    };
    let store_dir = exp.ingest.store.clone();
    let plan = [
        source,
        format!("ingest → {}", store_dir.display()),
        format!("label ({} protocol)", exp.labelling.protocol.name()),
        format!("features ({} protocol)", exp.features.protocol.name()),
        format!(
            "train {} ({} split, {} epochs)",
            train_cfg.models.join(", "),
            train_cfg.split.name(),
            train_cfg.dsa.epochs
        ),
        format!("report → {}", exp.report_dir().display()),
    ];
    println!("experiment {} (seed {}):", exp.name, exp.seed);
    for (i, p) in plan.iter().enumerate() {
        println!("  {}. {p}", i + 1);
    }
    if dry_run {
        return Ok(());
    }
    let _lock = super::lock_store(&store_dir, wait, true)?;
    let stages = progress::Stages::new(plan.len() as u64, quiet);
    let mut timings = Timings::default();
    let t_all = std::time::Instant::now();

    stages.next(if exp.data.source == Source::Simulate { "simulate" } else { "data" });
    if let (Source::Simulate, Some(sim)) = (exp.data.source, &exp.simulate) {
        let cfg = dlc_sim::SimConfig { seed: exp.seed, ..sim.clone() };
        if simulation_unchanged(&exp.data.dir, &cfg) {
            stages.println(format!(
                "simulate: unchanged ({} has this config's output)",
                exp.data.dir.display()
            ));
        } else {
            timings.time("simulate", || {
                // A stale stamp must not survive a run that is interrupted half-way.
                let _ = std::fs::remove_file(exp.data.dir.join("simulation.json"));
                let pb = stages.count(cfg.recordings as u64, "simulate");
                let summary = dlc_sim::simulate(&cfg, &exp.data.dir, &|_| pb.inc(1))?;
                pb.finish_and_clear();
                stages.println(format!(
                    "simulated {} recordings: {} vehicles, {} lane changes",
                    summary.recordings.len(),
                    summary.total.vehicles,
                    summary.total.lane_changes
                ));
                Ok(())
            })?;
        }
    }
    stages.next("ingest");
    let selection = exp.data.recordings.as_deref().map(dlc_highd::parse_selection).transpose()?;
    let recs = dlc_highd::discover(&exp.data.dir, selection.as_ref())?;
    let report = timings.time("ingest", || {
        let total: u64 = recs.iter().map(|r| r.total_bytes()).sum();
        let pb = stages.bytes(total, "ingest");
        let opts = dlc_highd::IngestOptions {
            lenient: exp.ingest.lenient,
            force: false,
            zstd_level: exp.ingest.zstd_level,
        };
        let report = dlc_highd::ingest(&recs, &store_dir, &opts, &|n| pb.inc(n))?;
        pb.finish_and_clear();
        Ok(report)
    })?;
    stages.println(report.to_string().trim_end());

    stages.next("label");
    let truth = (exp.data.source == Source::Simulate).then_some(exp.data.dir.as_path());
    let labels = timings.time("label", || {
        let pb = stages.count(recs.len() as u64, "label");
        let labels = dlc_label::label_store(&store_dir, &exp.labelling, truth, false, &|_| pb.inc(1))?;
        pb.finish_and_clear();
        Ok(labels)
    })?;
    stages.println(labels.to_string().trim_end());

    stages.next("features");
    let features = timings.time("features", || {
        let n_cases: u64 = labels.totals.cases.values().sum();
        let pb = stages.count(n_cases, "features");
        let f = dlc_features::compute_features(&store_dir, &exp.features, &|n| pb.inc(n))?;
        pb.finish_and_clear();
        Ok(f)
    })?;
    stages.println(features.to_string().trim_end());

    stages.next("train");
    let models_dir = train_cfg.model_dir.clone().unwrap_or_else(|| store_dir.join("models"));
    if train_is_current(&store_dir, &train_cfg)? {
        stages.println("train: unchanged (same [train] config, seed and features)");
    } else {
        let rows: Vec<TrainedModel> =
            timings.time("train", || stages.suspend(|| train(&store_dir, &train_cfg, quiet)))?;
        stages.suspend(|| super::train::print(&rows));
    }

    stages.next("report");
    let out = exp.report_dir();
    let opts = dlc_report::ReportOptions {
        experiment: exp.name.clone(),
        data_source: match exp.data.source {
            Source::Simulate => format!("simulated (dlc-sim) in {}", exp.data.dir.display()),
            Source::Highd => format!("highD at {}", exp.data.dir.display()),
        },
        protocol: match (exp.labelling.protocol.name(), exp.features.protocol.name()) {
            (l, f) if l == f => l.to_string(),
            (l, f) => format!("labelling {l}, features {f}"),
        },
        reference: exp.report.reference.clone(),
        bootstrap_resamples: exp.report.bootstrap_resamples,
        seed: exp.seed,
        figures: exp.report.figures,
    };
    let t_report = std::time::Instant::now();
    let built = dlc_report::build_report(&store_dir, &models_dir, &opts)?;
    timings.0.push(("report (metrics)".into(), t_report.elapsed().as_secs_f64()));
    timings.0.push(("total".into(), t_all.elapsed().as_secs_f64()));
    let manifest = super::manifest::manifest(path, &exp, &store_dir, &timings.0)?;
    dlc_report::write_report(&out, &store_dir, &built, exp.report.figures, &[("manifest.json", manifest)])?;
    stages.finish();
    print_summary(&built.data, &out);
    Ok(())
}

/// The end-of-run table: accuracy and macro-F1 per model, with the selection rule.
fn print_summary(d: &dlc_report::ReportData, out: &Path) {
    println!("{:<24} {:>9} {:>9} {:>9}  selection", "model", "accuracy", "macro-F1", "bal. acc");
    for m in &d.models {
        println!(
            "{:<24} {:>9.4} {:>9.4} {:>9.4}  {}{}",
            m.name,
            m.metrics.accuracy,
            m.metrics.macro_f1,
            m.metrics.balanced_accuracy,
            m.selection_label,
            if m.uses_test { " †" } else { "" }
        );
    }
    println!("report written to {}", out.display());
}
