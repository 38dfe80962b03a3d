//! Run-time choice of the instruction set for the generic SPH neighbour loops.
//!
//! The default binary targets baseline x86-64 (two f64 per vector). The hot loops are written
//! over fixed lanes of plain arrays so that the compiler vectorises them; `dispatch!` compiles
//! such a loop a second time for AVX2 and FMA and takes that copy when the CPU has both. The
//! non-generic gravity kernels use the `multiversion` crate for the same purpose; its macro
//! does not accept generic functions, which the kernel-generic SPH loops are.
//!
//! Rust never contracts a * b + c into a fused multiply-add on its own, and the lanes are
//! added in a fixed order, so both copies give the same bits.

/// True when the CPU has AVX2 and FMA (the answer is cached by the standard library).
#[cfg(target_arch = "x86_64")]
#[inline]
pub fn has_avx2() -> bool {
    std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
}

/// Call `f` from a function compiled with AVX2 and FMA enabled, so that `f`, when it is
/// inlined (closures marked `#[inline(always)]` by `dispatch!`), is compiled for them too.
///
/// # Safety
/// The CPU must have AVX2 and FMA (`has_avx2`).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub unsafe fn on_avx2<R>(f: impl FnOnce() -> R) -> R {
    f()
}

/// Evaluate an expression (a call of an `#[inline(always)]` loop) in its AVX2 copy when the
/// CPU has AVX2 and FMA, in its baseline copy otherwise.
#[macro_export]
macro_rules! simd_dispatch {
    ($e:expr) => {{
        #[cfg(target_arch = "x86_64")]
        {
            if $crate::simd::has_avx2() {
                // SAFETY: the CPU has AVX2 and FMA, checked just above
                unsafe {
                    $crate::simd::on_avx2(
                        #[inline(always)]
                        || $e,
                    )
                }
            } else {
                $e
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            $e
        }
    }};
}
pub use simd_dispatch as dispatch;
