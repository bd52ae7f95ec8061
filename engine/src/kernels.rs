//! The compute kernels, generic over [`Simd`], and their per-instruction-set entry points.
//!
//! - [`Isa::gemm`]: C = epilogue(A B) with B packed once ([`crate::packed`]): panels of
//!   [`NR`] columns, k-major, so the micro-kernel streams B with aligned full-vector loads and
//!   broadcasts A from row-major memory (no packing of A: every A here is written by us in the
//!   layout the kernel reads).
//! - [`Isa::gru_step`]: one GRU step (eq. 29) for every sequence. Its columns interleave the r, z
//!   and n gates of 16 hidden units. With AVX-512 (and portable code) the hidden product and the
//!   gates run in one pass, a tile holding all three gate pre-activations of the same units in
//!   registers; with AVX2 the product is a plain GEMM and the gates a second pass
//!   ([`GruPacking`]).
//! - [`Isa::diffuse`]: the supports of one step applied to the present nodes' features, written
//!   directly in the (node, support * channel) layout of eq. 13's fused matmul (no permute copy).
//! - [`Isa::lmul`]: a small left multiplication out = W X + b (the learned time maps).
//! - [`Isa::softmax_rows`]: row-wise softmax with the vector exp.

// The tile loops are unrolled over const row indices (row0 + I with I = 0 in the first row)
// and index several register arrays by one column counter: clippy's rewrites would obscure them.
#![allow(clippy::identity_op, clippy::erasing_op, clippy::needless_range_loop)]

use seq_macro::seq;

use crate::simd::Simd;

/// Columns per packed panel of B.
pub(crate) const NR: usize = 32;
/// Hidden units per GRU weight block (each block holds 3 * 16 interleaved columns).
pub(crate) const GRU_UNITS: usize = 16;

/// What is applied to `A B` before it is stored, in this order: `+ bias[col]`,
/// `+ pre[row, col]`, ReLU, `+ post[row, col]`. `pre` may be `C` itself (accumulate).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Epilogue {
    /// Padded to a multiple of [`NR`], or null.
    pub bias: *const f32,
    pub pre: *const f32,
    pub pre_ld: usize,
    pub relu: bool,
    pub post: *const f32,
    pub post_ld: usize,
}

impl Epilogue {
    pub(crate) const NONE: Self = Self {
        bias: std::ptr::null(),
        pre: std::ptr::null(),
        pre_ld: 0,
        relu: false,
        post: std::ptr::null(),
        post_ld: 0,
    };
}

/// `C (m x n, ldc) = epilogue(A (m x k, lda) * B (k x n packed))`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct GemmArgs {
    pub m: usize,
    pub k: usize,
    pub n: usize,
    pub a: *const f32,
    pub lda: usize,
    /// Packed panels: `ceil(n / NR)` blocks of `k * NR` floats.
    pub b: *const f32,
    pub c: *mut f32,
    pub ldc: usize,
    pub ep: Epilogue,
    /// The ranges `[start, len]` of K to sum over (`k_run_count` of them, ascending), or null:
    /// all of K. Rows of B outside them meet zero columns of A (absent nodes) and are skipped.
    pub k_runs: *const [usize; 2],
    pub k_run_count: usize,
}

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

/// The nodes present at one graph step, ascending, and the first of their rows in the compact
/// layout (only present nodes have rows: absent ones are zero all through the DGCN, eq. 13).
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct StepNodes {
    pub start: u32,
    pub count: u32,
    pub nodes: [u8; N],
}

/// Supports of `steps` graph steps applied to the present nodes' features, rows compact:
/// `out[row(n), s*c + ch] = sum_m sup[step][s][n][m] * h[row(m), ch]` over present `n`, `m`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct DiffuseArgs {
    pub steps: usize,
    pub supports: usize,
    /// (steps, supports, N, N) row-major.
    pub sup: *const f32,
    /// `steps` entries.
    pub nodes: *const StepNodes,
    pub h: *const f32,
    pub ld_h: usize,
    pub c: usize,
    pub out: *mut f32,
    /// Row stride of `out` (>= supports * c).
    pub ld_out: usize,
}

