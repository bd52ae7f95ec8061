//! Cache-line-aligned buffers and the packed weight layout the kernels read.

use crate::kernels::{GRU_UNITS, NR};

#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct Line([f32; 16]);

/// A zero-initialised f32 buffer aligned to 64 bytes, allocated once.
#[derive(Debug, Clone, Default)]
pub(crate) struct Buf {
    lines: Vec<Line>,
    len: usize,
}

impl Buf {
    pub(crate) fn zeros(len: usize) -> Self {
        Self { lines: vec![Line([0.0; 16]); len.div_ceil(16)], len }
    }

    pub(crate) fn len(&self) -> usize {
        self.len
    }

    pub(crate) fn as_slice(&self) -> &[f32] {
        // SAFETY: `lines` holds at least `len` contiguous, initialised f32s.
        unsafe { std::slice::from_raw_parts(self.lines.as_ptr().cast::<f32>(), self.len) }
    }

    pub(crate) fn as_mut_slice(&mut self) -> &mut [f32] {
        // SAFETY: as above, uniquely borrowed.
        unsafe { std::slice::from_raw_parts_mut(self.lines.as_mut_ptr().cast::<f32>(), self.len) }
    }

    pub(crate) fn ptr(&self) -> *const f32 {
        self.lines.as_ptr().cast()
    }

    pub(crate) fn mut_ptr(&mut self) -> *mut f32 {
        self.lines.as_mut_ptr().cast()
    }
}

/// Floats of a packed B with `k` rows and `n` columns.
pub(crate) fn packed_len(k: usize, n: usize) -> usize {
    n.div_ceil(NR) * k * NR
}

/// Writes B (`k` x `n`, element `(kk, col)` from `at`) into `dst` in panels of [`NR`] columns,
/// k-major, zero-padded.
pub(crate) fn pack_into(dst: &mut [f32], k: usize, n: usize, at: impl Fn(usize, usize) -> f32) {
    for p in 0..n.div_ceil(NR) {
        let panel = &mut dst[p * k * NR..(p + 1) * k * NR];
        for kk in 0..k {
            for j in 0..NR {
                let col = p * NR + j;
                panel[kk * NR + j] = if col < n { at(kk, col) } else { 0.0 };
            }
        }
    }
}

/// [`pack_into`] for a B given by its rows (`row(kk)` holds the `n` floats of row `kk`): one
/// copy per row and panel, where `pack_into` reads element by element (the per-group packing of
/// the decoder's H~ projection was 1.7 % of the small network's samples).
pub(crate) fn pack_rows_into<'a>(dst: &mut [f32], k: usize, n: usize, row: impl Fn(usize) -> &'a [f32]) {
    for p in 0..n.div_ceil(NR) {
        let (c0, w) = (p * NR, NR.min(n - p * NR));
        let panel = &mut dst[p * k * NR..(p + 1) * k * NR];
        for (kk, out) in panel.chunks_exact_mut(NR).enumerate() {
            out[..w].copy_from_slice(&row(kk)[c0..c0 + w]);
            out[w..].fill(0.0);
        }
    }
}

/// A linear layer `y = x W^T + b` packed for [`crate::kernels::Isa::gemm`]: B = W^T.
#[derive(Debug, Clone)]
pub(crate) struct Linear {
    pub w: Buf,
    /// Padded to the panel width; empty when the layer has no bias.
    pub bias: Buf,
    pub k: usize,
    pub n: usize,
}

impl Linear {
    /// From a row-major `(out, in)` weight and an optional `out` bias. `col_map` maps a packed
    /// output column to the layer's output row (None: a zero padding column).
    pub(crate) fn new(
        weight: &[f32],
        d_out: usize,
        d_in: usize,
        bias: Option<&[f32]>,
        n: usize,
        col_map: impl Fn(usize) -> Option<usize>,
    ) -> Self {
        debug_assert_eq!(weight.len(), d_out * d_in);
        let mut w = Buf::zeros(packed_len(d_in, n));
        pack_into(w.as_mut_slice(), d_in, n, |kk, col| col_map(col).map_or(0.0, |o| weight[o * d_in + kk]));
        let bias = match bias {
            Some(b) => {
                let mut buf = Buf::zeros(n.div_ceil(NR) * NR);
                for (col, v) in buf.as_mut_slice().iter_mut().enumerate().take(n) {
                    *v = col_map(col).map_or(0.0, |o| b[o]);
                }
                buf
            }
            None => Buf::default(),
        };
        Self { w, bias, k: d_in, n }
    }

    /// The plain layer: packed column `c` is output `c`.
    pub(crate) fn plain(weight: &[f32], d_out: usize, d_in: usize, bias: Option<&[f32]>) -> Self {
        Self::new(weight, d_out, d_in, bias, d_out, Some)
    }

    pub(crate) fn bias_ptr(&self) -> *const f32 {
        if self.bias.len() == 0 {
            std::ptr::null()
        } else {
            self.bias.ptr()
        }
    }
}

/// The GRU's interleaved column order: block `u` of 16 hidden units holds 48 columns, the r, z
/// and n gates of those units. Maps a column to the PyTorch row `gate * G + unit`.
pub(crate) fn gru_column(col: usize, hidden: usize) -> Option<usize> {
    let (blk, within) = (col / (3 * GRU_UNITS), col % (3 * GRU_UNITS));
    let (gate, u) = (within / GRU_UNITS, within % GRU_UNITS);
    let unit = blk * GRU_UNITS + u;
    (unit < hidden).then_some(gate * hidden + unit)
}

/// W_hh (3G x G, PyTorch order r, z, n) in GRU blocks: block `u` is G rows of 48 floats,
/// row `k` holding W_hh[gate*G + unit, k] for the block's 16 units and 3 gates.
pub(crate) fn pack_gru_hidden(w_hh: &[f32], hidden: usize) -> Buf {
    let blocks = hidden.div_ceil(GRU_UNITS);
    let width = 3 * GRU_UNITS;
    let mut out = Buf::zeros(blocks * hidden * width);
    let o = out.as_mut_slice();
    for blk in 0..blocks {
        for k in 0..hidden {
            for j in 0..width {
                if let Some(row) = gru_column(blk * width + j, hidden) {
                    o[(blk * hidden + k) * width + j] = w_hh[row * hidden + k];
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both packings give the same panels, padding included, for widths below, at and past NR.
    #[test]
    fn packing_by_rows_equals_packing_by_elements() {
        for (k, n) in [(1, 1), (41, 64), (7, 33), (3, 95)] {
            let b: Vec<f32> = (0..k * n).map(|i| i as f32 * 0.5 - 3.0).collect();
            let (mut by_elem, mut by_row) =
                (vec![f32::NAN; packed_len(k, n)], vec![f32::NAN; packed_len(k, n)]);
            pack_into(&mut by_elem, k, n, |kk, c| b[kk * n + c]);
            pack_rows_into(&mut by_row, k, n, |kk| &b[kk * n..(kk + 1) * n]);
            assert_eq!(by_elem, by_row, "{k} x {n}");
        }
    }
}
