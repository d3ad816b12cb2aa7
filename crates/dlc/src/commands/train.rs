//! `dlc train`: fits the configured models on the features store with a held-out test split (SPEC §8), saves
//! each model directory, writes the `splits` and `predictions` stores and prints test accuracy per model.
//! `dlc evaluate`: loads saved model directories and predicts a split (or every case) of a features store.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use dlc_dsa::{DsaConfig, DsaModel, Variant};
use dlc_models::{
    FitData, ForestConfig, ForestModel, GapConfig, GapModel, LogisticConfig, LogisticModel, MobilConfig,
    MobilModel, Model, ModelInput, PredictionSet, Selection, SplitKind, SplitSide, argmax3, oversample_lc,
    read_splits, split, split_indices, write_predictions, write_training_outputs,
};
use serde::{Deserialize, Serialize};

use crate::progress;

/// Every model `dlc train` knows, in report order.
pub use dlc_models::MODEL_NAMES as ALL_MODELS;

/// `[train]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// `random` (the paper), `recording` (honest default) or `vehicle`.
    pub split: SplitKind,
    /// Share held out for testing (of cases, recordings or vehicles).
    pub test_fraction: f64,
    /// Share of the training side carved out for validation (model selection).
    pub valid_fraction: f64,
    /// Lane-change cases repeated this many times in training only.
    pub oversample_lc: usize,
    /// Seed of the splits.
    pub seed: u64,
    /// Models to fit (names from [`ALL_MODELS`]).
    pub models: Vec<String>,
    /// DSA-DLC settings (the variant is set per model name).
    pub dsa: DsaConfig,
    /// Logistic regression.
    pub logistic: LogisticConfig,
    /// Random forest.
    pub random_forest: ForestConfig,
    /// Gap acceptance.
    pub gap_acceptance: GapConfig,
    /// MOBIL.
    pub mobil: MobilConfig,
    /// Where model directories go (default `<store>/models`).
    pub model_dir: Option<PathBuf>,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            split: SplitKind::Recording,
            test_fraction: 0.1,
            valid_fraction: 0.1,
            oversample_lc: 16,
            seed: 1,
            models: ALL_MODELS.iter().map(|s| s.to_string()).collect(),
            dsa: DsaConfig::default(),
            logistic: LogisticConfig::default(),
            random_forest: ForestConfig::default(),
            gap_acceptance: GapConfig::default(),
            mobil: MobilConfig::default(),
            model_dir: None,
        }
    }
}

impl TrainConfig {
    /// Rejects unknown model names and out-of-range fractions, naming the key.
    pub fn validate(&self) -> Result<()> {
        for (i, m) in self.models.iter().enumerate() {
            if self.models[..i].contains(m) {
                bail!("train.models: \"{m}\" is listed twice");
            }
            if !ALL_MODELS.contains(&m.as_str()) {
                bail!("train.models: unknown model \"{m}\" (known: {})", ALL_MODELS.join(", "));
            }
        }
        for (k, v) in [("test_fraction", self.test_fraction), ("valid_fraction", self.valid_fraction)] {
            if !(v.is_finite() && v > 0.0 && v < 1.0) {
                bail!("train.{k}: expected a number in (0, 1), found {v}");
            }
        }
        Ok(())
    }

    /// This config with an experiment's `seed` applied to the split, the network and the forest.
    pub fn seeded(mut self, seed: u64) -> Self {
        self.seed = seed;
        self.dsa.seed = seed;
        self.random_forest.seed = seed;
        self
    }

    fn build(&self, name: &str) -> Box<dyn Model> {
        let dsa = |variant| -> Box<dyn Model> {
            Box::new(DsaModel::new(DsaConfig { variant, ..self.dsa.clone() }))
        };
        match name {
            "dsa_dlc_no_ego_ds" => dsa(Variant::NoEgoDs),
            "dsa_dlc_no_surround_ds" => dsa(Variant::NoSurroundDs),
            "dsa_dlc_no_ds" => dsa(Variant::NoDs),
            "logistic" => Box::new(LogisticModel::new(self.logistic.clone())),
            "random_forest" => Box::new(ForestModel::new(self.random_forest.clone())),
            "gap_acceptance" => Box::new(GapModel::new(self.gap_acceptance.clone())),
            "mobil" => Box::new(MobilModel::new(self.mobil.clone())),
            _ => dsa(Variant::Full),
        }
    }
}

/// One model's outcome on the test split.
#[derive(Debug, Clone, Serialize)]
pub struct TrainedModel {
    /// Model name.
    pub model: String,
    /// Selection (config spelling).
    pub selection: String,
    /// Selection rule as reports must print it.
    pub selection_label: String,
    /// Parameters.
    pub params: usize,
    /// Test accuracy.
    pub test_accuracy: f64,
    /// Recall of keep, left, right on the test split.
    pub test_recall: [f64; 3],
    /// Seconds to fit (0 for a `max_test_over_steps` companion: same run).
    pub seconds: f64,
}

