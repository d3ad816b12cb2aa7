//! The order the network's matrix products sum in: one order on every x86-64 CPU with AVX2 and FMA.
//!
//! burn-flex multiplies through the gemm crate. gemm picks its kernel once per process from the CPU's
//! features: on x86-64 the FMA kernel when the CPU has FMA, else a scalar one (its AVX-512 kernel exists only
//! with gemm's `x86-v4` feature, which dlc leaves off, and burn-flex's `rayon` and `simd` features are off
//! too, so no product is split across threads and no reduction changes width with the CPU). Each output
//! element is then one sequential chain of fused multiply-adds over a block of the depth `k`, the blocks'
//! sums added in order. The block length is what may change with the machine: when both output dimensions
//! are at most 64 it is a fixed 512, otherwise gemm derives it from the L1 data cache's size and
//! associativity (at least 512, and all of `k` when `k ≤ 512`; 512 on a 32 KiB 8-way L1d, 1024 on a 48 KiB
//! 12-way one). [`at_b`] therefore splits a deeper product itself into balanced blocks of at most
//! [`DEPTH_BLOCK`] — the split gemm makes with 512 — so the sums are those of a 32 KiB 8-way L1d on every CPU.

use std::ops::Range;

use burn::backend::Flex;
use burn::backend::flex::FlexTensor;
use burn::backend::ops::FloatTensorOps;
use burn::tensor::Slice;
use serde::Serialize;

/// The longest depth one gemm call of the network sums in one block on every CPU.
pub const DEPTH_BLOCK: usize = 512;

/// The training batch up to which every product of the network sums in one order on every CPU with the
/// same kernel: burn's linear layers sum their weight gradients over the batch in one gemm call.
pub const MAX_FIXED_BATCH: usize = DEPTH_BLOCK;

/// Output dimensions up to which gemm blocks the depth in fixed [`DEPTH_BLOCK`]s whatever the cache.
const SMALL_OUTPUT: usize = 64;

/// How the network's matrix products sum on this machine (recorded in every experiment's manifest).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ProductOrder {
    /// The gemm kernel this CPU runs (see [`product_kernel`]); machines with the same kernel train to the
    /// same bits.
    pub kernel: &'static str,
    /// [`DEPTH_BLOCK`].
    pub depth_block: usize,
    /// [`MAX_FIXED_BATCH`].
    pub max_fixed_batch: usize,
}

/// The product order of this machine.
pub fn product_order() -> ProductOrder {
    ProductOrder { kernel: product_kernel(), depth_block: DEPTH_BLOCK, max_fixed_batch: MAX_FIXED_BATCH }
}

/// The f32 kernel gemm dispatches to here, by gemm's own test: `fma` on x86-64 with FMA (every CPU with
/// AVX2 that dlc targets), `scalar` on x86-64 without; elsewhere the architecture's name (another kernel).
pub fn product_kernel() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("fma") { "fma" } else { "scalar" }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        std::env::consts::ARCH
    }
}

/// The depth blocks of a product `k` deep: one block up to [`DEPTH_BLOCK`], else the fewest blocks of at
/// most [`DEPTH_BLOCK`], all `⌈k / blocks⌉` long but the last (gemm's own balanced split).
pub fn depth_blocks(k: usize) -> impl Iterator<Item = Range<usize>> {
    let blocks = k.div_ceil(DEPTH_BLOCK).max(1);
    let len = k.div_ceil(blocks).max(1);
    (0..k).step_by(len).map(move |start| start..(start + len).min(k))
}

/// `aᵀ·b` for `a: [k, m]` and `b: [k, n]` (row-major views), summed in the same order on every CPU with
/// the same gemm kernel: a product that gemm might block by the cache runs as one call per depth block
/// (rows of `a` and `b`), the blocks' results added in order.
pub fn at_b(a: FlexTensor, b: FlexTensor) -> FlexTensor {
    let (k, m, n) = (a.layout().shape()[0], a.layout().shape()[1], b.layout().shape()[1]);
    if k <= DEPTH_BLOCK || (m <= SMALL_OUTPUT && n <= SMALL_OUTPUT) {
        return Flex::float_matmul(Flex::float_transpose(a), b);
    }
    let rows = |t: &FlexTensor, r: &Range<usize>| {
        Flex::float_slice(
            t.clone(),
            &[Slice::new(r.start as isize, Some(r.end as isize), 1), Slice::from(..)],
        )
    };
    depth_blocks(k)
        .map(|r| Flex::float_matmul(Flex::float_transpose(rows(&a, &r)), rows(&b, &r)))
        .reduce(Flex::float_add)
        .unwrap_or_else(|| Flex::float_matmul(Flex::float_transpose(a), b))
}