/// `out[i, :] = bias[i] + sum_k w[i, k] * x_k` over `width` columns, where row k of X is
/// `x1 + k * ld_x` for `k < k1` and `x2 + (k - k1) * ld_x` after.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LmulArgs {
    pub m: usize,
    pub k: usize,
    pub w: *const f32,
    pub bias: *const f32,
    pub x1: *const f32,
    pub k1: usize,
    pub x2: *const f32,
    pub ld_x: usize,
    pub width: usize,
    pub out: *mut f32,
    pub ld_out: usize,
}

const N: usize = lanecast_model::config::N_NODES;

/// Depth of one pass over K: a 12-row block of A (12 x 256 floats, 12 KiB) stays in L1 while
/// every panel of B passes over it, and B's 256-row slab stays in L2.
const KC: usize = 256;

/// One R x (NV vectors) tile over `kc` rows of K from `kc0`, at columns `col0..` of a packed
/// panel (a tile covers the whole panel or, where registers are few, a part of it). Partial sums
/// of earlier K blocks are in C unless `first`; the epilogue runs with the `last` block.
#[inline(always)]
unsafe fn gemm_tile<S: Simd, const R: usize, const NV: usize>(
    g: &GemmArgs,
    row0: usize,
    col0: usize,
    kc0: usize,
    kc: usize,
    (first, last): (bool, bool),
) {
    let l = S::LANES;
    let (panel, in_panel) = (col0 / NR, col0 % NR);
    let ncols = (g.n - col0).min(NV * l);
    // SAFETY: rows row0..row0+R < m and the columns lie inside the buffers the caller described.
    unsafe {
        let a = g.a.add(row0 * g.lda + kc0);
        let b = g.b.add((panel * g.k + kc0) * NR + in_panel);
        // Every access to `acc` uses a literal row index (seq!) and loops of constant length:
        // LLVM keeps the accumulators in registers (loops over R were not unrolled for R > 8,
        // which left them on the stack).
        let mut acc = [[S::zero(); NV]; R];
        if !first {
            seq!(I in 0..15 {
                if I < R {
                    for j in 0..NV {
                        let col = col0 + j * l;
                        if col < g.n {
                            acc[I][j] = S::load_n(g.c.add((row0 + I) * g.ldc + col), ncols - j * l);
                        }
                    }
                }
            });
        }
        for kk in 0..kc {
            let bp = b.add(kk * NR);
            let bv: [S::V; NV] = std::array::from_fn(|j| S::load(bp.add(j * l)));
            seq!(I in 0..15 {
                if I < R {
                    let av = S::splat(*a.add(I * g.lda + kk));
                    for j in 0..NV {
                        acc[I][j] = S::fma(av, bv[j], acc[I][j]);
                    }
                }
            });
        }
        let ep = if last { g.ep } else { Epilogue::NONE };
        seq!(I in 0..15 {
            if I < R {
                gemm_store::<S, NV>(g, &ep, row0 + I, col0, ncols, &acc[I]);
            }
        });
    }
}

#[inline(always)]
unsafe fn gemm_store<S: Simd, const NV: usize>(
    g: &GemmArgs,
    ep: &Epilogue,
    r: usize,
    col0: usize,
    ncols: usize,
    acc: &[S::V; NV],
) {
    let l = S::LANES;
    // SAFETY: row r and the panel's columns lie inside the buffers the caller described.
    unsafe {
        for j in 0..NV {
            let col = col0 + j * l;
            if col >= g.n {
                continue;
            }
            let valid = ncols - j * l;
            let mut v = acc[j];
            if !ep.bias.is_null() {
                v = S::add(v, S::load(ep.bias.add(col)));
            }
            if !ep.pre.is_null() {
                v = S::add(v, S::load_n(ep.pre.add(r * ep.pre_ld + col), valid));
            }
            if ep.relu {
                v = S::relu(v);
            }
            if !ep.post.is_null() {
                v = S::add(v, S::load_n(ep.post.add(r * ep.post_ld + col), valid));
            }
            S::store_n(g.c.add(r * g.ldc + col), v, valid);
        }
    }
}

