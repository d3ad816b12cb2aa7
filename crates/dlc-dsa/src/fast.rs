//! The branches' convolutions as matrix products, for the network's fixed geometry.
//!
//! A branch reads `[c][7][8]`. `Conv2d(k4, pad 1)` gives 6×7 positions, of which `MaxPool2d(2)` reads the
//! 6×6 top-left ones (3×3 windows); `Conv2d(k5, pad 2)` over that 3×3 map gives 3×3 positions, of which the
//! second `MaxPool2d(2)` reads only the 4 top-left ones. So:
//! - the first convolution is one product of the input unfolded to one row per needed position (36 rows per
//!   case, window by window, so pooling is a maximum over 4 consecutive rows) with the kernel as a
//!   `[c·16, 16]` matrix. The input is data, not a learned tensor, so the batcher unfolds it on the host
//!   ([`unfold_case`]) and no gradient flows through the unfolding;
//! - the second convolution's 5×5 kernel covers the whole 3×3 map from every position: output position
//!   `(i, j)` reads the kernel's 3×3 sub-window at rows `2-i..5-i`, columns `2-j..5-j`, so it is one product
//!   of the pooled map `[9·16]` with the 4 sub-windows side by side (`[9·16, 4·out]`, [`conv2_matrix`]),
//!   gathered from the kernel by a burn `select`, so autodiff carries the gradient back to it.
//!
//! The matrices are gathered from the kernels with one burn `select` each, so autodiff carries the gradient
//! back to them. They are written for several branches side by side (block-diagonal, zeros between the
//! blocks: one pair of products for CNN1 and CNN2 together), but the network runs each branch on its own:
//! measured at batch 16, the zero blocks cost more than the operations they save.
//!
//! The result is the same function as burn's `Conv2d`/`MaxPool2d` per branch (tested against them, values
//! and gradients) at a fraction of their cost on these tiny maps: at batch 16, burn-flex's convolutions took
//! most of a training step.

use std::sync::{Mutex, OnceLock};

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

/// Offsets into a case's `[c·H·W, 0]` row (the trailing zero is padding) for each needed position of the
/// first convolution (window by window, then row-major within the window) and each kernel entry in
/// `Conv2d`'s weight order `[channel][kr][kc]`.
pub fn unfold_offsets(channels: usize) -> Vec<i64> {
    let zero = (channels * H * W) as i64;
    let mut idx = Vec::with_capacity(CONV1_POSITIONS * channels * K1 * K1);
    for (r, c) in conv1_positions() {
        for ch in 0..channels {
            for kr in 0..K1 {
                for kc in 0..K1 {
                    // Padding 1: input row r - 1 + kr, column c - 1 + kc.
                    let (ir, ic) = ((r + kr).checked_sub(1), (c + kc).checked_sub(1));
                    idx.push(match (ir, ic) {
                        (Some(ir), Some(ic)) if ir < H && ic < W => (ch * H * W + ir * W + ic) as i64,
                        _ => zero,
                    });
                }
            }
        }
    }
    idx
}

/// The first convolution's output positions pooling reads: window `(pr, pc)` row-major, then `(dr, dc)`.
fn conv1_positions() -> impl Iterator<Item = (usize, usize)> {
    (0..3).flat_map(|pr| (0..3).flat_map(move |pc| (0..4).map(move |k| (2 * pr + k / 2, 2 * pc + k % 2))))
}

/// [`unfold_offsets`] of the surroundings (7 channels) and the ego (1), computed once.
fn cached_offsets(channels: usize) -> Option<&'static [i64]> {
    static SURROUND: OnceLock<Vec<i64>> = OnceLock::new();
    static EGO: OnceLock<Vec<i64>> = OnceLock::new();
    match channels {
        7 => Some(SURROUND.get_or_init(|| unfold_offsets(7))),
        1 => Some(EGO.get_or_init(|| unfold_offsets(1))),
        _ => None,
    }
}

/// Values per case after unfolding `channels` channels: 36 rows of `channels · 16`.
pub fn unfolded_len(channels: usize) -> usize {
    CONV1_POSITIONS * channels * K1 * K1
}

/// Appends the 36 unfolded rows ([`unfold_offsets`]) of one case `[channels][7][8]` to `out`.
pub fn unfold_case(case: &[f32], channels: usize, out: &mut Vec<f32>) {
    let fresh;
    let offsets = match cached_offsets(channels) {
        Some(o) => o,
        None => {
            fresh = unfold_offsets(channels);
            &fresh
        }
    };
    out.extend(offsets.iter().map(|&o| case.get(o as usize).copied().unwrap_or(0.0)));
}

