//! The one interface every model implements ([`Model`]): fit on a training split (with an optional
//! validation split for model selection), predict class probabilities, save to and load from a model
//! directory, report the parameter count. Also the shared training records ([`EpochStats`], [`FitReport`])
//! and the atomic model-directory writer.

use std::path::Path;

use serde::{Deserialize, Serialize};

use dlc_core::N_CLASSES;

use crate::error::io;
use crate::{Cases, ModelError, ModelInput, Result};

/// Name of the JSON file of a model directory (kind, config, standardisation, fit report, parameters).
pub const MODEL_JSON: &str = "model.json";

/// How the reported model is chosen during training.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Selection {
    /// The epoch with the best [`SelectionMetric`] on the validation split carved from training data
    /// (default; needs a validation split, otherwise the last epoch is kept and [`FitReport::selection`] says
    /// `last_epoch`).
    #[default]
    BestValidation,
    /// The weights after the last epoch.
    LastEpoch,
    /// The authors' released code: test accuracy after every `eval_every_steps` optimiser steps, the weights
    /// with the maximum kept and that maximum reported. Optimistic (selection on the test split); every output
    /// that uses it must say so ([`Selection::label`]).
    MaxTestOverSteps,
    /// Predictions made outside dlc and imported (`dlc import-predictions`): how that model was trained and
    /// selected is not known to dlc. Never a way to train.
    Imported,
}

impl Selection {
    /// The config spelling.
    pub fn name(self) -> &'static str {
        match self {
            Selection::BestValidation => "best_validation",
            Selection::LastEpoch => "last_epoch",
            Selection::MaxTestOverSteps => "max_test_over_steps",
            Selection::Imported => "imported",
        }
    }

    /// The label reports print next to any figure produced under this selection.
    pub fn label(self) -> &'static str {
        match self {
            Selection::BestValidation => "best validation epoch",
            Selection::LastEpoch => "last epoch",
            Selection::MaxTestOverSteps => {
                "max_test_over_steps (authors' code: maximum test accuracy over training steps, selected on the test split)"
            }
            Selection::Imported => "imported: trained and selected outside dlc",
        }
    }

    /// The short label of tables and terminal summaries (the long [`Selection::label`] goes in one footnote).
    pub fn short_label(self) -> &'static str {
        match self {
            Selection::BestValidation => "best validation epoch",
            Selection::LastEpoch => "last epoch",
            Selection::MaxTestOverSteps => "authors' max test",
            Selection::Imported => "imported",
        }
    }

    /// The selection spelled `name` ([`Selection::name`]).
    pub fn from_name(name: &str) -> Option<Selection> {
        [Selection::BestValidation, Selection::LastEpoch, Selection::MaxTestOverSteps, Selection::Imported]
            .into_iter()
            .find(|s| s.name() == name)
    }

    /// True when the test split took part in selection.
    pub fn uses_test(self) -> bool {
        matches!(self, Selection::MaxTestOverSteps)
    }
}

/// The validation score that picks the epoch under [`Selection::BestValidation`] (`[train.dsa]
/// selection_metric`). Computed with [`dlc_core::metrics::Metrics`], the same definitions the report prints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SelectionMetric {
    /// Overall accuracy (the paper's selection; on 99 % keep data it favours the most keep-heavy epoch).
    Accuracy,
    /// Mean F1 over the classes present (default).
    #[default]
    MacroF1,
    /// Mean recall over the classes present.
    BalancedAccuracy,
}

impl SelectionMetric {
    /// The config spelling (`accuracy`, `macro_f1`, `balanced_accuracy`).
    pub fn name(self) -> &'static str {
        match self {
            SelectionMetric::Accuracy => "accuracy",
            SelectionMetric::MacroF1 => "macro_f1",
            SelectionMetric::BalancedAccuracy => "balanced_accuracy",
        }
    }

    /// The name tables print (`accuracy`, `macro-F1`, `balanced accuracy`).
    pub fn label(self) -> &'static str {
        match self {
            SelectionMetric::Accuracy => "accuracy",
            SelectionMetric::MacroF1 => "macro-F1",
            SelectionMetric::BalancedAccuracy => "balanced accuracy",
        }
    }

    /// This metric's value in `m` (NaN without cases).
    pub fn of(self, m: &dlc_core::metrics::Metrics) -> f64 {
        match self {
            SelectionMetric::Accuracy => m.accuracy,
            SelectionMetric::MacroF1 => m.macro_f1,
            SelectionMetric::BalancedAccuracy => m.balanced_accuracy,
        }
    }
}