/// Calls `$f::<S, R, ...>` with the const `R` equal to the runtime `$r` (1..=15).
macro_rules! with_rows {
    ($r:expr, $f:ident::<$s:ty, _, $($c:tt),*>($($arg:expr),*)) => {
        match $r {
            1 => $f::<$s, 1, $($c),*>($($arg),*),
            2 => $f::<$s, 2, $($c),*>($($arg),*),
            3 => $f::<$s, 3, $($c),*>($($arg),*),
            4 => $f::<$s, 4, $($c),*>($($arg),*),
            5 => $f::<$s, 5, $($c),*>($($arg),*),
            6 => $f::<$s, 6, $($c),*>($($arg),*),
            7 => $f::<$s, 7, $($c),*>($($arg),*),
            8 => $f::<$s, 8, $($c),*>($($arg),*),
            9 => $f::<$s, 9, $($c),*>($($arg),*),
            10 => $f::<$s, 10, $($c),*>($($arg),*),
            11 => $f::<$s, 11, $($c),*>($($arg),*),
            12 => $f::<$s, 12, $($c),*>($($arg),*),
            13 => $f::<$s, 13, $($c),*>($($arg),*),
            14 => $f::<$s, 14, $($c),*>($($arg),*),
            _ => $f::<$s, 15, $($c),*>($($arg),*),
        }
    };
}

/// MR x (NV vectors) tiles: NV * LANES divides [`NR`]. AVX-512 covers a panel with one tile of
/// 12 x 2 vectors; AVX2's 16 registers hold 6 x 2 (12 accumulators, 2 of B, 1 of A), a half panel.
/// Outputs of at most one vector (the 5 Gaussian parameters, the 4 future states, the 3 intention
/// classes) take tiles of 14 x 1 (AVX-512) and 12 x 1 (AVX2): a full panel would compute 32
/// columns for 5.
#[inline(always)]
unsafe fn gemm_generic<S: Simd, const MR: usize, const NV: usize>(g: &GemmArgs) {
    debug_assert_eq!(NR % (NV * S::LANES), 0);
    let whole = [[0, g.k]];
    let runs = if g.k_runs.is_null() {
        &whole[..]
    } else {
        // SAFETY: the caller describes `k_run_count` runs at `k_runs`.
        unsafe { std::slice::from_raw_parts(g.k_runs, g.k_run_count) }
    };
    // K blocks of at most KC; with no K at all, one empty block still stores the epilogue.
    let blocks = runs.iter().map(|r| r[1].div_ceil(KC)).sum::<usize>().max(1);
    debug_assert!(blocks == 1 || !std::ptr::eq(g.ep.pre, g.c), "accumulating into C needs one K block");
    let mut done = 0;
    for &[start, len] in runs {
        let mut kc0 = start;
        while kc0 < start + len {
            let kc = KC.min(start + len - kc0);
            // SAFETY: forwarded from the caller.
            unsafe { gemm_block::<S, MR, NV>(g, kc0, kc, (done == 0, done + 1 == blocks)) };
            done += 1;
            kc0 += kc;
        }
    }
    if done == 0 {
        // SAFETY: as above.
        unsafe { gemm_block::<S, MR, NV>(g, 0, 0, (true, true)) };
    }
}

