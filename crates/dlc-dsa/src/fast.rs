//! The branches' convolutions as matrix products, for the network's fixed geometry.
//!
//! A branch reads `[c][7][8]`. `Conv2d(k4, pad 1)` gives 6×7 positions, of which `MaxPool2d(2)` reads the
//! 6×6 top-left ones (3×3 windows); `Conv2d(k5, pad 2)` over that 3×3 map gives 3×3 positions, of which the
//! second `MaxPool2d(2)` reads only the 4 top-left ones. So:
//! - the first convolution is one product of the input unfolded to one row per needed position (36 rows per
//!   case, window by window, so pooling is a maximum over 4 consecutive rows) with the kernel as a
//!   `[c·16, 16]` matrix (`conv1_matrix`). The input is data, not a learned tensor, so the batcher unfolds
//!   it on the host ([`unfold_cases`]) and no gradient flows through the unfolding;
//! - the second convolution's 5×5 kernel covers the whole 3×3 map from every position: output position
//!   `(i, j)` reads the kernel's 3×3 sub-window at rows `2-i..5-i`, columns `2-j..5-j`, so it is one product
//!   of the pooled map `[9·16]` with the 4 sub-windows side by side (`[9·16, 4·out]`, `conv2_matrix`).
//!
//! The first matrix is the kernel itself reshaped and transposed; the second is gathered from its kernel with
//! one burn `select` (along the columns of a 1-row matrix: burn-flex's fast path). The result is the same
//! function as burn's `Conv2d`/`MaxPool2d` (tested against them, values and gradients) at a fraction of
//! their cost on these tiny maps: at batch 16, burn-flex's convolutions took most of a training step. The
//! network runs this form as one fused operation ([`crate::branch_op`], which gathers the second matrix on
//! the host by [`conv2_offsets_cached`]); `conv1_matrix` and `conv2_matrix` build the same matrices as
//! tensors for its reference form, `branch_op::composed`.
//! (Both branches as one block-diagonal pair of products was measured too: the zero blocks cost more than
//! the operations they save.)

use std::borrow::Cow;
use std::sync::OnceLock;

#[cfg(test)]
use burn::tensor::{Int, Tensor, TensorData};

/// Rows of the branch input.
pub const H: usize = 7;
/// Columns of the branch input.
pub const W: usize = 8;
/// First kernel size.
pub const K1: usize = 4;
/// Second kernel size.
pub const K2: usize = 5;
/// Channels out of the first convolution.
pub const CONV1_OUT: usize = 16;
/// Cells of the first pooled map (3×3).
pub const POOL1_CELLS: usize = 9;
/// Positions of the first convolution pooling reads (3×3 windows of 2×2).
pub const CONV1_POSITIONS: usize = POOL1_CELLS * 4;

/// Offsets into a case's `c·H·W` values (the offset `c·H·W` itself, one past the end, stands for the zero
/// padding) for each needed position of the first convolution (window by window, then row-major within the
/// window) and each kernel entry in `Conv2d`'s weight order `[channel][kr][kc]`.
pub fn unfold_offsets(channels: usize) -> Vec<usize> {
    let zero = channels * H * W;
    let mut idx = Vec::with_capacity(unfolded_len(channels));
    for (r, c) in conv1_positions() {
        for ch in 0..channels {
            for kr in 0..K1 {
                for kc in 0..K1 {
                    // Padding 1: input row r - 1 + kr, column c - 1 + kc.
                    let (ir, ic) = ((r + kr).checked_sub(1), (c + kc).checked_sub(1));
                    idx.push(match (ir, ic) {
                        (Some(ir), Some(ic)) if ir < H && ic < W => ch * H * W + ir * W + ic,
                        _ => zero,
                    });
                }
            }
        }
    }
    idx
}

/// The first convolution's output positions pooling reads: window `(pr, pc)` row-major, then `(dr, dc)`.
pub(crate) fn conv1_positions() -> impl Iterator<Item = (usize, usize)> {
    (0..3).flat_map(|pr| (0..3).flat_map(move |pc| (0..4).map(move |k| (2 * pr + k / 2, 2 * pc + k % 2))))
}

/// `make(n)`, computed once for the two sizes the network has (`known`: the surroundings' and the ego's
/// branch) and on the spot for any other.
fn once<T: Clone>(
    n: usize,
    known: [usize; 2],
    cells: &'static [OnceLock<Vec<T>>; 2],
    make: fn(usize) -> Vec<T>,
) -> Cow<'static, [T]> {
    match known.iter().position(|&k| k == n) {
        Some(i) => Cow::Borrowed(cells[i].get_or_init(|| make(n))),
        None => Cow::Owned(make(n)),
    }
}

