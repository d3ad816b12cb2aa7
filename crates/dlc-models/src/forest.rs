//! Random forest (smartcore `RandomForestClassifier`, seeded) on the standardised flattened input.
//!
//! smartcore 0.7 gives a forest's votes only as the winning class and cannot serialise a fitted forest
//! without its `serde` feature (which pulls `typetag`, not in this workspace). So the forest is built as
//! `n_trees` smartcore forests of one tree each (each with smartcore's stratified bootstrap and its
//! per-split random feature subset of size `m`, seed `seed + 7919·t`), fitted in parallel; the class
//! probabilities are the vote fractions. Saving writes the standardised training rows (`train_x.f32`,
//! little-endian) and the labels; loading refits, which reproduces the same trees because every tree is
//! seeded.

use std::path::Path;
use std::time::Instant;

use dlc_core::check::{Check, ConfigIssue, Issues};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use smartcore::ensemble::random_forest_classifier::{
    RandomForestClassifier, RandomForestClassifierParameters,
};
use smartcore::linalg::basic::matrix::DenseMatrix;

use crate::logistic::{finish_one_shot, not_fitted, one_shot_report, standardised_flat};
use crate::model::{
    FORMAT_VERSION, MODEL_JSON, read_f32_file, read_json, write_f32_file, write_json, write_model_dir,
};
use crate::{
    EpochStats, FLAT_LEN, FitData, FitReport, Model, ModelError, ModelInput, N_CLASSES, Result, Standardizer,
};

/// Kind name of the random-forest baseline.
pub const KIND: &str = "random_forest";
const TRAIN_X: &str = "train_x.f32";

/// Config of the random forest (`[models.random_forest]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ForestConfig {
    /// Trees, default 100.
    pub n_trees: u16,
    /// Maximum depth (None = unlimited), default None.
    pub max_depth: Option<u16>,
    /// Minimum samples in a leaf, default 1.
    pub min_samples_leaf: usize,
    /// Minimum samples to split, default 2.
    pub min_samples_split: usize,
    /// Features tried per split (None = ⌊√465⌋ = 21), default None.
    pub m: Option<usize>,
    /// Seed, default 42.
    pub seed: u64,
}

impl Default for ForestConfig {
    fn default() -> Self {
        Self { n_trees: 100, max_depth: None, min_samples_leaf: 1, min_samples_split: 2, m: None, seed: 42 }
    }
}

impl Check for ForestConfig {
    fn check(&self) -> Vec<ConfigIssue> {
        let mut i = Issues::default();
        i.at_least_one("n_trees", usize::from(self.n_trees));
        i.at_least_one("min_samples_leaf", self.min_samples_leaf);
        i.require(
            self.min_samples_split >= 2,
            "min_samples_split",
            format!("must be ≥ 2, found {}", self.min_samples_split),
        );
        if let Some(m) = self.m {
            i.require((1..=FLAT_LEN).contains(&m), "m", format!("must be in 1..={FLAT_LEN}, found {m}"));
        }
        if let Some(d) = self.max_depth {
            i.require(d >= 1, "max_depth", "must be ≥ 1");
        }
        i.into_vec()
    }
}

type Tree = RandomForestClassifier<f32, u32, DenseMatrix<f32>, Vec<u32>>;

#[derive(Serialize, Deserialize)]
struct Saved {
    kind: String,
    format_version: u32,
    config: ForestConfig,
    standardizer: Standardizer,
    labels: Vec<u8>,
    report: Option<FitReport>,
}

struct Fitted {
    standardizer: Standardizer,
    trees: Vec<Tree>,
    /// Standardised training rows and labels, kept for saving.
    train_x: Vec<f32>,
    labels: Vec<u8>,
}

/// Random-forest baseline.
pub struct ForestModel {
    /// Its config.
    pub config: ForestConfig,
    fitted: Option<Fitted>,
    report: Option<FitReport>,
}

impl std::fmt::Debug for ForestModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ForestModel")
            .field("config", &self.config)
            .field("fitted", &self.fitted.is_some())
            .finish()
    }
}

fn fit_trees(config: &ForestConfig, x: &[f32], labels: &[u8]) -> Result<Vec<Tree>> {
    let n = labels.len();
    let fail = |e: smartcore::error::Failed| ModelError::Fit { model: KIND.into(), message: e.to_string() };
    let m = DenseMatrix::new(n, FLAT_LEN, x.to_vec(), false).map_err(fail)?;
    let y: Vec<u32> = labels.iter().map(|&l| l as u32).collect();
    (0..config.n_trees as u64)
        .into_par_iter()
        .map(|t| {
            let mut p = RandomForestClassifierParameters::default()
                .with_n_trees(1)
                .with_min_samples_leaf(config.min_samples_leaf)
                .with_min_samples_split(config.min_samples_split)
                .with_seed(config.seed.wrapping_add(t.wrapping_mul(7919)));
            if let Some(d) = config.max_depth {
                p = p.with_max_depth(d);
            }
            if let Some(k) = config.m {
                p = p.with_m(k);
            }
            RandomForestClassifier::fit(&m, &y, p).map_err(fail)
        })
        .collect()
}

