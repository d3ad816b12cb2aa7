//! Multinomial logistic regression (linfa-logistic `MultiLogisticRegression`) on the standardised flattened
//! input (10 factors, 7 mask values, 448 DOP values = 465 columns).

use std::path::Path;
use std::time::Instant;

use dlc_core::check::{Check, ConfigIssue, Issues};
use linfa::prelude::*;
use linfa_logistic::MultiLogisticRegression;
use serde::{Deserialize, Serialize};

use crate::model::{FORMAT_VERSION, MODEL_JSON, read_json, softmax3, write_json, write_model_dir};
use crate::{
    EpochStats, FLAT_LEN, FitData, FitReport, Model, ModelError, ModelInput, N_CLASSES, Result, Selection,
    Standardizer,
};

/// Kind name of the logistic baseline.
pub const KIND: &str = "logistic";

/// Config of the logistic baseline (`[models.logistic]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LogisticConfig {
    /// L2 penalty (linfa `alpha`), default 1.0.
    pub alpha: f64,
    /// Maximum L-BFGS iterations, default 100.
    pub max_iterations: u64,
    /// Gradient tolerance, default 1e-4.
    pub gradient_tolerance: f64,
}

impl Default for LogisticConfig {
    fn default() -> Self {
        Self { alpha: 1.0, max_iterations: 100, gradient_tolerance: 1e-4 }
    }
}

impl Check for LogisticConfig {
    fn check(&self) -> Vec<ConfigIssue> {
        let mut i = Issues::default();
        i.require(
            self.alpha.is_finite() && self.alpha >= 0.0,
            "alpha",
            format!("must be a finite number ≥ 0, found {}", self.alpha),
        );
        i.positive("gradient_tolerance", self.gradient_tolerance);
        i.at_least_one("max_iterations", self.max_iterations as usize);
        i.into_vec()
    }
}

/// The fitted coefficients: scores `x·W + b` for the classes present in training; absent classes get −∞.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Fitted {
    standardizer: Standardizer,
    /// Classes in column order of `weights`.
    classes: Vec<u8>,
    /// `FLAT_LEN × classes.len()`, row-major.
    weights: Vec<f64>,
    intercept: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
struct Saved {
    kind: String,
    format_version: u32,
    config: LogisticConfig,
    fitted: Fitted,
    report: Option<FitReport>,
}

/// Multinomial logistic regression baseline.
#[derive(Debug, Clone)]
pub struct LogisticModel {
    /// Its config.
    pub config: LogisticConfig,
    fitted: Option<Fitted>,
    report: Option<FitReport>,
}

impl LogisticModel {
    /// An unfitted model.
    pub fn new(config: LogisticConfig) -> Self {
        Self { config, fitted: None, report: None }
    }

    /// Loads a model directory written by [`Model::save`].
    pub fn load(dir: &Path) -> Result<Self> {
        let s: Saved = read_json(&dir.join(MODEL_JSON))?;
        crate::model::check_kind(dir, &s.kind, KIND)?;
        Ok(Self { config: s.config, fitted: Some(s.fitted), report: s.report })
    }
}

pub(crate) fn standardised_flat(input: &ModelInput, st: &Standardizer) -> Vec<f32> {
    let mut x = input.flat();
    st.apply(&mut x);
    x
}

pub(crate) fn not_fitted(model: &str) -> ModelError {
    ModelError::Fit { model: model.into(), message: "predict before fit".into() }
}

impl Model for LogisticModel {
    fn kind(&self) -> String {
        KIND.into()
    }

