//! A convolutional branch as one differentiable operation (a burn backend extension with a hand-written
//! backward pass), for training speed.
//!
//! Written as burn tensor operations (`composed`, the matrix form of [`crate::fast`]), a branch is ≈ 20
//! operations (two products, bias additions, pooling as maxima, ReLU, reshapes and the second kernel's
//! gather). At batch 16 most of their cost is not arithmetic but burn's per-operation bookkeeping: the
//! dispatch layer and, while training, one autodiff graph node per operation (forward) and its backward
//! step. [`branch`] registers the branch as **one** autodiff node over its four parameters, on burn-flex
//! (the CPU backend dlc runs on). The matrix products and the bias gradients' sums run as the same burn-flex
//! operations on the same layouts as in the composed form (the sums over the same axes, by burn-autodiff's
//! rule, [`unbroadcast`]); everything else — bias addition, pooling (maximum and its position, burn-flex's
//! rule: the first NaN, as the standard NaN, else the first strict maximum), ReLU, the kernel gather and
//! their backward steps (mask, scatter into zeros, scatter-add in index order) — is exact data movement or
//! one f32 operation per element, done here in loops over the host buffers without the intermediate tensors
//! and copies. So values and gradients equal the composed form's to the bit: the tests below check it for
//! both branch shapes, on and off autodiff, and the pooling rule against burn-flex's own. The one exception
//! is by design: the kernel gradients' products sum in fixed depth blocks ([`crate::order`]), which equal
//! the composed form's single products wherever gemm's own block is 512 (a 32 KiB 8-way L1d). No gradient
//! flows to the unfolded input: it is data.

use std::borrow::Cow;

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::ops::FloatTensorOps;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, Dispatch, ExtensionType, Flex, Shape, backend_extension};
#[cfg(test)]
use burn::tensor::activation::relu;
use burn::tensor::{Tensor, TensorData};
use rayon::prelude::*;

use crate::fast::{self, CONV1_OUT, CONV1_POSITIONS, POOL1_CELLS};
use crate::order;

/// The branch's tensors: the unfolded input `[b·36, c·16]` and both kernels with their biases.
#[derive(ExtensionType)]
pub struct BranchInputs<B: Backend> {
    /// Unfolded input rows (data: no gradient).
    pub cols: FloatTensor<B>,
    /// First kernel `[16, c, 4, 4]`.
    pub w1: FloatTensor<B>,
    /// First bias `[16]`.
    pub b1: FloatTensor<B>,
    /// Second kernel `[out, 16, 5, 5]`.
    pub w2: FloatTensor<B>,
    /// Second bias `[out]`.
    pub b2: FloatTensor<B>,
}

/// The branch operation, on burn-flex with and without autodiff.
#[backend_extension(Flex, Autodiff)]
pub trait BranchBackend: Backend {
    /// `[cases, out]`: the branch's features of `cases` cases.
    fn dsa_branch(#[extension_type] inputs: BranchInputs<Self>, cases: usize) -> FloatTensor<Self>;
}

impl BranchBackend for Flex {
    fn dsa_branch(x: BranchInputs<Self>, cases: usize) -> FloatTensor<Self> {
        forward(x.cols, x.w1, &x.b1, x.w2, &x.b2, cases).0
    }
}

impl<C: CheckpointStrategy> BranchBackend for Autodiff<Flex, C> {
    fn dsa_branch(x: BranchInputs<Self>, cases: usize) -> FloatTensor<Self> {
        let nodes = [x.w1.node(), x.b1.node(), x.w2.node(), x.b2.node()];
        let (cols, w1, b1) = (x.cols.into_primitive(), x.w1.into_primitive(), x.b1.into_primitive());
        let (w2, b2) = (x.w2.into_primitive(), x.b2.into_primitive());
        match BranchBackward.prepare::<C>(nodes).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let (out, saved) = forward(cols, w1, &b1, w2, &b2, cases);
                prep.finish(saved, out)
            }
            OpsKind::UnTracked(prep) => prep.finish(forward(cols, w1, &b1, w2, &b2, cases).0),
        }
    }
}