/// Key of the train stage: the train config, the seed and the generations of the stores it reads.
fn train_key(store: &Path, cfg: &TrainConfig) -> Result<String> {
    let key = serde_json::json!({
        "train": cfg,
        "inputs": dlc_report::collect::input_generations(store)?,
        "version": env!("CARGO_PKG_VERSION"),
    });
    Ok(dlc_highd::hash::hash_bytes(&serde_json::to_vec(&key)?))
}

fn stages_file(store: &Path) -> PathBuf {
    store.join("stages.json")
}

fn stage_key(store: &Path, stage: &str) -> Option<String> {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(stages_file(store)).ok()?).ok()?;
    v.get(stage)?.as_str().map(str::to_string)
}

fn set_stage_key(store: &Path, stage: &str, key: Option<&str>) -> Result<()> {
    let mut v: serde_json::Value = std::fs::read(stages_file(store))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .unwrap_or_else(|| serde_json::json!({}));
    if let Some(obj) = v.as_object_mut() {
        match key {
            Some(k) => obj.insert(stage.into(), k.into()),
            None => obj.remove(stage),
        };
    }
    dlc_store::write_atomic(&stages_file(store), &serde_json::to_vec_pretty(&v)?)?;
    Ok(())
}

/// True when the store's models and predictions come from a completed `train` with exactly this config on
/// the current features (the key `train` records in `<store>/stages.json` when it finishes).
pub fn train_is_current(store: &Path, cfg: &TrainConfig) -> Result<bool> {
    Ok(stage_key(store, "train").as_deref() == Some(train_key(store, cfg)?.as_str()))
}

