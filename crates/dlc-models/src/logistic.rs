//! Multinomial logistic regression (linfa-logistic's objective and solver, with f64 sums over the shared
//! f32 features) on the standardised flattened input (10 factors, 7 mask values, 448 DOP values = 465
//! columns); see `fit_coefficients` for how the solve is set up so that it converges at 10⁵ cases.

use std::path::Path;
use std::time::Instant;

use dlc_core::N_CLASSES;
use dlc_core::{Check, ConfigIssue, Issues};
use serde::{Deserialize, Serialize};

use crate::logistic_solve::{FillRow, Objective, minimise};
use crate::model::{FORMAT_VERSION, MODEL_JSON, read_json, softmax3, write_json, write_model_dir};
use crate::{
    EpochStats, FLAT_LEN, FitData, FitReport, Model, ModelError, ModelInput, Result, Selection, Standardizer,
};

/// Kind name of the logistic baseline.
const KIND: &str = "logistic";

/// Config of the logistic baseline (`[models.logistic]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LogisticConfig {
    /// L2 penalty (linfa-logistic's `alpha`: `α/2·|W|²`, intercepts unpenalised), default 1.0.
    pub alpha: f64,
    /// Maximum L-BFGS iterations, default 30. The More–Thuente line search (argmin's, as linfa-logistic
    /// runs it) has no cap on its evaluations, and on near-separable data (lane changes ×16)
    /// the time per iteration grows sharply after 15–20 iterations while the test recalls hardly change,
    /// so 30 bounds the fit's time (docs/benchmarks.md has the figures).
    pub max_iterations: u64,
    /// Gradient tolerance per training case: L-BFGS stops when the L2 norm of the summed loss's gradient is
    /// below this × the number of cases (the mean loss's gradient below this), default 1e-4.
    pub gradient_tolerance: f64,
}