/// The branch's features `[b, out]` of a batch of `b` cases: one operation on the tensors' device.
pub fn branch(
    cols: Tensor<2>,
    w1: Tensor<4>,
    b1: Tensor<1>,
    w2: Tensor<4>,
    b2: Tensor<1>,
    b: usize,
) -> Tensor<2> {
    let inputs = BranchInputs {
        cols: cols.into_dispatch(),
        w1: w1.into_dispatch(),
        b1: b1.into_dispatch(),
        w2: w2.into_dispatch(),
        b2: b2.into_dispatch(),
    };
    Tensor::from_dispatch(<Dispatch as BranchBackend>::dsa_branch(inputs, b))
}

/// The composed form: the same branch as ≈ 20 separate tensor operations (each an autodiff node while
/// training). [`branch`] equals it in values and gradients to the bit; the tests check it.
#[cfg(test)]
pub fn composed(
    cols: Tensor<2>,
    w1: Tensor<4>,
    b1: Tensor<1>,
    w2: Tensor<4>,
    b2: Tensor<1>,
    b: usize,
) -> Tensor<2> {
    let y = cols.matmul(fast::conv1_matrix(w1)) + b1.reshape([1, CONV1_OUT]);
    // Pooling reads the 4 positions of a window as the innermost axis (a transposed view): burn-flex's
    // maximum over the last axis is its fast path (over a middle axis it walks strided, twice as slow).
    let y = relu(y.reshape([b * POOL1_CELLS, 4, CONV1_OUT]).swap_dims(1, 2).max_dim(2));
    let y = y.reshape([b, POOL1_CELLS * CONV1_OUT]);
    let out = w2.dims()[0];
    let z = y.matmul(fast::conv2_matrix(w2)).reshape([b, 4, out]) + b2.reshape([1, 1, out]);
    relu(z.swap_dims(1, 2).max_dim(2)).reshape([b, out])
}

/// What the backward pass reads.
#[derive(Debug, Clone)]
struct Saved {
    /// The unfolded input (the first product's left side).
    cols: FlexTensor,
    /// First pooling: maxima `[b·9, 16]` (the first ReLU's input), each with its position in its window.
    pool1: Pooled,
    /// The pooled map `[b, 144]` (the second product's left side) and the second kernel's matrix.
    map: FlexTensor,
    m2: FlexTensor,
    /// Second pooling: maxima `[b, out]` and positions.
    pool2: Pooled,
    w1_shape: Shape,
    w2_shape: Shape,
    cases: usize,
}

/// The backward node of the branch.
#[derive(Debug)]
struct BranchBackward;

impl Backward<Flex, 4> for BranchBackward {
    type State = Saved;

    fn backward(self, ops: Ops<Self::State, 4>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
        let grad = grads.consume::<Flex>(&ops.node);
        let [w1, b1, w2, b2] = ops.parents;
        let [gw1, gb1, gw2, gb2] = ops.state.backward(grad);
        for (node, g) in [(w1, gw1), (b1, gb1), (w2, gw2), (b2, gb2)] {
            if let Some(node) = node {
                grads.register::<Flex>(node.id, g);
            }
        }
    }
}

/// A contiguous f32 tensor of `shape` from host values.
fn tensor(values: Vec<f32>, shape: Shape) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape))
}

/// The f32 values of `t` in row-major order (borrowed when contiguous).
fn values(t: &FlexTensor) -> Cow<'_, [f32]> {
    match t.as_slice::<f32>() {
        Some(s) => Cow::Borrowed(s),
        None => Cow::Owned(t.clone().into_data().convert::<f32>().try_into_vec::<f32>().unwrap_or_default()),
    }
}

/// burn-flex's ReLU of one value (NaN passes, `-0.0` becomes `0.0`).
fn relu1(x: f32) -> f32 {
    if x.is_nan() || x > 0.0 { x } else { 0.0 }
}

/// burn-flex's ReLU backward of one value: the gradient where the input was positive or NaN.
fn relu1_backward(input: f32, grad: f32) -> f32 {
    if input.is_nan() || input > 0.0 { grad } else { 0.0 }
}

/// Elements from which a loop runs on rayon's pool (burn-flex's threshold for its maximum over an axis).
/// Every element is computed on its own, so the result does not depend on it.
const PARALLEL_FROM: usize = 32 * 1024;

