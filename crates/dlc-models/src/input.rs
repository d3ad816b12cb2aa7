//! What every model reads: per case the DOP tensor, the traffic factors, the neighbour mask and the label, as
//! contiguous `f32` buffers (the layout of [`dlc_features::FeatureSet`]), plus per-column standardisation.

use serde::{Deserialize, Serialize};

use crate::{ModelError, Result};

/// DOP values per case: `[8 vehicles][8 features][7 stats]`, index `(v·8 + f)·7 + s`.
pub const DOP_LEN: usize = dlc_features::DOP_LEN;
/// Vehicles of the DOP (E, P, PL, PR, FL, FR, ASL, ASR).
pub const N_VEHICLES: usize = dlc_features::N_VEHICLES;
/// DOP feature rows per vehicle.
pub const N_FEATURES: usize = dlc_features::N_FEATURES;
/// DOP statistics per feature.
pub const N_STATS: usize = dlc_features::N_STATS;
/// Traffic factors per case (SPEC §6 order).
pub const N_FACTORS: usize = dlc_features::N_FACTORS;
/// Neighbours in the mask (P, PL, PR, FL, FR, ASL, ASR).
pub const N_NEIGHBOURS: usize = dlc_features::N_NEIGHBOURS;
/// Width of the flattened input of the tabular baselines: factors, then mask, then DOP (10 + 7 + 448 = 465).
pub const FLAT_LEN: usize = N_FACTORS + N_NEIGHBOURS + DOP_LEN;
/// Classes: 0 keep, 1 left, 2 right.
pub const N_CLASSES: usize = 3;
/// Class names in class order.
pub const CLASS_NAMES: [&str; N_CLASSES] = ["keep", "left", "right"];

/// Where the rule models find the ego's longitudinal speed and headway in the DOP (they depend on the protocol).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct DopLayout {
    /// Feature row of the longitudinal speed (`v_lon` = 3 for `paper`, `v_x` = 2 for `authors`).
    pub v_lon_feature: usize,
    /// Feature row of the distance headway (`dhw` = 6 in both protocols).
    pub dhw_feature: usize,
    /// Statistic column of the mean (0 in both protocols).
    pub mean_stat: usize,
}

impl Default for DopLayout {
    fn default() -> Self {
        Self { v_lon_feature: 3, dhw_feature: 6, mean_stat: 0 }
    }
}

/// Model input: `n` cases as contiguous buffers.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ModelInput {
    /// `n × 448` DOP, `[vehicle][feature][stat]`.
    pub dop: Vec<f32>,
    /// `n × 10` traffic factors.
    pub factors: Vec<f32>,
    /// `n × 7` neighbour presence (0.0 / 1.0).
    pub mask: Vec<f32>,
    /// Class per case (0 keep, 1 left, 2 right).
    pub labels: Vec<u8>,
    /// Case ids.
    pub case_ids: Vec<i64>,
    /// Recording of each case.
    pub recording_ids: Vec<u32>,
    /// Ego track of each case.
    pub track_ids: Vec<i32>,
    /// Where the rule models read the ego's speed and headway.
    pub layout: DopLayout,
}

impl From<dlc_features::FeatureSet> for ModelInput {
    /// Takes the feature buffers over without copying them (at highD scale each copy is ~1.3 GB).
    fn from(f: dlc_features::FeatureSet) -> Self {
        let layout = match f.protocol {
            Some(dlc_features::Protocol::Authors) => DopLayout { v_lon_feature: 2, ..DopLayout::default() },
            _ => DopLayout::default(),
        };
        Self {
            dop: f.dop,
            factors: f.factors,
            mask: f.mask,
            labels: f.label,
            case_ids: f.case_id,
            recording_ids: f.recording_id,
            track_ids: f.track_id,
            layout,
        }
    }
}

impl From<&dlc_features::FeatureSet> for ModelInput {
    fn from(f: &dlc_features::FeatureSet) -> Self {
        Self::from(f.clone())
    }
}

impl ModelInput {
    /// Number of cases.
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// True when there are no cases.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    /// Checks that every buffer has the length `n` cases need and that labels are classes.
    pub fn validate(&self) -> Result<()> {
        let n = self.len();
        let checks = [
            ("dop", self.dop.len(), n * DOP_LEN),
            ("factors", self.factors.len(), n * N_FACTORS),
            ("mask", self.mask.len(), n * N_NEIGHBOURS),
            ("case_ids", self.case_ids.len(), n),
            ("recording_ids", self.recording_ids.len(), n),
            ("track_ids", self.track_ids.len(), n),
        ];
        for (name, got, want) in checks {
            if got != want {
                return Err(ModelError::Input(format!("{name} has {got} values, {n} cases need {want}")));
            }
        }
        if let Some(bad) = self.labels.iter().find(|&&l| l as usize >= N_CLASSES) {
            return Err(ModelError::Input(format!("label {bad} is not a class (0 keep, 1 left, 2 right)")));
        }
        if let Some(i) = self.factors.iter().chain(&self.dop).chain(&self.mask).position(|v| !v.is_finite()) {
            return Err(ModelError::Input(format!("non-finite input value at flat position {i}")));
        }
        Ok(())
    }

