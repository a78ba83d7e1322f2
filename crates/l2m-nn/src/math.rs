//! Small numeric kernels shared by the backends' ops and the crates above
//! them (no dependencies).

/// `exp(x)` for `x <= 0` as `2^i * 2^f` with a degree-6 polynomial for
/// `2^f` on `[-1/2, 1/2]`: relative error below `2e-7 (1 + |x|)` (the f32
/// argument reduction dominates); branch-free so loops
/// vectorise. Arguments below -87 give 0 (the probability underflows in
/// f32 anyway); NaN stays NaN.
#[inline(always)]
pub fn exp_nonpositive(x: f32) -> f32 {
    let xc = x.clamp(-87.0, 0.0);
    let t = xc * std::f32::consts::LOG2_E;
    // Round to nearest so that f lies in [-0.5, 0.5], where the degree-6
    // Taylor polynomial of 2^f is accurate to about 1e-7. Adding and
    // subtracting 1.5 · 2^23 rounds |t| < 2^22 to nearest (ties to even)
    // with two additions, where `f32::round` is a libm call on the x86-64
    // baseline and keeps the loop from vectorising.
    const ROUND: f32 = 12_582_912.0;
    let shifted = t + ROUND;
    let fi = shifted - ROUND;
    let f = t - fi;
    let p = exp2_fraction(f);
    // The integer `fi` (in -126..=0) read from the bits of `shifted`, whose
    // unit in the last place is 1 there: the same value as `fi as i32`,
    // without the saturating float-to-int conversion that kept the loops
    // of callers from vectorising.
    let i = shifted.to_bits() as i32 - ROUND.to_bits() as i32;
    let scale = f32::from_bits(((i + 127).max(0) as u32) << 23);
    let v = if xc <= -87.0 { 0.0 } else { scale * p };
    if x.is_nan() { f32::NAN } else { v }
}

/// `2^f` for `f` in `[-1/2, 1/2]`: the degree-6 Taylor polynomial, accurate
/// to about 1e-7 there.
#[inline(always)]
fn exp2_fraction(f: f32) -> f32 {
    1.0 + f
        * (std::f32::consts::LN_2
            + f * (0.240_226_5
                + f * (0.055_504_11
                    + f * (0.009_618_129 + f * (0.001_333_355_8 + f * 0.000_154_035_3)))))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The formula before the integer was read from the bits (`fi as i32`).
    fn exp_nonpositive_by_conversion(x: f32) -> f32 {
        let xc = x.clamp(-87.0, 0.0);
        let t = xc * std::f32::consts::LOG2_E;
        const ROUND: f32 = 12_582_912.0;
        let fi = (t + ROUND) - ROUND;
        let f = t - fi;
        let p = exp2_fraction(f);
        let scale = f32::from_bits(((fi as i32 + 127).max(0) as u32) << 23);
        let v = if xc <= -87.0 { 0.0 } else { scale * p };
        if x.is_nan() { f32::NAN } else { v }
    }

    #[test]
    fn the_bit_read_integer_gives_the_same_exp() {
        // Every f32 from 0 down to -88 in steps of its bit pattern
        // (every 64th), plus the extremes.
        let (lo, hi) = ((-88.0f32).to_bits(), (-0.0f32).to_bits());
        let mut checked = 0u32;
        for b in (hi..=lo).step_by(64).chain([lo, hi, 0]) {
            let x = f32::from_bits(b);
            let (a, want) = (exp_nonpositive(x), exp_nonpositive_by_conversion(x));
            assert_eq!(a.to_bits(), want.to_bits(), "x = {x}");
            checked += 1;
        }
        assert!(checked > 1_000_000);
        for x in [f32::NEG_INFINITY, -1e30, f32::MIN, 0.5, 1e30] {
            assert_eq!(
                exp_nonpositive(x).to_bits(),
                exp_nonpositive_by_conversion(x).to_bits()
            );
        }
    }

    #[test]
    fn fast_exp_matches_libm() {
        let mut worst = 0.0f64;
        // Relative error down to -80; below, results approach f32's
        // subnormal range (absolute error only), and from -87 they are 0.
        for i in 0..=86_900 {
            let x = -(i as f32) * 1e-3;
            let want = (x as f64).exp();
            let got = exp_nonpositive(x) as f64;
            if x >= -80.0 {
                // The f32 argument reduction `x * log2(e)` carries an
                // absolute error of about 6e-8 |x|, so the bound grows with |x|.
                worst = worst.max(((got - want) / want).abs() / (1.0 + x.abs() as f64));
            } else {
                assert!((got - want).abs() < 1e-36, "x = {x}: {got} vs {want}");
            }
        }
        assert!(worst < 2e-7, "worst scaled relative error {worst}");
        assert_eq!(exp_nonpositive(-100.0), 0.0);
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert!(exp_nonpositive(f32::NAN).is_nan());
    }
}