/// burn-autodiff's gradient of an operand of `shape` broadcast to `grad`'s shape (its `broadcast_shape`): a
/// sum over the axes where the two differ — one `sum_dim` for one axis, `sum_dims` for several (the two
/// may add in other orders, so the choice follows autodiff's exactly).
fn unbroadcast(grad: FlexTensor, shape: &[usize]) -> FlexTensor {
    let dims: Vec<usize> = grad
        .layout()
        .shape()
        .iter()
        .zip(shape)
        .enumerate()
        .filter(|(_, (g, s))| g != s)
        .map(|(i, _)| i)
        .collect();
    match dims.as_slice() {
        [] => grad,
        [dim] => Flex::float_sum_dim(grad, *dim),
        dims => Flex::float_sum_dims(grad, dims),
    }
}

/// Fills `out` chunk by chunk (`chunk` elements; `f(chunk index, chunk)`), on rayon's pool when large.
fn fill<T: Send>(out: &mut [T], chunk: usize, f: impl Fn(usize, &mut [T]) + Sync + Send) {
    if out.len() >= PARALLEL_FROM {
        let min = (4096 / chunk).max(1);
        out.par_chunks_mut(chunk).enumerate().with_min_len(min).for_each(|(i, c)| f(i, c));
    } else {
        out.chunks_mut(chunk).enumerate().for_each(|(i, c)| f(i, c));
    }
}

/// Pooled maxima with the row (0..4) each came from, element by element.
#[derive(Debug, Clone)]
struct Pooled {
    max: Vec<f32>,
    at: Vec<u32>,
}

/// Max-pooling with bias: `groups` blocks of 4 rows × `lanes` values (`y`, row-major), each lane's maximum
/// over its block's 4 rows after adding `bias[lane]`, and the row it came from — burn-flex's
/// `max_dim_with_indices` rule (the first NaN, else the first strict maximum), a NaN kept as the standard
/// NaN (burn-flex returns `f32::NAN`, not the NaN it met). Element `group · lanes + lane`. Written as
/// selects over whole rows (no branch per value), on rayon's pool when large.
fn pool4(y: &[f32], bias: &[f32], groups: usize, lanes: usize) -> Pooled {
    debug_assert_eq!(bias.len(), lanes, "one bias per lane");
    debug_assert_eq!(y.len(), groups * 4 * lanes, "4 rows of lanes per group");
    let mut max = vec![0.0f32; groups * lanes];
    let mut at = vec![0u32; groups * lanes];
    let group = |g: usize, max: &mut [f32], at: &mut [u32]| {
        let rows = &y[g * 4 * lanes..(g + 1) * 4 * lanes];
        let canonical = |v: f32| if v.is_nan() { f32::NAN } else { v };
        for ((m, &v), &b) in max.iter_mut().zip(&rows[..lanes]).zip(bias) {
            *m = canonical(v + b);
        }
        for k in 1..4u32 {
            let row = &rows[k as usize * lanes..(k as usize + 1) * lanes];
            for (((m, a), &v), &b) in max.iter_mut().zip(at.iter_mut()).zip(row).zip(bias) {
                let v = v + b;
                let take = !m.is_nan() & (v.is_nan() | (v > *m));
                *m = if take { canonical(v) } else { *m };
                *a = if take { k } else { *a };
            }
        }
    };
    if lanes == 0 {
        return Pooled { max, at };
    }
    if max.len() >= PARALLEL_FROM {
        let min = (4096 / lanes).max(1);
        max.par_chunks_mut(lanes)
            .zip(at.par_chunks_mut(lanes))
            .enumerate()
            .with_min_len(min)
            .for_each(|(g, (m, a))| group(g, m, a));
    } else {
        for (g, (m, a)) in max.chunks_mut(lanes).zip(at.chunks_mut(lanes)).enumerate() {
            group(g, m, a);
        }
    }
    Pooled { max, at }
}

/// The ReLU of pooled maxima as a contiguous tensor of `shape`.
fn relu_of(pooled: &Pooled, shape: Shape) -> FlexTensor {
    let v: Vec<f32> = if pooled.max.len() >= PARALLEL_FROM {
        pooled.max.par_iter().with_min_len(4096).map(|&x| relu1(x)).collect()
    } else {
        pooled.max.iter().map(|&x| relu1(x)).collect()
    };
    tensor(v, shape)
}

