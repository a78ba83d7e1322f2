//! The Gaussian blur of the objective crop (reference section 8.4, D10).

use crate::ActiveError;

/// Taps of the reference kernel (11 on each axis).
pub const BLUR_TAPS: usize = 11;
/// Standard deviation of the reference kernel, cells (10.5 on both axes).
pub const BLUR_SIGMA: f64 = 10.5;
/// Zero padding of the reference blur (`BLUR_TAPS / 2` = 5, same-size output).
pub const BLUR_PADDING: usize = BLUR_TAPS / 2;

/// The `n` taps of a normalised 1-D Gaussian of standard deviation `sigma`
/// (cells), sampled at offsets `i - (n - 1) / 2` from the centre and
/// divided by their sum. `gaussian_taps(11, 10.5)` is the reference kernel,
/// almost a box filter: 0.0849 at the ends, 0.0951 in the centre.
///
/// Returns an empty vector for `n = 0`.
///
/// # Panics
/// If `sigma` is not a finite number `> 0`.
pub fn gaussian_taps(n: usize, sigma: f64) -> Vec<f32> {
    assert!(
        sigma.is_finite() && sigma > 0.0,
        "gaussian_taps: sigma {sigma} must be a finite number > 0"
    );
    let centre = (n as f64 - 1.0) / 2.0;
    let raw: Vec<f64> = (0..n)
        .map(|i| {
            let x = i as f64 - centre;
            (-x * x / (2.0 * sigma * sigma)).exp()
        })
        .collect();
    let sum: f64 = raw.iter().sum();
    raw.iter().map(|v| (v / sum) as f32).collect()
}

/// The reference blur of a `size x size` crop (row-major): the separable
/// 11 x 11 Gaussian of sigma 10.5 with zero padding 5, so the output has the
/// input's size and cells within 5 of the border are damped (they average
/// in zeros from outside the crop).
pub fn blur(u: &[f32], size: usize) -> Result<Vec<f32>, ActiveError> {
    blur_with_taps(u, size, &gaussian_taps(BLUR_TAPS, BLUR_SIGMA))
}