    fn fit(&mut self, data: FitData<'_>, progress: &dyn Fn(EpochStats)) -> Result<FitReport> {
        crate::config_ok(&self.config, KIND)?;
        let train = data.train;
        train.validate()?;
        let start = Instant::now();
        let n = train.len();
        let flat = train.flat();
        let st = Standardizer::fit(&flat, FLAT_LEN);
        let mut x = flat;
        st.apply(&mut x);
        let present: Vec<u8> = (0..N_CLASSES as u8).filter(|c| train.label.contains(c)).collect();
        if present.len() < 2 {
            return Err(ModelError::Input(format!(
                "{KIND}: training data hold fewer than two classes ({present:?})"
            )));
        }
        // f32 records: L-BFGS time is dominated by matrixmultiply packing `x` for every cost/gradient
        // evaluation; in f32 a 5.6k × 465 fit took 4.3 s against 16.0 s in f64 (same accuracy ±0.2 pp).
        let records = ndarray016::Array2::from_shape_vec((n, FLAT_LEN), x)
            .map_err(|e| ModelError::Input(e.to_string()))?;
        let targets = ndarray016::Array1::from_iter(train.label.iter().map(|&l| l as usize));
        let ds = Dataset::new(records, targets);
        let fitted = MultiLogisticRegression::default()
            .alpha(self.config.alpha as f32)
            .max_iterations(self.config.max_iterations)
            .gradient_tolerance(self.config.gradient_tolerance as f32)
            .fit(&ds)
            .map_err(|e| ModelError::Fit { model: KIND.into(), message: e.to_string() })?;
        let classes: Vec<u8> = fitted.classes().iter().map(|&c| c as u8).collect();
        let weights = fitted.params().iter().map(|&w| w as f64).collect();
        let intercept = fitted.intercept().iter().map(|&b| b as f64).collect();
        self.fitted = Some(Fitted { standardizer: st, classes, weights, intercept });
        let mut report = one_shot_report(KIND, n, start);
        let acc = crate::accuracy(&self.predict_proba(train)?, &train.label);
        finish_one_shot(&mut report, self, data, acc, progress)?;
        self.report = Some(report.clone());
        Ok(report)
    }

    fn predict_proba(&self, input: &ModelInput) -> Result<Vec<[f32; N_CLASSES]>> {
        let f = self.fitted.as_ref().ok_or_else(|| not_fitted(KIND))?;
        let x = standardised_flat(input, &f.standardizer);
        let k = f.classes.len();
        Ok(x.chunks_exact(FLAT_LEN)
            .map(|row| {
                let mut s = [f64::NEG_INFINITY; N_CLASSES];
                for (j, &c) in f.classes.iter().enumerate() {
                    let mut z = f.intercept[j];
                    for (i, &v) in row.iter().enumerate() {
                        z += v as f64 * f.weights[i * k + j];
                    }
                    s[c as usize] = z;
                }
                softmax3(s)
            })
            .collect())
    }

    fn save(&self, dir: &Path) -> Result<()> {
        let fitted = self.fitted.clone().ok_or_else(|| not_fitted(KIND))?;
        let s = Saved {
            kind: KIND.into(),
            format_version: FORMAT_VERSION,
            config: self.config.clone(),
            fitted,
            report: self.report.clone(),
        };
        write_model_dir(dir, |tmp| write_json(&tmp.join(MODEL_JSON), &s))
    }

    fn param_count(&self) -> usize {
        self.fitted.as_ref().map(|f| f.weights.len() + f.intercept.len()).unwrap_or(0)
    }

    fn fit_report(&self) -> Option<&FitReport> {
        self.report.as_ref()
    }
}

/// A report for a model fitted in one shot (no epochs).
pub(crate) fn one_shot_report(kind: &str, n: usize, start: Instant) -> FitReport {
    FitReport {
        model: kind.into(),
        selection: Selection::LastEpoch,
        selected_epoch: 1,
        selected_step: None,
        reported_accuracy: None,
        selected_by: None,
        curves: Vec::new(),
        train_cases: n,
        seconds: start.elapsed().as_secs_f64(),
    }
}

/// Adds the single "epoch" (with validation accuracy when a validation split is given) and calls `progress`.
pub(crate) fn finish_one_shot(
    report: &mut FitReport,
    model: &dyn Model,
    data: FitData<'_>,
    train_acc: f64,
    progress: &dyn Fn(EpochStats),
) -> Result<()> {
    let valid_accuracy = match data.valid {
        Some(v) if !v.is_empty() => Some(crate::accuracy(&model.predict_proba(v)?, &v.label)),
        _ => None,
    };
    report.reported_accuracy = Some(match valid_accuracy {
        Some(a) => ("validation".into(), a),
        None => ("train".into(), train_acc),
    });
    let e = EpochStats {
        epoch: 1,
        epochs: 1,
        train_loss: f64::NAN,
        valid_accuracy,
        max_test_accuracy: None,
        seconds: report.seconds,
    };
    report.curves.push(e.clone());
    progress(e);
    Ok(())
}