/// Cases `[n][channels][7][8]` of one branch → their unfolded rows `[n·36][channels·16]`.
pub fn unfold_cases(cases: &[f32], channels: usize) -> Vec<f32> {
    let per_case = channels * H * W;
    let mut out = Vec::with_capacity(cases.len() / per_case.max(1) * unfolded_len(channels));
    for case in cases.chunks_exact(per_case) {
        unfold_case(case, channels, &mut out);
    }
    out
}

/// Offsets of the block-diagonal first matrix `[Σ c·16, 16·k]` into the branches' first kernels
/// (`[16][c][4][4]` each) flattened one after another, then one zero: row (branch, `[channel][kr][kc]`),
/// column (branch, out channel); entries between blocks read the zero.
pub fn conv1_offsets(channels: &[usize]) -> Vec<i32> {
    let widths: Vec<usize> = channels.iter().map(|c| c * K1 * K1).collect();
    let zero: usize = widths.iter().map(|w| w * CONV1_OUT).sum();
    let mut idx = Vec::with_capacity(widths.iter().sum::<usize>() * CONV1_OUT * channels.len());
    let mut base = 0;
    for (k, &w) in widths.iter().enumerate() {
        for r in 0..w {
            for kk in 0..channels.len() {
                for o in 0..CONV1_OUT {
                    idx.push(if kk == k { base + o * w + r } else { zero } as i32);
                }
            }
        }
        base += w * CONV1_OUT;
    }
    idx
}

/// Offsets of the block-diagonal second matrix `[9·16·k, 4·Σ out]` into the branches' second kernels
/// (`[out][16][5][5]` each) flattened one after another, then one zero: row (pooled cell `(pr, pc)`
/// row-major, branch, channel), column (output position `(i, j)` of the 4 that pooling reads, row-major,
/// branch, out channel). Output `(i, j)` meets cell `(pr, pc)` at kernel entry `(pr − i + 2, pc − j + 2)`
/// (padding 2), always within the 5×5 kernel here.
pub fn conv2_offsets(outs: &[usize]) -> Vec<i32> {
    let sizes: Vec<usize> = outs.iter().map(|o| o * CONV1_OUT * K2 * K2).collect();
    let bases: Vec<usize> = sizes.iter().scan(0, |acc, s| Some(std::mem::replace(acc, *acc + s))).collect();
    let zero: usize = sizes.iter().sum();
    let mut idx = Vec::with_capacity(POOL1_CELLS * CONV1_OUT * outs.len() * 4 * outs.iter().sum::<usize>());
    for cell in 0..POOL1_CELLS {
        let (pr, pc) = (cell / 3, cell % 3);
        for (k, &base) in bases.iter().enumerate() {
            for ch in 0..CONV1_OUT {
                for q in 0..4 {
                    let (kr, kc) = (pr + 2 - q / 2, pc + 2 - q % 2);
                    for (kk, &out) in outs.iter().enumerate() {
                        for o in 0..out {
                            idx.push(if kk == k {
                                base + ((o * CONV1_OUT + ch) * K2 + kr) * K2 + kc
                            } else {
                                zero
                            } as i32);
                        }
                    }
                }
            }
        }
    }
    idx
}

/// `offsets(key)`, computed once per key (the variants' few branch layouts).
fn cached(
    table: &Mutex<Vec<(Vec<usize>, Vec<i32>)>>,
    key: &[usize],
    offsets: fn(&[usize]) -> Vec<i32>,
) -> Vec<i32> {
    if let Ok(mut t) = table.lock() {
        if let Some((_, v)) = t.iter().find(|(k, _)| k == key) {
            return v.clone();
        }
        let v = offsets(key);
        t.push((key.to_vec(), v.clone()));
        return v;
    }
    offsets(key)
}

/// The kernels flattened one after another and one zero, gathered into a `[rows, cols]` matrix at
/// `offsets`: one burn `select` (along columns of a 1-row matrix: burn-flex's fast path), so autodiff
/// carries the gradient back to every kernel.
fn gather_matrix(kernels: Vec<Tensor<4>>, offsets: Vec<i32>, rows: usize, cols: usize) -> Tensor<2> {
    let device = match kernels.first() {
        Some(k) => k.device(),
        None => return Tensor::zeros([rows, cols], &Default::default()),
    };
    let mut flat: Vec<Tensor<2>> = kernels
        .into_iter()
        .map(|k| {
            let n = k.dims().iter().product();
            k.reshape([1, n])
        })
        .collect();
    flat.push(Tensor::zeros([1, 1], &device));
    let n = offsets.len();
    // i32: burn-flex's integer type (other integer data would be converted element by element).
    let idx = Tensor::<1, Int>::from_data(TensorData::new(offsets, [n]), &device);
    Tensor::cat(flat, 1).select(1, idx).reshape([rows, cols])
}

