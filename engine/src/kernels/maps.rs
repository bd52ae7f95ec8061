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
            let first = sn.start as usize;
            let at = Step {
                sn,
                h: d.h.add(first * d.ld_h),
                sup: d.sup.add(step * d.supports * N * N),
                out: d.out.add(first * d.ld_out),
            };
            let mut c0 = 0;
            while c0 + l < d.c {
                if c0 + 2 * l <= d.c {
                    diffuse_pair::<S, true>(d, &at, c0);
                } else {
                    diffuse_pair::<S, false>(d, &at, c0);
                }
                c0 += 2 * l;
            }
            if c0 < d.c {
                diffuse_one::<S>(d, &at, c0);
            }
        }
    }
}

/// One graph step's nodes and the rows of its `h` and `out`.
struct Step {
    sn: StepNodes,
    h: *const f32,
    sup: *const f32,
    out: *mut f32,
}

/// The supports' rows of output node `i` (a support index past the last repeats it: computed,
/// not stored, so the inner loops have no branch).
#[inline(always)]
unsafe fn support_rows(d: &DiffuseArgs, at: &Step, s0: usize, i: usize) -> [*const f32; DIFFUSE_SUPPORTS] {
    let ni = usize::from(at.sn.nodes[i]);
    // SAFETY: `sup` holds `supports` N x N matrices.
    std::array::from_fn(|q| unsafe { at.sup.add((((s0 + q).min(d.supports - 1)) * N + ni) * N) })
}

#[inline(always)]
unsafe fn store_supports<S: Simd>(
    d: &DiffuseArgs,
    dst: *mut f32,
    s0: usize,
    acc: &[S::V; DIFFUSE_SUPPORTS],
    w: usize,
) {
    for q in (0..DIFFUSE_SUPPORTS).filter(|q| s0 + q < d.supports) {
        // SAFETY: `dst` is an output row at column c0; `supports * c <= ld_out`.
        unsafe { S::store_n(dst.add((s0 + q) * d.c), acc[q], w) };
    }
}

/// Columns `c0..c0 + 2 LANES` (the second vector full when `FULL`): 2 x DIFFUSE_SUPPORTS
/// independent sums per node, enough to keep both FMA pipes busy (DIFFUSE_SUPPORTS alone waited
/// on the FMA latency); each coefficient is loaded once for both vectors.
#[inline(always)]
unsafe fn diffuse_pair<S: Simd, const FULL: bool>(d: &DiffuseArgs, at: &Step, c0: usize) {
    let l = S::LANES;
    let (p, w1) = (at.sn.count as usize, if FULL { l } else { d.c - c0 - l });
    // SAFETY: forwarded from the caller.
    unsafe {
        for s0 in (0..d.supports).step_by(DIFFUSE_SUPPORTS) {
            for i in 0..p {
                let coef = support_rows(d, at, s0, i);
                let mut acc = [[S::zero(); DIFFUSE_SUPPORTS]; 2];
                for j in 0..p {
                    let nj = usize::from(at.sn.nodes[j]);
                    let hj = at.h.add(j * d.ld_h + c0);
                    let (h0, h1) =
                        (S::load(hj), if FULL { S::load(hj.add(l)) } else { S::load_partial(hj.add(l), w1) });
                    for q in 0..DIFFUSE_SUPPORTS {
                        let cq = S::splat(*coef[q].add(nj));
                        acc[0][q] = S::fma(cq, h0, acc[0][q]);
                        acc[1][q] = S::fma(cq, h1, acc[1][q]);
                    }
                }
                let dst = at.out.add(i * d.ld_out + c0);
                store_supports::<S>(d, dst, s0, &acc[0], l);
                store_supports::<S>(d, dst.add(l), s0, &acc[1], w1);
            }
        }
    }
}

/// Columns `c0..` up to one vector: the nodes' vectors held in registers.
#[inline(always)]
unsafe fn diffuse_one<S: Simd>(d: &DiffuseArgs, at: &Step, c0: usize) {
    let (p, w) = (at.sn.count as usize, (d.c - c0).min(S::LANES));
    // SAFETY: forwarded from the caller.
    unsafe {
        let hv: [S::V; N] =
            std::array::from_fn(|j| if j < p { S::load_n(at.h.add(j * d.ld_h + c0), w) } else { S::zero() });
        for s0 in (0..d.supports).step_by(DIFFUSE_SUPPORTS) {
            for i in 0..p {
                let coef = support_rows(d, at, s0, i);
                let mut acc = [S::zero(); DIFFUSE_SUPPORTS];
                for j in 0..p {
                    let nj = usize::from(at.sn.nodes[j]);
                    for q in 0..DIFFUSE_SUPPORTS {
                        acc[q] = S::fma(S::splat(*coef[q].add(nj)), hv[j], acc[q]);
                    }
                }
                store_supports::<S>(d, at.out.add(i * d.ld_out + c0), s0, &acc, w);
            }
        }
    }
}