/// Every tile of C over the K rows `kc0..kc0 + kc`.
#[inline(always)]
unsafe fn gemm_block<S: Simd, const MR: usize, const NV: usize>(
    g: &GemmArgs,
    kc0: usize,
    kc: usize,
    first_last: (bool, bool),
) {
    let width = NV * S::LANES;
    let tiles = g.n.div_ceil(width);
    let (full, rem) = (g.m / MR, g.m % MR);
    // SAFETY: forwarded from the caller (valid buffers for the described shapes).
    unsafe {
        for rb in 0..full {
            for t in 0..tiles {
                gemm_tile::<S, MR, NV>(g, rb * MR, t * width, kc0, kc, first_last);
            }
        }
        if rem > 0 {
            for t in 0..tiles {
                with_rows!(rem, gemm_tile::<S, _, NV>(g, full * MR, t * width, kc0, kc, first_last));
            }
        }
    }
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
            let hn = S::add(acc[2][v], S::load(g.b_hn.add(one_blk + v * l)));
            let n = S::tanh(S::add(S::load(xp.add(2 * GRU_UNITS + v * l)), S::mul(r, hn)));
            let hp = if g.h_prev.is_null() {
                S::zero()
            } else {
                S::load(g.h_prev.add(row * g.ld_h + one_blk + v * l))
            };
            let h = S::add(n, S::mul(z, S::sub(hp, n)));
            S::store(g.h_out.add(row * g.ld_h + one_blk + v * l), h);
        }
    }
}

/// The hidden product as a GEMM into `hh`, then the gates of each row in two passes. Measured
/// on a Zen 2/3 VM (AVX2, small preset, batch 32): in the fused tile of 3 rows the gates were
/// more than half the step's time, their chain r -> n -> h (about 170 cycles of latency per
/// vector) stalling the next tile's FMAs. Here the GEMM runs with its 6 x 16 tiles, and every
/// r and z of a row is computed before any n, so the sigmoids are independent and overlap.
/// Every sum is the fused tile's, in the same order.
#[inline(always)]
unsafe fn gru_split<S: Simd, const MR: usize, const NV: usize>(g: &GruArgs) {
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
                for c in (blk * 3 * GRU_UNITS..blk * 3 * GRU_UNITS + 2 * GRU_UNITS).step_by(l) {
                    S::store(hh.add(c), S::sigmoid(S::add(S::load(xp.add(c)), S::load(hh.add(c)))));
                }
            }
            for blk in 0..g.blocks {
                for u in (0..GRU_UNITS).step_by(l) {
                    let (c, unit) = (blk * 3 * GRU_UNITS + u, blk * GRU_UNITS + u);
                    let (r, z) = (S::load(hh.add(c)), S::load(hh.add(c + GRU_UNITS)));
                    let hn = S::add(S::load(hh.add(c + 2 * GRU_UNITS)), S::load(g.b_hn.add(unit)));
                    let n = S::tanh(S::add(S::load(xp.add(c + 2 * GRU_UNITS)), S::mul(r, hn)));
                    let hp = if g.h_prev.is_null() {
                        S::zero()
                    } else {
                        S::load(g.h_prev.add(row * g.ld_h + unit))
                    };
                    S::store(g.h_out.add(row * g.ld_h + unit), S::add(n, S::mul(z, S::sub(hp, n))));
                }
            }
        }
    }
}

