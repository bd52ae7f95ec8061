//! One GRU step (eq. 29) for every sequence. Its columns interleave the r, z and n gates of
//! [`GRU_UNITS`] hidden units. With AVX-512 (and portable code) the hidden product and the gates
//! run in one pass, a tile holding all three gate pre-activations of the same units in
//! registers; with AVX2 the product is a plain GEMM and the gates a second pass
//! ([`GruPacking`]).

// The tile loops are unrolled over const row indices (row0 + I with I = 0 in the first row)
// and index several register arrays by one column counter: clippy's rewrites would obscure them.
#![allow(clippy::identity_op, clippy::erasing_op, clippy::needless_range_loop)]

use seq_macro::seq;

use super::gemm::{gemm_generic, Epilogue, GemmArgs};
use super::GRU_UNITS;
use crate::simd::Simd;

/// One GRU step over `rows` sequences: `h_out = GRU(x_proj, h_prev)`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct GruArgs {
    pub rows: usize,
    /// Hidden size G (the K of the hidden product).
    pub hidden: usize,
    /// Number of 16-unit blocks (G padded up to a multiple of 16).
    pub blocks: usize,
    /// Previous hidden state rows (`ld_h` apart), or null at the first step (h_0 = 0).
    pub h_prev: *const f32,
    pub ld_h: usize,
    /// Input projections with b_ih and the r, z parts of b_hh folded in, interleaved like the
    /// weights (`xp_ld` apart).
    pub xp: *const f32,
    pub xp_ld: usize,
    /// Packed W_hh in the instruction set's [`GruPacking`].
    pub w: *const f32,
    /// `rows` rows of `blocks * 48` floats for the hidden products ([`GruPacking::Panels`] only).
    pub hh: *mut f32,
    /// b_hh of the n gate, padded to `blocks * 16`.
    pub b_hn: *const f32,
    pub h_out: *mut f32,
}

/// How W_hh is packed for [`super::Isa::gru_step`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum GruPacking {
    /// `blocks` blocks of `hidden * 48` floats, for the fused tile.
    Blocks,
    /// The GEMM's panels ([`crate::packed::pack_into`]) of the interleaved columns.
    Panels,
}

#[inline(always)]
unsafe fn gru_tile<S: Simd, const R: usize, const VG: usize>(
    g: &GruArgs,
    row0: usize,
    blk: usize,
    u0: usize,
) {
    let l = S::LANES;
    let wstride = 3 * GRU_UNITS;
    // SAFETY: rows row0..row0+R and block blk lie inside the buffers the caller described.
    unsafe {
        let mut acc = [[[S::zero(); VG]; 3]; R];
        if !g.h_prev.is_null() {
            let w = g.w.add(blk * g.hidden * wstride);
            for kk in 0..g.hidden {
                let wp = w.add(kk * wstride);
                let wv: [[S::V; VG]; 3] = std::array::from_fn(|gate| {
                    std::array::from_fn(|v| S::load(wp.add(gate * GRU_UNITS + u0 + v * l)))
                });
                seq!(I in 0..15 {
                    if I < R {
                        let hv = S::splat(*g.h_prev.add((row0 + I) * g.ld_h + kk));
                        for gate in 0..3 {
                            for v in 0..VG {
                                acc[I][gate][v] = S::fma(hv, wv[gate][v], acc[I][gate][v]);
                            }
                        }
                    }
                });
            }
        }
        seq!(I in 0..15 {
            if I < R {
                gru_gates::<S, VG>(g, row0 + I, blk, u0, &acc[I]);
            }
        });
    }
}

/// Eq. 29's gates for one sequence and the hidden units `u0..u0 + VG * LANES` of block `blk`,
/// from the hidden products in `acc`.
#[inline(always)]
unsafe fn gru_gates<S: Simd, const VG: usize>(
    g: &GruArgs,
    row: usize,
    blk: usize,
    u0: usize,
    acc: &[[S::V; VG]; 3],
) {
    let l = S::LANES;
    let one_blk = blk * GRU_UNITS + u0;
    // SAFETY: row and block lie inside the buffers the caller described.
    unsafe {
        let xp = g.xp.add(row * g.xp_ld + blk * 3 * GRU_UNITS + u0);
        for v in 0..VG {
            let r = S::sigmoid(S::add(S::load(xp.add(v * l)), acc[0][v]));
            let z = S::sigmoid(S::add(S::load(xp.add(GRU_UNITS + v * l)), acc[1][v]));
            let x_n = S::load(xp.add(2 * GRU_UNITS + v * l));
            gru_output::<S>(g, row, one_blk + v * l, [r, z, x_n, acc[2][v]]);
        }
    }
}

