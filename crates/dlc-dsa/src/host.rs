//! The network's forward pass on plain f32 buffers, the path every score goes through: the weights are
//! taken out of the burn module once ([`HostNet::new`]), each tile of cases is unfolded straight from the
//! [`Prepared`] cases into buffers reused from tile to tile, and each layer is one gemm product over the
//! tile, laid out as in [`crate::fast`] (the first convolution over all 36 positions of every case, pooling
//! as a maximum over 4 rows, the second convolution and each dense layer one product). Batches of tiles run
//! in parallel on rayon's pool; a case's probabilities do not depend on its batch, tile or thread. No burn tensors,
//! no autodiff graph, no per-operation dispatch: the burn forward ([`crate::inference::predict_proba_burn`])
//! remains as the reference it is tested against.

use std::collections::HashMap;

use dlc_core::N_CLASSES;
use dlc_models::{ModelError, Result};
use rayon::prelude::*;

use crate::data::{EGO_LEN, Prepared, SURROUND_LEN};
use crate::fast::{self, CONV1_OUT, CONV1_POSITIONS, K1, POOL1_CELLS};
use crate::model::DsaNet;

/// Cases per tile: every product runs over a tile, whose unfolded surroundings (≈ 16 KB per case) stay
/// within a core's L2 cache. A batch (the parallel unit) is scored tile after tile.
const TILE: usize = 64;

/// A dense layer `y = x·w + b`, `w` row-major `[inputs, outputs]` (burn's `Linear` layout).
#[derive(Debug, Clone)]
struct Dense {
    inputs: usize,
    outputs: usize,
    w: Vec<f32>,
    b: Vec<f32>,
}

/// A convolutional branch as its two product matrices ([`crate::fast`]) and biases.
#[derive(Debug, Clone)]
struct Branch {
    channels: usize,
    out: usize,
    /// `[channels·16, 16]`: the first kernel reshaped and transposed.
    m1: Vec<f32>,
    b1: Vec<f32>,
    /// `[9·16, 4·out]`: the second kernel's entries gathered by `fast::conv2_offsets_cached`.
    m2: Vec<f32>,
    b2: Vec<f32>,
}

/// A trained [`DsaNet`]'s weights as plain matrices, scoring without burn.
#[derive(Debug, Clone)]
pub struct HostNet {
    factor_width: usize,
    surround: Option<Branch>,
    ego: Option<Branch>,
    dense: Vec<Dense>,
}

/// Buffers of one thread, reused from tile to tile.
#[derive(Debug, Default)]
struct Scratch {
    padded: Vec<f32>,
    cols: Vec<f32>,
    y: Vec<f32>,
    map: Vec<f32>,
    z: Vec<f32>,
    x: Vec<f32>,
    h: Vec<f32>,
}

fn shape_err(message: String) -> ModelError {
    ModelError::Fit { model: crate::KIND.into(), message }
}

impl HostNet {
    /// The weights of `net` (any variant), read once.
    pub fn new(net: &DsaNet) -> Result<HostNet> {
        let values = net.weights()?;
        let mut params: HashMap<String, (Vec<usize>, &[f32])> = HashMap::new();
        let mut at = 0;
        for (name, shape) in net.shapes() {
            let n: usize = shape.iter().product();
            let v = values.get(at..at + n).ok_or_else(|| shape_err(format!("{name}: weights too short")))?;
            params.insert(name, (shape, v));
            at += n;
        }
        let get = |name: &str| params.get(name).ok_or_else(|| shape_err(format!("{name} missing")));
        // A layer without a bias adds zeros.
        let bias = |name: &str, n: usize| params.get(name).map_or_else(|| vec![0.0; n], |(_, v)| v.to_vec());
        let branch = |prefix: &str| -> Result<Option<Branch>> {
            let Ok((s1, w1)) = get(&format!("{prefix}.conv1.weight")) else { return Ok(None) };
            let (s2, w2) = get(&format!("{prefix}.conv2.weight"))?;
            let (channels, out) = (s1[1], s2[0]);
            let k1 = channels * K1 * K1;
            let mut m1 = vec![0.0; k1 * CONV1_OUT];
            for (r, row) in m1.chunks_exact_mut(CONV1_OUT).enumerate() {
                for (o, m) in row.iter_mut().enumerate() {
                    *m = w1[o * k1 + r];
                }
            }
            let m2 = fast::conv2_offsets_cached(out)
                .iter()
                .map(|&o| {
                    w2.get(o as usize).copied().ok_or_else(|| shape_err(format!("{prefix}.conv2 too small")))
                })
                .collect::<Result<Vec<f32>>>()?;
            Ok(Some(Branch {
                channels,
                out,
                m1,
                b1: bias(&format!("{prefix}.conv1.bias"), CONV1_OUT),
                m2,
                b2: bias(&format!("{prefix}.conv2.bias"), out),
            }))
        };
        let (surround, ego) = (branch("surround")?, branch("ego")?);
        let mut dense = Vec::new();
        for name in ["fc1", "fc2", "fc3", "fc4"] {
            let (s, w) = get(&format!("{name}.weight"))?;
            dense.push(Dense {
                inputs: s[0],
                outputs: s[1],
                w: w.to_vec(),
                b: bias(&format!("{name}.bias"), s[1]),
            });
        }
        let branches: usize = [&surround, &ego].iter().filter_map(|b| b.as_ref()).map(|b| b.out).sum();
        let factor_width =
            dense[0].inputs.checked_sub(branches).ok_or_else(|| shape_err("fc1 too narrow".into()))?;
        Ok(HostNet { factor_width, surround, ego, dense })
    }

