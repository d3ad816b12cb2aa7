//! The DSA-DLC network (driving-style-aware discretionary lane-change decision, SPEC §7) in burn 0.22 on the
//! flex CPU backend with autodiff, its ablations (`no_ego_ds`, `no_surround_ds`, `no_ds`), the training
//! loop and save/load, behind the [`dlc_models::Model`] trait.
//!
//! Layout after burn's `examples/guide`: `data` (standardisation and the batcher), `model` (the module and
//! its seeded initialisation), `fast` (the convolutions as matrix products), `branch_op` (a branch as one
//! autodiff operation), `order` (the products' summation order, the same on every CPU), `training` (the
//! loop, curves, selection), `work` (a fit's steps and scoring, for its ETA), `adam` (the optimiser's update),
//! `host` (the forward pass in plain f32 that scores), `inference` (probabilities). The public surface:
//! [`DsaModel`] (the [`dlc_models::Model`]), its [`DsaConfig`], and for benchmarks [`Prepared`], [`DsaNet`],
//! [`train`], [`EvalSet`], [`HostNet`] and [`predict_proba_burn`].
//!
//! A model directory holds `model.json` (kind, config, standardisation statistics, fit report with the
//! curves, parameter shapes) and `weights.f32` (every parameter, little-endian f32, in the order of
//! `model.json`'s `shapes`), written atomically.

mod adam;
mod branch_op;
mod config;
mod data;
mod fast;
mod host;
mod inference;
mod model;
mod order;
mod training;
mod work;

use std::path::Path;

use burn::module::Module;
use burn::tensor::Device;
use dlc_core::N_CLASSES;
use dlc_models::{
    EpochStats, FitData, FitProgress, FitReport, MODEL_JSON, Model, ModelError, ModelInput, Result,
    Standardizer, read_f32_file, read_json, write_f32_file, write_json, write_model_dir,
};
use serde::{Deserialize, Serialize};

pub use config::{ClassWeight, DsaConfig, Variant};
pub use data::{Prepared, TrainCases, check_styles, fit_standardizer, fit_standardizer_on, std_width};
pub use host::HostNet;
pub use inference::{EvalSet, predict_proba_burn};
pub use model::DsaNet;
pub use order::{DEPTH_BLOCK, MAX_FIXED_BATCH, ProductOrder, product_kernel, product_order};
pub use training::{Trained, train};
pub use work::{FitWork, SCORED_PER_TRAINED_CASE};

/// Kind name of the full network (ablations: `dsa_dlc_no_ego_ds`, `dsa_dlc_no_surround_ds`, `dsa_dlc_no_ds`;
/// with the true styles: `dsa_dlc_oracle`).
pub const KIND: &str = "dsa_dlc";
/// Weights file of a model directory.
pub const WEIGHTS_FILE: &str = "weights.f32";

#[derive(Serialize, Deserialize)]
struct Saved {
    kind: String,
    format_version: u32,
    config: DsaConfig,
    standardizer: Standardizer,
    report: Option<FitReport>,
    param_count: usize,
    shapes: Vec<(String, Vec<usize>)>,
}

/// The DSA-DLC model (any variant).
#[derive(Debug)]
pub struct DsaModel {
    /// Its config.
    pub config: DsaConfig,
    standardizer: Option<Standardizer>,
    net: Option<DsaNet>,
    report: Option<FitReport>,
    /// The `max_test_over_steps` weights of the same run (with `also_max_test_over_steps`).
    max_test: Option<(DsaNet, FitReport)>,
}

impl DsaModel {
    /// An unfitted model.
    pub fn new(config: DsaConfig) -> Self {
        Self { config, standardizer: None, net: None, report: None, max_test: None }
    }

    /// Parameter count of a fresh network of `variant` (no training needed).
    pub fn param_count_of(variant: Variant) -> usize {
        DsaNet::new(variant, 0, &Device::flex()).num_params()
    }