/// Values per case after unfolding `channels` channels: 36 rows of `channels · 16`.
pub fn unfolded_len(channels: usize) -> usize {
    CONV1_POSITIONS * channels * K1 * K1
}

/// Appends the 36 unfolded rows ([`unfold_offsets`]) of one case `[channels][7][8]` to `out`.
fn unfold_case(case: &[f32], channels: usize, out: &mut Vec<f32>) {
    static CELLS: [OnceLock<Vec<usize>>; 2] = [OnceLock::new(), OnceLock::new()];
    let offsets = once(channels, [7, 1], &CELLS, unfold_offsets);
    out.extend(offsets.iter().map(|&o| case.get(o).copied().unwrap_or(0.0)));
}

/// Cases (each `[channels][7][8]`) → their unfolded rows `[n·36][channels·16]`, case after case.
pub fn unfold_cases<'a>(cases: impl ExactSizeIterator<Item = &'a [f32]>, channels: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(cases.len() * unfolded_len(channels));
    for case in cases {
        unfold_case(case, channels, &mut out);
    }
    out
}

/// Offsets into the second kernel (flattened `[out][16][5][5]`) of each entry of the `[9·16, 4·out]` matrix:
/// row (pooled cell `(pr, pc)` row-major, channel), column (output position `(i, j)` of the 4 that pooling
/// reads, row-major, out channel). Output `(i, j)` meets cell `(pr, pc)` at kernel entry
/// `(pr − i + 2, pc − j + 2)` (padding 2), always within the 5×5 kernel here.
fn conv2_offsets(out: usize) -> Vec<i32> {
    let mut idx = Vec::with_capacity(POOL1_CELLS * CONV1_OUT * 4 * out);
    for cell in 0..POOL1_CELLS {
        let (pr, pc) = (cell / 3, cell % 3);
        for ch in 0..CONV1_OUT {
            for q in 0..4 {
                let (kr, kc) = (pr + 2 - q / 2, pc + 2 - q % 2);
                for o in 0..out {
                    idx.push((((o * CONV1_OUT + ch) * K2 + kr) * K2 + kc) as i32);
                }
            }
        }
    }
    idx
}

/// The kernel's entries at `offsets` as a `[rows, cols]` matrix: one burn `select`.
#[cfg(test)]
fn gather(kernel: Tensor<4>, offsets: Cow<'_, [i32]>, rows: usize, cols: usize) -> Tensor<2> {
    let device = kernel.device();
    let n: usize = kernel.dims().iter().product();
    let offsets = offsets.into_owned();
    let len = offsets.len();
    // i32: burn-flex's integer type (other integer data would be converted element by element).
    let idx = Tensor::<1, Int>::from_data(TensorData::new(offsets, [len]), &device);
    kernel.reshape([1, n]).select(1, idx).reshape([rows, cols])
}

/// The first kernel `[16, c, 4, 4]` as the `[c·16, 16]` matrix the unfolded rows multiply: row
/// `[channel][kr][kc]`, column out channel — the kernel reshaped to `[16, c·16]` and transposed (the
/// composed form the tests compare the fused branch with).
#[cfg(test)]
pub fn conv1_matrix(kernel: Tensor<4>) -> Tensor<2> {
    let channels = kernel.dims()[1];
    kernel.reshape([CONV1_OUT, channels * K1 * K1]).transpose()
}

/// The second kernel `[out, 16, 5, 5]` as the `[9·16, 4·out]` matrix the pooled map multiplies.
#[cfg(test)]
pub fn conv2_matrix(kernel: Tensor<4>) -> Tensor<2> {
    let out = kernel.dims()[0];
    gather(kernel, conv2_offsets_cached(out), POOL1_CELLS * CONV1_OUT, 4 * out)
}