    /// Probabilities `[keep, left, right]` of every case of `p`, in order, `batch` cases per job on rayon's
    /// pool.
    pub fn predict_proba(&self, p: &Prepared, batch: usize) -> Result<Vec<[f32; N_CLASSES]>> {
        if p.factor_width != self.factor_width {
            return Err(ModelError::Input(format!(
                "the cases carry {} factors, the network reads {}",
                p.factor_width, self.factor_width
            )));
        }
        let n = p.len();
        let short = |what: &str, have: usize, want: usize| {
            (have < want)
                .then(|| ModelError::Input(format!("{what}: {have} values for {n} cases, {want} needed")))
        };
        let checks = [
            short("factors", p.factors.len(), n * p.factor_width),
            self.surround.as_ref().and_then(|_| short("surroundings", p.surround.len(), n * SURROUND_LEN)),
            self.ego.as_ref().and_then(|_| short("ego", p.ego.len(), n * EGO_LEN)),
        ];
        if let Some(e) = checks.into_iter().flatten().next() {
            return Err(e);
        }
        let mut out = vec![[0.0f32; N_CLASSES]; n];
        let batch = batch.max(1);
        out.par_chunks_mut(batch).enumerate().for_each_init(Scratch::default, |s, (i, probs)| {
            for (t, tile) in probs.chunks_mut(TILE).enumerate() {
                self.tile(p, i * batch + t * TILE, tile, s);
            }
        });
        Ok(out)
    }

    /// The probabilities of the `probs.len()` cases of `p` from `start`.
    fn tile(&self, p: &Prepared, start: usize, probs: &mut [[f32; N_CLASSES]], s: &mut Scratch) {
        let b = probs.len();
        let (fw, fc_in) = (self.factor_width, self.dense[0].inputs);
        s.x.clear();
        s.x.resize(b * fc_in, 0.0);
        for (i, row) in s.x.chunks_exact_mut(fc_in).enumerate() {
            row[..fw].copy_from_slice(&p.factors[(start + i) * fw..(start + i + 1) * fw]);
        }
        let mut col = fw;
        for (br, src, len) in [(&self.surround, &p.surround, SURROUND_LEN), (&self.ego, &p.ego, EGO_LEN)] {
            if let Some(br) = br {
                br.features(&src[start * len..(start + b) * len], b, col, fc_in, s);
                col += br.out;
            }
        }
        let layers = self.dense.len();
        let (mut cur, mut next) = (std::mem::take(&mut s.x), std::mem::take(&mut s.h));
        for (l, d) in self.dense.iter().enumerate() {
            d.apply(&cur, b, &mut next, l + 1 < layers);
            std::mem::swap(&mut cur, &mut next);
        }
        for (q, logits) in probs.iter_mut().zip(cur.chunks_exact(N_CLASSES)) {
            *q = softmax(logits);
        }
        (s.x, s.h) = (cur, next);
    }
}