/// MR rows x VG vectors of each gate per tile: AVX-512 covers a 16-unit block with one vector,
/// AVX2 covers half a block with 3 rows (9 accumulators, 3 of W, 1 of h: with 4 rows, 16
/// registers in all, LLVM spilled an accumulator and the kernel ran at half speed).
#[inline(always)]
unsafe fn gru_generic<S: Simd, const MR: usize, const VG: usize>(g: &GruArgs) {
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

/// Supports diffused together: the 2 x 2 of the paper's Chebyshev order 2 (`n_supports`).
const DIFFUSE_SUPPORTS: usize = 4;

// Absent nodes have zero rows and columns in every support (graph.rs): skipping them leaves
// each sum, and its order, as the dense product computes it.
#[inline(always)]
unsafe fn diffuse_generic<S: Simd>(d: &DiffuseArgs) {
    let l = S::LANES;
    // SAFETY: forwarded from the caller.
    unsafe {
        for step in 0..d.steps {
            let sn = *d.nodes.add(step);
            let (p, first) = (sn.count as usize, sn.start as usize);
            let h = d.h.add(first * d.ld_h);
            let sup = d.sup.add(step * d.supports * N * N);
            let out = d.out.add(first * d.ld_out);
            let mut c0 = 0;
            while c0 < d.c {
                let w = (d.c - c0).min(l);
                let hv: [S::V; N] =
                    std::array::from_fn(
                        |j| if j < p { S::load_n(h.add(j * d.ld_h + c0), w) } else { S::zero() },
                    );
                // DIFFUSE_SUPPORTS supports at once: independent sums, where one sum of p
                // dependent FMAs at a time waited on the FMA latency. A support index past the
                // last repeats it (computed, not stored) so the inner loop has no branch.
                for s0 in (0..d.supports).step_by(DIFFUSE_SUPPORTS) {
                    let ss: [usize; DIFFUSE_SUPPORTS] = std::array::from_fn(|q| (s0 + q).min(d.supports - 1));
                    for i in 0..p {
                        let ni = usize::from(sn.nodes[i]);
                        let coef: [*const f32; DIFFUSE_SUPPORTS] =
                            std::array::from_fn(|q| sup.add((ss[q] * N + ni) * N));
                        let mut acc = [S::zero(); DIFFUSE_SUPPORTS];
                        for j in 0..p {
                            let nj = usize::from(sn.nodes[j]);
                            for q in 0..DIFFUSE_SUPPORTS {
                                acc[q] = S::fma(S::splat(*coef[q].add(nj)), hv[j], acc[q]);
                            }
                        }
                        for q in (0..DIFFUSE_SUPPORTS).filter(|q| s0 + q < d.supports) {
                            S::store_n(out.add(i * d.ld_out + (s0 + q) * d.c + c0), acc[q], w);
                        }
                    }
                }
                c0 += l;
            }
        }
    }
}

#[inline(always)]
unsafe fn lmul_generic<S: Simd>(a: &LmulArgs) {
    // SAFETY: forwarded from the caller.
    unsafe {
        let mut i = 0;
        while i + 2 <= a.m {
            lmul_rows::<S, 2>(a, i);
            i += 2;
        }
        if i < a.m {
            lmul_rows::<S, 1>(a, i);
        }
    }
}

/// Output rows `i0..i0 + R`, 4 vectors of columns at a time: R x 4 independent sums (one row's
/// 4 waited on the FMA latency), each loaded X vector used R times.
#[inline(always)]
unsafe fn lmul_rows<S: Simd, const R: usize>(a: &LmulArgs, i0: usize) {
    const V: usize = 4;
    let l = S::LANES;
    // SAFETY: forwarded from the caller.
    unsafe {
        let row = |k: usize| if k < a.k1 { a.x1.add(k * a.ld_x) } else { a.x2.add((k - a.k1) * a.ld_x) };
        let b: [S::V; R] = std::array::from_fn(|r| S::splat(*a.bias.add(i0 + r)));
        let w: [*const f32; R] = std::array::from_fn(|r| a.w.add((i0 + r) * a.k));
        let mut c0 = 0;
        while c0 < a.width {
            let widths: [usize; V] = std::array::from_fn(|v| (a.width.saturating_sub(c0 + v * l)).min(l));
            let mut acc: [[S::V; V]; R] = std::array::from_fn(|r| [b[r]; V]);
            for k in 0..a.k {
                let x = row(k).add(c0);
                let xv: [S::V; V] = std::array::from_fn(|v| {
                    if widths[v] > 0 {
                        S::load_n(x.add(v * l), widths[v])
                    } else {
                        S::zero()
                    }
                });
                for r in 0..R {
                    let wk = S::splat(*w[r].add(k));
                    for v in 0..V {
                        acc[r][v] = S::fma(wk, xv[v], acc[r][v]);
                    }
                }
            }
            for r in 0..R {
                let out = a.out.add((i0 + r) * a.ld_out);
                for v in (0..V).filter(|&v| widths[v] > 0) {
                    S::store_n(out.add(c0 + v * l), acc[r][v], widths[v]);
                }
            }
            c0 += V * l;
        }
    }
}

#[inline(always)]
unsafe fn softmax_rows_generic<S: Simd>(x: *mut f32, rows: usize, width: usize, ld: usize) {
    let l = S::LANES;
    // SAFETY: forwarded from the caller.
    unsafe {
        for r in 0..rows {
            let p = x.add(r * ld);
            let mut m = f32::NEG_INFINITY;
            for c in 0..width {
                m = m.max(*p.add(c));
            }
            let mv = S::splat(m);
            let mut sum = 0.0f32;
            let mut c = 0;
            while c < width {
                let w = (width - c).min(l);
                let e = S::exp(S::sub(S::load_n(p.add(c), w), mv));
                S::store_n(p.add(c), e, w);
                c += l;
            }
            for c in 0..width {
                sum += *p.add(c);
            }
            let sv = S::splat(sum);
            let mut c = 0;
            while c < width {
                let w = (width - c).min(l);
                S::store_n(p.add(c), S::div(S::load_n(p.add(c), w), sv), w);
                c += l;
            }
        }
    }
}

/// The instruction set the kernels run with, chosen once at load.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// AVX-512F (x86-64 v4).
    Avx512,
    /// AVX2 + FMA (x86-64 v3).
    Avx2,
    /// Plain Rust, vectorised by the compiler for the build target.
    Portable,
}

