//! Lane-change decision models behind one interface ([`Model`]), the protocols they are trained under, and
//! the `predictions` store.
//!
//! - [`input`]: [`ModelInput`] (DOP `n×448` `[vehicle][feature][stat]`, factors `n×10`, mask `n×7`, labels,
//!   ids; `From<&dlc_features::FeatureSet>`), per-column [`Standardizer`] (training statistics only; constant
//!   columns map to 0).
//! - [`split`]: `random` / `recording` / `vehicle` splits ([`split()`], [`split_indices`] for the validation
//!   split carved from training data) and [`oversample_lc`] (training side only).
//! - [`model`]: the [`Model`] trait, [`FitData`], [`EpochStats`], [`FitReport`], [`Selection`] (including the
//!   authors' `max_test_over_steps`, always labelled), the atomic model-directory writer.
//! - Baselines: [`logistic`] (linfa multinomial logistic regression), [`forest`] (smartcore random forest),
//!   [`gap`] (gap acceptance, Ahmed 1996), [`mobil`] (MOBIL with IDM); [`scene`] reconstructs the neighbours'
//!   speeds and distances they need from the factors.
//! - [`predictions`]: the `predictions` and `splits` stores (writers and readers).
//!
//! - [`leak`]: the leak probe, one decision stump per input scalar (`leak_probe.json`).
//! - [`summary`]: what a training run records for reports, as types (`train.json`, `model.json`'s head).
//!
//! The DSA-DLC network lives in `dlc-dsa` and implements the same trait; `dlc-train`'s registry builds and
//! loads every model by name.

pub mod error;
pub mod forest;
pub mod gap;
pub mod input;
pub mod leak;
pub mod logistic;
pub mod mobil;
pub mod model;
pub mod predictions;
pub mod rng;
pub mod scene;
pub mod split;
pub mod summary;
pub mod synthetic;

pub use error::{ModelError, Result};
pub use forest::{ForestConfig, ForestModel};
pub use gap::{CriticalGap, GapConfig, GapModel, GapParams};
pub use input::{
    CLASS_NAMES, DOP_LEN, DopLayout, FLAT_LEN, ModelInput, N_CLASSES, N_FACTORS, N_FEATURES, N_NEIGHBOURS,
    N_STATS, N_VEHICLES, Standardizer, accuracy, argmax3, recall_per_class,
};
pub use leak::{LEAK_PROBE, LEAK_THRESHOLD, LeakProbe};
pub use logistic::{LogisticConfig, LogisticModel};
pub use mobil::{IdmConfig, MobilConfig, MobilModel};
pub use model::{
    EpochStats, FitData, FitReport, MODEL_JSON, Model, Selection, SelectionMetric, model_kind, read_f32_file,
    read_json, softmax3, write_f32_file, write_json, write_model_dir,
};
pub use predictions::{
    PREDICTIONS, PredictionSet, SPLITS, SplitSide, StoredPredictions, prediction_commits, predictions_batch,
    predictions_schema, read_predictions, read_splits, write_predictions, write_splits,
    write_training_outputs,
};
pub use rng::SplitMix64;
pub use scene::SceneConfig;
pub use split::{Split, SplitKind, oversample_lc, split, split_indices};
pub use summary::{
    Generations, ModelFileHead, ModelSummary, PredictionsInfo, SplitSummary, TRAIN_SUMMARY,
    TRAIN_SUMMARY_VERSION, TrainSummary, selection_label,
};

/// `Ok` when `config` has no [`dlc_core::Check`] issue; else the first one as a [`ModelError::Config`] with
/// `model.` before its key (models re-check their config before fitting; experiment files are checked whole,
/// with full keys, before any work).
pub fn config_ok(config: &impl dlc_core::Check, model: &str) -> Result<()> {
    match config.check().into_iter().next() {
        None => Ok(()),
        Some(i) => Err(ModelError::Config { key: format!("{model}.{}", i.key), message: i.message }),
    }
}
