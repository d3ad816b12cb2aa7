//! The batcher: standardises the inputs with training statistics (the factor vector's width follows the
//! variant: [`crate::Variant::factor_width`]; the training side one batch at a time, straight from the
//! shared features: [`TrainCases`]), lays each vehicle's DOP out as
//! `[channels][7 stats][8 features]` (surroundings: 7 channels P…ASR; ego: 1 channel) and, per batch, unfolds
//! it into the rows the first convolution reads (`[b·36, c·16]`, [`crate::fast`]).

use crate::{Variant, fast};
use burn::tensor::{Device, Int, Tensor, TensorData};
use dlc_features::{DOP_LEN, N_FEATURES, N_STATS, N_VEHICLES, dop_index};
use dlc_models::{Cases, ModelError, ModelInput, Result, Standardizer};

/// Values per case of the surroundings' tensor (7 × 7 × 8).
pub const SURROUND_LEN: usize = (N_VEHICLES - 1) * N_STATS * N_FEATURES;
/// Values per case of the ego's tensor (1 × 7 × 8).
pub const EGO_LEN: usize = N_STATS * N_FEATURES;
/// Width of the standardised columns of `variant`: its factor vector then the 448 DOP values
/// (`[vehicle][feature][stat]`).
pub fn std_width(variant: Variant) -> usize {
    variant.factor_width() + DOP_LEN
}

/// Standardisation statistics over `variant`'s factor vector then the DOP ([`std_width`] columns) of the
/// training split; the oracle's is refused on cases without true styles.
pub fn fit_standardizer(train: &ModelInput, variant: Variant) -> Result<Standardizer> {
    fit_standardizer_on(Cases::all(train), variant)
}

/// [`fit_standardizer`] over training cases read row by row from the shared input (no copy).
pub fn fit_standardizer_on(train: Cases<'_>, variant: Variant) -> Result<Standardizer> {
    let input = train.input();
    check_styles(input, variant)?;
    Ok(Standardizer::fit_rows(std_width(variant), train.len(), |k, row| {
        raw_row(input, train.row(k), variant, row)
    }))
}

/// Refuses a variant that reads true styles on cases that carry none.
pub fn check_styles(input: &ModelInput, variant: Variant) -> Result<()> {
    if variant.reads_styles() && !input.is_empty() && !input.has_styles() {
        return Err(ModelError::Input(format!(
            "{} reads the drivers' true styles, but these features carry none: compute them with \
             `true_styles = true` in [features] on simulated data (real highD has no styles)",
            crate::DsaConfig { variant, ..Default::default() }.kind()
        )));
    }
    Ok(())
}

/// Case `i`'s raw columns appended to `out`: the factors, for the oracle the presence mask and the true
/// styles (NaN when absent), then the DOP.
fn raw_row(input: &ModelInput, i: usize, variant: Variant, out: &mut Vec<f32>) {
    out.extend_from_slice(input.factors_of(i));
    if variant.reads_styles() {
        out.extend_from_slice(input.mask_of(i));
        out.extend_from_slice(input.styles_of(i).unwrap_or_default());
    }
    out.extend_from_slice(input.dop_of(i));
}

/// Cases standardised and laid out for the network, in input order.
#[derive(Debug, Clone, Default)]
pub struct Prepared {
    /// Width of each case's factor vector ([`Variant::factor_width`]).
    pub factor_width: usize,
    /// `n × factor_width`.
    pub factors: Vec<f32>,
    /// `n × 7 × 7 × 8` (channel P…ASR, stat, feature).
    pub surround: Vec<f32>,
    /// `n × 1 × 7 × 8`.
    pub ego: Vec<f32>,
    /// Classes.
    pub labels: Vec<u8>,
}

impl Prepared {
    /// Standardises `input` with `st` (fitted for `variant`) and transposes each vehicle's
    /// `[feature][stat]` to `[stat][feature]`.
    pub fn new(input: &ModelInput, st: &Standardizer, variant: Variant) -> Result<Prepared> {
        check_layout(input, st, variant)?;
        Ok(Prepared::of_rows(input, 0..input.len(), st, variant))
    }