impl std::fmt::Display for Isa {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Avx512 => "avx512",
            Self::Avx2 => "avx2+fma",
            Self::Portable => "portable",
        })
    }
}

impl Isa {
    /// The best instruction set this CPU has.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Self::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                return Self::Avx2;
            }
        }
        Self::Portable
    }

    /// Whether this CPU can run `self`.
    pub fn is_supported(self) -> bool {
        match self {
            Self::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Self::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(target_arch = "x86_64")]
            Self::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }
}

macro_rules! entry_points {
    ($(#[$attr:meta])* $name:ident, $s:ty, mr = $mr:literal, nv = $nv:literal, narrow_mr = $nmr:literal,
     gru_mr = $gmr:literal, vg = $vg:literal, gru = $gru:expr) => {
        mod $name {
            #[allow(unused_imports)]
            use super::*;
            $(#[$attr])*
            pub(super) unsafe fn gemm(g: &GemmArgs) {
                // SAFETY: forwarded; the attribute's features are present (checked by `Isa`).
                unsafe {
                    if g.n <= <$s as Simd>::LANES {
                        gemm_generic::<$s, $nmr, 1>(g)
                    } else {
                        gemm_generic::<$s, $mr, $nv>(g)
                    }
                }
            }
            $(#[$attr])*
            pub(super) unsafe fn gru_step(g: &GruArgs) {
                // SAFETY: as above.
                unsafe {
                    match $gru {
                        GruPacking::Blocks => gru_generic::<$s, $gmr, $vg>(g),
                        GruPacking::Panels => gru_split::<$s, $mr, $nv>(g),
                    }
                }
            }
            $(#[$attr])*
            pub(super) unsafe fn diffuse(d: &DiffuseArgs) {
                // SAFETY: as above.
                unsafe { diffuse_generic::<$s>(d) }
            }
            $(#[$attr])*
            pub(super) unsafe fn lmul(a: &LmulArgs) {
                // SAFETY: as above.
                unsafe { lmul_generic::<$s>(a) }
            }
            $(#[$attr])*
            pub(super) unsafe fn softmax_rows(x: *mut f32, rows: usize, width: usize, ld: usize) {
                // SAFETY: as above.
                unsafe { softmax_rows_generic::<$s>(x, rows, width, ld) }
            }
        }
    };
}

#[cfg(target_arch = "x86_64")]
entry_points!(
    #[target_feature(enable = "avx512f")]
    avx512,
    crate::simd::Avx512,
    mr = 12,
    nv = 2,
    narrow_mr = 14,
    gru_mr = 8,
    vg = 1,
    gru = GruPacking::Blocks
);
#[cfg(target_arch = "x86_64")]
entry_points!(
    #[target_feature(enable = "avx2,fma")]
    avx2,
    crate::simd::Avx2,
    mr = 6,
    nv = 2,
    narrow_mr = 12,
    gru_mr = 3,
    vg = 1,
    gru = GruPacking::Panels
);
entry_points!(
    portable,
    crate::simd::Portable,
    mr = 4,
    nv = 4,
    narrow_mr = 4,
    gru_mr = 2,
    vg = 2,
    gru = GruPacking::Blocks
);

macro_rules! dispatch {
    ($isa:expr, $f:ident($($arg:expr),*)) => {
        // SAFETY: an `Isa` other than `Portable` is only used after `is_supported` (see
        // `Network`); the buffers are the caller's responsibility (documented on each method).
        unsafe {
            match $isa {
                #[cfg(target_arch = "x86_64")]
                Isa::Avx512 => avx512::$f($($arg),*),
                #[cfg(target_arch = "x86_64")]
                Isa::Avx2 => avx2::$f($($arg),*),
                _ => portable::$f($($arg),*),
            }
        }
    };
}

/// How W_hh is packed for [`Isa::gru_step`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum GruPacking {
    /// `blocks` blocks of `hidden * 48` floats, for the fused tile.
    Blocks,
    /// The GEMM's panels ([`crate::packed::pack_into`]) of the interleaved columns.
    Panels,
}

impl Isa {
    pub(crate) fn gru_packing(self) -> GruPacking {
        match self {
            Self::Avx2 => GruPacking::Panels,
            _ => GruPacking::Blocks,
        }
    }

    /// # Safety
    /// `g` describes valid, non-overlapping buffers (except `ep.pre == c`, read before write),
    /// and `self.is_supported()`.
    pub(crate) unsafe fn gemm(self, g: &GemmArgs) {
        if g.m > 0 && g.n > 0 {
            dispatch!(self, gemm(g))
        }
    }

    /// # Safety
    /// As [`Isa::gemm`], for the buffers `g` describes.
    pub(crate) unsafe fn gru_step(self, g: &GruArgs) {
        if g.rows > 0 {
            dispatch!(self, gru_step(g))
        }
    }

    /// # Safety
    /// As [`Isa::gemm`], for the buffers `d` describes.
    pub(crate) unsafe fn diffuse(self, d: &DiffuseArgs) {
        dispatch!(self, diffuse(d))
    }

    /// # Safety
    /// As [`Isa::gemm`], for the buffers `a` describes.
    pub(crate) unsafe fn lmul(self, a: &LmulArgs) {
        dispatch!(self, lmul(a))
    }

    /// # Safety
    /// `x` holds `rows` rows of `width` floats, `ld` apart.
    pub(crate) unsafe fn softmax_rows(self, x: *mut f32, rows: usize, width: usize, ld: usize) {
        dispatch!(self, softmax_rows(x, rows, width, ld))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::packed::{pack_into, packed_len};

    fn cpu_ns() -> u64 {
        std::fs::read_to_string("/proc/thread-self/schedstat")
            .ok()
            .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
            .unwrap_or(0)
    }

    const ISAS: [Isa; 3] = [Isa::Avx512, Isa::Avx2, Isa::Portable];

    /// Runs the kernel on deterministic inputs with every epilogue term and checks each element
    /// against a plain triple loop over the rows of K in `runs` (None: all of K).
    fn check_gemm(isa: Isa, (m, k, n): (usize, usize, usize), runs: Option<&[[usize; 2]]>) {
        let a: Vec<f32> = (0..m * k).map(|i| ((i * 7919) % 101) as f32 / 50.0 - 1.0).collect();
        let bm: Vec<f32> = (0..k * n).map(|i| ((i * 104_729) % 97) as f32 / 48.0 - 1.0).collect();
        let bias: Vec<f32> = (0..n.div_ceil(NR) * NR).map(|i| i as f32 * 0.01).collect();
        let post: Vec<f32> = (0..m * n).map(|i| (i % 5) as f32).collect();
        let mut packed = vec![0.0; packed_len(k, n)];
        pack_into(&mut packed, k, n, |kk, c| bm[kk * n + c]);
        let mut c = vec![f32::NAN; m * n];
        let ep =
            Epilogue { bias: bias.as_ptr(), relu: true, post: post.as_ptr(), post_ld: n, ..Epilogue::NONE };
        let (k_runs, k_run_count) = runs.map_or((std::ptr::null(), 0), |r| (r.as_ptr(), r.len()));
        let (a_ptr, b, c_ptr) = (a.as_ptr(), packed.as_ptr(), c.as_mut_ptr());
        let args = GemmArgs { m, k, n, a: a_ptr, lda: k, b, c: c_ptr, ldc: n, ep, k_runs, k_run_count };
        // SAFETY: buffers of exactly the described shapes.
        unsafe { isa.gemm(&args) };
        let summed = |kk: usize| runs.is_none_or(|r| r.iter().any(|r| kk >= r[0] && kk < r[0] + r[1]));
        for i in 0..m {
            for j in 0..n {
                let dot: f32 = (0..k).filter(|&kk| summed(kk)).map(|kk| a[i * k + kk] * bm[kk * n + j]).sum();
                let want = (dot + bias[j]).max(0.0) + post[i * n + j];
                let got = c[i * n + j];
                assert!(
                    (got - want).abs() <= 1e-4 * (1.0 + want.abs()),
                    "{isa} {m}x{k}x{n} [{i},{j}]: {got} vs {want}"
                );
            }
        }
    }

    /// GEMM against the definition, for every instruction set and odd shapes (narrow outputs,
    /// K past one KC block).
    #[test]
    fn gemm_matches_the_definition() {
        for isa in ISAS.into_iter().filter(|i| i.is_supported()) {
            for shape in [(1, 1, 1), (13, 7, 5), (31, 300, 3), (29, 300, 70), (40, 513, 33)] {
                check_gemm(isa, shape, None);
            }
        }
    }

    /// GEMM over K runs sums over those rows of K only (A is not zero outside them here, so a
    /// kernel that ignored the runs would fail), with a run split at KC and an empty run list.
    #[test]
    fn k_runs_sum_over_their_rows_only() {
        for isa in ISAS.into_iter().filter(|i| i.is_supported()) {
            check_gemm(isa, (17, 600, 40), Some(&[[0, 32], [96, 300], [500, 64]]));
            check_gemm(isa, (17, 600, 40), Some(&[]));
        }
    }

    /// On-CPU GFLOP/s of the kernel on the network's shapes, A with row stride `lda`
    /// (`cargo test --release -- --ignored`). The paper DGCN shape runs at both strides: 1,024
    /// floats (4 KiB, the 12 rows of a tile in one L1 set) and the engine's padded 1,040.
    #[test]
    #[ignore]
    fn gemm_speed() {
        let isa = Isa::detect();
        for (m, k, n, lda) in [
            (1152usize, 128usize, 32usize, 128usize),
            (2000, 64, 192, 64),
            (2000, 64, 64, 64),
            (328, 288, 64, 288),
            (1152, 1024, 256, 1024),
            (1152, 1024, 256, 1040),
            (328, 2304, 256, 2304),
            (2000, 128, 384, 128),
        ] {
            let a = vec![0.5f32; m * lda];
            let packed = vec![0.25f32; packed_len(k, n)];
            let mut c = vec![0.0f32; m * n];
            let args = GemmArgs {
                m,
                k,
                n,
                a: a.as_ptr(),
                lda,
                b: packed.as_ptr(),
                c: c.as_mut_ptr(),
                ldc: n,
                ep: Epilogue::NONE,
                k_runs: std::ptr::null(),
                k_run_count: 0,
            };
            let reps = (2e9 / (2.0 * (m * k * n) as f64)).ceil() as usize;
            let t0 = cpu_ns();
            for _ in 0..reps {
                // SAFETY: as above.
                unsafe { isa.gemm(&args) };
            }
            let s = (cpu_ns() - t0) as f64 / 1e9;
            println!("{m}x{k}x{n}, lda {lda}: {:.1} GFLOP/s", 2.0 * (m * k * n * reps) as f64 / s / 1e9);
        }
    }
}
