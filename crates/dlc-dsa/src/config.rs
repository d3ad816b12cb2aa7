//! Config of the DSA-DLC network and its training (`[train.dsa]`), checked ([`Check`]) before training.

use dlc_core::{Check, ConfigIssue, Issues};
use dlc_models::{Selection, SelectionMetric};
use serde::{Deserialize, Serialize};

/// Which parts of the network exist (SPEC §7 ablations).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// Factors, CNN1 (surroundings) and CNN2 (ego): 10 + 32 + 8 = 50 inputs to the classifier.
    #[default]
    Full,
    /// CNN2 (ego driving style) removed: 10 + 32 = 42.
    NoEgoDs,
    /// CNN1 (surroundings' driving style) removed: 10 + 8 = 18.
    NoSurroundDs,
    /// Both removed: the classifier on the 10 factors only.
    NoDs,
    /// The full network with the drivers' true styles as extra factors (`dsa_dlc_oracle`): the 10 factors,
    /// the 7 neighbour-presence flags and the 8 × 11 true style parameters (`features.true_styles`), then
    /// CNN1 and CNN2 as in `full`: 105 + 32 + 8 = 145. The ceiling of what knowing each driver's style can add.
    Oracle,
}

impl Variant {
    /// The config spelling (`full`, `no_ego_ds`, `no_surround_ds`, `no_ds`, `oracle`).
    pub fn name(self) -> &'static str {
        match self {
            Variant::Full => "full",
            Variant::NoEgoDs => "no_ego_ds",
            Variant::NoSurroundDs => "no_surround_ds",
            Variant::NoDs => "no_ds",
            Variant::Oracle => "oracle",
        }
    }

    /// The paper's network and its ablations (SPEC §7), which read only what every data set has; the
    /// oracle, which needs ground-truth styles, is not among them.
    pub const ALL: [Variant; 4] = [Variant::Full, Variant::NoEgoDs, Variant::NoSurroundDs, Variant::NoDs];

    /// True when CNN1 (surroundings) is present.
    pub fn has_surround(self) -> bool {
        matches!(self, Variant::Full | Variant::NoEgoDs | Variant::Oracle)
    }

    /// True when CNN2 (ego) is present.
    pub fn has_ego(self) -> bool {
        matches!(self, Variant::Full | Variant::NoSurroundDs | Variant::Oracle)
    }

    /// True when the factor vector carries the drivers' true styles (and the presence flags beside them).
    pub fn reads_styles(self) -> bool {
        self == Variant::Oracle
    }

    /// Width of the factor vector: the traffic factors, and for the oracle the neighbour mask and the true
    /// styles of the features' layout.
    pub fn factor_width(self) -> usize {
        dlc_features::N_FACTORS
            + if self.reads_styles() { dlc_features::N_NEIGHBOURS + dlc_features::STYLES_LEN } else { 0 }
    }

    /// Width of the classifier's input.
    pub fn fc_input(self) -> usize {
        self.factor_width()
            + if self.has_surround() { crate::model::SURROUND_OUT } else { 0 }
            + if self.has_ego() { crate::model::EGO_OUT } else { 0 }
    }
}

/// Per-class weights of the cross-entropy loss (`class_weight`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ClassWeight {
    /// Every sample weighs 1 (the paper's loss; default).
    #[default]
    None,
    /// Inverse class frequency of the training samples as the network sees them, i.e. after the lane-change
    /// oversampling: `w_k = n / (K · n_k)` over the `K` classes present (sklearn's `"balanced"`); a class
    /// without training samples gets 1 (it never enters the loss).
    Balanced,
}

impl ClassWeight {
    /// The config spelling (`none`, `balanced`).
    pub fn name(self) -> &'static str {
        match self {
            ClassWeight::None => "none",
            ClassWeight::Balanced => "balanced",
        }
    }
}

