//! Random forest on the flattened input (smartcore's CART trees, seeded), fitted tree by tree in parallel.
//!
//! smartcore 0.7 gives a forest's votes only as the winning class, and its splitter walks the sorted order of
//! *all* rows of its matrix at every node for every candidate feature (cost ∝ rows × nodes). So each tree is
//! a one-tree smartcore forest (smartcore's stratified bootstrap and its per-split random feature subset of
//! size `m`) fitted on its own matrix: a stratified random `max_samples` share of the training rows, drawn
//! without replacement, over the columns that are not constant in training. Every tree's seed is drawn from
//! one [`SplitMix64`] stream seeded with `seed`, so the forest does not depend on how rayon schedules trees.
//! A fitted tree is converted (through smartcore's `serde` representation) into a [`FlatTree`] of node arrays
//! with exact `f64` thresholds: prediction walks those, the class probabilities are the vote fractions, and
//! saving writes them to `trees.json`, so loading needs neither the training data nor a refit.

use std::path::Path;
use std::time::Instant;

use dlc_core::{Check, ConfigIssue, Issues};
use dlc_core::{N_CLASSES, SplitMix64};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use smartcore::ensemble::random_forest_classifier::{
    RandomForestClassifier, RandomForestClassifierParameters,
};
use smartcore::linalg::basic::matrix::DenseMatrix;

use crate::logistic::{finish_one_shot, not_fitted, one_shot_report};
use crate::model::{FORMAT_VERSION, MODEL_JSON, read_json, write_json, write_model_dir};
use crate::{EpochStats, FLAT_LEN, FitData, FitReport, Model, ModelError, ModelInput, Result};

/// Kind name of the random-forest baseline.
const KIND: &str = "random_forest";
/// The fitted trees of a saved forest.
const TREES_JSON: &str = "trees.json";
/// `FlatTree::feature` of a leaf.
const LEAF: u32 = u32::MAX;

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
    /// Share of each class's training rows each tree is fitted on (drawn without replacement, then
    /// bootstrapped by smartcore), in (0, 1]; default 0.25. smartcore's fit time is about proportional to
    /// it (30 trees on a 13.8 k-row store: 14.0 / 6.8 / 2.9 CPU s at 1 / 0.5 / 0.25), and on two simulated
    /// stores (paper and authors protocols, `dlc bench forest`) test accuracy and balanced accuracy were
    /// the same at all three shares (within one test case) and equal to scikit-learn's full bootstrap.
    pub max_samples: f64,
    /// Seed, default 42.
    pub seed: u64,
}

impl Default for ForestConfig {
    fn default() -> Self {
        Self {
            n_trees: 100,
            max_depth: None,
            min_samples_leaf: 1,
            min_samples_split: 2,
            m: None,
            max_samples: 0.25,
            seed: 42,
        }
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
        i.require(
            self.max_samples > 0.0 && self.max_samples <= 1.0,
            "max_samples",
            format!("must be in (0, 1], found {}", self.max_samples),
        );
        i.into_vec()
    }
}

/// One fitted tree as node arrays (node 0 is the root).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct FlatTree {
    /// Split column (index into the flattened input), or [`LEAF`].
    feature: Vec<u32>,
    /// Split value as `f64` bits: a row goes to `left` when `x[feature] as f64 <= value`.
    threshold: Vec<u64>,
    /// Child for `x ≤ value` (0 at a leaf).
    left: Vec<u32>,
    /// Child for `x > value` (0 at a leaf).
    right: Vec<u32>,
    /// Class voted for at the node (used at leaves).
    class: Vec<u8>,
}

impl FlatTree {
    /// Checks that every child index is in range and points forward (so walking always ends) and that
    /// every split column and class exists.
    fn validate(&self) -> std::result::Result<(), String> {
        let n = self.feature.len();
        if n == 0 || [self.threshold.len(), self.left.len(), self.right.len(), self.class.len()] != [n; 4] {
            return Err(format!("a tree's node arrays are empty or differ in length ({n} features)"));
        }
        for i in 0..n {
            if usize::from(self.class[i]) >= N_CLASSES {
                return Err(format!("node {i}: class {} is not 0, 1 or 2", self.class[i]));
            }
            if self.feature[i] == LEAF {
                continue;
            }
            if self.feature[i] as usize >= FLAT_LEN {
                return Err(format!("node {i}: split column {} ≥ {FLAT_LEN}", self.feature[i]));
            }
            for c in [self.left[i], self.right[i]] {
                if c as usize <= i || c as usize >= n {
                    return Err(format!("node {i}: child {c} is not a later node of {n}"));
                }
            }
        }
        Ok(())
    }