#[inline(always)]
pub(super) unsafe fn lmul_generic<S: Simd>(a: &LmulArgs) {
    let l = S::LANES;
    let full = a.width / l;
    // SAFETY: forwarded from the caller.
    unsafe {
        let mut v0 = 0;
        while v0 + 4 <= full {
            lmul_columns::<S, 4>(a, v0 * l, l);
            v0 += 4;
        }
        for v in v0..full {
            lmul_columns::<S, 1>(a, v * l, l);
        }
        if !a.width.is_multiple_of(l) {
            lmul_columns::<S, 1>(a, full * l, a.width % l);
        }
    }
}

/// Every output row, `V` vectors of columns from `c0` on (the last `w` lanes wide, `w < LANES`
/// only when `V` is 1): two rows at a time.
#[inline(always)]
unsafe fn lmul_columns<S: Simd, const V: usize>(a: &LmulArgs, c0: usize, w: usize) {
    // SAFETY: forwarded from the caller.
    unsafe {
        let mut i = 0;
        while i + 2 <= a.m {
            lmul_tile::<S, 2, V>(a, i, c0, w);
            i += 2;
        }
        if i < a.m {
            lmul_tile::<S, 1, V>(a, i, c0, w);
        }
    }
}

/// One k of a tile: X's row `x` times column k of the tile's rows of W. A function, not a
/// closure: a closure would not inherit the caller's target features.
#[inline(always)]
unsafe fn lmul_step<S: Simd, const R: usize, const V: usize>(
    acc: &mut [[S::V; V]; R],
    wr: &[*const f32; R],
    k: usize,
    x: *const f32,
    w: usize,
) {
    let l = S::LANES;
    // SAFETY: forwarded from the caller.
    unsafe {
        let xv: [S::V; V] =
            std::array::from_fn(|v| if V > 1 { S::load(x.add(v * l)) } else { S::load_n(x, w) });
        for r in 0..R {
            let wk = S::splat(*wr[r].add(k));
            for v in 0..V {
                acc[r][v] = S::fma(wk, xv[v], acc[r][v]);
            }
        }
    }
}