impl Branch {
    /// The branch's `out` features of `b` cases (`cases`: `b × channels × 7 × 8`), written into columns
    /// `col..col + out` of `s.x` (rows of `stride`).
    fn features(&self, cases: &[f32], b: usize, col: usize, stride: usize, s: &mut Scratch) {
        let (k1, out) = (self.channels * K1 * K1, self.out);
        unfold(cases, self.channels, &mut s.padded, &mut s.cols);
        let rows = b * CONV1_POSITIONS;
        s.y.resize(rows * CONV1_OUT, 0.0);
        matmul(rows, CONV1_OUT, k1, &s.cols, &self.m1, &mut s.y);
        // Bias, the maximum over each window's 4 rows, ReLU: the pooled map [b, 9·16].
        s.map.resize(b * POOL1_CELLS * CONV1_OUT, 0.0);
        for (cell, window) in s.map.chunks_exact_mut(CONV1_OUT).zip(s.y.chunks_exact(4 * CONV1_OUT)) {
            pool_relu(window, &self.b1, cell);
        }
        s.z.resize(b * 4 * out, 0.0);
        matmul(b, 4 * out, POOL1_CELLS * CONV1_OUT, &s.map, &self.m2, &mut s.z);
        for (row, z) in s.x.chunks_exact_mut(stride).zip(s.z.chunks_exact(4 * out)) {
            pool_relu(z, &self.b2, &mut row[col..col + out]);
        }
    }
}

impl Dense {
    /// `y = x·w + b` of `b` rows, with ReLU when `relu`.
    fn apply(&self, x: &[f32], b: usize, y: &mut Vec<f32>, relu: bool) {
        y.clear();
        y.resize(b * self.outputs, 0.0);
        matmul(b, self.outputs, self.inputs, &x[..b * self.inputs], &self.w, y);
        for row in y.chunks_exact_mut(self.outputs) {
            for (v, &bias) in row.iter_mut().zip(&self.b) {
                *v += bias;
                if relu {
                    *v = relu1(*v);
                }
            }
        }
    }
}

/// Rows and columns of a channel padded by one zero on every side (the first convolution's padding).
const PAD_H: usize = fast::H + 2;
const PAD_W: usize = fast::W + 2;

/// The cases `[channels][7][8]` unfolded into `cols` as [`fast::unfold_cases`] lays them out (`[n·36,
/// channels·16]`). Each case is first copied into a zero-bordered `[channels][9][10]` map (`padded`), so
/// every unfolded row is `channels × 4` runs of 4 contiguous values and no padding is decided per value.
fn unfold(cases: &[f32], channels: usize, padded: &mut Vec<f32>, cols: &mut Vec<f32>) {
    let case_len = channels * fast::H * fast::W;
    let n = cases.len() / case_len;
    padded.clear();
    padded.resize(channels * PAD_H * PAD_W, 0.0);
    cols.clear();
    cols.resize(n * fast::unfolded_len(channels), 0.0);
    // Where each run of 4 starts in `padded`: position (r, c) reads rows r..r+4 and columns c..c+4 of every
    // channel.
    let runs: Vec<usize> = fast::conv1_positions()
        .flat_map(|(r, c)| (0..channels * K1).map(move |run| ((run / K1) * PAD_H + r + run % K1) * PAD_W + c))
        .collect();
    let mut rows = cols.chunks_exact_mut(channels * K1 * K1);
    for case in cases.chunks_exact(case_len) {
        // Only the interior is written: the border stays zero from case to case.
        for (ch, src) in case.chunks_exact(fast::H * fast::W).enumerate() {
            for (r, line) in src.chunks_exact(fast::W).enumerate() {
                let at = (ch * PAD_H + r + 1) * PAD_W + 1;
                padded[at..at + fast::W].copy_from_slice(line);
            }
        }
        // The positions drive the loop (`zip` takes from its first iterator first): 36 rows per case.
        for (starts, row) in runs.chunks_exact(channels * K1).zip(&mut rows) {
            for (dst, &at) in row.chunks_exact_mut(K1).zip(starts) {
                dst.copy_from_slice(&padded[at..at + K1]);
            }
        }
    }
}

/// burn-flex's ReLU of one value (NaN passes, `-0.0` becomes `0.0`).
fn relu1(x: f32) -> f32 {
    if x.is_nan() || x > 0.0 { x } else { 0.0 }
}

