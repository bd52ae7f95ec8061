//! The vector vocabulary every kernel is written in, with one implementation per instruction set:
//! AVX-512 (16 lanes), AVX2 + FMA (8 lanes) and a portable one (plain arrays of 8 lanes that the
//! compiler vectorises for whatever the target has).
//!
//! Kernels are generic over [`Simd`] and `#[inline(always)]`; each instruction set instantiates
//! them inside one `#[target_feature]` entry point (see `kernels.rs`), so the intrinsics inline
//! into code compiled for that instruction set.

// Every method is a thin unsafe wrapper around intrinsics or pointer accesses whose contract is
// the trait's: an unsafe block per call would only repeat it.
#![allow(unsafe_op_in_unsafe_fn)]

/// Lanes of one vector register (or its portable stand-in).
pub(crate) trait Simd: Copy {
    type V: Copy;
    const LANES: usize;

    /// # Safety
    /// Every method: the CPU supports the instruction set, pointers are valid for `LANES`
    /// floats (or `n` for the partial forms).
    unsafe fn splat(x: f32) -> Self::V;
    unsafe fn load(p: *const f32) -> Self::V;
    unsafe fn store(p: *mut f32, v: Self::V);
    /// Loads the first `n < LANES` floats, the rest are zero.
    unsafe fn load_partial(p: *const f32, n: usize) -> Self::V;
    /// Stores the first `n < LANES` lanes.
    unsafe fn store_partial(p: *mut f32, v: Self::V, n: usize);
    /// `a * b + c`.
    unsafe fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    unsafe fn add(a: Self::V, b: Self::V) -> Self::V;
    unsafe fn sub(a: Self::V, b: Self::V) -> Self::V;
    unsafe fn mul(a: Self::V, b: Self::V) -> Self::V;
    unsafe fn div(a: Self::V, b: Self::V) -> Self::V;
    unsafe fn max(a: Self::V, b: Self::V) -> Self::V;
    unsafe fn min(a: Self::V, b: Self::V) -> Self::V;
    /// Round to nearest, ties to even.
    unsafe fn round(a: Self::V) -> Self::V;
    /// 2^n for integral `n` in [-126, 127].
    unsafe fn pow2i(n: Self::V) -> Self::V;

    /// `p * 2^n` for integral `n` in [-126, 128], where the product is a normal float: in two
    /// halves, so that n = 128 (e^x near x = 88.4) does not overflow the exponent field.
    #[inline(always)]
    unsafe fn scale_pow2(p: Self::V, n: Self::V) -> Self::V {
        let half = Self::round(Self::mul(n, Self::splat(0.5)));
        Self::mul(Self::mul(p, Self::pow2i(half)), Self::pow2i(Self::sub(n, half)))
    }

    #[inline(always)]
    unsafe fn zero() -> Self::V {
        Self::splat(0.0)
    }

    /// Loads `n` floats (`n <= LANES`), zero-filling the rest.
    #[inline(always)]
    unsafe fn load_n(p: *const f32, n: usize) -> Self::V {
        if n >= Self::LANES {
            Self::load(p)
        } else {
            Self::load_partial(p, n)
        }
    }

    /// Stores `n` lanes (`n <= LANES`).
    #[inline(always)]
    unsafe fn store_n(p: *mut f32, v: Self::V, n: usize) {
        if n >= Self::LANES {
            Self::store(p, v)
        } else {
            Self::store_partial(p, v, n)
        }
    }

    /// e^x (Cephes' expf: range reduction by ln 2, degree-5 polynomial; about 1 ulp).
    #[inline(always)]
    unsafe fn exp(x: Self::V) -> Self::V {
        let x = Self::min(Self::max(x, Self::splat(-87.3)), Self::splat(88.37));
        let (p, n) = Self::exp_reduced(x);
        Self::scale_pow2(p, n)
    }

