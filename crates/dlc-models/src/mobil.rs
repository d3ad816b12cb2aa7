//! MOBIL baseline (Kesting, Treiber, Helbing 2007) with IDM accelerations on the reconstructed
//! [`Scene`](crate::scene) (which quantities come from where is in that module's docs).
//!
//! For a change to side `s` (target-lane leader `L`, target-lane follower `N` = FL or FR):
//! - `a_c = IDM(vE | P)`, `ã_c = IDM(vE | L)` (no leader: free-road IDM);
//! - `a_n = IDM(vN | L, gap dN + dL − length)` (or free), `ã_n = IDM(vN | E, gap dN − length)`; no `N`: 0;
//! - the old follower (the ego's follower in its own lane) is not in the features, so its term is 0;
//! - safety: `ã_n ≥ −b_safe`, positive gaps to `L` and `N`, and no vehicle alongside on that side;
//! - the lane must exist: some vehicle seen in it (`require_target_neighbour`, default true);
//! - incentive `Δ = ã_c − a_c + p·(ã_n − a_n)`; left if `Δ > Δa_th + a_bias`, right if `Δ > Δa_th − a_bias`
//!   (the asymmetric keep-right rule), margin = Δ minus that threshold;
//! - probabilities `softmax([0, m_L/τ, m_R/τ])` (τ = `temperature`, m/s²), argmax = the rule's decision
//!   (the larger positive margin).
//!
//! Nothing is fitted; every parameter is in [`MobilConfig`].

use std::path::Path;
use std::time::Instant;

use dlc_core::N_CLASSES;
use dlc_core::{Check, ConfigIssue};
use serde::{Deserialize, Serialize};

use crate::logistic::{finish_one_shot, one_shot_report};
use crate::model::{FORMAT_VERSION, MODEL_JSON, read_json, softmax3, write_json, write_model_dir};
use crate::scene::{Neighbour, Scene, SceneConfig, SceneSide, scenes};
use crate::{EpochStats, FitData, FitReport, Model, ModelInput, Result};

/// Kind name of the MOBIL baseline.
const KIND: &str = "mobil";

/// IDM parameters (Treiber, Hennecke, Helbing 2000).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IdmConfig {
    /// Desired speed v0 (m/s), default 33.3.
    pub v0: f64,
    /// Desired time gap T (s), default 1.5.
    pub time_gap: f64,
    /// Minimum gap s0 (m), default 2.0.
    pub s0: f64,
    /// Maximum acceleration a (m/s²), default 1.0.
    pub a_max: f64,
    /// Comfortable deceleration b (m/s²), default 2.0.
    pub b_comf: f64,
    /// Acceleration exponent δ, default 4.
    pub delta: f64,
}

impl Default for IdmConfig {
    fn default() -> Self {
        Self { v0: 33.3, time_gap: 1.5, s0: 2.0, a_max: 1.0, b_comf: 2.0, delta: 4.0 }
    }
}

impl IdmConfig {
    /// IDM acceleration of a vehicle at speed `v` behind a leader at speed `v_lead` with bumper gap `gap`
    /// (None = free road).
    pub fn accel(&self, v: f64, leader: Option<(f64, f64)>) -> f64 {
        let v = v.max(0.0);
        let free = 1.0 - (v / self.v0).powf(self.delta);
        match leader {
            None => self.a_max * free,
            Some((v_lead, gap)) => {
                let gap = gap.max(0.1);
                let dv = v - v_lead;
                let s_star = self.s0
                    + (v * self.time_gap + v * dv / (2.0 * (self.a_max * self.b_comf).sqrt())).max(0.0);
                self.a_max * (free - (s_star / gap).powi(2))
            }
        }
    }
}

/// Config of the MOBIL baseline (`[models.mobil]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MobilConfig {
    /// Politeness p, default 0.5.
    pub politeness: f64,
    /// Changing threshold Δa_th (m/s²), default 0.1.
    pub threshold: f64,
    /// Safe deceleration b_safe (m/s²), default 4.0.
    pub b_safe: f64,
    /// Keep-right bias a_bias (m/s²), default 0.3.
    pub keep_right_bias: f64,
    /// Soft-mapping temperature τ (m/s²), default 0.2.
    pub temperature: f64,
    /// A target lane counts only when some vehicle is seen in it, default true.
    pub require_target_neighbour: bool,
    /// Car following.
    pub idm: IdmConfig,
    /// Scene reconstruction.
    pub scene: SceneConfig,
}

impl Default for MobilConfig {
    fn default() -> Self {
        Self {
            politeness: 0.5,
            threshold: 0.1,
            b_safe: 4.0,
            keep_right_bias: 0.3,
            temperature: 0.2,
            require_target_neighbour: true,
            idm: IdmConfig::default(),
            scene: SceneConfig::default(),
        }
    }
}