/// Network and training settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DsaConfig {
    /// Ablation, default `full`.
    pub variant: Variant,
    /// Epochs, default 50.
    pub epochs: usize,
    /// Batch size, default 16.
    pub batch_size: usize,
    /// Adam learning rate, default 0.001.
    pub learning_rate: f64,
    /// Adam ε, default 1e-8 (PyTorch's; burn's own default is 1e-5).
    pub adam_epsilon: f32,
    /// Seed of the initial weights and the shuffling, default 42.
    pub seed: u64,
    /// Model selection, default `best_validation`.
    pub selection: Selection,
    /// The validation metric of `best_validation`: `accuracy` (the paper), `macro_f1` (default) or
    /// `balanced_accuracy`. Unset means the default; setting it under another selection is an error (it would
    /// have no effect).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub selection_metric: Option<SelectionMetric>,
    /// Class weights of the loss: `none` (default) or `balanced`.
    pub class_weight: ClassWeight,
    /// Under `max_test_over_steps`: evaluate the test split every this many optimiser steps (1 = after every
    /// step, as the authors' code), default 1.
    pub eval_every_steps: usize,
    /// Also keep, from the same run, the weights the authors' `max_test_over_steps` selection would pick
    /// (test accuracy every `eval_every_steps` steps), so reports can print both selections side by side.
    /// The honest selection still decides the model's own weights. Default false.
    pub also_max_test_over_steps: bool,
    /// Cases per parallel job of inference, default 1024.
    pub predict_batch: usize,
}

impl Default for DsaConfig {
    fn default() -> Self {
        Self {
            variant: Variant::Full,
            epochs: 50,
            batch_size: 16,
            learning_rate: 1e-3,
            adam_epsilon: 1e-8,
            seed: 42,
            selection: Selection::BestValidation,
            selection_metric: None,
            class_weight: ClassWeight::None,
            eval_every_steps: 1,
            also_max_test_over_steps: false,
            predict_batch: 1024,
        }
    }
}

impl Check for DsaConfig {
    fn check(&self) -> Vec<ConfigIssue> {
        let mut i = Issues::default();
        i.at_least_one("epochs", self.epochs);
        i.at_least_one("batch_size", self.batch_size);
        i.at_least_one("predict_batch", self.predict_batch);
        i.at_least_one("eval_every_steps", self.eval_every_steps);
        i.positive("learning_rate", self.learning_rate);
        i.positive("adam_epsilon", f64::from(self.adam_epsilon));
        i.require(
            self.selection != Selection::Imported,
            "selection",
            "\"imported\" marks predictions made outside dlc (`dlc import-predictions`); train with \
             \"best_validation\", \"last_epoch\" or \"max_test_over_steps\"",
        );
        if let Some(m) = self.selection_metric {
            i.require(
                self.selection == Selection::BestValidation,
                "selection_metric",
                format!(
                    "selection_metric = \"{}\" only applies to selection = \"best_validation\" (the selection is \"{}\"{}); \
                     remove it or select by validation",
                    m.name(),
                    self.selection.name(),
                    if self.selection.uses_test() { ", which keeps the maximum test accuracy" } else { "" },
                ),
            );
        }
        i.into_vec()
    }
}

impl DsaConfig {
    /// The validation metric of `best_validation` (default `macro_f1`).
    pub fn selection_metric(&self) -> SelectionMetric {
        self.selection_metric.unwrap_or_default()
    }

    /// The model's kind name: `dsa_dlc` or `dsa_dlc_<variant>`.
    pub fn kind(&self) -> String {
        match self.variant {
            Variant::Full => crate::KIND.to_string(),
            v => format!("{}_{}", crate::KIND, v.name()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn selection_metric_is_refused_where_it_would_have_no_effect() {
        let ok = DsaConfig { selection_metric: Some(SelectionMetric::Accuracy), ..DsaConfig::default() };
        assert!(ok.check().is_empty(), "{:?}", ok.check());
        assert_eq!(ok.selection_metric(), SelectionMetric::Accuracy);
        assert_eq!(DsaConfig::default().selection_metric(), SelectionMetric::MacroF1);
        for selection in [Selection::LastEpoch, Selection::MaxTestOverSteps] {
            let bad = DsaConfig { selection, ..ok.clone() };
            let issues = bad.check();
            assert_eq!(issues.len(), 1, "{issues:?}");
            assert_eq!(issues[0].key, "selection_metric");
            assert!(issues[0].message.contains(selection.name()), "{}", issues[0].message);
            // Unset, the default applies silently under any selection.
            assert!(DsaConfig { selection, ..DsaConfig::default() }.check().is_empty());
        }
    }
}
