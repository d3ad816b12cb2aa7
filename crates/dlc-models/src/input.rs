//! What every model reads: per case the DOP tensor, the traffic factors, the neighbour mask and the label, as
//! contiguous `f32` buffers (the layout of [`dlc_features::FeatureSet`]), plus per-column standardisation.

use serde::{Deserialize, Serialize};

use dlc_core::{N_CLASSES, Protocol};
use dlc_features::{
    DOP_LEN, FeatureSet, N_FACTORS, N_FEATURES, N_NEIGHBOURS, N_STATS, ProtocolLayout, STYLES_LEN, Stat,
    dop_index,
};

use crate::{ModelError, Result};

/// Width of the flattened input of the tabular baselines: factors, then mask, then DOP (10 + 7 + 448 = 465).
pub const FLAT_LEN: usize = N_FACTORS + N_NEIGHBOURS + DOP_LEN;

/// Where the rule models find the ego's longitudinal speed and headway in the DOP: derived from the
/// protocol's feature and statistic lists ([`dlc_features::ProtocolLayout`]), never hard-coded per protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct DopLayout {
    /// Feature row of the longitudinal speed (`v_lon` in the paper's features, `v_x` in the authors').
    pub v_lon_feature: usize,
    /// Feature row of the distance headway (`dhw`).
    pub dhw_feature: usize,
    /// Statistic column of the mean.
    pub mean_stat: usize,
}

/// Names the longitudinal speed has in the protocols' feature lists.
const LONGITUDINAL_SPEED: [&str; 2] = ["v_lon", "v_x"];
/// Name of the distance headway in every feature list.
const DISTANCE_HEADWAY: &str = "dhw";

impl DopLayout {
    /// The layout of `protocol`'s DOP.
    pub fn of(protocol: Protocol) -> Result<DopLayout> {
        let features = protocol.features();
        let find = |want: &dyn Fn(&str) -> bool, what: &str| {
            features.iter().position(|f| want(f)).ok_or_else(|| {
                ModelError::Input(format!(
                    "the {protocol} protocol's DOP has no {what} feature ({features:?})"
                ))
            })
        };
        Ok(DopLayout {
            v_lon_feature: find(&|f| LONGITUDINAL_SPEED.contains(&f), "longitudinal speed")?,
            dhw_feature: find(&|f| f == DISTANCE_HEADWAY, DISTANCE_HEADWAY)?,
            mean_stat: protocol.stats().iter().position(|s| *s == Stat::Mean).ok_or_else(|| {
                ModelError::Input(format!("the {protocol} protocol's DOP has no mean statistic"))
            })?,
        })
    }
}

impl DopLayout {
    /// DOP index of the ego's mean longitudinal speed (rows and columns out of range are clamped, as a
    /// layout read from a file may be).
    pub fn ego_mean_speed(self) -> usize {
        dop_index(0, self.v_lon_feature.min(N_FEATURES - 1), self.mean_stat.min(N_STATS - 1))
    }

    /// DOP index of the ego's mean distance headway (clamped like [`DopLayout::ego_mean_speed`]).
    pub fn ego_mean_headway(self) -> usize {
        dop_index(0, self.dhw_feature.min(N_FEATURES - 1), self.mean_stat.min(N_STATS - 1))
    }
}

impl Default for DopLayout {
    /// The paper protocol's layout.
    fn default() -> Self {
        DopLayout::of(Protocol::Paper).unwrap_or(DopLayout { v_lon_feature: 3, dhw_feature: 6, mean_stat: 0 })
    }
}

/// Model input: the cases as the features store holds them ([`FeatureSet`], read through `Deref`: `label`,
/// `case_id`, `dop_of(i)`, …) and the DOP layout of their protocol.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ModelInput {
    /// The cases.
    pub set: FeatureSet,
    /// Where the rule models read the ego's speed and headway.
    pub layout: DopLayout,
}

impl std::ops::Deref for ModelInput {
    type Target = FeatureSet;
    fn deref(&self) -> &FeatureSet {
        &self.set
    }
}

impl std::ops::DerefMut for ModelInput {
    fn deref_mut(&mut self) -> &mut FeatureSet {
        &mut self.set
    }
}

impl From<FeatureSet> for ModelInput {
    /// Takes the feature buffers over without copying them (at highD scale each copy is ~1.3 GB).
    fn from(set: FeatureSet) -> Self {
        let layout = set.protocol.and_then(|p| DopLayout::of(p).ok()).unwrap_or_default();
        Self { set, layout }
    }
}

impl From<&FeatureSet> for ModelInput {
    fn from(f: &FeatureSet) -> Self {
        Self::from(f.clone())
    }
}