    /// The class this tree votes for on one flattened row.
    fn vote(&self, row: &[f32]) -> u8 {
        let mut i = 0;
        loop {
            let f = self.feature[i];
            if f == LEAF {
                return self.class[i];
            }
            i = if f64::from(row[f as usize]) <= f64::from_bits(self.threshold[i]) {
                self.left[i]
            } else {
                self.right[i]
            } as usize;
        }
    }
}

/// The part of smartcore's `serde` form of a one-tree forest that [`FlatTree`] needs.
#[derive(Deserialize)]
struct SmartForest {
    trees: Option<Vec<SmartTree>>,
}

#[derive(Deserialize)]
struct SmartTree {
    nodes: Vec<SmartNode>,
    classes: Vec<u32>,
}

#[derive(Deserialize)]
struct SmartNode {
    output: usize,
    split_feature: usize,
    split_value: Option<f64>,
    true_child: Option<usize>,
    false_child: Option<usize>,
}

type Smart = RandomForestClassifier<f32, u32, DenseMatrix<f32>, Vec<u32>>;

/// Converts a fitted one-tree smartcore forest whose columns are `columns` of the flattened input.
fn flatten(forest: &Smart, columns: &[u32]) -> std::result::Result<FlatTree, String> {
    let value = serde_json::to_value(forest).map_err(|e| e.to_string())?;
    let sf: SmartForest = serde_json::from_value(value).map_err(|e| e.to_string())?;
    let tree = match sf.trees.as_deref() {
        Some([t]) => t,
        _ => return Err("smartcore forest does not hold exactly one tree".into()),
    };
    let n = tree.nodes.len();
    let mut t = FlatTree {
        feature: Vec::with_capacity(n),
        threshold: Vec::with_capacity(n),
        left: Vec::with_capacity(n),
        right: Vec::with_capacity(n),
        class: Vec::with_capacity(n),
    };
    let index = |c: usize| u32::try_from(c).map_err(|_| format!("node index {c} too large"));
    for (i, node) in tree.nodes.iter().enumerate() {
        let class = tree.classes.get(node.output).and_then(|&c| u8::try_from(c).ok());
        t.class.push(class.ok_or_else(|| format!("node {i}: output {} is no class", node.output))?);
        match (node.true_child, node.false_child, node.split_value) {
            (Some(l), Some(r), Some(v)) => {
                let col = columns.get(node.split_feature).ok_or_else(|| format!("node {i}: no column"))?;
                t.feature.push(*col);
                t.threshold.push(v.to_bits());
                t.left.push(index(l)?);
                t.right.push(index(r)?);
            }
            _ => {
                t.feature.push(LEAF);
                t.threshold.push(0);
                t.left.push(0);
                t.right.push(0);
            }
        }
    }
    t.validate()?;
    Ok(t)
}

/// Indices of the columns of `x` (`rows × FLAT_LEN`, row-major) that are not constant.
fn varying_columns(x: &[f32]) -> Vec<u32> {
    let mut rows = x.chunks_exact(FLAT_LEN);
    let Some(first) = rows.next() else { return Vec::new() };
    let mut varies = vec![false; FLAT_LEN];
    for row in rows {
        for ((v, a), b) in varies.iter_mut().zip(row).zip(first) {
            *v |= a != b;
        }
    }
    (0..FLAT_LEN as u32).filter(|&j| varies[j as usize]).collect()
}