impl Default for LogisticConfig {
    fn default() -> Self {
        Self { alpha: 1.0, max_iterations: 30, gradient_tolerance: 1e-4 }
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
    /// The kind name this model writes to `model.json` (and [`crate::Model::kind`] returns).
    pub const KIND: &str = KIND;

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

pub(crate) fn not_fitted(model: &str) -> ModelError {
    ModelError::Fit { model: model.into(), message: "predict before fit".into() }
}

/// Fits multinomial coefficients on the `labels.len()` standardised rows of `d` columns that `fill`
/// appends, and returns the classes present, the `d × classes` weights (row-major) and the intercepts.
///
/// The objective is linfa-logistic's: the *sum* `−Σ log softmax(x·W + b) + α/2·|W|²`, minimised by L-BFGS
/// from a given start, so its first step is the raw gradient, whose size grows with the number of cases
/// and with the number of columns that carry the same signal: at 10⁴–10⁵ cases the More–Thuente line
/// search failed on that first step, L-BFGS exited, and the all-zero start came back (all scores tie, so
/// every case was `keep`) after the iteration budget went on line-search evaluations. Hence:
/// - the sums are in f64 (f32 sums of 10⁵ terms cannot resolve the line search's sufficient decrease),
///   over rows read one at a time: the features are never copied, neither to f64 nor to a matrix;
/// - columns that are constant in training (`std == 0`, all zeros after standardisation) are left out
///   (their L2-penalised weights are exactly 0), which shrinks every product;
/// - the start is `W = 0` with intercepts at the log class frequencies, so the intercepts' gradient is 0;
/// - `gradient_tolerance` is per case (multiplied by the number of cases for the summed gradient);
/// - a fit whose training loss is not below the start's is an error, never a silent all-keep model.
pub(crate) fn fit_coefficients(
    d: usize,
    fill: FillRow<'_>,
    labels: &[u8],
    std: &[f32],
    config: &LogisticConfig,
) -> Result<(Vec<u8>, Vec<f64>, Vec<f64>)> {
    let n = labels.len();
    if std.len() != d {
        return Err(ModelError::Input(format!("{KIND}: {} column scales for {d} columns", std.len())));
    }
    let present: Vec<u8> = (0..N_CLASSES as u8).filter(|c| labels.contains(c)).collect();
    if present.len() < 2 {
        return Err(ModelError::Input(format!(
            "{KIND}: training data hold fewer than two classes ({present:?})"
        )));
    }
    let kept: Vec<usize> = (0..d).filter(|&j| std[j] > 0.0).collect();
    let k = present.len();
    let objective = Objective::new(fill, labels, &present, &kept, config.alpha);
    let mut init = vec![0f64; objective.len()];
    for (c, &class) in present.iter().enumerate() {
        let count = labels.iter().filter(|&&l| l == class).count();
        init[kept.len() * k + c] = (count as f64 / n as f64).ln();
    }
    let start_loss = objective.data_loss(&init).0 / n as f64;
    let check = Objective::new(fill, labels, &present, &kept, config.alpha);
    let params =
        minimise(objective, init, config.max_iterations, config.gradient_tolerance * n as f64, KIND)?;
    let end_loss = check.data_loss(&params).0 / n as f64;
    let mut weights = vec![0f64; d * k];
    for (r, &j) in kept.iter().enumerate() {
        weights[j * k..(j + 1) * k].copy_from_slice(&params[r * k..(r + 1) * k]);
    }
    let intercept = params[kept.len() * k..].to_vec();
    let improved = end_loss < start_loss; // false for NaN too
    if !improved || weights.iter().chain(&intercept).any(|w| !w.is_finite()) {
        return Err(ModelError::Fit {
            model: KIND.into(),
            message: format!(
                "L-BFGS did not improve on the class priors (mean training log-loss {end_loss:.6} vs {start_loss:.6} at the start)"
            ),
        });
    }
    Ok((present, weights, intercept))
}

/// Case `i` of `input` flattened ([`ModelInput::flat_row`]) and standardised with `st`, appended to `out`.
fn standardised_row(input: &ModelInput, st: &Standardizer, i: usize, out: &mut Vec<f32>) {
    let at = out.len();
    input.flat_row(i, out);
    for (j, v) in out[at..].iter_mut().enumerate() {
        *v = st.value(j, *v);
    }
}

impl Fitted {
    /// Class probabilities of one standardised flattened row.
    fn proba(&self, row: &[f32]) -> [f32; N_CLASSES] {
        let k = self.classes.len();
        let mut s = [f64::NEG_INFINITY; N_CLASSES];
        for (j, &c) in self.classes.iter().enumerate() {
            let mut z = self.intercept[j];
            for (i, &v) in row.iter().enumerate() {
                z += v as f64 * self.weights[i * k + j];
            }
            s[c as usize] = z;
        }
        softmax3(s)
    }

    /// Class probabilities of the cases of `input` at `rows`, one row flattened at a time.
    fn proba_rows(&self, input: &ModelInput, rows: impl Iterator<Item = usize>) -> Vec<[f32; N_CLASSES]> {
        let mut row = Vec::with_capacity(FLAT_LEN);
        rows.map(|i| {
            row.clear();
            standardised_row(input, &self.standardizer, i, &mut row);
            self.proba(&row)
        })
        .collect()
    }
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
        let input = train.input();
        let st = Standardizer::fit_rows(FLAT_LEN, n, |k, row| input.flat_row(train.row(k), row));
        let fill = |k: usize, row: &mut Vec<f32>| standardised_row(input, &st, train.row(k), row);
        let labels = train.labels();
        let (classes, weights, intercept) =
            fit_coefficients(FLAT_LEN, &fill, &labels, &st.std, &self.config)?;
        let fitted = Fitted { standardizer: st, classes, weights, intercept };
        let acc = crate::accuracy(&fitted.proba_rows(input, train.rows()), &labels);
        self.fitted = Some(fitted);
        let mut report = one_shot_report(KIND, n, start);
        finish_one_shot(&mut report, self, data, acc, progress)?;
        self.report = Some(report.clone());
        Ok(report)
    }

    fn predict_proba(&self, input: &ModelInput) -> Result<Vec<[f32; N_CLASSES]>> {
        let f = self.fitted.as_ref().ok_or_else(|| not_fitted(KIND))?;
        Ok(f.proba_rows(input, 0..input.len()))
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
        scoring_seconds: 0.0,
    };
    report.curves.push(e.clone());
    progress(e);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use dlc_core::SplitMix64;
    use dlc_core::metrics::Metrics;

    /// `n` cases × `d` columns, 98 % keep, 1 % each left and right. Columns 0 and 1 and every other column
    /// from 2 on carry the signal (a +3 shift for left on even, for right on odd columns, as the DOP
    /// statistics of one quantity all move together), at scales from 0.01 to 1000 and offset by 7.
    fn imbalanced(n: usize, d: usize, seed: u64) -> (Vec<f32>, Vec<u8>) {
        let mut r = SplitMix64::new(seed);
        let mut gauss = move || {
            let u1 = r.next_f64().max(1e-12);
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * r.next_f64()).cos()
        };
        let mut x = Vec::with_capacity(n * d);
        let mut y = Vec::with_capacity(n);
        for i in 0..n {
            let l: u8 = match i % 100 {
                0 => 1,
                50 => 2,
                _ => 0,
            };
            for j in 0..d {
                let signal = (l == 1 && j % 2 == 0) || (l == 2 && j % 2 == 1);
                let v = gauss() + if signal { 3.0 } else { 0.0 };
                x.push((v * [1000.0, 0.01, 5.0, 1.0][j % 4] + 7.0) as f32);
            }
            y.push(l);
        }
        (x, y)
    }

    /// The cases standardised with their own statistics, and those statistics.
    fn standardised((mut x, y): (Vec<f32>, Vec<u8>), d: usize) -> (Vec<f32>, Vec<u8>, Standardizer) {
        let st = Standardizer::fit(&x, d);
        st.apply(&mut x);
        (x, y, st)
    }