/// One epoch of training (iterative models) or the single fit of a one-shot model (epoch 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochStats {
    /// 1-based epoch.
    pub epoch: usize,
    /// Total epochs planned.
    pub epochs: usize,
    /// Mean training loss over the epoch (cross-entropy; NaN when the model has none; `null` in JSON).
    #[serde(with = "dlc_core::nan_null")]
    pub train_loss: f64,
    /// Accuracy on the validation split after the epoch.
    pub valid_accuracy: Option<f64>,
    /// Best test accuracy seen so far over steps (only under [`Selection::MaxTestOverSteps`]).
    pub max_test_accuracy: Option<f64>,
    /// Wall seconds of the epoch.
    pub seconds: f64,
    /// Of which scoring during training: the validation split after the epoch and the test split every
    /// `eval_every_steps` steps for the authors' selection (0 in files written before it was recorded).
    #[serde(default)]
    pub scoring_seconds: f64,
}

/// The data a fit sees.
#[derive(Debug, Clone, Copy)]
pub struct FitData<'a> {
    /// Training cases (already oversampled if wanted), as rows of the run's shared input.
    pub train: Cases<'a>,
    /// Validation cases carved from training data (never oversampled), for model selection.
    pub valid: Option<&'a ModelInput>,
    /// Test cases, read only under [`Selection::MaxTestOverSteps`].
    pub test: Option<&'a ModelInput>,
}

impl<'a> FitData<'a> {
    /// Training data only: every case of `train`.
    pub fn train(train: &'a ModelInput) -> Self {
        Self { train: Cases::all(train), valid: None, test: None }
    }
}

/// What a fit did, saved with the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// Model kind.
    pub model: String,
    /// The selection actually applied (may fall back to `last_epoch` when no validation split was given).
    pub selection: Selection,
    /// Epoch whose weights were kept (1-based).
    pub selected_epoch: usize,
    /// Optimiser step whose weights were kept (only under `max_test_over_steps`).
    pub selected_step: Option<usize>,
    /// The accuracy the selection reports, and on which split (`"validation"`, `"test"`, `"train"`).
    pub reported_accuracy: Option<(String, f64)>,
    /// Under [`Selection::BestValidation`]: the validation metric that picked the epoch and its value there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub selected_by: Option<(SelectionMetric, f64)>,
    /// Training curves.
    pub curves: Vec<EpochStats>,
    /// Training cases seen per epoch.
    pub train_cases: usize,
    /// Wall seconds of the whole fit.
    pub seconds: f64,
}

impl FitReport {
    /// One line for logs and reports, always naming the selection.
    pub fn summary(&self) -> String {
        let acc = match &self.reported_accuracy {
            Some((on, a)) => format!(", {on} accuracy {:.2} %", a * 100.0),
            None => String::new(),
        };
        let rule = match self.selected_by {
            Some((m, v)) => format!("best validation {} {v:.4}", m.label()),
            None => self.selection.label().to_string(),
        };
        format!("{}: epoch {} [{rule}]{acc}", self.model, self.selected_epoch)
    }
}

/// A lane-change decision model (`Send`: `dlc train` fits the models side by side on rayon's pool and saves
/// them once all have fitted).
pub trait Model: Send {
    /// Kind name as stored in `model.json` and the predictions store (`dsa_dlc`, `logistic`, ...).
    fn kind(&self) -> String;