/// The rest of eq. 29 for one vector of units from `unit` on, of sequence `row`, given
/// `[r, z, x_n, h_n]` (the n gate's input and hidden products): n = tanh(x_n + r (h_n + b_hn)),
/// h = n + z (h_prev - n), stored to `h_out`.
#[inline(always)]
unsafe fn gru_output<S: Simd>(g: &GruArgs, row: usize, unit: usize, [r, z, x_n, h_n]: [S::V; 4]) {
    // SAFETY: row and unit lie inside the buffers the caller described.
    unsafe {
        let hn = S::add(h_n, S::load(g.b_hn.add(unit)));
        let n = S::tanh(S::add(x_n, S::mul(r, hn)));
        let hp = if g.h_prev.is_null() { S::zero() } else { S::load(g.h_prev.add(row * g.ld_h + unit)) };
        S::store(g.h_out.add(row * g.ld_h + unit), S::add(n, S::mul(z, S::sub(hp, n))));
    }
}

/// The hidden product as a GEMM into `hh`, then the gates of each row in two passes. Measured
/// on a Zen 2/3 VM (AVX2, small preset, batch 32): in the fused tile of 3 rows the gates were
/// more than half the step's time, their chain r -> n -> h (about 170 cycles of latency per
/// vector) stalling the next tile's FMAs. Here the GEMM runs with its 6 x 16 tiles, and every
/// r and z of a row is computed before any n, so the sigmoids are independent and overlap.
/// Every sum is the fused tile's, in the same order.
#[inline(always)]
pub(super) unsafe fn gru_split<S: Simd, const MR: usize, const NV: usize>(g: &GruArgs) {
    let (l, width) = (S::LANES, g.blocks * 3 * GRU_UNITS);
    // SAFETY: forwarded from the caller.
    unsafe {
        if g.h_prev.is_null() {
            std::ptr::write_bytes(g.hh, 0, g.rows * width);
        } else {
            let args = GemmArgs {
                m: g.rows,
                k: g.hidden,
                n: width,
                a: g.h_prev,
                lda: g.ld_h,
                b: g.w,
                c: g.hh,
                ldc: width,
                ep: Epilogue::NONE,
                k_runs: std::ptr::null(),
                k_run_count: 0,
            };
            gemm_generic::<S, MR, NV>(&args);
        }
        for row in 0..g.rows {
            let (hh, xp) = (g.hh.add(row * width), g.xp.add(row * g.xp_ld));
            for blk in 0..g.blocks {
                let rz = blk * 3 * GRU_UNITS;
                for c in (rz..rz + 2 * GRU_UNITS).step_by(l) {
                    S::store(hh.add(c), S::sigmoid(S::add(S::load(xp.add(c)), S::load(hh.add(c)))));
                }
            }
            for blk in 0..g.blocks {
                for u in (0..GRU_UNITS).step_by(l) {
                    let c = blk * 3 * GRU_UNITS + u;
                    let at = |gate: usize, p: *const f32| S::load(p.add(c + gate * GRU_UNITS));
                    let gates = [at(0, hh), at(1, hh), at(2, xp), at(2, hh)];
                    gru_output::<S>(g, row, blk * GRU_UNITS + u, gates);
                }
            }
        }
    }
}

/// MR rows x VG vectors of each gate per tile: AVX-512 covers a 16-unit block with one vector,
/// AVX2 covers half a block with 3 rows (9 accumulators, 3 of W, 1 of h: with 4 rows, 16
/// registers in all, LLVM spilled an accumulator and the kernel ran at half speed).
#[inline(always)]
pub(super) unsafe fn gru_generic<S: Simd, const MR: usize, const VG: usize>(g: &GruArgs) {
    debug_assert_eq!(GRU_UNITS % (VG * S::LANES), 0);
    let width = VG * S::LANES;
    let full = g.rows / MR;
    let rem = g.rows % MR;
    // SAFETY: forwarded from the caller.
    unsafe {
        for blk in 0..g.blocks {
            for u0 in (0..GRU_UNITS).step_by(width) {
                for rb in 0..full {
                    gru_tile::<S, MR, VG>(g, rb * MR, blk, u0);
                }
                if rem > 0 {
                    with_rows!(rem, gru_tile::<S, _, VG>(g, full * MR, blk, u0));
                }
            }
        }
    }
}