impl Check for MobilConfig {
    fn check(&self) -> Vec<ConfigIssue> {
        let i = &self.idm;
        let checks = [
            ("politeness", self.politeness >= 0.0),
            ("b_safe", self.b_safe > 0.0),
            ("temperature", self.temperature > 0.0),
            ("idm.v0", i.v0 > 0.0),
            ("idm.a_max", i.a_max > 0.0),
            ("idm.b_comf", i.b_comf > 0.0),
            ("idm.delta", i.delta > 0.0),
            ("idm.time_gap", i.time_gap >= 0.0),
            ("idm.s0", i.s0 >= 0.0),
            ("threshold", self.threshold.is_finite()),
            ("keep_right_bias", self.keep_right_bias.is_finite()),
        ];
        let mut out: Vec<ConfigIssue> = checks
            .into_iter()
            .filter(|(_, ok)| !ok)
            .map(|(key, _)| {
                ConfigIssue::new(
                    key,
                    "is out of range (must be finite; positive where it is a rate or scale)",
                )
            })
            .collect();
        out.extend(self.scene.check().into_iter().map(|x| x.under("scene")));
        out
    }
}

impl MobilConfig {
    fn margin(&self, s: &Scene, side: &SceneSide, right: bool) -> f64 {
        let len = self.scene.length;
        if side.alongside || (self.require_target_neighbour && !side.seen()) {
            return f64::NEG_INFINITY;
        }
        let lead = |n: Option<Neighbour>| n.map(|n| (n.v, n.d - len));
        if matches!(side.lead, Some(n) if n.d - len <= 0.0) || matches!(side.lag, Some(n) if n.d - len <= 0.0)
        {
            return f64::NEG_INFINITY;
        }
        let a_c = self.idm.accel(s.v_e, lead(s.p));
        let a_c_new = self.idm.accel(s.v_e, lead(side.lead));
        let (a_n, a_n_new) = match side.lag {
            None => (0.0, 0.0),
            Some(n) => {
                let before = self.idm.accel(n.v, side.lead.map(|l| (l.v, n.d + l.d - len)));
                let after = self.idm.accel(n.v, Some((s.v_e, n.d - len)));
                (before, after)
            }
        };
        if a_n_new < -self.b_safe {
            return f64::NEG_INFINITY;
        }
        let incentive = a_c_new - a_c + self.politeness * (a_n_new - a_n);
        let threshold =
            if right { self.threshold - self.keep_right_bias } else { self.threshold + self.keep_right_bias };
        incentive - threshold
    }

    /// Margins `(left, right)`: positive means MOBIL changes to that side.
    pub fn margins(&self, s: &Scene) -> (f64, f64) {
        (self.margin(s, &s.left, false), self.margin(s, &s.right, true))
    }
}

/// MOBIL baseline.
#[derive(Debug, Clone)]
pub struct MobilModel {
    /// Its config.
    pub config: MobilConfig,
    report: Option<FitReport>,
}

#[derive(Serialize, Deserialize)]
struct Saved {
    kind: String,
    format_version: u32,
    config: MobilConfig,
    report: Option<FitReport>,
}

impl MobilModel {
    /// The kind name this model writes to `model.json` (and [`crate::Model::kind`] returns).
    pub const KIND: &str = KIND;

    /// A model (nothing to fit; `fit` only records a report).
    pub fn new(config: MobilConfig) -> Self {
        Self { config, report: None }
    }

    /// Loads a model directory.
    pub fn load(dir: &Path) -> Result<Self> {
        let s: Saved = read_json(&dir.join(MODEL_JSON))?;
        crate::model::check_kind(dir, &s.kind, KIND)?;
        Ok(Self { config: s.config, report: s.report })
    }
}

impl Model for MobilModel {
    fn kind(&self) -> String {
        KIND.into()
    }

    fn fit(&mut self, data: FitData<'_>, progress: &dyn Fn(EpochStats)) -> Result<FitReport> {
        crate::config_ok(&self.config, KIND)?;
        data.train.validate()?;
        let start = Instant::now();
        let mut report = one_shot_report(KIND, data.train.len(), start);
        let probs = data.train.map_chunks(|chunk| self.predict_proba(chunk))?;
        let acc = crate::accuracy(&probs, &data.train.labels());
        finish_one_shot(&mut report, self, data, acc, progress)?;
        self.report = Some(report.clone());
        Ok(report)
    }

    fn predict_proba(&self, input: &ModelInput) -> Result<Vec<[f32; N_CLASSES]>> {
        crate::config_ok(&self.config, KIND)?;
        let t = self.config.temperature;
        Ok(scenes(input, &self.config.scene)
            .iter()
            .map(|s| {
                let (l, r) = self.config.margins(s);
                softmax3([0.0, l / t, r / t])
            })
            .collect())
    }

    fn save(&self, dir: &Path) -> Result<()> {
        let s = Saved {
            kind: KIND.into(),
            format_version: FORMAT_VERSION,
            config: self.config.clone(),
            report: self.report.clone(),
        };
        write_model_dir(dir, |tmp| write_json(&tmp.join(MODEL_JSON), &s))
    }

    /// No fitted parameters.
    fn param_count(&self) -> usize {
        0
    }

    fn fit_report(&self) -> Option<&FitReport> {
        self.report.as_ref()
    }
}