impl ModelInput {
    /// Checks that every buffer has the length `n` cases need and that labels are classes.
    pub fn validate(&self) -> Result<()> {
        let n = self.len();
        let checks = [
            ("dop", self.dop.len(), n * DOP_LEN),
            ("factors", self.factors.len(), n * N_FACTORS),
            ("mask", self.mask.len(), n * N_NEIGHBOURS),
            ("label", self.label.len(), n),
            ("recording_id", self.recording_id.len(), n),
            ("track_id", self.track_id.len(), n),
        ];
        for (name, got, want) in checks {
            if got != want {
                return Err(ModelError::Input(format!("{name} has {got} values, {n} cases need {want}")));
            }
        }
        // Optional per-case columns: absent (empty) or one entry per case.
        for (name, got, per_case) in [
            ("decision_frame", self.decision_frame.len(), 1),
            ("neighbour_ids", self.neighbour_ids.len(), N_NEIGHBOURS),
            ("styles", self.styles.len(), STYLES_LEN),
        ] {
            if got != 0 && got != n * per_case {
                return Err(ModelError::Input(format!(
                    "{name} has {got} values, {n} cases need {} (or none)",
                    n * per_case
                )));
            }
        }
        if let Some(bad) = self.label.iter().find(|&&l| l as usize >= N_CLASSES) {
            return Err(ModelError::Input(format!("label {bad} is not a class (0 keep, 1 left, 2 right)")));
        }
        if let Some(i) = self.factors.iter().chain(&self.dop).chain(&self.mask).position(|v| !v.is_finite()) {
            return Err(ModelError::Input(format!("non-finite input value at flat position {i}")));
        }
        Ok(())
    }

    /// The cases at `idx`, in that order (indices may repeat, e.g. after oversampling).
    pub fn select(&self, idx: &[usize]) -> ModelInput {
        let f = &self.set;
        let n = f.len();
        // Optional columns (empty in hand-built inputs) stay empty; present ones are picked like the rest.
        let decision_frame = if f.decision_frame.len() == n {
            idx.iter().map(|&i| f.decision_frame[i]).collect()
        } else {
            Vec::new()
        };
        let mut out = FeatureSet {
            protocol: f.protocol,
            case_id: idx.iter().map(|&i| f.case_id[i]).collect(),
            recording_id: idx.iter().map(|&i| f.recording_id[i]).collect(),
            track_id: idx.iter().map(|&i| f.track_id[i]).collect(),
            decision_frame,
            label: idx.iter().map(|&i| f.label[i]).collect(),
            ..FeatureSet::default()
        };
        let with_ids = f.neighbour_ids.len() == n * N_NEIGHBOURS;
        let with_styles = f.has_styles();
        out.dop.reserve(idx.len() * DOP_LEN);
        out.factors.reserve(idx.len() * N_FACTORS);
        out.mask.reserve(idx.len() * N_NEIGHBOURS);
        for &i in idx {
            out.dop.extend_from_slice(f.dop_of(i));
            out.factors.extend_from_slice(f.factors_of(i));
            out.mask.extend_from_slice(f.mask_of(i));
            if with_ids {
                out.neighbour_ids
                    .extend_from_slice(&f.neighbour_ids[i * N_NEIGHBOURS..(i + 1) * N_NEIGHBOURS]);
            }
            if with_styles && let Some(s) = f.styles_of(i) {
                out.styles.extend_from_slice(s);
            }
        }
        ModelInput { set: out, layout: self.layout }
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
        for &l in &self.label {
            if let Some(x) = c.get_mut(l as usize) {
                *x += 1;
            }
        }
        c
    }
}

/// Per-column standardisation `(x − mean) / std` with statistics of the training split; a constant column
/// (std below 1e-6) maps to 0. A missing value (NaN, e.g. an absent neighbour's true style) is left out of
/// its column's statistics and maps to 0, the column's mean.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Standardizer {
    /// Column means.
    pub mean: Vec<f32>,
    /// Column standard deviations (population); 0 for constant columns.
    pub std: Vec<f32>,
}

impl Standardizer {
    /// Fits on `rows × width` values (row-major), over each column's non-NaN values. Accumulates in f64.
    pub fn fit(values: &[f32], width: usize) -> Standardizer {
        let n = values.len().checked_div(width).unwrap_or(0);
        let w = width.max(1);
        Self::fit_rows(width, n, |i, row| row.extend_from_slice(&values[i * w..(i + 1) * w]))
    }

