//! The complementary error function, which the Hasimoto real-space kernel needs and `std` does not
//! provide (stable). Absolute error below 1e-15 on the real line, relative error below 1e-13 where
//! erfc(x) is a normal number (x < 26.5).

/// erfc(x) = (2/√π)∫ₓ^∞ e^{−t²} dt.
///
/// For 0 ≤ x < 2 it uses erf(x) = (2/√π) e^{−x²} Σₙ 2ⁿ x^{2n+1}/(1·3···(2n+1)) (all terms positive, so
/// no cancellation inside the sum; Abramowitz & Stegun 7.1.6); for x ≥ 2 the continued fraction
/// erfc(x) = e^{−x²}/√π · 1/(x + (1/2)/(x + 1/(x + (3/2)/(x + …)))) (A&S 7.1.14), evaluated backward
/// from 10 + ⌈190/x²⌉ levels (57 at x = 2, 22 at x = 4: the depth that reaches rounding, found by
/// comparing with a 400-level evaluation); erfc(−x) = 2 − erfc(x). NaN maps to NaN.
pub fn erfc(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x < 0.0 {
        return 2.0 - erfc(-x);
    }
    let frac_2_sqrt_pi = std::f64::consts::FRAC_2_SQRT_PI;
    if x < 2.0 {
        let x2 = x * x;
        let mut term = x;
        let mut sum = x;
        let mut n = 0.0;
        while term > 1e-17 * sum {
            n += 1.0;
            term *= 2.0 * x2 / (2.0 * n + 1.0);
            sum += term;
        }
        1.0 - frac_2_sqrt_pi * (-x2).exp() * sum
    } else if x < 27.3 {
        let depth = 10 + (190.0 / (x * x)).ceil() as usize;
        let mut t = x;
        for n in (1..=depth).rev() {
            t = x + 0.5 * n as f64 / t;
        }
        0.5 * frac_2_sqrt_pi * (-x * x).exp() / t
    } else {
        // e^{−x²} underflows to zero here.
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values from a double-precision libm erfc (C99), to 17 digits.
    #[test]
    fn erfc_against_reference_values() {
        let table = [
            (0.0, 1.0),
            (0.1, 0.887_537_083_981_715_2),
            (0.5, 0.479_500_122_186_953_5),
            (1.0, 0.157_299_207_050_285_13),
            (1.5, 0.033_894_853_524_689_274),
            (2.0, 0.004_677_734_981_047_265),
            (2.5, 0.000_406_952_017_444_958_9),
            (3.0, 2.209_049_699_858_543_8e-5),
            (4.0, 1.541_725_790_028_002e-8),
            (5.0, 1.537_459_794_428_035_1e-12),
            (6.0, 2.151_973_671_249_891_6e-17),
            (8.0, 1.122_429_717_298_292_8e-29),
            (2.2, 0.001_862_846_297_981_889_4),
            (3.3, 3.057_709_796_438_165_4e-6),
            (4.7, 2.995_259_786_379_655_5e-11),
        ];
        for (x, want) in table {
            let got = erfc(x);
            assert!((got - want).abs() < 1e-15, "erfc({x}) = {got}, want {want}");
            assert!((got - want).abs() <= 1e-13 * want, "erfc({x}) relative");
            assert!((erfc(-x) - (2.0 - want)).abs() < 1e-15);
        }
        assert_eq!(erfc(30.0), 0.0);
        assert!(erfc(f64::NAN).is_nan());
    }
}