/// A stratified draw without replacement: `⌈share × count⌉` rows of every class, in ascending row order.
fn subsample(labels: &[u8], share: f64, rng: &mut SplitMix64) -> Vec<usize> {
    let mut rows = Vec::new();
    for class in 0..N_CLASSES as u8 {
        let mut of_class: Vec<usize> = (0..labels.len()).filter(|&i| labels[i] == class).collect();
        let k = ((of_class.len() as f64 * share).ceil() as usize).min(of_class.len());
        // Partial Fisher–Yates: the first k positions become a uniform k-subset.
        for i in 0..k {
            let j = i + rng.below((of_class.len() - i) as u64) as usize;
            of_class.swap(i, j);
        }
        rows.extend_from_slice(&of_class[..k]);
    }
    rows.sort_unstable();
    rows
}

fn fit_trees(config: &ForestConfig, x: &[f32], labels: &[u8]) -> Result<Vec<FlatTree>> {
    let fail = |message: String| ModelError::Fit { model: KIND.into(), message };
    let columns = varying_columns(x);
    if columns.is_empty() {
        return Err(ModelError::Input(format!("{KIND}: every input column is constant in training")));
    }
    let mut stream = SplitMix64::new(config.seed);
    let seeds: Vec<u64> = (0..config.n_trees).map(|_| stream.next_u64()).collect();
    seeds
        .into_par_iter()
        .map(|seed| {
            let mut rng = SplitMix64::new(seed);
            let rows = subsample(labels, config.max_samples, &mut rng);
            let mut sub = Vec::with_capacity(rows.len() * columns.len());
            for &r in &rows {
                let row = &x[r * FLAT_LEN..(r + 1) * FLAT_LEN];
                sub.extend(columns.iter().map(|&c| row[c as usize]));
            }
            let y: Vec<u32> = rows.iter().map(|&r| u32::from(labels[r])).collect();
            let m =
                DenseMatrix::new(rows.len(), columns.len(), sub, false).map_err(|e| fail(e.to_string()))?;
            let mut p = RandomForestClassifierParameters::default()
                .with_n_trees(1)
                .with_min_samples_leaf(config.min_samples_leaf)
                .with_min_samples_split(config.min_samples_split)
                .with_m(config.m.unwrap_or((FLAT_LEN as f64).sqrt() as usize).min(columns.len()))
                .with_seed(rng.next_u64());
            if let Some(d) = config.max_depth {
                p = p.with_max_depth(d);
            }
            let forest = RandomForestClassifier::fit(&m, &y, p).map_err(|e| fail(e.to_string()))?;
            flatten(&forest, &columns).map_err(fail)
        })
        .collect()
}

#[derive(Serialize, Deserialize)]
struct Saved {
    kind: String,
    format_version: u32,
    config: ForestConfig,
    report: Option<FitReport>,
}

/// Random-forest baseline.
#[derive(Debug)]
pub struct ForestModel {
    /// Its config.
    pub config: ForestConfig,
    trees: Option<Vec<FlatTree>>,
    report: Option<FitReport>,
}

impl ForestModel {
    /// The kind name this model writes to `model.json` (and [`crate::Model::kind`] returns).
    pub const KIND: &str = KIND;

    /// An unfitted model.
    pub fn new(config: ForestConfig) -> Self {
        Self { config, trees: None, report: None }
    }

    /// Loads a model directory written by [`Model::save`] (the fitted trees; no refit).
    pub fn load(dir: &Path) -> Result<Self> {
        let s: Saved = read_json(&dir.join(MODEL_JSON))?;
        crate::model::check_kind(dir, &s.kind, KIND)?;
        let path = dir.join(TREES_JSON);
        if !path.exists() {
            return Err(ModelError::ModelDir {
                path: dir.into(),
                message: format!(
                    "no {TREES_JSON} (a forest saved by an older dlc that refitted on load: retrain it)"
                ),
            });
        }
        let trees: Vec<FlatTree> = read_json(&path)?;
        for (i, t) in trees.iter().enumerate() {
            t.validate().map_err(|m| ModelError::ModelDir {
                path: path.clone(),
                message: format!("tree {i}: {m}"),
            })?;
        }
        if trees.is_empty() {
            return Err(ModelError::ModelDir { path, message: "no trees".into() });
        }
        Ok(Self { config: s.config, trees: Some(trees), report: s.report })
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
        // The trees read the training cases flattened (a copy: smartcore takes a matrix of its own).
        let mut x = Vec::with_capacity(train.len() * FLAT_LEN);
        for i in train.rows() {
            train.input().flat_row(i, &mut x);
        }
        let labels = train.labels();
        let trees = fit_trees(&self.config, &x, &labels)?;
        drop(x);
        self.trees = Some(trees);
        let mut report = one_shot_report(KIND, train.len(), start);
        let acc = crate::accuracy(&train.map_chunks(|chunk| self.predict_proba(chunk))?, &labels);
        finish_one_shot(&mut report, self, data, acc, progress)?;
        self.report = Some(report.clone());
        Ok(report)
    }