/// Output rows `i0..i0 + R` x `V` vectors: R x V independent sums (one row's 4 waited on the
/// FMA latency), each loaded X vector used R times. The rows of X come from two blocks, so K
/// runs as two loops: no per-k select, no per-k width test (they were most of the samples).
#[inline(always)]
unsafe fn lmul_tile<S: Simd, const R: usize, const V: usize>(a: &LmulArgs, i0: usize, c0: usize, w: usize) {
    let l = S::LANES;
    // SAFETY: forwarded from the caller.
    unsafe {
        let wr: [*const f32; R] = std::array::from_fn(|r| a.w.add((i0 + r) * a.k));
        let mut acc: [[S::V; V]; R] = std::array::from_fn(|r| [S::splat(*a.bias.add(i0 + r)); V]);
        for k in 0..a.k1.min(a.k) {
            lmul_step::<S, R, V>(&mut acc, &wr, k, a.x1.add(k * a.ld_x + c0), w);
        }
        for k in a.k1..a.k {
            lmul_step::<S, R, V>(&mut acc, &wr, k, a.x2.add((k - a.k1) * a.ld_x + c0), w);
        }
        for r in 0..R {
            let out = a.out.add((i0 + r) * a.ld_out + c0);
            for v in 0..V {
                if V > 1 {
                    S::store(out.add(v * l), acc[r][v]);
                } else {
                    S::store_n(out, acc[r][v], w);
                }
            }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::Isa;

    const SUPPORTS: usize = 5;

    /// Whether the kernels' FMAs round once: the portable kernel rounds the product apart where
    /// the target has no FMA (simd.rs).
    fn rounds_once(isa: Isa) -> bool {
        isa != Isa::Portable || cfg!(any(target_feature = "fma", target_arch = "aarch64"))
    }

    /// Steps with every node present, and with absent nodes at either end.
    fn steps() -> Vec<StepNodes> {
        let mut start = 0;
        let present: [&[u8]; 3] = [&[0, 1, 2, 3, 4, 5, 6, 7, 8], &[0, 3, 8], &[2, 5, 6, 7]];
        present
            .iter()
            .map(|p| {
                let mut nodes = [0u8; N];
                nodes[..p.len()].copy_from_slice(p);
                let sn = StepNodes { start, count: p.len() as u32, nodes };
                start += p.len() as u32;
                sn
            })
            .collect()
    }

    /// The definition at (step, output node, support, channel): FMAs over the present
    /// neighbours, ascending (products rounded apart where `fused` is false).
    fn definition(
        d: &DiffuseArgs,
        sup: &[f32],
        h: &[f32],
        fused: bool,
        (step, i, s, ch): (usize, usize, usize, usize),
    ) -> f32 {
        let sn = steps()[step];
        let coef = &sup[((step * d.supports + s) * N + usize::from(sn.nodes[i])) * N..][..N];
        (0..sn.count as usize).fold(0.0f32, |acc, j| {
            let (a, b) = (coef[usize::from(sn.nodes[j])], h[(sn.start as usize + j) * d.ld_h + ch]);
            if fused {
                a.mul_add(b, acc)
            } else {
                a * b + acc
            }
        })
    }

    /// The diffusion against its definition, bit for bit, for widths of one vector, of pairs,
    /// and with partial vectors, on every instruction set.
    #[test]
    fn diffuse_matches_the_definition() {
        let steps = steps();
        let rows: usize = steps.iter().map(|s| s.count as usize).sum();
        let sup: Vec<f32> =
            (0..steps.len() * SUPPORTS * N * N).map(|i| ((i * 7919) % 101) as f32 / 50.0 - 1.0).collect();
        for isa in Isa::ALL.into_iter().filter(|i| i.is_supported()) {
            let fused = rounds_once(isa);
            for c in [3, 8, 12, 16, 32, 40, 70] {
                let (ld_h, ld_out) = (c + 1, SUPPORTS * c + 3);
                let h: Vec<f32> =
                    (0..rows * ld_h).map(|i| ((i * 104_729) % 97) as f32 / 48.0 - 1.0).collect();
                let mut out = vec![f32::NAN; rows * ld_out];
                let (sup_ptr, nodes, out_ptr) = (sup.as_ptr(), steps.as_ptr(), out.as_mut_ptr());
                let d = DiffuseArgs {
                    steps: steps.len(),
                    supports: SUPPORTS,
                    sup: sup_ptr,
                    nodes,
                    h: h.as_ptr(),
                    ld_h,
                    c,
                    out: out_ptr,
                    ld_out,
                };
                // SAFETY: buffers of exactly the described shapes.
                unsafe { isa.diffuse(&d) };
                for (step, sn) in steps.iter().enumerate() {
                    for i in 0..sn.count as usize {
                        for (s, ch) in (0..SUPPORTS).flat_map(|s| (0..c).map(move |ch| (s, ch))) {
                            let got = out[(sn.start as usize + i) * ld_out + s * c + ch];
                            let want = definition(&d, &sup, &h, fused, (step, i, s, ch));
                            assert_eq!(
                                got.to_bits(),
                                want.to_bits(),
                                "{isa} c={c} step {step} row {i} support {s} ch {ch}"
                            );
                        }
                    }
                }
            }
        }
    }

    /// The time map against its definition, bit for bit (the bias, then FMAs over k
    /// ascending), with X's rows split across its two blocks at every place (none in the second,
    /// none in the first) and widths of whole tiles, single vectors and partial ones.
    #[test]
    fn lmul_matches_the_definition() {
        let (m, k, ld_x) = (7, 11, 80);
        let w: Vec<f32> = (0..m * k).map(|i| ((i * 7919) % 101) as f32 / 50.0 - 1.0).collect();
        let bias: Vec<f32> = (0..m).map(|i| i as f32 * 0.1 - 0.3).collect();
        let x: Vec<f32> = (0..2 * k * ld_x).map(|i| ((i * 104_729) % 97) as f32 / 48.0 - 1.0).collect();
        for isa in Isa::ALL.into_iter().filter(|i| i.is_supported()) {
            let fused = rounds_once(isa);
            for (k1, width) in [(4, 64), (0, 70), (11, 13), (5, 8), (3, 3), (6, 40)] {
                let x2 = k * ld_x;
                let ld_out = width + 5;
                let mut out = vec![f32::NAN; m * ld_out];
                let (w_ptr, b_ptr, x_ptr, out_ptr) =
                    (w.as_ptr(), bias.as_ptr(), x.as_ptr(), out.as_mut_ptr());
                // SAFETY: x2 points k rows into x, which holds 2k rows of ld_x >= width.
                let x2_ptr = unsafe { x_ptr.add(x2) };
                let a = LmulArgs {
                    m,
                    k,
                    w: w_ptr,
                    bias: b_ptr,
                    x1: x_ptr,
                    k1,
                    x2: x2_ptr,
                    ld_x,
                    width,
                    out: out_ptr,
                    ld_out,
                };
                // SAFETY: buffers of exactly the described shapes.
                unsafe { isa.lmul(&a) };
                for (i, c) in (0..m).flat_map(|i| (0..width).map(move |c| (i, c))) {
                    let row = |kk: usize| if kk < k1 { kk * ld_x } else { x2 + (kk - k1) * ld_x };
                    let want = (0..k).fold(bias[i], |acc, kk| {
                        let (p, q) = (w[i * k + kk], x[row(kk) + c]);
                        if fused {
                            p.mul_add(q, acc)
                        } else {
                            p * q + acc
                        }
                    });
                    let got = out[i * ld_out + c];
                    assert_eq!(got.to_bits(), want.to_bits(), "{isa} k1={k1} width={width} [{i},{c}]");
                }
            }
        }
    }
}