/// `composed`'s forward pass, and what its backward pass reads (shared buffers and the pooling's
/// results, which the forward pass computes anyway; dropped when untracked).
fn forward(
    cols: FlexTensor,
    w1: FlexTensor,
    b1: &FlexTensor,
    w2: FlexTensor,
    b2: &FlexTensor,
    b: usize,
) -> (FlexTensor, Saved) {
    let (w1_shape, w2_shape) = (w1.layout().shape().clone(), w2.layout().shape().clone());
    let channels = w1_shape[1];
    let out = w2_shape[0];
    // The network builds these shapes (a mismatch is a programming error, not a property of the data).
    let all_f32 = [&cols, &w1, b1, &w2, b2].iter().all(|t| t.dtype() == burn::tensor::DType::F32);
    assert!(all_f32, "the DSA branch runs in f32");
    assert_eq!(w1_shape.to_vec(), [CONV1_OUT, channels, 4, 4], "first kernel's shape");
    assert_eq!(w2_shape.to_vec(), [out, CONV1_OUT, 5, 5], "second kernel's shape");
    assert_eq!(
        cols.layout().shape().to_vec(),
        [b * CONV1_POSITIONS, channels * 16],
        "unfolded input of {b} cases"
    );
    // First product, as `conv1_matrix` builds it: the kernel reshaped, then transposed (a view).
    let m1 = Flex::float_swap_dims(Flex::float_reshape(w1, Shape::new([CONV1_OUT, channels * 16])), 0, 1);
    let y = Flex::float_matmul(cols.clone(), m1);
    // Bias, pooling over each window's 4 rows, ReLU: the map [b, 144] (rows: case, cell, channel).
    let (y, bias1) = (values(&y), values(b1));
    let pool1 = pool4(&y, &bias1, b * POOL1_CELLS, CONV1_OUT);
    let map = relu_of(&pool1, Shape::new([b, POOL1_CELLS * CONV1_OUT]));
    // Second product with the kernel's entries gathered into its matrix.
    let offsets = fast::conv2_offsets_cached(out);
    let kernel = values(&w2);
    let m2: Vec<f32> = offsets.iter().map(|&o| kernel.get(o as usize).copied().unwrap_or(f32::NAN)).collect();
    let m2 = tensor(m2, Shape::new([POOL1_CELLS * CONV1_OUT, 4 * out]));
    let z = Flex::float_matmul(map.clone(), m2.clone());
    let (z, bias2) = (values(&z), values(b2));
    let pool2 = pool4(&z, &bias2, b, out);
    let features = relu_of(&pool2, Shape::new([b, out]));
    let saved = Saved { cols, pool1, map, m2, pool2, w1_shape, w2_shape, cases: b };
    (features, saved)
}