    fn predict_proba(&self, input: &ModelInput) -> Result<Vec<[f32; N_CLASSES]>> {
        let trees = self.trees.as_ref().ok_or_else(|| not_fitted(KIND))?;
        let x = input.flat();
        let k = trees.len().max(1) as f32;
        Ok(x.par_chunks_exact(FLAT_LEN)
            .map(|row| {
                let mut votes = [0f32; N_CLASSES];
                for t in trees {
                    votes[usize::from(t.vote(row))] += 1.0;
                }
                votes.map(|v| v / k)
            })
            .collect())
    }

    fn save(&self, dir: &Path) -> Result<()> {
        let trees = self.trees.as_ref().ok_or_else(|| not_fitted(KIND))?;
        let s = Saved {
            kind: KIND.into(),
            format_version: FORMAT_VERSION,
            config: self.config.clone(),
            report: self.report.clone(),
        };
        write_model_dir(dir, |tmp| {
            write_json(&tmp.join(MODEL_JSON), &s)?;
            write_json(&tmp.join(TREES_JSON), trees)
        })
    }

    /// Number of tree nodes.
    fn param_count(&self) -> usize {
        self.trees.as_ref().map(|t| t.iter().map(|t| t.feature.len()).sum()).unwrap_or(0)
    }

    fn fit_report(&self) -> Option<&FitReport> {
        self.report.as_ref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic::lane_change_problem;

    fn small() -> ForestConfig {
        ForestConfig { n_trees: 8, max_samples: 0.5, ..ForestConfig::default() }
    }

    #[test]
    fn saved_forest_predicts_identically_without_training_data() {
        let train = lane_change_problem(600, 4, 3);
        let test = lane_change_problem(300, 4, 99);
        let mut m = ForestModel::new(small());
        m.fit(FitData::train(&train), &|_| {}).unwrap();
        let before = m.predict_proba(&test).unwrap();
        assert!(crate::accuracy(&before, &test.label) > 0.8, "the forest learns the synthetic rule");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("forest");
        m.save(&path).unwrap();
        drop(m);
        let names: Vec<String> = std::fs::read_dir(&path)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into())
            .collect();
        assert!(
            names.iter().all(|n| n == MODEL_JSON || n == TREES_JSON),
            "no training rows saved: {names:?}"
        );
        let loaded = ForestModel::load(&path).unwrap();
        assert_eq!(loaded.predict_proba(&test).unwrap(), before);
    }

    #[test]
    fn same_seed_same_forest_whatever_the_thread_count() {
        let train = lane_change_problem(400, 4, 5);
        let fit = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| fit_trees(&small(), &train.flat(), &train.label).unwrap())
        };
        let one = fit(1);
        assert_eq!(one, fit(2));
        let other = fit_trees(&ForestConfig { seed: 43, ..small() }, &train.flat(), &train.label).unwrap();
        assert_ne!(one, other, "the seed matters");
    }

    #[test]
    fn subsample_is_stratified_and_distinct() {
        let labels: Vec<u8> = (0..1000).map(|i| if i % 10 == 0 { 1 } else { 0 }).collect();
        let rows = subsample(&labels, 0.25, &mut SplitMix64::new(1));
        assert_eq!(rows.len(), 225 + 25);
        assert_eq!(rows.iter().filter(|&&r| labels[r] == 1).count(), 25);
        assert!(rows.windows(2).all(|w| w[0] < w[1]), "sorted, no repeats");
    }

    #[test]
    fn corrupt_tree_is_rejected_on_load() {
        let t =
            FlatTree { feature: vec![0], threshold: vec![0], left: vec![0], right: vec![0], class: vec![0] };
        assert!(t.validate().is_err(), "a split whose child is itself would loop");
    }
}