    /// `(p, n)` with e^x = p 2^n, n = round(x / ln 2).
    // The constants as Cephes publishes them.
    #[allow(clippy::excessive_precision)]
    #[inline(always)]
    unsafe fn exp_reduced(x: Self::V) -> (Self::V, Self::V) {
        let n = Self::round(Self::mul(x, Self::splat(std::f32::consts::LOG2_E)));
        let r = Self::fma(n, Self::splat(-0.693_359_375), x);
        let r = Self::fma(n, Self::splat(2.121_944_4e-4), r);
        let mut p = Self::splat(1.987_569_1e-4);
        p = Self::fma(p, r, Self::splat(1.398_199_9e-3));
        p = Self::fma(p, r, Self::splat(8.333_452e-3));
        p = Self::fma(p, r, Self::splat(4.166_579_6e-2));
        p = Self::fma(p, r, Self::splat(1.666_666_5e-1));
        p = Self::fma(p, r, Self::splat(5.000_000_1e-1));
        (Self::fma(p, Self::mul(r, r), Self::add(r, Self::splat(1.0))), n)
    }

    /// 1 / (1 + e^-x), the same formula as candle's sigmoid, with e^-x taken on [-17.5, 17.5]
    /// only: there 2^n is one exponent field, and outside it the sigmoid is within 2.6e-8 (a
    /// fifth of an ulp of 1) of 0 or 1.
    #[inline(always)]
    unsafe fn sigmoid(x: Self::V) -> Self::V {
        let t = Self::min(Self::max(Self::sub(Self::zero(), x), Self::splat(-17.5)), Self::splat(17.5));
        let (p, n) = Self::exp_reduced(t);
        Self::recip(Self::add(Self::splat(1.0), Self::mul(p, Self::pow2i(n))))
    }

    /// `1 / x` for `x >= 1`, as exact as a division.
    #[inline(always)]
    unsafe fn recip(x: Self::V) -> Self::V {
        Self::div(Self::splat(1.0), x)
    }

    /// tanh(x) = 2 sigmoid(2x) - 1, the model's `fast_tanh`.
    #[inline(always)]
    unsafe fn tanh(x: Self::V) -> Self::V {
        let s = Self::sigmoid(Self::add(x, x));
        Self::sub(Self::add(s, s), Self::splat(1.0))
    }

    #[inline(always)]
    unsafe fn relu(x: Self::V) -> Self::V {
        Self::max(x, Self::zero())
    }
}

/// Plain arrays: correct everywhere, vectorised by the compiler for the build target.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Portable;

const PL: usize = 8;

impl Simd for Portable {
    type V = [f32; PL];
    const LANES: usize = PL;

    #[inline(always)]
    unsafe fn splat(x: f32) -> Self::V {
        [x; PL]
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> Self::V {
        // SAFETY: the caller guarantees PL readable floats.
        unsafe { std::ptr::read_unaligned(p.cast::<[f32; PL]>()) }
    }
    #[inline(always)]
    unsafe fn store(p: *mut f32, v: Self::V) {
        // SAFETY: the caller guarantees PL writable floats.
        unsafe { std::ptr::write_unaligned(p.cast::<[f32; PL]>(), v) }
    }
    #[inline(always)]
    unsafe fn load_partial(p: *const f32, n: usize) -> Self::V {
        let mut v = [0.0; PL];
        for (i, x) in v.iter_mut().enumerate().take(n) {
            // SAFETY: i < n readable floats.
            *x = unsafe { *p.add(i) };
        }
        v
    }
    #[inline(always)]
    unsafe fn store_partial(p: *mut f32, v: Self::V, n: usize) {
        for (i, x) in v.iter().enumerate().take(n) {
            // SAFETY: i < n writable floats.
            unsafe { *p.add(i) = *x };
        }
    }
    #[inline(always)]
    unsafe fn fma(a: Self::V, b: Self::V, c: Self::V) -> Self::V {
        // A fused multiply-add where the build target has one in hardware (aarch64, x86-64 v3+);
        // elsewhere `mul_add` would be a slow libm call, so the product is rounded twice.
        if cfg!(any(target_feature = "fma", target_arch = "aarch64")) {
            std::array::from_fn(|i| a[i].mul_add(b[i], c[i]))
        } else {
            std::array::from_fn(|i| a[i] * b[i] + c[i])
        }
    }
    #[inline(always)]
    unsafe fn add(a: Self::V, b: Self::V) -> Self::V {
        std::array::from_fn(|i| a[i] + b[i])
    }
    #[inline(always)]
    unsafe fn sub(a: Self::V, b: Self::V) -> Self::V {
        std::array::from_fn(|i| a[i] - b[i])
    }
    #[inline(always)]
    unsafe fn mul(a: Self::V, b: Self::V) -> Self::V {
        std::array::from_fn(|i| a[i] * b[i])
    }
    #[inline(always)]
    unsafe fn div(a: Self::V, b: Self::V) -> Self::V {
        std::array::from_fn(|i| a[i] / b[i])
    }
    #[inline(always)]
    unsafe fn max(a: Self::V, b: Self::V) -> Self::V {
        std::array::from_fn(|i| if a[i] > b[i] { a[i] } else { b[i] })
    }
    #[inline(always)]
    unsafe fn min(a: Self::V, b: Self::V) -> Self::V {
        std::array::from_fn(|i| if a[i] < b[i] { a[i] } else { b[i] })
    }
    #[inline(always)]
    unsafe fn round(a: Self::V) -> Self::V {
        a.map(f32::round_ties_even)
    }
    #[inline(always)]
    unsafe fn pow2i(n: Self::V) -> Self::V {
        n.map(|v| f32::from_bits(((v as i32 + 127) as u32) << 23))
    }
}

#[cfg(target_arch = "x86_64")]
pub(crate) use x86::{Avx2, Avx512, Avx512Emulated};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;