/// The model folders under `root` (those holding a `model.json`; hidden temporary folders skipped), sorted.
fn model_dirs(root: &Path) -> Result<Vec<PathBuf>> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(root)
        .with_context(|| format!("read model directory {}", root.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| !p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.')))
        .filter(|p| p.join(dlc_models::MODEL_JSON).is_file())
        .collect();
    dirs.sort();
    Ok(dirs)
}

/// Directory name of a model's `max_test_over_steps` companion next to the model itself.
pub fn companion_dir_name(model: &str) -> String {
    format!("{model}.{}", Selection::MaxTestOverSteps.name())
}

/// Fits every configured model on the store's features: writes the `splits` table, each model directory
/// (plus `<name>.max_test_over_steps` companions), the test-split `predictions`, and returns one row per
/// model (companions included).
pub fn train(store: &Path, cfg: &TrainConfig, quiet: bool) -> Result<Vec<TrainedModel>> {
    cfg.validate()?;
    // Cleared first: a run killed mid-way must not look finished.
    set_stage_key(store, "train", None)?;
    let fs =
        dlc_features::load_features_dir(store, None).context("load features (run `dlc features` first)")?;
    let input = ModelInput::from(fs);
    input.validate()?;
    let outer = split(&input, cfg.split, cfg.test_fraction, cfg.seed)?;
    let inner = split_indices(&input, &outer.train, cfg.split, cfg.valid_fraction, cfg.seed.wrapping_add(1))?;
    let mut sides = vec![SplitSide::Train; input.len()];
    for &i in &inner.test {
        sides[i] = SplitSide::Validation;
    }
    for &i in &outer.test {
        sides[i] = SplitSide::Test;
    }
    let split_info = serde_json::json!({
        "kind": cfg.split.name(),
        "test_fraction": cfg.test_fraction,
        "valid_fraction": cfg.valid_fraction,
        "seed": cfg.seed,
        "oversample_lc": cfg.oversample_lc,
        "train": inner.train.len(),
        "validation": inner.test.len(),
        "test": outer.test.len(),
    });
    let all_case_ids = input.case_ids.clone();
    let train_idx = oversample_lc(&input, &inner.train, cfg.oversample_lc);
    let (train_in, valid_in, test_in) =
        (input.select(&train_idx), input.select(&inner.test), input.select(&outer.test));
    drop(input);
    if test_in.is_empty() || train_in.is_empty() {
        bail!(
            "the {} split left an empty side ({} train, {} test cases): add recordings or change train.split",
            cfg.split.name(),
            train_in.len(),
            test_in.len()
        );
    }
    if !quiet {
        eprintln!(
            "split {}: {} train cases ({} after ×{} lane-change oversampling), {} validation, {} test",
            cfg.split.name(),
            inner.train.len(),
            train_in.len(),
            cfg.oversample_lc,
            valid_in.len(),
            test_in.len()
        );
    }
    let model_root = cfg.model_dir.clone().unwrap_or_else(|| store.join("models"));
    let mut rows = Vec::new();
    let mut all_probs = Vec::new();
    let mut produced: Vec<String> = Vec::new();
    for name in &cfg.models {
        let mut model = cfg.build(name);
        let pb = progress::count(cfg.dsa.epochs as u64, quiet || !name.starts_with("dsa"), name);
        let data = FitData { train: &train_in, valid: Some(&valid_in), test: Some(&test_in) };
        let report = model
            .fit(data, &|e| {
                pb.set_position(e.epoch as u64);
                pb.set_message(format!(
                    "{name} loss {:.4} valid acc {:.3}",
                    e.train_loss,
                    e.valid_accuracy.unwrap_or(f64::NAN)
                ));
            })
            .with_context(|| format!("fit {name}"))?;
        pb.finish_and_clear();
        let mut fitted: Vec<(String, Box<dyn Model>, f64)> = Vec::new();
        // (`produced` collects every model folder this run writes; others are pruned below.)
        let companion = model.max_test_companion();
        fitted.push((name.clone(), model, report.seconds));
        if let Some(c) = companion {
            fitted.push((companion_dir_name(name), c, 0.0));
        }
        for (dir_name, model, seconds) in fitted {
            produced.push(dir_name.clone());
            let selection = model.fit_report().map(|r| r.selection).unwrap_or(Selection::LastEpoch);
            let probs = model.predict_proba(&test_in)?;
            model.save(&model_root.join(&dir_name)).with_context(|| format!("save {dir_name}"))?;
            let (acc, recall) = score(&probs, &test_in.labels);
            rows.push(TrainedModel {
                model: name.clone(),
                selection: selection.name().to_string(),
                selection_label: selection.label().to_string(),
                params: model.param_count(),
                test_accuracy: acc,
                test_recall: recall,
                seconds,
            });
            all_probs.push((name.clone(), selection, probs));
        }
    }
    let sets: Vec<PredictionSet<'_>> = all_probs
        .iter()
        .map(|(name, selection, probs)| PredictionSet {
            model: name,
            split: SplitSide::Test.name(),
            selection: *selection,
            case_ids: &test_in.case_ids,
            probs,
        })
        .collect();
    // Model folders first (with train.json, stale folders of models no longer configured removed), then the
    // splits and predictions in one store commit, then the stage key: a kill leaves the key cleared.
    let summary = serde_json::json!({ "config": cfg, "split": split_info, "models": rows });
    let mut bytes = serde_json::to_vec_pretty(&summary)?;
    bytes.push(b'\n');
    std::fs::create_dir_all(&model_root).with_context(|| format!("create {}", model_root.display()))?;
    dlc_store::write_atomic(&model_root.join(dlc_report::collect::TRAIN_SUMMARY), &bytes)?;
    for dir in model_dirs(&model_root)? {
        let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if !produced.contains(&name) {
            std::fs::remove_dir_all(&dir).with_context(|| format!("remove stale model {}", dir.display()))?;
        }
    }
    let info = serde_json::json!({
        "split_kind": cfg.split.name(),
        "inputs": dlc_report::collect::input_generations(store)?,
    });
    write_training_outputs(store, &all_case_ids, &sides, split_info, &sets, &info)?;
    set_stage_key(store, "train", Some(&train_key(store, cfg)?))?;
    Ok(rows)
}

/// Accuracy and per-class recall (NaN for a class without cases).
fn score(probs: &[[f32; 3]], labels: &[u8]) -> (f64, [f64; 3]) {
    let pred: Vec<u8> = probs.iter().map(argmax3).collect();
    let correct = pred.iter().zip(labels).filter(|(p, l)| p == l).count();
    let mut recall = [f64::NAN; 3];
    for (c, r) in recall.iter_mut().enumerate() {
        let n = labels.iter().filter(|&&l| l as usize == c).count();
        let hit = labels.iter().zip(&pred).filter(|&(&l, &p)| l as usize == c && p as usize == c).count();
        if n > 0 {
            *r = hit as f64 / n as f64;
        }
    }
    (correct as f64 / pred.len().max(1) as f64, recall)
}

/// Prints the per-model table.
pub fn print(rows: &[TrainedModel]) {
    println!(
        "{:<24} {:>8} {:>9} {:>8} {:>8} {:>8} {:>8}  selection",
        "model", "params", "accuracy", "keep", "left", "right", "fit s"
    );
    for r in rows {
        println!(
            "{:<24} {:>8} {:>9.4} {:>8.4} {:>8.4} {:>8.4} {:>8.1}  {}",
            r.model,
            r.params,
            r.test_accuracy,
            r.test_recall[0],
            r.test_recall[1],
            r.test_recall[2],
            r.seconds,
            r.selection_label
        );
    }
}

/// Which cases `dlc evaluate` predicts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum EvalCases {
    /// The test side of the store's `splits` table.
    Test,
    /// The validation side.
    Validation,
    /// The training side (before oversampling).
    Train,
    /// Every case of the features store (e.g. models trained on another data set).
    All,
}