/// The offsets of `conv2_matrix`'s entries into the flattened kernel of `out` output channels (row-major
/// over the matrix), computed once for the network's two sizes.
pub fn conv2_offsets_cached(out: usize) -> Cow<'static, [i32]> {
    static CELLS: [OnceLock<Vec<i32>>; 2] = [OnceLock::new(), OnceLock::new()];
    once(out, [32, 8], &CELLS, conv2_offsets)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unfolded_rows_name_the_inputs_a_naive_convolution_reads() {
        // Position (r, c), kernel (kr, kc) of channel ch reads input (r - 1 + kr, c - 1 + kc) or padding.
        let ch_n = 2;
        let idx = unfold_offsets(ch_n);
        let positions: Vec<_> = conv1_positions().collect();
        assert_eq!(positions.len(), CONV1_POSITIONS);
        // Every one of the 6×6 top-left positions once; window 4 (centre) holds rows 2-3, columns 2-3.
        let mut seen = positions.clone();
        seen.sort();
        seen.dedup();
        assert_eq!(seen.len(), 36);
        assert!(seen.iter().all(|&(r, c)| r < 6 && c < 6));
        assert_eq!(&positions[16..20], &[(2, 2), (2, 3), (3, 2), (3, 3)]);
        let row = K1 * K1 * ch_n;
        for (p, &(r, c)) in positions.iter().enumerate() {
            for ch in 0..ch_n {
                for kr in 0..K1 {
                    for kc in 0..K1 {
                        let got = idx[p * row + ch * 16 + kr * 4 + kc];
                        let (ir, ic) = (r as i64 - 1 + kr as i64, c as i64 - 1 + kc as i64);
                        let want = if (0..H as i64).contains(&ir) && (0..W as i64).contains(&ic) {
                            ch * 56 + ir as usize * 8 + ic as usize
                        } else {
                            ch_n * 56
                        };
                        assert_eq!(got, want, "position ({r},{c}) channel {ch} kernel ({kr},{kc})");
                    }
                }
            }
        }
    }

    #[test]
    fn unfolding_a_case_reads_its_values_and_zero_padding() {
        let case: Vec<f32> = (0..2 * 56).map(|v| v as f32 + 1.0).collect();
        let rows = unfold_cases(case.chunks_exact(112), 2);
        assert_eq!(rows.len(), unfolded_len(2));
        let idx = unfold_offsets(2);
        for (v, &o) in rows.iter().zip(&idx) {
            assert_eq!(*v, if o == 112 { 0.0 } else { case[o] });
        }
        // Position (0, 0), channel 0: kernel row 0 and column 0 are padding, (1, 1) reads input (0, 0).
        assert_eq!(&rows[..6], &[0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        // Two cases unfold to the rows of each in turn; an odd channel count is computed on the spot.
        let two = unfold_cases([case.as_slice(), case.as_slice()].into_iter(), 2);
        assert_eq!(two, [rows.clone(), rows].concat());
        assert_eq!(unfold_cases([vec![1.0; 3 * 56].as_slice()].into_iter(), 3).len(), unfolded_len(3));
    }

    #[test]
    fn the_matrices_hold_the_kernel_entry_each_product_needs() {
        use burn::tensor::Device;
        let device = Device::flex();
        let kernel = |shape: [usize; 4]| {
            let v: Vec<f32> = (0..shape.iter().product::<usize>()).map(|i| 1.0 + i as f32).collect();
            (v.clone(), Tensor::<4>::from_data(TensorData::new(v, shape), &device))
        };
        let values = |t: Tensor<2>| t.into_data().try_to_vec::<f32>().unwrap_or_default();
        // Second kernel, out 3 (a size computed on the spot) and 8 (cached): entry (cell, ch) × (q, o).
        for out in [3, 8] {
            let (w, k) = kernel([out, 16, 5, 5]);
            let m = conv2_matrix(k);
            assert_eq!(m.dims(), [9 * 16, 4 * out]);
            let m = values(m);
            for cell in 0..POOL1_CELLS {
                let (pr, pc) = (cell / 3, cell % 3);
                for c in 0..CONV1_OUT {
                    for q in 0..4 {
                        let (i, j) = (q / 2, q % 2);
                        for o in 0..out {
                            // Output (i, j) meets cell (pr, pc) at kernel entry (pr - i + 2, pc - j + 2).
                            let want = w[((o * CONV1_OUT + c) * K2 + pr + 2 - i) * K2 + pc + 2 - j];
                            let got = m[(cell * CONV1_OUT + c) * 4 * out + q * out + o];
                            assert_eq!(got, want, "out {out} cell {cell} ch {c} q {q} o {o}");
                        }
                    }
                }
            }
        }
        // First kernel of 2 channels: the [2·16, 16] matrix is the kernel [16, 32] transposed.
        let (w, k) = kernel([16, 2, 4, 4]);
        let m = values(conv1_matrix(k));
        assert_eq!(m.len(), 32 * 16);
        for r in 0..32 {
            for o in 0..16 {
                assert_eq!(m[r * 16 + o], w[o * 32 + r], "row {r} col {o}");
            }
        }
    }
}
