//! The small kernels around the products: the diffusion of eq. 13 (the supports of one step
//! applied to the present nodes' features, written directly in the (node, support * channel)
//! layout of the fused matmul, no permute copy), the learned time maps (`out = W X + b`) and
//! the row-wise softmax.

// The loops index several register arrays by one counter: clippy's rewrites would obscure them.
#![allow(clippy::needless_range_loop)]

use crate::simd::Simd;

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

/// Supports diffused together: the 2 x 2 of the paper's Chebyshev order 2 (`n_supports`).
const DIFFUSE_SUPPORTS: usize = 4;

// Absent nodes have zero rows and columns in every support (graph.rs): skipping them leaves
// each sum, and its order, as the dense product computes it.
#[inline(always)]
pub(super) unsafe fn diffuse_generic<S: Simd>(d: &DiffuseArgs) {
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
pub(super) unsafe fn lmul_generic<S: Simd>(a: &LmulArgs) {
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
pub(super) unsafe fn softmax_rows_generic<S: Simd>(x: *mut f32, rows: usize, width: usize, ld: usize) {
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