    /// [`Prepared::new`] of the cases of `input` at `rows` (checked by [`check_layout`]).
    fn of_rows(
        input: &ModelInput,
        rows: impl ExactSizeIterator<Item = usize>,
        st: &Standardizer,
        variant: Variant,
    ) -> Prepared {
        let n = rows.len();
        let width = std_width(variant);
        let factor_width = variant.factor_width();
        let mut p = Prepared {
            factor_width,
            factors: Vec::with_capacity(n * factor_width),
            surround: Vec::with_capacity(n * SURROUND_LEN),
            ego: Vec::with_capacity(n * EGO_LEN),
            labels: Vec::with_capacity(n),
        };
        let mut row = Vec::with_capacity(width);
        for i in rows {
            row.clear();
            raw_row(input, i, variant, &mut row);
            st.apply(&mut row);
            p.labels.push(input.label[i]);
            p.factors.extend_from_slice(&row[..factor_width]);
            let dop = &row[factor_width..];
            for v in 0..N_VEHICLES {
                let out = if v == 0 { &mut p.ego } else { &mut p.surround };
                for s in 0..N_STATS {
                    for f in 0..N_FEATURES {
                        out.push(dop[dop_index(v, f, s)]);
                    }
                }
            }
        }
        p
    }

    /// Number of cases.
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }
}

/// Refuses a standardisation fitted for another variant and a variant that reads styles the cases lack.
fn check_layout(input: &ModelInput, st: &Standardizer, variant: Variant) -> Result<()> {
    let width = std_width(variant);
    if st.width() != width {
        return Err(ModelError::Input(format!(
            "the standardisation has {} columns, the {} variant reads {width}",
            st.width(),
            variant.name()
        )));
    }
    check_styles(input, variant)
}

/// The training cases as the network reads them: rows of the shared input, standardised and laid out one
/// batch at a time ([`TrainCases::batch`]), so no standardised copy of the training side is kept.
#[derive(Debug, Clone)]
pub struct TrainCases<'a> {
    cases: Cases<'a>,
    st: &'a Standardizer,
    variant: Variant,
    /// Class of every case, in order.
    pub labels: Vec<u8>,
}

impl<'a> TrainCases<'a> {
    /// `cases` standardised with `st` (fitted for `variant`).
    pub fn new(cases: Cases<'a>, st: &'a Standardizer, variant: Variant) -> Result<TrainCases<'a>> {
        check_layout(cases.input(), st, variant)?;
        Ok(TrainCases { cases, st, variant, labels: cases.labels() })
    }

    /// Number of cases.
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    /// The batch of cases `idx` (positions in these cases), only with the branches the network has: the
    /// same values [`batch`] builds from a [`Prepared`] of all the cases.
    pub fn batch(&self, idx: &[usize], surround: bool, ego: bool, device: &Device) -> Batch {
        let rows = idx.iter().map(|&k| self.cases.row(k));
        let p = Prepared::of_rows(self.cases.input(), rows, self.st, self.variant);
        let all: Vec<usize> = (0..idx.len()).collect();
        batch(&p, &all, surround, ego, device)
    }
}

/// One batch as tensors.
#[derive(Debug, Clone)]
pub struct Batch {
    /// Cases in the batch.
    pub len: usize,
    /// `[b, factor_width]`.
    pub factors: Tensor<2>,
    /// The surroundings `[b, 7, 7, 8]` unfolded for CNN1's first convolution: `[b·36, 7·16]`
    /// ([`crate::fast`]; None when the variant has no CNN1: the tensor is then not even built).
    pub surround: Option<Tensor<2>>,
    /// The ego `[b, 1, 7, 8]` unfolded for CNN2: `[b·36, 16]` (None without CNN2).
    pub ego: Option<Tensor<2>>,
    /// `[b]` classes.
    pub targets: Tensor<1, Int>,
}

/// Builds the batch of cases `idx` of `p` on `device`, only with the branches the network has.
pub fn batch(p: &Prepared, idx: &[usize], surround: bool, ego: bool, device: &Device) -> Batch {
    let b = idx.len();
    let unfolded = |src: &[f32], channels: usize| -> Tensor<2> {
        let w = channels * N_STATS * N_FEATURES;
        let v = fast::unfold_cases(idx.iter().map(|&i| &src[i * w..(i + 1) * w]), channels);
        let shape = [b * fast::CONV1_POSITIONS, channels * fast::K1 * fast::K1];
        Tensor::<2>::from_data(TensorData::new(v, shape), device)
    };
    let w = p.factor_width;
    let mut factors = Vec::with_capacity(b * w);
    for &i in idx {
        factors.extend_from_slice(&p.factors[i * w..(i + 1) * w]);
    }
    let factors = Tensor::<2>::from_data(TensorData::new(factors, [b, w]), device);
    let surround = surround.then(|| unfolded(&p.surround, N_VEHICLES - 1));
    let ego = ego.then(|| unfolded(&p.ego, 1));
    // i32: burn-flex's integer type (i64 data would be converted element by element).
    let labels: Vec<i32> = idx.iter().map(|&i| i32::from(p.labels[i])).collect();
    let targets = Tensor::<1, Int>::from_data(TensorData::new(labels, [b]), device);
    Batch { len: b, factors, surround, ego, targets }
}
