//! Gap-acceptance baseline (SPEC §7): change to an adjacent lane when the speed incentive passes a threshold
//! and both the lead and the lag gap exceed critical gaps `G_cr = exp(β0 + β1·min(0,Δv) + β2·max(0,Δv))`
//! (Ahmed 1996; `Δv` = the target-lane vehicle's speed minus the ego's), unless a vehicle is alongside.
//!
//! Per side `s` on the reconstructed [`Scene`](crate::scene):
//! - the lane counts as existing when any of its lead, lag or alongside vehicles is present, or when
//!   `empty_lane_ok` (fitted) says an empty lane may be taken;
//! - incentive `= v_lane(s) − v_lane(own)` where a lane's speed is its leader's speed, or `vE + free_gain`
//!   when it has no leader; plus `right_bias` for the right side (keep-right);
//! - margin `m_s = min(incentive − threshold_s, ln g_lead − ln G_cr_lead, ln g_lag − ln G_cr_lag)` with gaps
//!   `g = d − length` (a missing vehicle imposes no constraint; `g ≤ 0` forbids the change);
//! - decision: the side with the larger positive margin, keep otherwise; probabilities
//!   `softmax([0, m_L/τ, m_R/τ])` (τ = `temperature`), whose argmax is that decision.
//!
//! **Fitting** (on the training split): coordinate search over fixed grids — thresholds
//! {−2, −1, 0, 0.5, 1, 2, 3, 5} m/s, `free_gain` {0, 2, 5, 10} m/s, `right_bias` {−1, 0, 1, 2} m/s,
//! `β0` ln{1, 2, 5, 10, 20, 40} for lead and lag, `β1` {0, −0.05, −0.1, −0.3}, `β2` {0, 0.05, 0.1, 0.3},
//! `empty_lane_ok` {false, true}; each parameter in turn takes the grid value maximising training accuracy
//! (ties keep the current value), for three sweeps from the defaults. Training accuracy on the split the
//! caller passes (oversampled, if it was, so lane changes weigh ×16).

use std::path::Path;
use std::time::Instant;

use dlc_core::N_CLASSES;
use dlc_core::{Check, ConfigIssue, Issues};
use serde::{Deserialize, Serialize};

use crate::logistic::{finish_one_shot, not_fitted};
use crate::model::{FORMAT_VERSION, MODEL_JSON, read_json, softmax3, write_json, write_model_dir};
use crate::scene::{Neighbour, Scene, SceneConfig, SceneSide, scenes};
use crate::{EpochStats, FitData, FitReport, Model, ModelError, ModelInput, Result, Selection};

/// Kind name of the gap-acceptance baseline.
const KIND: &str = "gap_acceptance";

/// Critical-gap coefficients `G_cr = exp(β0 + β1·min(0,Δv) + β2·max(0,Δv))` (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CriticalGap {
    /// β0 (log metres).
    pub beta0: f64,
    /// β1 (per m/s, applies to negative Δv).
    pub beta1: f64,
    /// β2 (per m/s, applies to positive Δv).
    pub beta2: f64,
}

impl CriticalGap {
    /// `ln G_cr` for a speed difference `dv`.
    pub fn ln_gcr(&self, dv: f64) -> f64 {
        self.beta0 + self.beta1 * dv.min(0.0) + self.beta2 * dv.max(0.0)
    }
}

/// The rule's parameters (fitted by [`Model::fit`], or set by hand).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GapParams {
    /// Incentive threshold for a left change (m/s).
    pub threshold_left: f64,
    /// Incentive threshold for a right change (m/s).
    pub threshold_right: f64,
    /// Speed gain assumed in a lane with no leader (m/s).
    pub free_gain: f64,
    /// Incentive added to the right side (keep-right, m/s).
    pub right_bias: f64,
    /// Lead critical gap.
    pub lead: CriticalGap,
    /// Lag critical gap.
    pub lag: CriticalGap,
    /// Whether a lane with no vehicle seen may be taken.
    pub empty_lane_ok: bool,
}

impl Default for GapParams {
    fn default() -> Self {
        Self {
            threshold_left: 1.0,
            threshold_right: 1.0,
            free_gain: 5.0,
            right_bias: 0.0,
            lead: CriticalGap { beta0: 10f64.ln(), beta1: -0.1, beta2: 0.0 },
            lag: CriticalGap { beta0: 10f64.ln(), beta1: 0.0, beta2: 0.1 },
            empty_lane_ok: false,
        }
    }
}

