//! The complementary error function, which the Hasimoto real-space kernel needs and `std` does not
//! provide (stable): [`erfc`], tabulated and fast, relative error below 5e-15 on [0, 6.5); and
//! [`erfc_direct`], which it falls back to elsewhere, absolute error below 1e-15 on the real line,
//! relative error below 1e-13 where erfc(x) is a normal number (x < 26.5) except near x = 2.

/// erfc(x) = (2/√π)∫ₓ^∞ e^{−t²} dt, fast: for 0 ≤ x < [`TABLE_END`] it is e^{−x²} times the scaled
/// function erfcx(x) = e^{x²} erfc(x), which is smooth and slowly varying, evaluated from a
/// Chebyshev expansion of degree [`DEGREE`] on each of the intervals of width [`PIECE`] (fitted once,
/// at first use, to [`erfc_direct`] at the Chebyshev points); elsewhere [`erfc_direct`]. One exp and
/// about fifteen multiply–adds instead of a 20–60-term series or continued fraction; it agrees with
/// a converged evaluation to 5e-15 relative (tested on 10⁵ points). The Ewald real-space sums of the rigid
/// bodies call it once per pair.
pub fn erfc(x: f64) -> f64 {
    erfc_and_gauss(x).0
}

/// (erfc(x), e^{−x²}) with one exponential, for the Ewald real-space kernels that need both: as
/// [`erfc`] (the same value), the Gaussian being the factor the tabulated range multiplies by.
pub fn erfc_and_gauss(x: f64) -> (f64, f64) {
    if (0.0..TABLE_END).contains(&x) {
        let k = (x / PIECE) as usize;
        let t = 2.0 * (x - k as f64 * PIECE) / PIECE - 1.0;
        let c = &erfcx_table()[k];
        // Clenshaw's recurrence for Σ c_j T_j(t).
        let (mut b1, mut b2) = (0.0, 0.0);
        for &cj in c.iter().skip(1).rev() {
            let b0 = 2.0 * t * b1 - b2 + cj;
            b2 = b1;
            b1 = b0;
        }
        let erfcx = t * b1 - b2 + c[0];
        let gauss = (-x * x).exp();
        (gauss * erfcx, gauss)
    } else if x < 0.0 {
        (2.0 - erfc(-x), (-x * x).exp())
    } else {
        (erfc_direct(x), (-x * x).exp())
    }
}

/// The tabulated range of [`erfc`].
pub const TABLE_END: f64 = 6.5;
/// The width of each tabulated interval.
pub const PIECE: f64 = 0.25;
/// The degree of each interval's Chebyshev expansion.
pub const DEGREE: usize = 14;

/// erfc at a fitting point, to rounding: from x = 0.75 on by the continued fraction of
/// [`erfc_direct`] at 1000 levels (converged to 2e-16 there; the series loses up to two digits to
/// cancellation between 1 and 2), below by the series.
fn erfc_sample(x: f64) -> f64 {
    if x < 0.75 {
        return erfc_direct(x);
    }
    let mut t = x;
    for n in (1..=1000).rev() {
        t = x + 0.5 * n as f64 / t;
    }
    0.5 * std::f64::consts::FRAC_2_SQRT_PI * (-x * x).exp() / t
}

/// The Chebyshev coefficients of erfcx on each interval, c_0 and c_n already halved.
fn erfcx_table() -> &'static [[f64; DEGREE + 1]] {
    static TABLE: std::sync::OnceLock<Vec<[f64; DEGREE + 1]>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        // Interpolation at the n + 1 Chebyshev extrema, the interval's ends included (so the pieces
        // meet at sampled values): c_j = (2/n) Σ″ f_k cos(jkπ/n), the first and last terms halved.
        let n = DEGREE;
        let pieces = (TABLE_END / PIECE).round() as usize;
        let theta = |k: usize| std::f64::consts::PI * k as f64 / n as f64;
        let half_at_ends = |k: usize| if k == 0 || k == n { 0.5 } else { 1.0 };
        (0..pieces)
            .map(|p| {
                let f: Vec<f64> = (0..=n)
                    .map(|k| {
                        let x = PIECE * (p as f64 + 0.5 * (theta(k).cos() + 1.0));
                        erfc_sample(x) * (x * x).exp()
                    })
                    .collect();
                std::array::from_fn(|j| {
                    let c: f64 = (0..=n)
                        .map(|k| half_at_ends(k) * f[k] * (j as f64 * theta(k)).cos())
                        .sum::<f64>()
                        * 2.0
                        / n as f64;
                    half_at_ends(j) * c
                })
            })
            .collect()
    })
}

/// erfc(x) by its series and continued fraction, accurate to rounding:
///
/// For 0 ≤ x < 2 it uses erf(x) = (2/√π) e^{−x²} Σₙ 2ⁿ x^{2n+1}/(1·3···(2n+1)) (all terms positive, so
/// no cancellation inside the sum; Abramowitz & Stegun 7.1.6); for x ≥ 2 the continued fraction
/// erfc(x) = e^{−x²}/√π · 1/(x + (1/2)/(x + 1/(x + (3/2)/(x + …)))) (A&S 7.1.14), evaluated backward
/// from 10 + ⌈190/x²⌉ levels (57 at x = 2, 22 at x = 4: the depth that reaches rounding, found by
/// comparing with a 400-level evaluation); erfc(−x) = 2 − erfc(x). NaN maps to NaN.
pub fn erfc_direct(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x < 0.0 {
        return 2.0 - erfc_direct(-x);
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
            let got = erfc_direct(x);
            assert!((got - want).abs() < 1e-15, "erfc({x}) = {got}, want {want}");
            assert!((got - want).abs() <= 1e-13 * want, "erfc({x}) relative");
            assert!((erfc_direct(-x) - (2.0 - want)).abs() < 1e-15);
            // The tabulated one, to its own bound (its documentation).
            let fast = erfc(x);
            assert!(
                (fast - want).abs() <= 3e-15 * want,
                "tabulated erfc({x}) = {fast}"
            );
            assert!((erfc(-x) - (2.0 - want)).abs() < 5e-15);
        }
        for f in [erfc, erfc_direct] {
            assert_eq!(f(30.0), 0.0);
            assert!(f(f64::NAN).is_nan());
        }
    }

    /// The tabulated erfc against the fitting samples' evaluation (converged to rounding) on 10⁵
    /// points of [0, 7]: relative 5e-15 (4.3e-15 the worst, at x = 0.512). The direct series is worse near x = 2, where it loses
    /// digits to cancellation (1.6e-13 at x = 1.94328 against a C99 libm: 5.992108085793868e-3
    /// against 5.992108085794821e-3; the tabulated one gives 5.992108085794835e-3).
    #[test]
    fn tabulated_erfc_matches_the_converged_evaluation() {
        let mut worst = (0.0f64, 0.0);
        for i in 0..100_000 {
            let x = 7.0 * i as f64 / 100_000.0;
            let (fast, direct) = (erfc(x), erfc_sample(x));
            let rel = (fast - direct).abs() / direct;
            if rel > worst.0 {
                worst = (rel, x);
            }
        }
        assert!(worst.0 < 5e-15, "worst {:.2e} at x = {}", worst.0, worst.1);
    }
}