/// The first kernels `[16, c, 4, 4]` of the branches as the block-diagonal `[Σ c·16, 16·k]` matrix.
pub fn conv1_matrix(kernels: Vec<Tensor<4>>) -> Tensor<2> {
    static TABLE: Mutex<Vec<(Vec<usize>, Vec<i32>)>> = Mutex::new(Vec::new());
    let channels: Vec<usize> = kernels.iter().map(|k| k.dims()[1]).collect();
    let rows = channels.iter().sum::<usize>() * K1 * K1;
    let offsets = cached(&TABLE, &channels, conv1_offsets);
    gather_matrix(kernels, offsets, rows, CONV1_OUT * channels.len())
}

/// The second kernels `[out, 16, 5, 5]` of the branches as the block-diagonal `[9·16·k, 4·Σ out]` matrix.
pub fn conv2_matrix(kernels: Vec<Tensor<4>>) -> Tensor<2> {
    static TABLE: Mutex<Vec<(Vec<usize>, Vec<i32>)>> = Mutex::new(Vec::new());
    let outs: Vec<usize> = kernels.iter().map(|k| k.dims()[0]).collect();
    let offsets = cached(&TABLE, &outs, conv2_offsets);
    gather_matrix(kernels, offsets, POOL1_CELLS * CONV1_OUT * outs.len(), 4 * outs.iter().sum::<usize>())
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
                            ch as i64 * 56 + ir * 8 + ic
                        } else {
                            (ch_n * 56) as i64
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
        let rows = unfold_cases(&case, 2);
        assert_eq!(rows.len(), unfolded_len(2));
        let idx = unfold_offsets(2);
        for (v, &o) in rows.iter().zip(&idx) {
            assert_eq!(*v, if o == 112 { 0.0 } else { case[o as usize] });
        }
        // Position (0, 0), channel 0: kernel row 0 and column 0 are padding, (1, 1) reads input (0, 0).
        assert_eq!(&rows[..6], &[0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        // Two cases unfold to the rows of each in turn; an odd channel count is computed on the spot.
        let two = unfold_cases(&[case.clone(), case].concat(), 2);
        assert_eq!(two, [rows.clone(), rows].concat());
        assert_eq!(unfold_cases(&vec![1.0; 3 * 56], 3).len(), unfolded_len(3));
    }

    #[test]
    fn the_block_matrices_hold_each_kernel_entry_once_and_zeros_between_branches() {
        use burn::tensor::{Device, TensorData};
        let device = Device::flex();
        let kernel = |shape: [usize; 4], from: f32| {
            let v: Vec<f32> = (0..shape.iter().product::<usize>()).map(|i| from + i as f32).collect();
            (v.clone(), Tensor::<4>::from_data(TensorData::new(v, shape), &device))
        };
        // Second kernels of two branches, out 3 and 2, values 1.. and 1001..
        let ((wa, ka), (wb, kb)) = (kernel([3, 16, 5, 5], 1.0), kernel([2, 16, 5, 5], 1001.0));
        let m = conv2_matrix(vec![ka, kb]);
        assert_eq!(m.dims(), [9 * 32, 4 * 5]);
        let m = m.into_data().try_to_vec::<f32>().unwrap_or_default();
        for cell in 0..POOL1_CELLS {
            let (pr, pc) = (cell / 3, cell % 3);
            for (k, w) in [(0, &wa), (1, &wb)] {
                for c in 0..CONV1_OUT {
                    let row = (cell * 2 + k) * CONV1_OUT + c;
                    for q in 0..4 {
                        let (i, j) = (q / 2, q % 2);
                        for kk in 0..2 {
                            for o in 0..[3, 2][kk] {
                                let col = q * 5 + [0, 3][kk] + o;
                                // Output (i, j) meets cell (pr, pc) at kernel entry (pr - i + 2, pc - j + 2).
                                let want = if kk == k {
                                    w[((o * CONV1_OUT + c) * K2 + pr + 2 - i) * K2 + pc + 2 - j]
                                } else {
                                    0.0
                                };
                                assert_eq!(
                                    m[row * 20 + col],
                                    want,
                                    "cell {cell} branch {k} ch {c} q {q} col {col}"
                                );
                            }
                        }
                    }
                }
            }
        }
        // First kernels of a 2- and a 1-channel branch: [32 + 16 rows, 32 columns], blocks on the diagonal.
        let ((wa, ka), (wb, kb)) = (kernel([16, 2, 4, 4], 1.0), kernel([16, 1, 4, 4], 1001.0));
        let m = conv1_matrix(vec![ka, kb]).into_data().try_to_vec::<f32>().unwrap_or_default();
        assert_eq!(m.len(), 48 * 32);
        for r in 0..48 {
            for col in 0..32 {
                let want = match (r < 32, col < 16) {
                    (true, true) => wa[col * 32 + r],
                    (false, false) => wb[(col - 16) * 16 + r - 32],
                    _ => 0.0,
                };
                assert_eq!(m[r * 32 + col], want, "row {r} col {col}");
            }
        }
    }
}
