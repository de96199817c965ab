//! The instruction set of the vector path, picked at run time, and the
//! `target_feature` entry points that monomorphise the kernel for it (no closures
//! inside them: they would lose FMA).

use super::*;

/// The instruction set the vector path is compiled for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// Portable baseline, bundles of 2.
    Baseline,
    /// AVX2, bundles of 4.
    Avx2,
    /// AVX-512F, bundles of 8. Compiled only with the crate's `avx512` feature (off by
    /// default: never the default path, and a third of the crate's compile time);
    /// without it [`Isa::is_supported`] is false for it.
    Avx512,
}

impl Isa {
    /// The instruction set the solvers use by default: AVX2 with FMA where present.
    /// AVX-512 is not the default: on the reference machine (docs/performance.md) its
    /// 64-byte unaligned accesses of the odd sweep, each splitting a cache line, make it
    /// ~15% slower than AVX2.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Isa::Avx2;
            }
        }
        Isa::Baseline
    }

    /// Whether this processor can run `self`.
    pub fn is_supported(self) -> bool {
        match self {
            Isa::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[cfg(all(target_arch = "x86_64", feature = "avx512"))]
            Isa::Avx512 => {
                std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("fma")
            }
            #[allow(unreachable_patterns)]
            _ => false,
        }
    }
}

#[cfg(all(target_arch = "x86_64", feature = "avx512"))]
#[target_feature(enable = "avx512f,avx2,fma")]
pub(crate) unsafe fn plane_avx512(
    s: &Sweep<'_>,
    z: usize,
    even: bool,
    forced: bool,
    psm: Option<(&PlaneCells, PlanePsm)>,
) {
    // SAFETY: forwarded.
    unsafe { plane_dispatch::<8, true>(s, z, even, forced, psm) }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn plane_avx2(
    s: &Sweep<'_>,
    z: usize,
    even: bool,
    forced: bool,
    psm: Option<(&PlaneCells, PlanePsm)>,
) {
    // SAFETY: forwarded.
    unsafe { plane_dispatch::<4, true>(s, z, even, forced, psm) }
}

#[inline(always)]
pub(crate) unsafe fn plane_dispatch<const N: usize, const FUSED: bool>(
    s: &Sweep<'_>,
    z: usize,
    even: bool,
    forced: bool,
    psm: Option<(&PlaneCells, PlanePsm)>,
) {
    // SAFETY: forwarded.
    unsafe {
        match (even, forced, psm.is_some()) {
            (true, false, false) => plane_kernel::<N, true, false, FUSED, false>(s, z, psm),
            (true, true, false) => plane_kernel::<N, true, true, FUSED, false>(s, z, psm),
            (false, false, false) => plane_kernel::<N, false, false, FUSED, false>(s, z, psm),
            (false, true, false) => plane_kernel::<N, false, true, FUSED, false>(s, z, psm),
            (true, false, true) => plane_kernel::<N, true, false, FUSED, true>(s, z, psm),
            (true, true, true) => plane_kernel::<N, true, true, FUSED, true>(s, z, psm),
            (false, false, true) => plane_kernel::<N, false, false, FUSED, true>(s, z, psm),
            (false, true, true) => plane_kernel::<N, false, true, FUSED, true>(s, z, psm),
        }
    }
}