impl Saved {
    /// Gradients of `w1, b1, w2, b2` from the features' gradient `[b, out]`: `composed`'s steps in
    /// reverse, as burn-autodiff 0.22 runs them.
    fn backward(self, grad: FlexTensor) -> [FlexTensor; 4] {
        let b = self.cases;
        let out = self.w2_shape[0];
        // Second pooling: ReLU's mask, then the gradient scattered (added to zeros) at each maximum's
        // position: `[b, out, 4]`.
        let grad = values(&grad);
        let mut g2 = vec![0.0f32; b * out * 4];
        fill(&mut g2, 4, |r, window| {
            let (p, at) = (self.pool2.max[r], self.pool2.at[r]);
            window[at as usize] = 0.0 + relu1_backward(p, grad[r]);
        });
        // The bias gradient sums the swapped view `[b, 4, out]` over the axes autodiff sums ([`unbroadcast`]:
        // both, or only the second for a single case); the product reads that view made contiguous.
        let mut gz = vec![0.0f32; b * 4 * out];
        fill(&mut gz, 4 * out, |case, rows| {
            for o in 0..out {
                for q in 0..4 {
                    rows[q * out + o] = g2[(case * out + o) * 4 + q];
                }
            }
        });
        let swapped = Flex::float_swap_dims(tensor(g2, Shape::new([b, out, 4])), 1, 2);
        let gb2 = Flex::float_reshape(unbroadcast(swapped, &[1, 1, out]), Shape::new([out]));
        let gz = tensor(gz, Shape::new([b, 4 * out]));
        let g_map = Flex::float_matmul(gz.clone(), Flex::float_transpose(self.m2));
        let g_m2 = order::at_b(self.map, gz);
        // The select's backward: the matrix's gradient added, entry by entry in order, into the kernel's.
        let offsets = fast::conv2_offsets_cached(out);
        let mut gw2 = vec![0.0f32; self.w2_shape.num_elements()];
        for (&o, &g) in offsets.iter().zip(values(&g_m2).iter()) {
            if let Some(slot) = gw2.get_mut(o as usize) {
                *slot += g;
            }
        }
        let gw2 = tensor(gw2, self.w2_shape);
        // First pooling: ReLU's mask and the scatter, straight into the product's layout `[b·36, 16]`
        // (a window's 4 rows of 16 channels at a time).
        let g_map = values(&g_map);
        let mut g1 = vec![0.0f32; b * CONV1_POSITIONS * CONV1_OUT];
        fill(&mut g1, 4 * CONV1_OUT, |window, rows| {
            for ch in 0..CONV1_OUT {
                let r = window * CONV1_OUT + ch;
                let (p, at) = (self.pool1.max[r], self.pool1.at[r]);
                rows[at as usize * CONV1_OUT + ch] = 0.0 + relu1_backward(p, g_map[r]);
            }
        });
        let g1 = tensor(g1, Shape::new([b * CONV1_POSITIONS, CONV1_OUT]));
        let gb1 = Flex::float_reshape(unbroadcast(g1.clone(), &[1, CONV1_OUT]), Shape::new([CONV1_OUT]));
        // First product (the input takes no gradient; `b·36` deep, in fixed blocks: [`order`]), then back
        // through the transpose and reshape.
        let g_m1 = Flex::float_swap_dims(order::at_b(self.cols, g1), 1, 0);
        let gw1 = Flex::float_reshape(g_m1, self.w1_shape);
        [gw1, gb1, gw2, gb2]
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use burn::module::Param;
    use burn::tensor::Device;
    use dlc_core::SplitMix64;

    fn bits<const D: usize>(t: Tensor<D>) -> Vec<u32> {
        t.into_data().try_to_vec::<f32>().unwrap().iter().map(|v| v.to_bits()).collect()
    }

    /// Random values in ±2, a `zeros` share of them exactly 0 (so that window maxima tie and ReLUs close).
    fn random<const D: usize>(
        rng: &mut SplitMix64,
        shape: [usize; D],
        zeros: f64,
        device: &Device,
    ) -> Tensor<D> {
        let n = shape.iter().product();
        let v: Vec<f32> = (0..n)
            .map(|_| if rng.next_f64() < zeros { 0.0 } else { (rng.next_f64() * 4.0 - 2.0) as f32 })
            .collect();
        Tensor::from_data(TensorData::new(v, shape), device)
    }

    #[test]
    fn the_fused_branch_equals_the_composed_one_to_the_bit_in_values_and_gradients() {
        let device = Device::flex().autodiff();
        let mut rng = SplitMix64::new(17);
        // Both branches of the network (7 channels → 32, 1 → 8), an odd size, batches of 1 and more; inputs
        // with and without many zeros (ties in pooling, closed ReLUs), gradients arriving through a `cat`
        // (a strided view) as in the network; 300 cases run the first stage's loops on rayon's pool (the
        // second pooling's parallel path is tested on its own below).
        for (channels, out, b, zeros) in [
            (7, 32, 16, 0.0),
            (1, 8, 5, 0.6),
            (3, 5, 1, 0.3),
            (7, 32, 3, 0.9),
            (1, 8, 300, 0.5),
            (7, 32, 300, 0.5),
        ] {
            // Whole rows of zeros: a window of them pools to its bias exactly (a tie of 4, and a closed
            // ReLU where that bias is 0).
            let row = channels * 16;
            let cols: Vec<f32> = (0..b * 36)
                .flat_map(|_| {
                    let zero = rng.next_f64() < zeros;
                    (0..row)
                        .map(|_| if zero { 0.0 } else { (rng.next_f64() * 4.0 - 2.0) as f32 })
                        .collect::<Vec<_>>()
                })
                .collect();
            let cols = Tensor::<2>::from_data(TensorData::new(cols, [b * 36, row]), &device);
            let w1 = Param::from_tensor(random(&mut rng, [16, channels, 4, 4], 0.0, &device));
            let b1 = Param::from_tensor(random(&mut rng, [16], zeros, &device));
            let w2 = Param::from_tensor(random(&mut rng, [out, 16, 5, 5], 0.0, &device));
            let b2 = Param::from_tensor(random(&mut rng, [out], zeros, &device));
            let run = |f: fn(Tensor<2>, Tensor<4>, Tensor<1>, Tensor<4>, Tensor<1>, usize) -> Tensor<2>| {
                let y = f(cols.clone(), w1.val(), b1.val(), w2.val(), b2.val(), b);
                let other = Tensor::<2>::ones([b, 3], &device);
                let r = random(&mut SplitMix64::new(3), [b, out + 3], 0.0, &device);
                let grads = (Tensor::cat(vec![other, y.clone()], 1) * r).sum().backward();
                let g = [
                    bits(w1.grad(&grads).unwrap()),
                    bits(b1.grad(&grads).unwrap()),
                    bits(w2.grad(&grads).unwrap()),
                    bits(b2.grad(&grads).unwrap()),
                ];
                (bits(y), g)
            };
            let (fused, fused_grads) = run(branch);
            let (reference, reference_grads) = run(composed);
            let case = format!("channels {channels}, out {out}, batch {b}, zeros {zeros}");
            assert_eq!(fused, reference, "{case}: features");
            // The first kernel's gradient of the wide branch beyond one depth block runs in fixed blocks
            // ([`order`]); the reference's single product sums in those only where gemm's own block is 512.
            let blocked = channels * 16 > 64 && b * CONV1_POSITIONS > order::DEPTH_BLOCK;
            for (name, (f, r)) in
                ["w1", "b1", "w2", "b2"].iter().zip(fused_grads.iter().zip(&reference_grads))
            {
                if *name == "w1" && blocked && !order::gemm_blocks_as_fixed() {
                    let close = f.iter().zip(r).all(|(&x, &y)| {
                        let (x, y) = (f32::from_bits(x), f32::from_bits(y));
                        (x - y).abs() <= 1e-4 * (1.0 + y.abs())
                    });
                    assert!(close, "{case}: gradient of {name} beyond rounding");
                    continue;
                }
                assert_eq!(f, r, "{case}: gradient of {name}");
                assert!(f.iter().any(|&v| v != 0), "{case}: gradient of {name} is all zero");
            }
            // Without autodiff (scoring): the same features.
            let plain = Device::flex();
            let inner = |t: &Param<Tensor<4>>| Tensor::<4>::from_data(t.val().into_data(), &plain);
            let inner1 = |t: &Param<Tensor<1>>| Tensor::<1>::from_data(t.val().into_data(), &plain);
            let c = Tensor::<2>::from_data(cols.clone().into_data(), &plain);
            let y = branch(c.clone(), inner(&w1), inner1(&b1), inner(&w2), inner1(&b2), b);
            let y_ref = composed(c, inner(&w1), inner1(&b1), inner(&w2), inner1(&b2), b);
            assert_eq!(bits(y), bits(y_ref), "{case}: features without autodiff");
        }
    }

    #[test]
    fn pooling_follows_burn_flexs_rule_for_ties_nans_signed_zeros_and_infinities() {
        // Lanes of 4 rows each (two groups), pooled by `pool4` and by burn-flex (bias added, the 4 rows as
        // the innermost axis, maximum with its position, and the values-only maximum scoring uses).
        let inf = f32::INFINITY;
        let lanes: [[f32; 4]; 8] = [
            [1.0, 1.0, 0.5, 1.0],            // a tie: the first
            [0.5, 2.0, 2.0, -1.0],           // a tie after the start
            [f32::NAN, 3.0, 1.0, 5.0],       // a NaN first
            [1.0, -f32::NAN, 9.0, f32::NAN], // NaNs later (the first wins, whatever its bits)
            [-0.0, 0.0, -0.0, 0.0],          // signed zeros tie
            [-inf, inf, inf, 2.0],           // infinities
            [1.0, inf, 2.0, 3.0],            // with the bias -inf: -inf, NaN (computed), -inf, -inf
            [-3.0, -2.0, -1.0, -1.0],        // all negative
        ];
        let bias = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -inf, 0.5];
        let n = lanes.len();
        let groups = 2;
        let mut y = vec![0.0f32; groups * 4 * n];
        for g in 0..groups {
            for (l, rows) in lanes.iter().enumerate() {
                for k in 0..4 {
                    // The second group reads each lane's rows in reverse.
                    y[(g * 4 + k) * n + l] = rows[if g == 0 { k } else { 3 - k }];
                }
            }
        }
        let pooled = pool4(&y, &bias, groups, n);
        let device = Device::flex();
        let t = Tensor::<2>::from_data(TensorData::new(y, [groups * 4, n]), &device)
            + Tensor::<1>::from_data(TensorData::new(bias.to_vec(), [n]), &device).reshape([1, n]);
        let t = t.reshape([groups, 4, n]).swap_dims(1, 2);
        let (values, at) = t.clone().max_dim_with_indices(2);
        let at: Vec<i64> = at.into_data().convert::<i64>().try_to_vec::<i64>().unwrap();
        assert_eq!(bits(values), pooled.max.iter().map(|p| p.to_bits()).collect::<Vec<_>>(), "maxima");
        assert_eq!(
            bits(t.max_dim(2)),
            pooled.max.iter().map(|p| p.to_bits()).collect::<Vec<_>>(),
            "maxima only"
        );
        assert_eq!(at, pooled.at.iter().map(|&p| i64::from(p)).collect::<Vec<_>>(), "positions");
        // The cases this test is about do occur: a tie after the start, a computed NaN.
        assert_eq!(pooled.at[1], 1);
        assert!(pooled.max[6].is_nan() && pooled.at[6] == 1);
    }