/// Whether one gemm call on this machine sums a product that gemm blocks by the cache in [`at_b`]'s blocks
/// (so that a single-call reference equals [`at_b`] to the bit): true where gemm's own block is 512.
#[cfg(test)]
pub(crate) fn gemm_blocks_as_fixed() -> bool {
    let (k, m, n) = (576, 112, 16);
    let ramp = |len: usize, step: f32| (0..len).map(|i| ((i % 97) as f32 * step).sin()).collect::<Vec<f32>>();
    let a = FlexTensor::from_data(burn::tensor::TensorData::new(ramp(k * m, 0.37), [k, m]));
    let b = FlexTensor::from_data(burn::tensor::TensorData::new(ramp(k * n, 0.61), [k, n]));
    let one = Flex::float_matmul(Flex::float_transpose(a.clone()), b.clone());
    one.as_slice::<f32>() == at_b(a, b).as_slice::<f32>()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use burn::tensor::TensorData;
    use dlc_core::SplitMix64;

    fn random(rng: &mut SplitMix64, rows: usize, cols: usize) -> (Vec<f32>, FlexTensor) {
        let v: Vec<f32> = (0..rows * cols).map(|_| (rng.next_f64() * 4.0 - 2.0) as f32).collect();
        let t = FlexTensor::from_data(TensorData::new(v.clone(), [rows, cols]));
        (v, t)
    }

    /// `aᵀ·b` in the documented order, on the host: per element one chain of multiply-adds (fused for the
    /// FMA kernel, as the scalar kernel's `a·b + c` otherwise) over each block, the blocks added in order.
    fn reference(a: &[f32], b: &[f32], k: usize, m: usize, n: usize, blocks: &[Range<usize>]) -> Vec<u32> {
        let fused = product_kernel() == "fma";
        let mut out = Vec::with_capacity(m * n);
        for i in 0..m {
            for j in 0..n {
                let mut total: Option<f32> = None;
                for r in blocks {
                    let mut acc = 0.0f32;
                    for p in r.clone() {
                        let (x, y) = (a[p * m + i], b[p * n + j]);
                        acc = if fused { x.mul_add(y, acc) } else { x * y + acc };
                    }
                    total = Some(total.map_or(acc, |t| t + acc));
                }
                debug_assert!(blocks.iter().map(|r| r.len()).sum::<usize>() == k);
                out.push(total.unwrap_or(0.0).to_bits());
            }
        }
        out
    }

    #[test]
    fn depth_blocks_are_gemms_balanced_split_with_512() {
        let split = |k| depth_blocks(k).collect::<Vec<_>>();
        assert_eq!(split(0), Vec::<Range<usize>>::new());
        assert_eq!(split(144), vec![0..144]);
        assert_eq!(split(512), vec![0..512]);
        assert_eq!(split(576), [0..288, 288..576]);
        assert_eq!(split(2304), [0..461, 461..922, 922..1383, 1383..1844, 1844..2304]);
        for k in [1, 511, 513, 1025, 9216, 10800] {
            let s = split(k);
            assert_eq!(s.len(), k.div_ceil(DEPTH_BLOCK), "k {k}");
            assert!(s.iter().all(|r| !r.is_empty() && r.len() <= DEPTH_BLOCK), "k {k}: {s:?}");
            assert!(s.windows(2).all(|w| w[0].end == w[1].start), "k {k}: contiguous");
            assert_eq!((s[0].start, s[s.len() - 1].end), (0, k), "k {k}: covers the depth");
        }
    }

    #[test]
    fn products_sum_in_the_documented_order_whatever_the_cache() {
        // The network's products deeper than one block: the surroundings branch's first kernel gradient
        // (k = 36 · batch, 112 × 16: gemm would block it by the cache) at batches 16 and 64, the ego
        // branch's (16 × 16: gemm's fixed 512s) and an odd shape wider than 64 in both dimensions.
        let mut rng = SplitMix64::new(5);
        for (k, m, n) in [(576, 112, 16), (2304, 112, 16), (576, 16, 16), (1100, 70, 65), (300, 112, 16)] {
            let (av, a) = random(&mut rng, k, m);
            let (bv, b) = random(&mut rng, k, n);
            let got: Vec<u32> = at_b(a, b).as_slice::<f32>().unwrap().iter().map(|v| v.to_bits()).collect();
            let blocks: Vec<_> = if m <= SMALL_OUTPUT && n <= SMALL_OUTPUT {
                (0..k).step_by(DEPTH_BLOCK).map(|s| s..(s + DEPTH_BLOCK).min(k)).collect()
            } else {
                depth_blocks(k).collect()
            };
            assert_eq!(got, reference(&av, &bv, k, m, n, &blocks), "k {k}, {m} × {n}");
        }
    }

    #[test]
    fn the_recorded_order_names_this_machines_kernel() {
        let order = product_order();
        assert_eq!(order.depth_block, DEPTH_BLOCK);
        #[cfg(target_arch = "x86_64")]
        assert_eq!(order.kernel == "fma", std::arch::is_x86_feature_detected!("fma"));
    }
}