    /// Loads a model directory written by [`Model::save`].
    pub fn load(dir: &Path) -> Result<Self> {
        let s: Saved = read_json(&dir.join(MODEL_JSON))?;
        if s.kind != s.config.kind() {
            return Err(ModelError::ModelDir {
                path: dir.into(),
                message: format!("kind {} does not match its config ({})", s.kind, s.config.kind()),
            });
        }
        let values = read_f32_file(&dir.join(WEIGHTS_FILE))?;
        let device = Device::flex();
        let net = DsaNet::new(s.config.variant, s.config.seed, &device)
            .with_weights(&values, &device)
            .map_err(|e| ModelError::ModelDir { path: dir.into(), message: e.to_string() })?;
        Ok(Self {
            config: s.config,
            standardizer: Some(s.standardizer),
            net: Some(net),
            report: s.report,
            max_test: None,
        })
    }

    /// The trained network (None before fitting).
    pub fn net(&self) -> Option<&DsaNet> {
        self.net.as_ref()
    }
}

fn not_fitted() -> ModelError {
    ModelError::Fit { model: KIND.into(), message: "predict before fit".into() }
}

impl Model for DsaModel {
    fn kind(&self) -> String {
        self.config.kind()
    }

    fn fit(&mut self, data: FitData<'_>, progress: &dyn Fn(EpochStats)) -> Result<FitReport> {
        self.fit_observed(data, &dlc_models::EpochsOnly(progress))
    }

    fn fit_observed(&mut self, data: FitData<'_>, progress: &dyn FitProgress) -> Result<FitReport> {
        dlc_models::config_ok(&self.config, "dsa")?;
        data.train.validate()?;
        for d in [data.valid, data.test].into_iter().flatten() {
            d.validate()?;
        }
        let variant = self.config.variant;
        let st = fit_standardizer_on(data.train, variant)?;
        let train = TrainCases::new(data.train, &st, variant)?;
        let valid = data.valid.map(|v| Prepared::new(v, &st, variant)).transpose()?;
        let reads_test = self.config.selection == dlc_models::Selection::MaxTestOverSteps
            || self.config.also_max_test_over_steps;
        let test =
            if reads_test { data.test.map(|t| Prepared::new(t, &st, variant)).transpose()? } else { None };
        let trained = training::train(&self.config, &train, valid.as_ref(), test.as_ref(), progress)?;
        self.net = Some(trained.net.valid());
        self.max_test = trained.max_test.map(|(n, r)| (n.valid(), r));
        self.standardizer = Some(st);
        self.report = Some(trained.report.clone());
        Ok(trained.report)
    }

    fn predict_proba(&self, input: &ModelInput) -> Result<Vec<[f32; N_CLASSES]>> {
        let (net, st) = match (&self.net, &self.standardizer) {
            (Some(n), Some(s)) => (n, s),
            _ => return Err(not_fitted()),
        };
        input.validate()?;
        let p = Prepared::new(input, st, self.config.variant)?;
        inference::predict_proba(net, &p, self.config.predict_batch)
    }

    fn save(&self, dir: &Path) -> Result<()> {
        let (net, st) = match (&self.net, &self.standardizer) {
            (Some(n), Some(s)) => (n, s),
            _ => return Err(not_fitted()),
        };
        let weights = net.weights()?;
        let saved = Saved {
            kind: self.kind(),
            format_version: 1,
            config: self.config.clone(),
            standardizer: st.clone(),
            report: self.report.clone(),
            param_count: weights.len(),
            shapes: net.shapes(),
        };
        write_model_dir(dir, |tmp| {
            write_json(&tmp.join(MODEL_JSON), &saved)?;
            write_f32_file(&tmp.join(WEIGHTS_FILE), &weights)
        })
    }

    fn param_count(&self) -> usize {
        match &self.net {
            Some(n) => n.num_params(),
            None => Self::param_count_of(self.config.variant),
        }
    }

    fn fit_report(&self) -> Option<&FitReport> {
        self.report.as_ref()
    }

    fn max_test_companion(&self) -> Option<Box<dyn Model>> {
        let (net, report) = self.max_test.as_ref()?;
        let config = DsaConfig {
            selection: dlc_models::Selection::MaxTestOverSteps,
            selection_metric: None,
            also_max_test_over_steps: false,
            ..self.config.clone()
        };
        Some(Box::new(DsaModel {
            config,
            standardizer: self.standardizer.clone(),
            net: Some(net.clone()),
            report: Some(report.clone()),
            max_test: None,
        }))
    }
}
