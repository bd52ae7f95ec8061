//! The compute kernels, generic over [`Simd`], and their per-instruction-set entry points.
//!
//! - [`Isa::gemm`] ([`gemm`]): C = epilogue(A B) with B packed once.
//! - [`Isa::gru_step`] ([`gru`]): one GRU step (eq. 29) for every sequence.
//! - [`Isa::diffuse`], [`Isa::lmul`], [`Isa::softmax_rows`] ([`maps`]): the diffusion of eq. 13,
//!   the learned time maps and the row-wise softmax.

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

mod gemm;
mod gru;
mod maps;

pub(crate) use gemm::{Epilogue, GemmArgs};
pub(crate) use gru::{GruArgs, GruPacking};
pub(crate) use maps::{DiffuseArgs, LmulArgs, StepNodes};

use crate::simd::Simd;

/// Columns per packed panel of B.
pub(crate) const NR: usize = 32;
/// Hidden units per GRU weight block (each block holds 3 * 16 interleaved columns).
pub(crate) const GRU_UNITS: usize = 16;

/// The instruction set the kernels run with, chosen once at load.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// AVX-512F (x86-64 v4).
    Avx512,
    /// AVX2 + FMA (x86-64 v3).
    Avx2,
    /// Plain Rust, vectorised by the compiler for the build target.
    Portable,
    /// The AVX-512 kernels (16 lanes, their tile shapes and GRU packing) on pairs of AVX2
    /// vectors, computing the same bits: for testing the AVX-512 path on a CPU without it.
    /// Slower than [`Isa::Avx2`] (its tiles spill); never detected.
    Avx512Emulated,
}

impl std::fmt::Display for Isa {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Avx512 => "avx512",
            Self::Avx2 => "avx2+fma",
            Self::Portable => "portable",
            Self::Avx512Emulated => "avx512 (emulated)",
        })
    }
}

impl Isa {
    /// Every instruction set, the emulation included (tests run each one the CPU supports).
    pub const ALL: [Self; 4] = [Self::Avx512, Self::Avx2, Self::Portable, Self::Avx512Emulated];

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
            Self::Avx2 | Self::Avx512Emulated => {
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
                        super::gemm::gemm_generic::<$s, $nmr, 1>(g)
                    } else {
                        super::gemm::gemm_generic::<$s, $mr, $nv>(g)
                    }
                }
            }
            $(#[$attr])*
            pub(super) unsafe fn gru_step(g: &GruArgs) {
                // SAFETY: as above.
                unsafe {
                    match $gru {
                        GruPacking::Blocks => super::gru::gru_generic::<$s, $gmr, $vg>(g),
                        GruPacking::Panels => super::gru::gru_split::<$s, $mr, $nv>(g),
                    }
                }
            }
            $(#[$attr])*
            pub(super) unsafe fn diffuse(d: &DiffuseArgs) {
                // SAFETY: as above.
                unsafe { super::maps::diffuse_generic::<$s>(d) }
            }
            $(#[$attr])*
            pub(super) unsafe fn lmul(a: &LmulArgs) {
                // SAFETY: as above.
                unsafe { super::maps::lmul_generic::<$s>(a) }
            }
            $(#[$attr])*
            pub(super) unsafe fn softmax_rows(x: *mut f32, rows: usize, width: usize, ld: usize) {
                // SAFETY: as above.
                unsafe { super::maps::softmax_rows_generic::<$s>(x, rows, width, ld) }
            }
        }
    };
}

/// AVX-512's tile shapes, for the hardware and its emulation alike.
macro_rules! avx512_entry_points {
    ($(#[$attr:meta])* $name:ident, $s:ty) => {
        entry_points!(
            $(#[$attr])* $name, $s, mr = 12, nv = 2, narrow_mr = 14, gru_mr = 8, vg = 1,
            gru = GruPacking::Blocks
        );
    };
}

#[cfg(target_arch = "x86_64")]
avx512_entry_points!(
    #[target_feature(enable = "avx512f")]
    avx512,
    crate::simd::Avx512
);
#[cfg(target_arch = "x86_64")]
avx512_entry_points!(
    #[target_feature(enable = "avx2,fma")]
    avx512_emulated,
    crate::simd::Avx512Emulated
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
                #[cfg(target_arch = "x86_64")]
                Isa::Avx512Emulated => avx512_emulated::$f($($arg),*),
                _ => portable::$f($($arg),*),
            }
        }
    };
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