    /// Fits on `data.train`; standardisation statistics come from `data.train` only.
    fn fit(&mut self, data: FitData<'_>, progress: &dyn Fn(EpochStats)) -> Result<FitReport>;

    /// [`Model::fit`], reporting its work as it goes to `progress`: models that know their whole work in
    /// advance override it to plan and advance it; by default only the epochs are reported.
    fn fit_observed(&mut self, data: FitData<'_>, progress: &dyn crate::FitProgress) -> Result<FitReport> {
        self.fit(data, &|e| progress.epoch(e))
    }

    /// Class probabilities `[p_keep, p_left, p_right]` per case.
    fn predict_proba(&self, input: &ModelInput) -> Result<Vec<[f32; N_CLASSES]>>;

    /// Predicted classes (argmax of [`Model::predict_proba`]).
    fn predict(&self, input: &ModelInput) -> Result<Vec<u8>> {
        Ok(self.predict_proba(input)?.iter().map(crate::argmax3).collect())
    }

    /// Writes the model directory `dir` atomically (replacing an existing one).
    fn save(&self, dir: &Path) -> Result<()>;

    /// Number of fitted parameters (weights, coefficients, tree nodes, or rule parameters).
    fn param_count(&self) -> usize;

    /// The last fit's report (None before fitting).
    fn fit_report(&self) -> Option<&FitReport>;

    /// The same run's weights under the authors' `max_test_over_steps` selection, when the model tracked them
    /// (DSA-DLC with `also_max_test_over_steps`); reports print them beside the honest selection.
    fn max_test_companion(&self) -> Option<Box<dyn Model>> {
        None
    }
}

/// The common head of every `model.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModelHeader {
    /// Model kind.
    pub kind: String,
    /// Layout version of the directory.
    pub format_version: u32,
}

/// Current model-directory layout version.
pub const FORMAT_VERSION: u32 = 1;

/// Reads the kind from `dir/model.json`.
pub fn model_kind(dir: &Path) -> Result<String> {
    let h: ModelHeader = read_json(&dir.join(MODEL_JSON))?;
    Ok(h.kind)
}

/// The error for a model directory whose `model.json` names another kind than the loader's.
pub fn check_kind(dir: &Path, found: &str, expected: &str) -> Result<()> {
    if found == expected {
        Ok(())
    } else {
        Err(ModelError::ModelDir { path: dir.into(), message: format!("kind {found} is not {expected}") })
    }
}

/// Reads a JSON file.
pub fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = std::fs::read(path).map_err(io("read", path))?;
    serde_json::from_slice(&bytes).map_err(|e| ModelError::ModelDir {
        path: path.parent().map(Path::to_path_buf).unwrap_or_default(),
        message: format!("{}: {e}", path.display()),
    })
}

/// Serialises `value` as pretty JSON to `path`.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    let bytes = serde_json::to_vec_pretty(value)
        .map_err(|e| ModelError::ModelDir { path: path.to_path_buf(), message: format!("serialise: {e}") })?;
    std::fs::write(path, bytes).map_err(io("write", path))
}

/// Writes a model directory atomically ([`dlc_core::write_dir_atomic`]): `write` fills a fresh temporary
/// sibling directory, which then replaces `dir`.
pub fn write_model_dir(dir: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    dlc_core::write_dir_atomic(dir, write)
}

/// Writes `values` as little-endian f32 (the weights file of the network and the forest's training rows).
pub fn write_f32_file(path: &Path, values: &[f32]) -> Result<()> {
    let mut bytes = Vec::with_capacity(values.len() * 4);
    for v in values {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(path, bytes).map_err(io("write", path))
}

/// Reads a file written by [`write_f32_file`].
pub fn read_f32_file(path: &Path) -> Result<Vec<f32>> {
    let bytes = std::fs::read(path).map_err(io("read", path))?;
    if bytes.len() % 4 != 0 {
        return Err(ModelError::ModelDir {
            path: path.to_path_buf(),
            message: format!("{} bytes is not a whole number of f32 values", bytes.len()),
        });
    }
    Ok(bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
}

/// Softmax of three scores (numerically stable).
pub fn softmax3(s: [f64; N_CLASSES]) -> [f32; N_CLASSES] {
    let m = s.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !m.is_finite() {
        return [1.0, 0.0, 0.0];
    }
    let e = s.map(|x| (x - m).exp());
    let z: f64 = e.iter().sum();
    e.map(|x| (x / z) as f32)
}
