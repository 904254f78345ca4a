//! Near contact: Brenner's (1961) bispherical series for a sphere approaching a plane, and two equal
//! spheres squeezed together at gaps down to 0.01 a with meshes graded toward the gap
//! (docs/references.md "Near contact and roughness"; docs/bim-spec.md "Near contact").

use super::reference::{brenner_normal, squeeze_resistance, CONTACT_FINEST, CONTACT_GRADING};

/// The no-slip series reproduces the tabulated λ⊥ (docs/references.md "One wall, normal approach",
/// five digits) and tends to Cox & Brenner's (1967) 1/ε + (1/5) ln(1/ε) + 0.971; the free-surface
/// series to Jeffrey & Onishi's (1984) squeeze 1/(2ξ) + (9/20) ln(1/ξ) + O(1) at surface gap
/// ξ = 2ε, whose O(1) settles.
#[test]
fn brenner_series_match_the_table_and_the_lubrication_limits() {
    for (h, want) in [
        (1.1, 11.459),
        (1.25, 5.3053),
        (1.5, 3.2054),
        (2.0, 2.1255),
        (3.0, 1.5692),
    ] {
        let got = brenner_normal(h, true).unwrap();
        assert!(
            (got - want).abs() < 6e-4 * want,
            "h = {h}: {got} against {want}"
        );
    }
    let cox_brenner = |e: f64| 1.0 / e + 0.2 * (1.0 / e).ln() + 0.971;
    for e in [1e-3, 1e-4] {
        let got = brenner_normal(1.0 + e, true).unwrap();
        assert!((got - cox_brenner(e)).abs() < 2e-3, "ε = {e}: {got}");
    }
    let remainder = |xi: f64| {
        brenner_normal(1.0 + 0.5 * xi, false).unwrap() - (0.5 / xi + 0.45 * (1.0 / xi).ln())
    };
    let (r3, r4) = (remainder(1e-3), remainder(1e-4));
    eprintln!("squeeze: O(1) remainder {r3:.4} at ξ = 1e-3, {r4:.4} at 1e-4");
    assert!((r3 - r4).abs() < 0.02 && r4 > 0.5 && r4 < 2.0);
    // Far apart both tend to Stokes drag; the no-slip wall resists more than the free surface.
    let (wall, free) = (
        brenner_normal(50.0, true).unwrap(),
        brenner_normal(50.0, false).unwrap(),
    );
    assert!((wall - 1.0).abs() < 0.03 && (free - 1.0).abs() < 0.02 && wall > free);
    for h in [1.0, 0.5, f64::NAN, f64::INFINITY] {
        assert!(brenner_normal(h, true).is_err(), "h = {h}");
    }
}

/// Two spheres squeezed at gaps 0.1, 0.03 and 0.01 a, meshed from level 3 with edges of 0.075 √gap
/// at the gap growing by 0.3 per unit distance: within 5 % of Brenner's exact squeeze (measured,
/// release: +0.17 %, −0.49 %, −3.41 %, with 1228, 1426 and 1624 vertices a sphere, 55 GMRES
/// iterations at 0.01, where the uniform level-3 and level-4 meshes are 7.6 % and 2.5 % low
/// at 0.1 and 71 % and 61 % low at 0.01); and the error falls as the finest edge does (at gap 0.03
/// with grading 0.5: 9.1 % at 0.3 √gap, 1.6 % at 0.15 √gap, 0.31 % at 0.075 √gap).
#[test]
fn two_spheres_squeezed_at_small_gaps_match_brenner_with_graded_meshes() {
    for gap in [0.1, 0.03, 0.01] {
        let want = brenner_normal(1.0 + 0.5 * gap, false).unwrap();
        let (got, its, nv) =
            squeeze_resistance(gap, 3, CONTACT_FINEST * gap.sqrt(), CONTACT_GRADING).unwrap();
        let e = got / want - 1.0;
        eprintln!(
            "gap {gap}: λ {got:.3} against {want:.3} ({e:+.2e}), {its} iterations, {nv} vertices"
        );
        assert!(e.abs() < 0.05, "gap {gap}: {got} against {want}");
    }
    let gap: f64 = 0.03;
    let want = brenner_normal(1.0 + 0.5 * gap, false).unwrap();
    let errors: Vec<f64> = [0.3, 0.15, 0.075]
        .iter()
        .map(|f| (squeeze_resistance(gap, 3, f * gap.sqrt(), 0.5).unwrap().0 / want - 1.0).abs())
        .collect();
    eprintln!("gap 0.03, finest 0.3 / 0.15 / 0.075 √gap: errors {errors:?}");
    assert!(
        errors[0] > 3.0 * errors[1] && errors[1] > 3.0 * errors[2],
        "{errors:?}"
    );
}