    use super::Simd;

    /// AVX-512F (16 lanes). Only used inside `#[target_feature(enable = "avx512f")]` code.
    #[derive(Debug, Clone, Copy)]
    pub(crate) struct Avx512;

    // SAFETY (every method below): the caller guarantees AVX-512F and valid pointers.
    impl Simd for Avx512 {
        type V = __m512;
        const LANES: usize = 16;

        #[inline(always)]
        unsafe fn splat(x: f32) -> __m512 {
            unsafe { _mm512_set1_ps(x) }
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> __m512 {
            unsafe { _mm512_loadu_ps(p) }
        }
        #[inline(always)]
        unsafe fn store(p: *mut f32, v: __m512) {
            unsafe { _mm512_storeu_ps(p, v) }
        }
        #[inline(always)]
        unsafe fn load_partial(p: *const f32, n: usize) -> __m512 {
            unsafe { _mm512_maskz_loadu_ps(((1u32 << n) - 1) as u16, p) }
        }
        #[inline(always)]
        unsafe fn store_partial(p: *mut f32, v: __m512, n: usize) {
            unsafe { _mm512_mask_storeu_ps(p, ((1u32 << n) - 1) as u16, v) }
        }
        #[inline(always)]
        unsafe fn fma(a: __m512, b: __m512, c: __m512) -> __m512 {
            unsafe { _mm512_fmadd_ps(a, b, c) }
        }
        #[inline(always)]
        unsafe fn add(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_add_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn sub(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_sub_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn mul(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_mul_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn div(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_div_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn max(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_max_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn min(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_min_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn round(a: __m512) -> __m512 {
            unsafe { _mm512_roundscale_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(a) }
        }
        #[inline(always)]
        unsafe fn pow2i(n: __m512) -> __m512 {
            unsafe {
                let i = _mm512_add_epi32(_mm512_cvtps_epi32(n), _mm512_set1_epi32(127));
                _mm512_castsi512_ps(_mm512_slli_epi32::<23>(i))
            }
        }
        /// One `vscalefps`: exact for the normal products `exp` makes, as the two halves are.
        #[inline(always)]
        unsafe fn scale_pow2(p: __m512, n: __m512) -> __m512 {
            unsafe { _mm512_scalef_ps(p, n) }
        }
    }

    /// AVX-512's arithmetic on pairs of AVX2 vectors, for [`crate::Isa::Avx512Emulated`]: 16
    /// lanes, and every operation [`Avx512`] uses rounds the same (IEEE add, mul, div, fused
    /// multiply-add; exact min, max, round and powers of two), so the kernels compute the same
    /// bits as on AVX-512. Only used inside `avx2,fma` code.
    #[derive(Debug, Clone, Copy)]
    pub(crate) struct Avx512Emulated;

    /// The methods `$op(V, ...) -> V` that apply [`Avx2`]'s to each half.
    macro_rules! on_halves {
        ($($op:ident($($v:ident),*)),*) => {
            $(
                #[inline(always)]
                unsafe fn $op($($v: Self::V),*) -> Self::V {
                    unsafe { [Avx2::$op($($v[0]),*), Avx2::$op($($v[1]),*)] }
                }
            )*
        };
    }

    // SAFETY (every method below): the caller guarantees AVX2 + FMA and valid pointers.
    impl Simd for Avx512Emulated {
        type V = [__m256; 2];
        const LANES: usize = 16;

        #[inline(always)]
        unsafe fn splat(x: f32) -> Self::V {
            unsafe { [Avx2::splat(x); 2] }
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> Self::V {
            unsafe { [Avx2::load(p), Avx2::load(p.add(8))] }
        }
        #[inline(always)]
        unsafe fn store(p: *mut f32, v: Self::V) {
            unsafe {
                Avx2::store(p, v[0]);
                Avx2::store(p.add(8), v[1]);
            }
        }
        #[inline(always)]
        unsafe fn load_partial(p: *const f32, n: usize) -> Self::V {
            unsafe {
                if n < 8 {
                    [Avx2::load_partial(p, n), Avx2::zero()]
                } else {
                    [Avx2::load(p), Avx2::load_partial(p.add(8), n - 8)]
                }
            }
        }
        #[inline(always)]
        unsafe fn store_partial(p: *mut f32, v: Self::V, n: usize) {
            unsafe {
                if n < 8 {
                    Avx2::store_partial(p, v[0], n);
                } else {
                    Avx2::store(p, v[0]);
                    Avx2::store_partial(p.add(8), v[1], n - 8);
                }
            }
        }
        on_halves!(
            fma(a, b, c),
            add(a, b),
            sub(a, b),
            mul(a, b),
            div(a, b),
            max(a, b),
            min(a, b),
            round(a),
            pow2i(a)
        );
    }

    /// AVX2 + FMA (8 lanes). Only used inside `#[target_feature(enable = "avx2,fma")]` code.
    #[derive(Debug, Clone, Copy)]
    pub(crate) struct Avx2;

    #[inline(always)]
    unsafe fn mask8(n: usize) -> __m256i {
        let idx = unsafe { _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7) };
        unsafe { _mm256_cmpgt_epi32(_mm256_set1_epi32(n as i32), idx) }
    }

    // SAFETY (every method below): the caller guarantees AVX2 + FMA and valid pointers.
    impl Simd for Avx2 {
        type V = __m256;
        const LANES: usize = 8;

        #[inline(always)]
        unsafe fn splat(x: f32) -> __m256 {
            unsafe { _mm256_set1_ps(x) }
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> __m256 {
            unsafe { _mm256_loadu_ps(p) }
        }
        #[inline(always)]
        unsafe fn store(p: *mut f32, v: __m256) {
            unsafe { _mm256_storeu_ps(p, v) }
        }
        #[inline(always)]
        unsafe fn load_partial(p: *const f32, n: usize) -> __m256 {
            unsafe { _mm256_maskload_ps(p, mask8(n)) }
        }
        #[inline(always)]
        unsafe fn store_partial(p: *mut f32, v: __m256, n: usize) {
            unsafe { _mm256_maskstore_ps(p, mask8(n), v) }
        }
        #[inline(always)]
        unsafe fn fma(a: __m256, b: __m256, c: __m256) -> __m256 {
            unsafe { _mm256_fmadd_ps(a, b, c) }
        }
        #[inline(always)]
        unsafe fn add(a: __m256, b: __m256) -> __m256 {
            unsafe { _mm256_add_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn sub(a: __m256, b: __m256) -> __m256 {
            unsafe { _mm256_sub_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn mul(a: __m256, b: __m256) -> __m256 {
            unsafe { _mm256_mul_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn div(a: __m256, b: __m256) -> __m256 {
            unsafe { _mm256_div_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn max(a: __m256, b: __m256) -> __m256 {
            unsafe { _mm256_max_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn min(a: __m256, b: __m256) -> __m256 {
            unsafe { _mm256_min_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn round(a: __m256) -> __m256 {
            unsafe { _mm256_round_ps::<{ _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC }>(a) }
        }
        #[inline(always)]
        unsafe fn pow2i(n: __m256) -> __m256 {
            unsafe {
                let i = _mm256_add_epi32(_mm256_cvtps_epi32(n), _mm256_set1_epi32(127));
                _mm256_castsi256_ps(_mm256_slli_epi32::<23>(i))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The largest error of `f` against the f64 function `want` on `xs` (relative or absolute).
    #[inline(always)]
    unsafe fn worst<S: Simd>(
        xs: &[f32],
        f: impl Fn(S::V) -> S::V,
        want: impl Fn(f64) -> f64,
        rel: bool,
    ) -> f64 {
        let mut worst = 0f64;
        let mut out = vec![0f32; S::LANES];
        for chunk in xs.chunks(S::LANES) {
            // SAFETY: `out` holds LANES floats, `chunk` at most LANES.
            unsafe { S::store(out.as_mut_ptr(), f(S::load_n(chunk.as_ptr(), chunk.len()))) };
            for (x, y) in chunk.iter().zip(&out) {
                let w = want(f64::from(*x));
                let e = (f64::from(*y) - w).abs();
                worst = worst.max(if rel { e / w } else { e });
            }
        }
        worst
    }

    fn grid(lo: f32, hi: f32, n: usize) -> Vec<f32> {
        (0..=n).map(|i| lo + (hi - lo) * i as f32 / n as f32).chain([lo, hi, 0.0]).collect()
    }

    /// The largest relative error of `S::exp` over [-87.3, 88.37] (both ends included) against
    /// f64's exp, and the largest absolute error of `S::sigmoid` over [-120, 120].
    #[inline(always)]
    unsafe fn worst_exp_sigmoid<S: Simd>() -> (f64, f64) {
        let (lo, hi) = (-87.3f32, 88.37f32);
        // SAFETY: forwarded from the caller.
        unsafe {
            let exp = worst::<S>(
                &grid(lo, hi, 200_000),
                |v| S::exp(v),
                |x| x.clamp(lo.into(), hi.into()).exp(),
                true,
            );
            let sig = worst::<S>(
                &grid(-120.0, 120.0, 200_000),
                |v| S::sigmoid(v),
                |x| 1.0 / (1.0 + (-x).exp()),
                false,
            );
            (exp, sig)
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn worst_avx512() -> (f64, f64) {
        unsafe { worst_exp_sigmoid::<Avx512>() }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn worst_avx2() -> (f64, f64) {
        unsafe { worst_exp_sigmoid::<Avx2>() }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn worst_avx512_emulated() -> (f64, f64) {
        unsafe { worst_exp_sigmoid::<Avx512Emulated>() }
    }

    /// Every instruction set's exp is within 2 f32 ulps (2.4e-7 relative) of the true value on
    /// the whole clamped range, the ends included (where 2^n needs n = 128); its sigmoid within 2
    /// ulps of 1 absolute.
    #[test]
    fn exp_and_sigmoid_are_within_two_ulps_everywhere() {
        let tol = 2.0 * f64::from(f32::EPSILON);
        let check = |isa: &str, (exp, sig): (f64, f64)| {
            assert!(exp <= tol, "{isa} exp: {exp}");
            assert!(sig <= tol, "{isa} sigmoid: {sig}");
        };
        // SAFETY: plain Rust.
        check("portable", unsafe { worst_exp_sigmoid::<Portable>() });
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the feature is present.
                check("avx512", unsafe { worst_avx512() });
            }
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                // SAFETY: the features are present.
                check("avx2", unsafe { worst_avx2() });
                // SAFETY: as above.
                check("avx512 (emulated)", unsafe { worst_avx512_emulated() });
            }
        }
    }
}