/// `out[lane] = ReLU(max over the 4 rows k of rows[k·lanes + lane] + bias[lane])`, the bias added before the
/// maximum as in the burn path, and burn-flex's rule for a NaN (the first NaN wins). Written as selects over
/// whole rows, without a branch per value.
fn pool_relu(rows: &[f32], bias: &[f32], out: &mut [f32]) {
    let lanes = out.len();
    for ((m, &v), &b) in out.iter_mut().zip(&rows[..lanes]).zip(bias) {
        *m = v + b;
    }
    for row in rows[lanes..4 * lanes].chunks_exact(lanes) {
        for ((m, &v), &b) in out.iter_mut().zip(row).zip(bias) {
            let v = v + b;
            let take = !m.is_nan() & (v.is_nan() | (v > *m));
            *m = if take { v } else { *m };
        }
    }
    for m in out.iter_mut() {
        *m = relu1(*m);
    }
}

/// Softmax of one row of logits in f32, as burn computes it: `exp(x − max) / Σ exp(x − max)`.
fn softmax(logits: &[f32]) -> [f32; N_CLASSES] {
    let max = logits.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
    let mut e = [0.0f32; N_CLASSES];
    for (e, &v) in e.iter_mut().zip(logits) {
        *e = (v - max).exp();
    }
    let sum: f32 = e.iter().sum();
    e.map(|v| v / sum)
}

/// `c = a·b` for row-major `a` `[m, k]`, `b` `[k, n]`, `c` `[m, n]`, single-threaded (the tiles are the
/// parallel unit). Panics on slices too short for the shapes: the callers size them from the same shapes.
#[allow(unsafe_code)]
fn matmul(m: usize, n: usize, k: usize, a: &[f32], b: &[f32], c: &mut [f32]) {
    assert!(a.len() >= m * k && b.len() >= k * n && c.len() >= m * n, "matmul operands too short");
    if m == 0 || n == 0 {
        return;
    }
    let (k_, n_) = (k as isize, n as isize);
    // SAFETY: the three slices hold at least m·k, k·n and m·n values (checked above), every index gemm
    // forms from these row-major strides stays inside them, and `c` does not alias `a` or `b` (it is
    // borrowed mutably). With `read_dst` false, `c` is overwritten with 1·a·b.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n_,
            false,
            a.as_ptr(),
            1,
            k_,
            b.as_ptr(),
            1,
            n_,
            0.0f32,
            1.0f32,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unfolding_through_the_padded_map_lays_cases_out_as_the_batcher_does() {
        for channels in [7, 1] {
            let len = channels * fast::H * fast::W;
            // Three cases, so that a case's rows cannot borrow from its neighbour's border.
            let cases: Vec<f32> = (0..3 * len).map(|v| v as f32 + 1.0).collect();
            let (mut padded, mut cols) = (Vec::new(), vec![9.0; 5]);
            unfold(&cases, channels, &mut padded, &mut cols);
            assert_eq!(cols, fast::unfold_cases(cases.chunks_exact(len), channels), "{channels} channels");
            // The buffers are reused: a second, shorter call leaves nothing of the first.
            unfold(&cases[..len], channels, &mut padded, &mut cols);
            assert_eq!(cols, fast::unfold_cases(cases[..len].chunks_exact(len), channels));
        }
    }

    #[test]
    fn pooling_adds_the_bias_keeps_the_first_nan_and_clips_at_zero() {
        let rows = [1.0, -5.0, 2.0, -6.0, f32::NAN, -7.0, 3.0, -4.0];
        let mut out = [0.0; 2];
        pool_relu(&rows, &[0.5, 1.0], &mut out);
        assert!(out[0].is_nan(), "a NaN wins the maximum");
        assert_eq!(out[1], 0.0, "max(-5, -6, -7, -4) + 1 = -3, clipped");
        pool_relu(&[1.0, 4.0, 3.0, 2.0], &[-2.0], &mut out[..1]);
        assert_eq!(out[0], 2.0);
    }

    #[test]
    fn softmax_sums_to_one_and_survives_large_logits() {
        let q = softmax(&[1000.0, 999.0, 0.0]);
        assert!((q.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert!((q[0] / q[1] - std::f32::consts::E).abs() < 1e-3);
        assert_eq!(q[2], 0.0);
    }
}