    #[test]
    fn pooling_on_rayons_pool_equals_burn_flexs_for_wide_and_odd_lanes() {
        // Sizes past the parallel threshold (32 outputs a group as the surroundings' second pooling at
        // scoring's batch size, and an odd 5), with special values strewn in.
        let mut rng = SplitMix64::new(29);
        let special = [f32::NAN, -f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 0.0, -0.0, 1.0];
        for (groups, lanes) in [(1100, 32), (7000, 5)] {
            let n = groups * 4 * lanes;
            let y: Vec<f32> = (0..n)
                .map(|_| {
                    let u = rng.next_f64();
                    if u < 0.02 {
                        special[(u * 350.0) as usize % special.len()]
                    } else {
                        (u * 4.0 - 2.0) as f32
                    }
                })
                .collect();
            let bias: Vec<f32> =
                (0..lanes).map(|l| if l == 1 { 0.0 } else { (rng.next_f64() - 0.5) as f32 }).collect();
            let pooled = pool4(&y, &bias, groups, lanes);
            assert!(pooled.max.len() >= PARALLEL_FROM);
            let device = Device::flex();
            let t = Tensor::<2>::from_data(TensorData::new(y, [groups * 4, lanes]), &device)
                + Tensor::<1>::from_data(TensorData::new(bias, [lanes]), &device).reshape([1, lanes]);
            let (values, at) = t.reshape([groups, 4, lanes]).swap_dims(1, 2).max_dim_with_indices(2);
            let at: Vec<i64> = at.into_data().convert::<i64>().try_to_vec::<i64>().unwrap();
            let case = format!("{groups} groups of {lanes}");
            assert_eq!(bits(values), pooled.max.iter().map(|p| p.to_bits()).collect::<Vec<_>>(), "{case}");
            assert_eq!(at, pooled.at.iter().map(|&p| i64::from(p)).collect::<Vec<_>>(), "{case}");
            assert!(pooled.max.iter().any(|v| v.is_nan()), "{case}: a NaN pooled");
        }
    }
}
