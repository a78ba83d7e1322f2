//! Hot loops compiled twice: for the x86-64 baseline (SSE2) and for AVX2,
//! chosen at run time ([`avx2_dispatch!`]). The AVX2 copy does the same
//! operations in the same order on wider lanes; the compiler never fuses a
//! multiply and an add on its own (no fast-math in Rust), so both copies
//! give the same bits, which the callers' tests check against their scalar
//! formulas on whichever copy the machine runs.

/// Defines `fn NAME(args) -> R` that runs `ANY(args)`, compiled with AVX2
/// enabled when the CPU has it (checked once per call, a cached atomic
/// load), and as it is otherwise. `ANY` should be `#[inline(always)]`, so
/// that its body is compiled inside the AVX2 copy.
///
/// ```
/// #[inline(always)]
/// fn sum_any(x: &[f32]) -> f32 {
///     x.iter().sum()
/// }
/// l2m_core::avx2_dispatch!(
///     /// The sum.
///     pub fn sum(x: &[f32]) -> f32 => sum_any
/// );
/// assert_eq!(sum(&[1.0, 2.0]), 3.0);
/// ```
#[macro_export]
macro_rules! avx2_dispatch {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? => $any:path) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                fn avx2($($arg: $ty),*) $(-> $ret)? {
                    $any($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx2") {
                    #[allow(unsafe_code)]
                    // SAFETY: the CPU has AVX2, checked just above.
                    return unsafe { avx2($($arg),*) };
                }
            }
            $any($($arg),*)
        }
    };
}