/// Loads every model directory under `models` (or only `only`), predicts the chosen cases of the store's
/// features, writes them to the `predictions` table (replacing those partitions) and returns one row per model.
pub fn evaluate(
    store: &Path,
    models: &Path,
    cases: EvalCases,
    only: &[String],
    quiet: bool,
) -> Result<Vec<TrainedModel>> {
    let fs =
        dlc_features::load_features_dir(store, None).context("load features (run `dlc features` first)")?;
    let input = ModelInput::from(fs);
    input.validate()?;
    let (split_name, idx): (&str, Vec<usize>) = match cases {
        EvalCases::All => ("all", (0..input.len()).collect()),
        side => {
            let side = match side {
                EvalCases::Test => SplitSide::Test,
                EvalCases::Validation => SplitSide::Validation,
                _ => SplitSide::Train,
            };
            let (map, _) = read_splits(store)?;
            let idx: Vec<usize> = input
                .case_ids
                .iter()
                .enumerate()
                .filter(|(_, id)| map.get(id) == Some(&side))
                .map(|(i, _)| i)
                .collect();
            (side.name(), idx)
        }
    };
    let sub = input.select(&idx);
    drop(input);
    if sub.is_empty() {
        bail!("no {split_name} cases in {} (train first, or use --cases all)", store.display());
    }
    let mut dirs = model_dirs(models)?;
    let base = |p: &Path| {
        let n = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        n.strip_suffix(&format!(".{}", Selection::MaxTestOverSteps.name())).map(str::to_string).unwrap_or(n)
    };
    if !only.is_empty() {
        dirs.retain(|d| only.contains(&base(d)));
    }
    if dirs.is_empty() {
        bail!("no model directories (with {}) under {}", dlc_models::MODEL_JSON, models.display());
    }
    let pb = progress::count(dirs.len() as u64, quiet, "evaluate");
    let mut rows = Vec::new();
    let mut all = Vec::new();
    for d in &dirs {
        let model = dlc_dsa::load_model(d).with_context(|| format!("load {}", d.display()))?;
        let selection = model.fit_report().map(|r| r.selection).unwrap_or(Selection::LastEpoch);
        let probs = model.predict_proba(&sub).with_context(|| format!("predict with {}", d.display()))?;
        let (acc, recall) = score(&probs, &sub.labels);
        rows.push(TrainedModel {
            model: base(d),
            selection: selection.name().to_string(),
            selection_label: selection.label().to_string(),
            params: model.param_count(),
            test_accuracy: acc,
            test_recall: recall,
            seconds: model.fit_report().map(|r| r.seconds).unwrap_or(0.0),
        });
        all.push((base(d), selection, probs));
        pb.inc(1);
    }
    pb.finish_and_clear();
    let sets: Vec<PredictionSet<'_>> = all
        .iter()
        .map(|(name, selection, probs)| PredictionSet {
            model: name,
            split: split_name,
            selection: *selection,
            case_ids: &sub.case_ids,
            probs,
        })
        .collect();
    let info = serde_json::json!({
        "evaluated_from": models.display().to_string(),
        "inputs": dlc_report::collect::input_generations(store)?,
    });
    // Test predictions from other model folders no longer come from the recorded training run.
    if split_name == SplitSide::Test.name() && models != store.join("models") {
        set_stage_key(store, "train", None)?;
    }
    write_predictions(store, &sets, &info, false)?;
    Ok(rows)
}

/// `dlc evaluate`.
pub fn run_evaluate(
    store: &Path,
    models: Option<&Path>,
    cases: EvalCases,
    only: &[String],
    quiet: bool,
) -> Result<()> {
    let default = store.join("models");
    let rows = evaluate(store, models.unwrap_or(&default), cases, only, quiet)?;
    print(&rows);
    Ok(())
}

/// `dlc train`.
pub fn run(store: &Path, config: Option<&Path>, quiet: bool) -> Result<()> {
    let cfg: TrainConfig = match config {
        Some(p) => {
            let mut cfg: TrainConfig = super::read_section(p, "train")?;
            // An experiment file's top-level seed applies as in `dlc run`.
            let text = std::fs::read_to_string(p)?;
            if let Some(seed) = toml::from_str::<toml::Table>(&text)?.get("seed").and_then(|v| v.as_integer())
            {
                let seed =
                    u64::try_from(seed).map_err(|_| anyhow::anyhow!("{}: seed must be ≥ 0", p.display()))?;
                cfg = cfg.seeded(seed);
            }
            cfg
        }
        None => TrainConfig::default(),
    };
    let rows = train(store, &cfg, quiet)?;
    print(&rows);
    Ok(())
}
