//! Run-time choice of the instruction set for the vectorised kernels.
//!
//! The hot loops are written once, as plain Rust the compiler vectorises, and compiled
//! twice: for the baseline target and, on x86-64, with AVX2 enabled. The AVX2 build is
//! used when the CPU has it. Neither build uses FMA, so both perform the same IEEE
//! operations on every element and give bit-identical results.

#[cfg(test)]
use std::cell::Cell;

#[cfg(test)]
thread_local! {
    /// Unit tests set this to exercise the baseline build on an AVX2 machine.
    pub(crate) static FORCE_BASELINE: Cell<bool> = const { Cell::new(false) };
}

/// Whether to run the AVX2 build of a kernel (always `false` off x86-64).
#[inline]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
pub(crate) fn use_avx2() -> bool {
    #[cfg(test)]
    {
        if FORCE_BASELINE.with(Cell::get) {
            return false;
        }
    }
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