    /// Fits on `n` rows of `width` values that `fill(i, row)` appends to `row` one at a time (two passes, no
    /// copy of the matrix), with the arithmetic of [`Standardizer::fit`].
    pub fn fit_rows(width: usize, n: usize, fill: impl Fn(usize, &mut Vec<f32>)) -> Standardizer {
        let mut sum = vec![0f64; width];
        let mut sq = vec![0f64; width];
        let mut count = vec![0usize; width];
        let mut row = Vec::with_capacity(width);
        for i in 0..n {
            row.clear();
            fill(i, &mut row);
            for (j, &v) in row.iter().enumerate().take(width) {
                if !v.is_nan() {
                    sum[j] += v as f64;
                    count[j] += 1;
                }
            }
        }
        let nf: Vec<f64> = count.iter().map(|&c| c.max(1) as f64).collect();
        let mean: Vec<f64> = sum.iter().zip(&nf).map(|(s, n)| s / n).collect();
        for i in 0..n {
            row.clear();
            fill(i, &mut row);
            for (j, &v) in row.iter().enumerate().take(width) {
                if !v.is_nan() {
                    let d = v as f64 - mean[j];
                    sq[j] += d * d;
                }
            }
        }
        let std = sq
            .iter()
            .zip(&nf)
            .map(|(s, n)| (s / n).sqrt())
            .map(|s| if s < 1e-6 { 0.0 } else { s as f32 })
            .collect();
        Standardizer { mean: mean.into_iter().map(|m| m as f32).collect(), std }
    }

    /// Number of columns.
    pub fn width(&self) -> usize {
        self.mean.len()
    }

    /// Standardises the value `v` of column `j` (what [`Standardizer::apply`] does to each value).
    pub fn value(&self, j: usize, v: f32) -> f32 {
        let (m, s) = (self.mean[j], self.std[j]);
        if s > 0.0 && !v.is_nan() { (v - m) / s } else { 0.0 }
    }

    /// Standardises `values` (row-major, [`Standardizer::width`] columns) in place.
    pub fn apply(&self, values: &mut [f32]) {
        let w = self.width().max(1);
        for row in values.chunks_exact_mut(w) {
            for ((v, m), s) in row.iter_mut().zip(&self.mean).zip(&self.std) {
                *v = if *s > 0.0 && !v.is_nan() { (*v - m) / s } else { 0.0 };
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

/// Recall of keep, left and right: the share of each class's cases whose argmax is that class (NaN for a
/// class without cases).
pub fn recall_per_class(probs: &[[f32; N_CLASSES]], labels: &[u8]) -> [f64; N_CLASSES] {
    let mut hit = [0usize; N_CLASSES];
    let mut n = [0usize; N_CLASSES];
    for (p, &l) in probs.iter().zip(labels) {
        if let Some(c) = n.get_mut(usize::from(l)) {
            *c += 1;
            if argmax3(p) == l {
                hit[usize::from(l)] += 1;
            }
        }
    }
    std::array::from_fn(|c| if n[c] > 0 { hit[c] as f64 / n[c] as f64 } else { f64::NAN })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recall_counts_each_class_on_its_own_cases() {
        let p = |c: usize| {
            let mut v = [0.1f32; N_CLASSES];
            v[c] = 0.8;
            v
        };
        // keep: 2 of 3 right; left: 1 of 1; right: none in the data.
        let probs = [p(0), p(0), p(1), p(1)];
        let labels = [0, 0, 0, 1];
        let r = recall_per_class(&probs, &labels);
        assert!((r[0] - 2.0 / 3.0).abs() < 1e-12 && r[1] == 1.0 && r[2].is_nan(), "{r:?}");
    }

    #[test]
    fn standardizer_zeroes_constant_columns() {
        let v = vec![1.0, 5.0, 3.0, 5.0];
        let s = Standardizer::fit(&v, 2);
        assert_eq!(s.std[1], 0.0);
        let mut x = v.clone();
        s.apply(&mut x);
        assert_eq!(x, vec![-1.0, 0.0, 1.0, 0.0]);
    }

    #[test]
    fn standardizer_leaves_missing_values_out_and_maps_them_to_the_mean() {
        let v = vec![1.0, f32::NAN, 3.0, 2.0, f32::NAN, 4.0];
        let s = Standardizer::fit(&v, 2);
        assert_eq!((s.mean.clone(), s.std.clone()), (vec![2.0, 3.0], vec![1.0, 1.0]));
        let mut x = v.clone();
        s.apply(&mut x);
        assert_eq!(x[1], 0.0);
        assert_eq!(x[5], 1.0);
        assert!(x.iter().all(|v| v.is_finite()));
    }
}