    /// [`fit_coefficients`] over the rows of the standardised `n × d` matrix `x`.
    fn fit_rows(
        x: &[f32],
        d: usize,
        y: &[u8],
        std: &[f32],
        config: &LogisticConfig,
    ) -> Result<(Vec<u8>, Vec<f64>, Vec<f64>)> {
        let fill = |i: usize, row: &mut Vec<f32>| row.extend_from_slice(&x[i * d..(i + 1) * d]);
        fit_coefficients(d, &fill, y, std, config)
    }

    /// The solve over rows finds linfa-logistic's coefficients (its objective and solver on an f64 copy of
    /// the matrix), from the same start, on a problem small enough for both to converge.
    #[test]
    fn coefficients_match_linfa_on_a_small_problem() {
        use linfa::prelude::*;
        let d = 6;
        let (x, y, st) = standardised(imbalanced(3_000, d, 11), d);
        let config = LogisticConfig { max_iterations: 200, gradient_tolerance: 1e-9, ..Default::default() };
        let (classes, w, b) = fit_rows(&x, d, &y, &st.std, &config).unwrap();
        let n = y.len();
        let records = ndarray016::Array2::from_shape_fn((n, d), |(i, j)| f64::from(x[i * d + j]));
        let targets = ndarray016::Array1::from_iter(y.iter().map(|&l| usize::from(l)));
        let mut init = ndarray016::Array2::<f64>::zeros((d + 1, classes.len()));
        for (c, &class) in classes.iter().enumerate() {
            init[[d, c]] = (y.iter().filter(|&&l| l == class).count() as f64 / n as f64).ln();
        }
        let linfa = linfa_logistic::MultiLogisticRegression::default()
            .alpha(config.alpha)
            .max_iterations(config.max_iterations)
            .gradient_tolerance(config.gradient_tolerance * n as f64)
            .initial_params(init)
            .fit(&Dataset::new(records, targets))
            .unwrap();
        let k = classes.len();
        let mut worst = 0f64;
        for j in 0..d {
            for c in 0..k {
                worst = worst.max((w[j * k + c] - linfa.params()[[j, c]]).abs());
            }
        }
        for (bc, lc) in b.iter().zip(linfa.intercept()) {
            worst = worst.max((bc - lc).abs());
        }
        let scale = w.iter().fold(0f64, |a, v| a.max(v.abs()));
        assert!(scale > 0.1, "the problem has signal: largest weight {scale}");
        assert!(
            worst < 1e-5 * scale.max(1.0),
            "largest coefficient difference {worst} (weights up to {scale})"
        );
    }

    fn predict(x: &[f32], d: usize, classes: &[u8], w: &[f64], b: &[f64]) -> Vec<u8> {
        x.chunks_exact(d)
            .map(|row| {
                let score = |c: usize| {
                    b[c] + row
                        .iter()
                        .enumerate()
                        .map(|(i, &v)| v as f64 * w[i * classes.len() + c])
                        .sum::<f64>()
                };
                let best = (0..classes.len()).max_by(|&a, &c| score(a).total_cmp(&score(c))).unwrap_or(0);
                classes[best]
            })
            .collect()
    }

    /// The old solve (f32, zero start, tolerance on the summed gradient) returned its all-zero start on this
    /// set — every case `keep`, macro-F1 0.330 = the majority class's.
    #[test]
    fn learns_both_lane_change_classes_on_100k_imbalanced_cases() {
        let d = 40;
        let (x, y, st) = standardised(imbalanced(100_000, d, 7), d);
        let (classes, w, b) = fit_rows(&x, d, &y, &st.std, &LogisticConfig::default()).unwrap();
        assert_eq!(classes, [0, 1, 2]);
        let (mut tx, ty) = imbalanced(20_000, d, 8);
        st.apply(&mut tx);
        let m = Metrics::from_labels(&ty, &predict(&tx, d, &classes, &w, &b)).unwrap();
        let majority = Metrics::from_labels(&ty, &vec![0; ty.len()]).unwrap();
        assert!(m.recall[1] > 0.0 && m.recall[2] > 0.0, "recall {:?}", m.recall);
        assert!(
            m.macro_f1 > majority.macro_f1 + 0.2,
            "macro-F1 {} vs majority {}",
            m.macro_f1,
            majority.macro_f1
        );
    }

    #[test]
    fn constant_columns_get_zero_weight_and_a_failed_fit_is_an_error() {
        let d = 3;
        let (mut x, y) = imbalanced(2_000, d, 1);
        for row in x.chunks_exact_mut(d) {
            row[2] = 5.0;
        }
        let st = Standardizer::fit(&x, d);
        st.apply(&mut x);
        let (classes, w, _) = fit_rows(&x, d, &y, &st.std, &LogisticConfig::default()).unwrap();
        assert!(w[2 * classes.len()..].iter().all(|&v| v == 0.0), "weights of the constant column: {w:?}");
        // Nothing to learn: every column constant, so the loss cannot go below the priors'.
        let flat = vec![0f32; x.len()];
        let err = fit_rows(&flat, d, &y, &[0.0; 3], &LogisticConfig::default()).unwrap_err();
        assert!(err.to_string().contains("did not improve"), "{err}");
    }
}
