//! The GEMM: `C = epilogue(A B)` with B packed once ([`crate::packed`]) in panels of [`NR`]
//! columns, k-major, so the micro-kernel streams B with aligned full-vector loads and broadcasts
//! A from row-major memory (no packing of A: every A here is written by us in the layout the
//! kernel reads).

// The tile loops are unrolled over const row indices (row0 + I with I = 0 in the first row)
// and index several register arrays by one column counter: clippy's rewrites would obscure them.
#![allow(clippy::identity_op, clippy::erasing_op, clippy::needless_range_loop)]

use seq_macro::seq;

use super::NR;
use crate::simd::Simd;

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
        if ncols == NV * l {
            gemm_store_tile::<S, R, NV>(g, &ep, row0, col0, acc);
        } else {
            seq!(I in 0..15 {
                if I < R {
                    gemm_store::<S, NV>(g, &ep, row0 + I, col0, ncols, &acc[I]);
                }
            });
        }
    }
}

/// `$body` for every vector of an R x NV tile, `$i` and `$j` its row and vector, with literal
/// row indices (see [`gemm_tile`]). A macro, not a closure: a closure that LLVM does not inline
/// is compiled without the caller's target features, and its intrinsics become calls.
macro_rules! each_vector {
    ($r:ident, $nv:ident, |$i:ident, $j:ident| $body:expr) => {
        seq!(I in 0..15 {
            if I < $r {
                for $j in 0..$nv {
                    let $i = I;
                    $body;
                }
            }
        })
    };
}

/// [`gemm_store`] of a whole tile of full vectors: each epilogue term is tested once per tile
/// and the bias loaded once, not per row and vector (the same operations in the same order).
/// Tested per row and vector, with the partial-width checks, the stores took a tenth of the
/// GEMM's samples (small preset, batch 8, AVX2), where K is 32-64.
#[inline(always)]
unsafe fn gemm_store_tile<S: Simd, const R: usize, const NV: usize>(
    g: &GemmArgs,
    ep: &Epilogue,
    row0: usize,
    col0: usize,
    mut v: [[S::V; NV]; R],
) {
    let l = S::LANES;
    // SAFETY: rows row0..row0+R and columns col0..col0 + NV * LANES lie inside the buffers.
    unsafe {
        let at = |p: *const f32, ld: usize, i: usize, j: usize| p.add((row0 + i) * ld + col0 + j * l);
        if !ep.bias.is_null() {
            let b: [S::V; NV] = std::array::from_fn(|j| S::load(ep.bias.add(col0 + j * l)));
            each_vector!(R, NV, |i, j| v[i][j] = S::add(v[i][j], b[j]));
        }
        if !ep.pre.is_null() {
            each_vector!(R, NV, |i, j| v[i][j] = S::add(v[i][j], S::load(at(ep.pre, ep.pre_ld, i, j))));
        }
        if ep.relu {
            each_vector!(R, NV, |i, j| v[i][j] = S::relu(v[i][j]));
        }
        if !ep.post.is_null() {
            each_vector!(R, NV, |i, j| v[i][j] = S::add(v[i][j], S::load(at(ep.post, ep.post_ld, i, j))));
        }
        each_vector!(R, NV, |i, j| S::store(g.c.add((row0 + i) * g.ldc + col0 + j * l), v[i][j]));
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

/// MR x (NV vectors) tiles: NV * LANES divides [`NR`]. AVX-512 covers a panel with one tile of
/// 12 x 2 vectors; AVX2's 16 registers hold 6 x 2 (12 accumulators, 2 of B, 1 of A), a half panel.
/// Outputs of at most one vector (the 5 Gaussian parameters, the 4 future states, the 3 intention
/// classes) take tiles of 14 x 1 (AVX-512) and 12 x 1 (AVX2): a full panel would compute 32
/// columns for 5.
#[inline(always)]
pub(super) unsafe fn gemm_generic<S: Simd, const MR: usize, const NV: usize>(g: &GemmArgs) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::Isa;
    use crate::packed::{pack_into, packed_len};

    fn cpu_ns() -> u64 {
        std::fs::read_to_string("/proc/thread-self/schedstat")
            .ok()
            .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
            .unwrap_or(0)
    }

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
        for isa in Isa::ALL.into_iter().filter(|i| i.is_supported()) {
            for shape in [(1, 1, 1), (13, 7, 5), (31, 300, 3), (29, 300, 70), (40, 513, 33)] {
                check_gemm(isa, shape, None);
            }
        }
    }

    /// GEMM over K runs sums over those rows of K only (A is not zero outside them here, so a
    /// kernel that ignored the runs would fail), with a run split at KC and an empty run list.
    #[test]
    fn k_runs_sum_over_their_rows_only() {
        for isa in Isa::ALL.into_iter().filter(|i| i.is_supported()) {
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