/// A separable same-size blur of a `size x size` crop with the 1-D `taps`
/// (odd count `k`, applied along rows then columns, zero padding `k / 2`).
/// `out(r, c) = sum_(i, j) taps[i] * taps[j] * u(r + i - k/2, c + j - k/2)`,
/// with `u = 0` outside the crop. Sums run in `f64`.
pub fn blur_with_taps(u: &[f32], size: usize, taps: &[f32]) -> Result<Vec<f32>, ActiveError> {
    if taps.len().is_multiple_of(2) {
        return Err(ActiveError::Taps { len: taps.len() });
    }
    if u.len() != size * size {
        return Err(ActiveError::GridShape {
            what: "blur input",
            got: u.len(),
            rows: size,
            cols: size,
            expected: size * size,
        });
    }
    let half = (taps.len() / 2) as i64;
    let n = size as i64;
    // Horizontal pass.
    let mut tmp = vec![0.0f64; size * size];
    for r in 0..size {
        let row = &u[r * size..(r + 1) * size];
        for c in 0..n {
            let mut acc = 0.0f64;
            for (k, &t) in taps.iter().enumerate() {
                let cc = c + k as i64 - half;
                if (0..n).contains(&cc) {
                    acc += t as f64 * row[cc as usize] as f64;
                }
            }
            tmp[r * size + c as usize] = acc;
        }
    }
    // Vertical pass.
    let mut out = vec![0.0f32; size * size];
    for r in 0..n {
        for c in 0..size {
            let mut acc = 0.0f64;
            for (k, &t) in taps.iter().enumerate() {
                let rr = r + k as i64 - half;
                if (0..n).contains(&rr) {
                    acc += t as f64 * tmp[rr as usize * size + c];
                }
            }
            out[r as usize * size + c] = acc as f32;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The 1-D taps listed in the reference, section 8.4 (4 decimals).
    const REFERENCE_TAPS: [f64; 11] = [
        0.0849, 0.0884, 0.0912, 0.0933, 0.0946, 0.0951, 0.0946, 0.0933, 0.0912, 0.0884, 0.0849,
    ];

    #[test]
    fn taps_match_the_reference_list() {
        let taps = gaussian_taps(BLUR_TAPS, BLUR_SIGMA);
        assert_eq!(taps.len(), 11);
        for (i, (&t, &r)) in taps.iter().zip(REFERENCE_TAPS.iter()).enumerate() {
            assert!((t as f64 - r).abs() < 5e-5, "tap {i}: {t} vs {r}");
        }
        let sum: f32 = taps.iter().sum();
        assert!((sum - 1.0).abs() < 1e-6, "normalised: {sum}");
    }

    #[test]
    fn taps_of_small_kernels_by_hand() {
        // n = 3, sigma = 1: weights exp(-1/2), 1, exp(-1/2) over their sum.
        let e = (-0.5f64).exp();
        let s = 1.0 + 2.0 * e;
        let t = gaussian_taps(3, 1.0);
        assert!((t[0] as f64 - e / s).abs() < 1e-7);
        assert!((t[1] as f64 - 1.0 / s).abs() < 1e-7);
        assert_eq!(t[0], t[2]);
        // Even counts are centred between the middle taps.
        let t = gaussian_taps(2, 1.0);
        assert_eq!(t, vec![0.5, 0.5]);
        assert!(gaussian_taps(0, 1.0).is_empty());
    }

    #[test]
    fn a_centred_delta_gives_the_outer_product_of_the_taps() {
        let size = 15;
        let mut u = vec![0.0f32; size * size];
        u[7 * size + 7] = 1.0;
        let out = blur(&u, size).unwrap();
        let taps = gaussian_taps(BLUR_TAPS, BLUR_SIGMA);
        for r in 0..size {
            for c in 0..size {
                let (dr, dc) = (r as i64 - 7, c as i64 - 7);
                let expected = if dr.abs() <= 5 && dc.abs() <= 5 {
                    taps[(dr + 5) as usize] as f64 * taps[(dc + 5) as usize] as f64
                } else {
                    0.0
                };
                let got = out[r * size + c] as f64;
                assert!(
                    (got - expected).abs() < 1e-7,
                    "({r}, {c}): {got} vs {expected}"
                );
            }
        }
        // The centre by hand from the listed taps: 0.0951^2 = 0.00904.
        assert!((out[7 * size + 7] - 0.009_044).abs() < 1e-5);
    }

    #[test]
    fn a_constant_crop_is_damped_near_the_border_as_zero_padding_says() {
        let size = 16;
        let u = vec![1.0f32; size * size];
        let out = blur(&u, size).unwrap();
        // Along one axis a cell at distance d < 5 from the border keeps the
        // taps 5 - d ..= 10 inside the crop (the others read padding zeros):
        //   d = 0: 0.0951 + 0.0946 + 0.0933 + 0.0912 + 0.0884 + 0.0849 = 0.5475
        //   d = 1: 0.5475 + 0.0946 = 0.6421
        //   d = 4: 0.0884 + ... + 0.0849 = 0.9150 (the listed taps sum to 0.9999)
        // and the 2-D value is the product of the two axes.
        let kept = |d: usize| -> f64 {
            if d >= 5 {
                1.0
            } else {
                REFERENCE_TAPS[5 - d..].iter().sum()
            }
        };
        assert!((kept(0) - 0.5475).abs() < 1e-9);
        assert!((kept(1) - 0.6421).abs() < 1e-9);
        assert!((kept(4) - 0.9150).abs() < 1e-9);
        for r in 0..size {
            for c in 0..size {
                let dr = r.min(size - 1 - r);
                let dc = c.min(size - 1 - c);
                let expected = kept(dr) * kept(dc);
                let got = out[r * size + c] as f64;
                assert!(
                    (got - expected).abs() < 3e-4,
                    "({r}, {c}): {got} vs {expected}"
                );
            }
        }
        // The corner by hand: 0.5475^2 = 0.29976; the interior is untouched.
        assert!((out[0] as f64 - 0.29976).abs() < 3e-4, "{}", out[0]);
        assert!((out[8 * size + 8] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn custom_taps_and_errors() {
        // A 3-tap box [1, 1, 1] on a 3 x 3 ramp: the centre sums all nine.
        let u: Vec<f32> = (1..=9).map(|v| v as f32).collect();
        let out = blur_with_taps(&u, 3, &[1.0, 1.0, 1.0]).unwrap();
        assert_eq!(out[4], 45.0);
        // Corner (0, 0): cells (0..2) x (0..2) = 1 + 2 + 4 + 5.
        assert_eq!(out[0], 12.0);
        assert_eq!(
            blur_with_taps(&u, 3, &[0.5, 0.5]),
            Err(ActiveError::Taps { len: 2 })
        );
        let err = blur(&u, 4).unwrap_err();
        assert!(
            err.to_string().contains("9 values, expected 4 x 4 = 16"),
            "{err}"
        );
    }
}