    /// Case `i`'s DOP.
    pub fn dop_of(&self, i: usize) -> &[f32] {
        &self.dop[i * DOP_LEN..(i + 1) * DOP_LEN]
    }

    /// Case `i`'s factors.
    pub fn factors_of(&self, i: usize) -> &[f32] {
        &self.factors[i * N_FACTORS..(i + 1) * N_FACTORS]
    }

    /// Case `i`'s mask.
    pub fn mask_of(&self, i: usize) -> &[f32] {
        &self.mask[i * N_NEIGHBOURS..(i + 1) * N_NEIGHBOURS]
    }

    /// The cases at `idx`, in that order (indices may repeat, e.g. after oversampling).
    pub fn select(&self, idx: &[usize]) -> ModelInput {
        let mut out = ModelInput { layout: self.layout, ..ModelInput::default() };
        out.dop.reserve(idx.len() * DOP_LEN);
        for &i in idx {
            out.dop.extend_from_slice(self.dop_of(i));
            out.factors.extend_from_slice(self.factors_of(i));
            out.mask.extend_from_slice(self.mask_of(i));
            out.labels.push(self.labels[i]);
            out.case_ids.push(self.case_ids[i]);
            out.recording_ids.push(self.recording_ids[i]);
            out.track_ids.push(self.track_ids[i]);
        }
        out
    }

    /// Case `i` flattened for the tabular baselines: factors, mask, DOP ([`FLAT_LEN`] values).
    pub fn flat_row(&self, i: usize, out: &mut Vec<f32>) {
        out.extend_from_slice(self.factors_of(i));
        out.extend_from_slice(self.mask_of(i));
        out.extend_from_slice(self.dop_of(i));
    }

    /// All cases flattened, `n × FLAT_LEN`.
    pub fn flat(&self) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.len() * FLAT_LEN);
        for i in 0..self.len() {
            self.flat_row(i, &mut out);
        }
        out
    }

    /// Cases per class.
    pub fn class_counts(&self) -> [usize; N_CLASSES] {
        let mut c = [0; N_CLASSES];
        for &l in &self.labels {
            if let Some(x) = c.get_mut(l as usize) {
                *x += 1;
            }
        }
        c
    }
}

/// Per-column standardisation `(x − mean) / std` with statistics of the training split; a constant column
/// (std below 1e-6) maps to 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Standardizer {
    /// Column means.
    pub mean: Vec<f32>,
    /// Column standard deviations (population); 0 for constant columns.
    pub std: Vec<f32>,
}

impl Standardizer {
    /// Fits on `rows × width` values (row-major). Accumulates in f64.
    pub fn fit(values: &[f32], width: usize) -> Standardizer {
        let n = values.len().checked_div(width).unwrap_or(0);
        let mut sum = vec![0f64; width];
        let mut sq = vec![0f64; width];
        for row in values.chunks_exact(width.max(1)).take(n) {
            for (j, &v) in row.iter().enumerate() {
                sum[j] += v as f64;
            }
        }
        let nf = n.max(1) as f64;
        let mean: Vec<f64> = sum.iter().map(|s| s / nf).collect();
        for row in values.chunks_exact(width.max(1)).take(n) {
            for (j, &v) in row.iter().enumerate() {
                let d = v as f64 - mean[j];
                sq[j] += d * d;
            }
        }
        let std = sq.iter().map(|s| (s / nf).sqrt()).map(|s| if s < 1e-6 { 0.0 } else { s as f32 }).collect();
        Standardizer { mean: mean.into_iter().map(|m| m as f32).collect(), std }
    }

    /// Number of columns.
    pub fn width(&self) -> usize {
        self.mean.len()
    }

    /// Standardises `values` (row-major, [`Standardizer::width`] columns) in place.
    pub fn apply(&self, values: &mut [f32]) {
        let w = self.width().max(1);
        for row in values.chunks_exact_mut(w) {
            for ((v, m), s) in row.iter_mut().zip(&self.mean).zip(&self.std) {
                *v = if *s > 0.0 { (*v - m) / s } else { 0.0 };
            }
        }
    }
}

/// Index of the largest of three probabilities (ties go to the lower class).
pub fn argmax3(p: &[f32; N_CLASSES]) -> u8 {
    let mut best = 0;
    for k in 1..N_CLASSES {
        if p[k] > p[best] {
            best = k;
        }
    }
    best as u8
}

/// Fraction of `probs` whose argmax equals `labels` (0 for no cases).
pub fn accuracy(probs: &[[f32; N_CLASSES]], labels: &[u8]) -> f64 {
    if labels.is_empty() {
        return 0.0;
    }
    let ok = probs.iter().zip(labels).filter(|(p, l)| argmax3(p) == **l).count();
    ok as f64 / labels.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standardizer_zeroes_constant_columns() {
        let v = vec![1.0, 5.0, 3.0, 5.0];
        let s = Standardizer::fit(&v, 2);
        assert_eq!(s.std[1], 0.0);
        let mut x = v.clone();
        s.apply(&mut x);
        assert_eq!(x, vec![-1.0, 0.0, 1.0, 0.0]);
    }
}
