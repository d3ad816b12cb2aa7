//! `dlc train`: fits the configured models on the features store with a held-out test split (SPEC §8), saves
//! each model directory, writes the `predictions` store and prints test accuracy per model.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use dlc_dsa::{DsaConfig, DsaModel, Variant};
use dlc_models::{
    FitData, ForestConfig, ForestModel, GapConfig, GapModel, LogisticConfig, LogisticModel, MobilConfig,
    MobilModel, Model, ModelInput, PredictionSet, SplitKind, oversample_lc, split, split_indices,
    write_predictions,
};
use serde::{Deserialize, Serialize};

use crate::progress;

/// Every model `dlc train` knows, in report order.
pub const ALL_MODELS: [&str; 8] = [
    "dsa_dlc",
    "dsa_dlc_no_ego_ds",
    "dsa_dlc_no_surround_ds",
    "dsa_dlc_no_ds",
    "logistic",
    "random_forest",
    "gap_acceptance",
    "mobil",
];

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
        for m in &self.models {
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

/// One model's outcome.
#[derive(Debug, Clone, Serialize)]
pub struct TrainedModel {
    /// Model name.
    pub model: String,
    /// Parameters.
    pub params: usize,
    /// Selection rule as reports must print it.
    pub selection: String,
    /// Test accuracy.
    pub test_accuracy: f64,
    /// Recall of keep, left, right on the test split.
    pub test_recall: [f64; 3],
    /// Seconds to fit.
    pub seconds: f64,
}

/// Fits every configured model on the store's features; returns one row per model.
pub fn train(store: &Path, cfg: &TrainConfig, quiet: bool) -> Result<Vec<TrainedModel>> {
    cfg.validate()?;
    let fs =
        dlc_features::load_features_dir(store, None).context("load features (run `dlc features` first)")?;
    let input = ModelInput::from(fs);
    input.validate()?;
    let outer = split(&input, cfg.split, cfg.test_fraction, cfg.seed)?;
    let inner = split_indices(&input, &outer.train, cfg.split, cfg.valid_fraction, cfg.seed.wrapping_add(1))?;
    let train_idx = oversample_lc(&input, &inner.train, cfg.oversample_lc);
    let (train_in, valid_in, test_in) =
        (input.select(&train_idx), input.select(&inner.test), input.select(&outer.test));
    if test_in.is_empty() || train_in.is_empty() {
        bail!(
            "the {} split left an empty side ({} train, {} test cases): add recordings or change train.split",
            cfg.split.name(),
            train_in.len(),
            test_in.len()
        );
    }
    println!(
        "split {}: {} train cases ({} after ×{} lane-change oversampling), {} validation, {} test",
        cfg.split.name(),
        inner.train.len(),
        train_in.len(),
        cfg.oversample_lc,
        valid_in.len(),
        test_in.len()
    );
    let model_root = cfg.model_dir.clone().unwrap_or_else(|| store.join("models"));
    let mut rows = Vec::new();
    let mut all_probs = Vec::new();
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
        let probs = model.predict_proba(&test_in)?;
        model.save(&model_root.join(name)).with_context(|| format!("save {name}"))?;
        let pred: Vec<u8> = probs.iter().map(argmax).collect();
        let correct = pred.iter().zip(&test_in.labels).filter(|(p, l)| p == l).count();
        let mut recall = [f64::NAN; 3];
        for (c, r) in recall.iter_mut().enumerate() {
            let n = test_in.labels.iter().filter(|&&l| l as usize == c).count();
            let hit = test_in
                .labels
                .iter()
                .zip(&pred)
                .filter(|&(&l, &p)| l as usize == c && p as usize == c)
                .count();
            if n > 0 {
                *r = hit as f64 / n as f64;
            }
        }
        rows.push(TrainedModel {
            model: name.clone(),
            params: model.param_count(),
            selection: report.selection.label().to_string(),
            test_accuracy: correct as f64 / pred.len() as f64,
            test_recall: recall,
            seconds: report.seconds,
        });
        all_probs.push((name.clone(), report.selection, probs));
    }
    let sets: Vec<PredictionSet<'_>> = all_probs
        .iter()
        .map(|(name, selection, probs)| PredictionSet {
            model: name,
            split: "test",
            selection: *selection,
            case_ids: &test_in.case_ids,
            probs,
        })
        .collect();
    write_predictions(store, &sets, &serde_json::to_value(cfg).unwrap_or_default())?;
    Ok(rows)
}

fn argmax(p: &[f32; 3]) -> u8 {
    let mut best = 0;
    for k in 1..3 {
        if p[k] > p[best] {
            best = k;
        }
    }
    best as u8
}

/// Prints the per-model table.
pub fn print(rows: &[TrainedModel]) {
    println!(
        "{:<24} {:>8} {:>9} {:>8} {:>8} {:>8} {:>8}  selection",
        "model", "params", "test acc", "keep", "left", "right", "fit s"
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
            r.selection
        );
    }
}

pub fn run(store: &Path, config: Option<&Path>, quiet: bool) -> Result<()> {
    let cfg: TrainConfig = match config {
        Some(p) => super::read_section(p, "train")?,
        None => TrainConfig::default(),
    };
    let rows = train(store, &cfg, quiet)?;
    print(&rows);
    Ok(())
}