impl ForestModel {
    /// An unfitted model.
    pub fn new(config: ForestConfig) -> Self {
        Self { config, fitted: None, report: None }
    }

    /// Loads a model directory (refits the seeded trees on the saved standardised training rows).
    pub fn load(dir: &Path) -> Result<Self> {
        let s: Saved = read_json(&dir.join(MODEL_JSON))?;
        crate::model::check_kind(dir, &s.kind, KIND)?;
        let train_x = read_f32_file(&dir.join(TRAIN_X))?;
        if train_x.len() != s.labels.len() * FLAT_LEN {
            return Err(ModelError::ModelDir {
                path: dir.into(),
                message: format!("{TRAIN_X} holds {} values for {} labels", train_x.len(), s.labels.len()),
            });
        }
        let trees = fit_trees(&s.config, &train_x, &s.labels)?;
        Ok(Self {
            config: s.config,
            fitted: Some(Fitted { standardizer: s.standardizer, trees, train_x, labels: s.labels }),
            report: s.report,
        })
    }
}

impl Model for ForestModel {
    fn kind(&self) -> String {
        KIND.into()
    }

    fn fit(&mut self, data: FitData<'_>, progress: &dyn Fn(EpochStats)) -> Result<FitReport> {
        crate::config_ok(&self.config, KIND)?;
        let train = data.train;
        train.validate()?;
        if train.is_empty() {
            return Err(ModelError::Input(format!("{KIND}: no training cases")));
        }
        let start = Instant::now();
        let flat = train.flat();
        let standardizer = Standardizer::fit(&flat, FLAT_LEN);
        let mut x = flat;
        standardizer.apply(&mut x);
        let trees = fit_trees(&self.config, &x, &train.label)?;
        self.fitted = Some(Fitted { standardizer, trees, train_x: x, labels: train.label.clone() });
        let mut report = one_shot_report(KIND, train.len(), start);
        let acc = crate::accuracy(&self.predict_proba(train)?, &train.label);
        finish_one_shot(&mut report, self, data, acc, progress)?;
        self.report = Some(report.clone());
        Ok(report)
    }

    fn predict_proba(&self, input: &ModelInput) -> Result<Vec<[f32; N_CLASSES]>> {
        let f = self.fitted.as_ref().ok_or_else(|| not_fitted(KIND))?;
        let n = input.len();
        let mut votes = vec![[0f32; N_CLASSES]; n];
        if n == 0 {
            return Ok(votes);
        }
        let x = standardised_flat(input, &f.standardizer);
        let fail =
            |e: smartcore::error::Failed| ModelError::Fit { model: KIND.into(), message: e.to_string() };
        let m = DenseMatrix::new(n, FLAT_LEN, x, false).map_err(fail)?;
        let preds: Vec<Vec<u32>> =
            f.trees.par_iter().map(|t| t.predict(&m).map_err(fail)).collect::<Result<_>>()?;
        for p in &preds {
            for (v, &c) in votes.iter_mut().zip(p) {
                if let Some(slot) = v.get_mut(c as usize) {
                    *slot += 1.0;
                }
            }
        }
        let k = f.trees.len().max(1) as f32;
        for v in &mut votes {
            for p in v.iter_mut() {
                *p /= k;
            }
        }
        Ok(votes)
    }

    fn save(&self, dir: &Path) -> Result<()> {
        let f = self.fitted.as_ref().ok_or_else(|| not_fitted(KIND))?;
        let s = Saved {
            kind: KIND.into(),
            format_version: FORMAT_VERSION,
            config: self.config.clone(),
            standardizer: f.standardizer.clone(),
            labels: f.labels.clone(),
            report: self.report.clone(),
        };
        write_model_dir(dir, |tmp| {
            write_json(&tmp.join(MODEL_JSON), &s)?;
            write_f32_file(&tmp.join(TRAIN_X), &f.train_x)
        })
    }

    /// Number of trees (smartcore does not expose node counts).
    fn param_count(&self) -> usize {
        self.fitted.as_ref().map(|f| f.trees.len()).unwrap_or(0)
    }

    fn fit_report(&self) -> Option<&FitReport> {
        self.report.as_ref()
    }
}