/// Number of fitted parameters in [`GapParams`].
pub const GAP_PARAMS: usize = 11;

/// Config of the gap-acceptance baseline (`[models.gap_acceptance]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GapConfig {
    /// Scene reconstruction.
    pub scene: SceneConfig,
    /// Soft-mapping temperature τ (m/s or log units), default 1.0.
    pub temperature: f64,
    /// Fit the parameters (true, default) or use `params` as given.
    pub fit: bool,
    /// Starting (or fixed) parameters.
    pub params: GapParams,
}

impl Default for GapConfig {
    fn default() -> Self {
        Self { scene: SceneConfig::default(), temperature: 1.0, fit: true, params: GapParams::default() }
    }
}

impl Check for GapConfig {
    fn check(&self) -> Vec<ConfigIssue> {
        let mut i = Issues::default();
        i.positive("temperature", self.temperature);
        let p = &self.params;
        for (key, v) in [
            ("params.threshold_left", p.threshold_left),
            ("params.threshold_right", p.threshold_right),
            ("params.free_gain", p.free_gain),
            ("params.right_bias", p.right_bias),
            ("params.lead.beta0", p.lead.beta0),
            ("params.lead.beta1", p.lead.beta1),
            ("params.lead.beta2", p.lead.beta2),
            ("params.lag.beta0", p.lag.beta0),
            ("params.lag.beta1", p.lag.beta1),
            ("params.lag.beta2", p.lag.beta2),
        ] {
            i.require(v.is_finite(), key, format!("must be a finite number, found {v}"));
        }
        i.nested("scene", self.scene.check());
        i.into_vec()
    }
}

/// Gap-acceptance baseline.
#[derive(Debug, Clone)]
pub struct GapModel {
    /// Its config.
    pub config: GapConfig,
    /// Current parameters (fitted after [`Model::fit`]).
    pub params: GapParams,
    fitted: bool,
    report: Option<FitReport>,
}

#[derive(Serialize, Deserialize)]
struct Saved {
    kind: String,
    format_version: u32,
    config: GapConfig,
    params: GapParams,
    report: Option<FitReport>,
}

fn side_margin(s: &Scene, side: &SceneSide, right: bool, p: &GapParams, length: f64) -> f64 {
    if side.alongside || (!side.seen() && !p.empty_lane_ok) {
        return f64::NEG_INFINITY;
    }
    let lane_v = |lead: Option<Neighbour>| lead.map(|n| n.v).unwrap_or(s.v_e + p.free_gain);
    let mut incentive = lane_v(side.lead) - lane_v(s.p);
    let threshold = if right {
        incentive += p.right_bias;
        p.threshold_right
    } else {
        p.threshold_left
    };
    let mut m = incentive - threshold;
    for (veh, gap) in [(side.lead, &p.lead), (side.lag, &p.lag)] {
        if let Some(n) = veh {
            let g = n.d - length;
            if g <= 0.0 {
                return f64::NEG_INFINITY;
            }
            m = m.min(g.ln() - gap.ln_gcr(n.v - s.v_e));
        }
    }
    m
}

/// Margins `(left, right)` of one scene: positive means the rule changes to that side.
pub fn margins(s: &Scene, p: &GapParams, length: f64) -> (f64, f64) {
    (side_margin(s, &s.left, false, p, length), side_margin(s, &s.right, true, p, length))
}

fn decide(m: (f64, f64)) -> u8 {
    if m.0 > 0.0 && m.0 >= m.1 {
        1
    } else if m.1 > 0.0 {
        2
    } else {
        0
    }
}

fn train_accuracy(sc: &[Scene], labels: &[u8], p: &GapParams, length: f64) -> usize {
    sc.iter().zip(labels).filter(|(s, l)| decide(margins(s, p, length)) == **l).count()
}

/// The coordinate search documented in the module docs; returns the parameters and their training accuracy.
pub fn fit_params(sc: &[Scene], labels: &[u8], start: GapParams, length: f64) -> (GapParams, f64) {
    let thr = [-2.0, -1.0, 0.0, 0.5, 1.0, 2.0, 3.0, 5.0];
    let b0: Vec<f64> = [1.0f64, 2.0, 5.0, 10.0, 20.0, 40.0].iter().map(|x| x.ln()).collect();
    let b1 = [0.0, -0.05, -0.1, -0.3];
    let b2 = [0.0, 0.05, 0.1, 0.3];
    type Setter = fn(&mut GapParams, f64);
    let axes: Vec<(Vec<f64>, Setter)> = vec![
        (thr.to_vec(), |p, v| p.threshold_left = v),
        (thr.to_vec(), |p, v| p.threshold_right = v),
        (vec![0.0, 2.0, 5.0, 10.0], |p, v| p.free_gain = v),
        (vec![-1.0, 0.0, 1.0, 2.0], |p, v| p.right_bias = v),
        (b0.clone(), |p, v| p.lead.beta0 = v),
        (b1.to_vec(), |p, v| p.lead.beta1 = v),
        (b2.to_vec(), |p, v| p.lead.beta2 = v),
        (b0, |p, v| p.lag.beta0 = v),
        (b1.to_vec(), |p, v| p.lag.beta1 = v),
        (b2.to_vec(), |p, v| p.lag.beta2 = v),
        (vec![0.0, 1.0], |p, v| p.empty_lane_ok = v > 0.5),
    ];
    let mut best = start;
    let mut best_ok = train_accuracy(sc, labels, &best, length);
    for _ in 0..3 {
        for (grid, set) in &axes {
            for &v in grid {
                let mut cand = best;
                set(&mut cand, v);
                let ok = train_accuracy(sc, labels, &cand, length);
                if ok > best_ok {
                    best_ok = ok;
                    best = cand;
                }
            }
        }
    }
    (best, best_ok as f64 / labels.len().max(1) as f64)
}

impl GapModel {
    /// The kind name this model writes to `model.json` (and [`crate::Model::kind`] returns).
    pub const KIND: &str = KIND;

    /// An unfitted model starting from `config.params`.
    pub fn new(config: GapConfig) -> Self {
        let params = config.params;
        Self { config, params, fitted: false, report: None }
    }

    /// Loads a model directory.
    pub fn load(dir: &Path) -> Result<Self> {
        let s: Saved = read_json(&dir.join(MODEL_JSON))?;
        crate::model::check_kind(dir, &s.kind, KIND)?;
        Ok(Self { config: s.config, params: s.params, fitted: true, report: s.report })
    }
}

impl Model for GapModel {
    fn kind(&self) -> String {
        KIND.into()
    }

    fn fit(&mut self, data: FitData<'_>, progress: &dyn Fn(EpochStats)) -> Result<FitReport> {
        if !(self.config.temperature.is_finite() && self.config.temperature > 0.0) {
            return Err(ModelError::Config {
                key: "models.gap_acceptance.temperature".into(),
                message: "must be a finite number > 0".into(),
            });
        }
        data.train.validate()?;
        let start = Instant::now();
        let sc = data.train.map_chunks(|chunk| Ok(scenes(chunk, &self.config.scene)))?;
        let labels = data.train.labels();
        let (params, acc) = if self.config.fit {
            fit_params(&sc, &labels, self.config.params, self.config.scene.length)
        } else {
            let ok = train_accuracy(&sc, &labels, &self.config.params, self.config.scene.length);
            (self.config.params, ok as f64 / data.train.len().max(1) as f64)
        };
        self.params = params;
        self.fitted = true;
        let mut report = crate::logistic::one_shot_report(KIND, data.train.len(), start);
        report.selection = Selection::LastEpoch;
        finish_one_shot(&mut report, self, data, acc, progress)?;
        self.report = Some(report.clone());
        Ok(report)
    }

    fn predict_proba(&self, input: &ModelInput) -> Result<Vec<[f32; N_CLASSES]>> {
        if !self.fitted {
            return Err(not_fitted(KIND));
        }
        let t = self.config.temperature;
        Ok(scenes(input, &self.config.scene)
            .iter()
            .map(|s| {
                let (l, r) = margins(s, &self.params, self.config.scene.length);
                softmax3([0.0, l / t, r / t])
            })
            .collect())
    }

    fn save(&self, dir: &Path) -> Result<()> {
        if !self.fitted {
            return Err(not_fitted(KIND));
        }
        let s = Saved {
            kind: KIND.into(),
            format_version: FORMAT_VERSION,
            config: self.config.clone(),
            params: self.params,
            report: self.report.clone(),
        };
        write_model_dir(dir, |tmp| write_json(&tmp.join(MODEL_JSON), &s))
    }

    fn param_count(&self) -> usize {
        GAP_PARAMS
    }

    fn fit_report(&self) -> Option<&FitReport> {
        self.report.as_ref()
    }
}
