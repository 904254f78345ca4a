//! The theory on the plausible synthetic Δ tables of `theory::synthetic` (the inputs under `examples/`):
//! the qualitative results of the seed's §IV, the Jacobian, the D̄ fit, and the hard cases.

use hemoflux_core::theory::{synthetic, FlowKind, Kappa, PreparedTheory, TheoryError, Trace};

fn poiseuille(lz: f64) -> PreparedTheory {
    PreparedTheory::new(&synthetic::input(lz, FlowKind::Poiseuille, None)).unwrap()
}

/// Ratio of the centerline volume fraction to the mean over the core [L − 3, L − 1].
fn centerline_excess(z: &[f64], phi: &[f64]) -> f64 {
    let l = *z.last().unwrap();
    let core: Vec<f64> = z
        .iter()
        .zip(phi)
        .filter(|(z, _)| **z >= l - 3.0 && **z <= l - 1.0)
        .map(|(_, p)| *p)
        .collect();
    phi.last().unwrap() / (core.iter().sum::<f64>() / core.len() as f64)
}

#[test]
fn analytic_jacobian_matches_finite_differences() {
    let p = poiseuille(12.0);
    let n = p.mesh().nodes();
    let phi: Vec<f64> = p
        .mesh()
        .positions()
        .iter()
        .map(|z| if *z == 0.0 { 0.0 } else { 0.15 + 0.02 * z })
        .collect();
    let d_bar = 0.01;
    let (r, j) = p.rbc_flux_residual(&phi, d_bar, true);
    let j = j.unwrap();
    let mut worst: f64 = 0.0;
    // One row per element, one column per node.
    let rows = n - 1;
    let scale = (0..rows)
        .flat_map(|i| (0..n).map(move |c| (i, c)))
        .map(|(i, c)| j[(i, c)].abs())
        .fold(0.0, f64::max);
    for col in [1, 7, 30, 64, 95, 96] {
        let h = 1e-6;
        let mut plus = phi.clone();
        plus[col] += h;
        let mut minus = phi.clone();
        minus[col] -= h;
        let (rp, _) = p.rbc_flux_residual(&plus, d_bar, false);
        let (rm, _) = p.rbc_flux_residual(&minus, d_bar, false);
        for i in 0..rows {
            let fd = (rp[i] - rm[i]) / (2.0 * h);
            worst = worst.max((fd - j[(i, col)]).abs());
        }
    }
    eprintln!("Jacobian: max |FD − analytic| = {worst:.3e} (largest entry {scale:.3e}); residual norm {:.3e}", r.iter().fold(0.0f64, |m, v| m.max(v.abs())));
    // The collision part is quadratic, so its central differences are exact up to rounding; the
    // fitted lift weight is smooth in φ, its differences are second order in h.
    assert!(worst < 1e-8 * scale, "{worst} vs {scale}");
}

#[test]
fn nonlocal_correction_controls_the_centerline_peak() {
    let base = synthetic::input(12.0, FlowKind::Poiseuille, None);
    let solve = |kappa: Kappa| {
        let mut input = base.clone();
        input.kappa = Some(kappa);
        PreparedTheory::new(&input).unwrap().solve_rbc(0.2, 0.0)
    };
    let eps = solve(Kappa::Epsilon).unwrap();
    let one = solve(Kappa::Value(1.0)).unwrap();
    let (ex_eps, ex_one) = (
        centerline_excess(&eps.z, &eps.phi),
        centerline_excess(&one.z, &one.phi),
    );
    let max_eps = eps.phi.iter().copied().fold(0.0, f64::max);
    eprintln!("κ = ε: centerline φ {:.4} = {ex_eps:.3} × core mean; κ = 1: {:.4} = {ex_one:.3} × core mean", eps.phi.last().unwrap(), one.phi.last().unwrap());
    // κ = ε: the profile peaks at the centerline, well above the core.
    assert_eq!(*eps.phi.last().unwrap(), max_eps);
    assert!(ex_eps > 1.8, "{ex_eps}");
    // κ = 1: the centerline is no longer the profile's peak (the near-wall one is), and the core stays
    // within 50 % of its mean.
    let max_one = one.phi.iter().copied().fold(0.0, f64::max);
    eprintln!(
        "κ = 1: profile maximum {max_one:.4}, first peak at {:.3} a",
        hemoflux_core::theory::summary::first_peak(&one.z, &one.phi)
    );
    assert!(
        *one.phi.last().unwrap() < max_one,
        "κ = 1 still peaks at the centerline"
    );
    assert!(ex_one < 1.5, "{ex_one}");
    // κ = ε²: the correction is too weak and the center packs beyond 1 (seed Fig. 11).
    match solve(Kappa::EpsilonSquared) {
        Err(TheoryError::ExceedsPacking { z, phi }) => {
            eprintln!("κ = ε²: φ = {phi:.3} at z = {z:.3}");
            assert!(phi > 1.0 && (z - 6.0).abs() < 0.5);
        }
        other => panic!("κ = ε² should exceed packing, got {other:?}"),
    }
}

#[test]
fn cell_free_layer_thins_as_hematocrit_rises() {
    let p = poiseuille(12.0);
    let l: Vec<f64> = [0.1, 0.2, 0.3]
        .iter()
        .map(|&ht| p.predict(ht, 0.0).unwrap().summary.cfl_thickness_a)
        .collect();
    eprintln!("cell-free layer at Ht 0.1, 0.2, 0.3: {l:.4?} a");
    assert!(l[0] > l[1] && l[1] > l[2], "{l:?}");
}

#[test]
fn shear_flow_profile_has_no_centerline_peak() {
    let p = PreparedTheory::new(&synthetic::input(12.0, FlowKind::Shear, None)).unwrap();
    let s = p.predict(0.2, 0.0).unwrap();
    let ex = centerline_excess(&s.rbc.z, &s.rbc.phi);
    let pois = poiseuille(12.0).predict(0.2, 0.0).unwrap();
    eprintln!(
        "shear: l = {:.4} a, centerline excess {ex:.3}; Poiseuille l = {:.4} a",
        s.summary.cfl_thickness_a, pois.summary.cfl_thickness_a
    );
    assert!(ex < 1.3, "{ex}");
}

#[test]
fn platelets_marginate_into_the_cell_free_layer() {
    let input = synthetic::input(17.73, FlowKind::Poiseuille, Some(synthetic::platelet()));
    let p = PreparedTheory::new(&input).unwrap();
    for ht in [0.1, 0.2] {
        let s = p.predict(ht, 0.0).unwrap().summary;
        let peak = s.trace_peak_z_a.unwrap();
        eprintln!(
            "platelets at Ht {ht}: peak at {peak:.4} a ({:.3} µm), RBC first peak {:.3} a, l {:.3} a, near-wall ratio {:.3}, peak {:.3} × mean",
            peak * 2.82,
            s.first_peak_z_a,
            s.cfl_thickness_a,
            s.trace_wall_ratio.unwrap(),
            s.trace_peak_relative.unwrap()
        );
        assert!(
            peak < s.cfl_thickness_a,
            "platelet peak {peak} outside the cell-free layer {}",
            s.cfl_thickness_a
        );
        assert!(s.trace_wall_ratio.unwrap() > 2.0);
    }
}

#[test]
fn brownian_motion_lowers_the_near_wall_peak_of_small_spheres() {
    let peak = |d: f64| {
        let input = synthetic::input(
            17.73,
            FlowKind::Poiseuille,
            Some(Trace::Sphere { diameter_um: d }),
        );
        let s = PreparedTheory::new(&input)
            .unwrap()
            .predict(0.1, 0.0)
            .unwrap()
            .summary;
        eprintln!(
            "sphere {d} µm: peak {:.3} × mean at {:.4} a, near-wall ratio {:.3}",
            s.trace_peak_relative.unwrap(),
            s.trace_peak_z_a.unwrap(),
            s.trace_wall_ratio.unwrap()
        );
        s.trace_peak_relative.unwrap()
    };
    let (small, large) = (peak(0.01), peak(1.0));
    assert!(small < 0.5 * large, "10 nm {small} vs 1 µm {large}");
}

#[test]
fn fitted_d_bar_reproduces_its_target() {
    let p = poiseuille(12.0);
    let l_at = p.predict(0.2, 0.01).unwrap().summary.cfl_thickness_a;
    let fit = p.fit_d_bar(0.2, l_at).unwrap();
    eprintln!(
        "D̄ fit: target l {l_at:.5} a (D̄ = 0.01), fitted D̄ {:.5}, l {:.5} a",
        fit.summary.d_bar, fit.summary.cfl_thickness_a
    );
    assert!((fit.summary.cfl_thickness_a - l_at).abs() < 2e-3 * l_at);
    // A layer no D̄ in [0, 1] gives is refused, saying what the range gives.
    let too_thick = p.fit_d_bar(0.2, 10.0).unwrap_err();
    assert!(
        matches!(too_thick, TheoryError::FitUnreachable { target, ref reason, .. }
            if target == 10.0 && reason.contains("the layers found lie between")),
        "{too_thick}"
    );
    let bad = p.fit_d_bar(0.2, -1.0).unwrap_err();
    assert!(matches!(bad, TheoryError::InvalidInput { ref field, .. } if field == "fit_d_bar"));
}

/// Hard cases: each converges, or fails with a typed error; never a NaN.
#[test]
fn hard_cases_converge_or_fail_typed() {
    let p = poiseuille(12.0);
    match p.predict(0.4, 0.0) {
        Ok(s) => assert!(s.summary.cfl_thickness_a.is_finite()),
        Err(e) => {
            eprintln!("Ht = 0.4, D̄ = 0: {e}");
            assert!(matches!(
                e,
                TheoryError::ExceedsPacking { .. } | TheoryError::Unreached { .. }
            ));
        }
    }
    match p.predict(0.4, 0.02) {
        Ok(s) => eprintln!(
            "Ht = 0.4, D̄ = 0.02: l = {:.4} a, centerline φ {:.4}",
            s.summary.cfl_thickness_a, s.summary.centerline_phi
        ),
        Err(e) => {
            eprintln!("Ht = 0.4, D̄ = 0.02: {e}");
            assert!(matches!(e, TheoryError::ExceedsPacking { .. }));
        }
    }
    let s = p.predict(0.4, 0.05).unwrap().summary;
    eprintln!(
        "Ht = 0.4, D̄ = 0.05: l = {:.4} a, centerline φ {:.4}",
        s.cfl_thickness_a, s.centerline_phi
    );
    for d_bar in [0.0, 0.02] {
        let s = p.predict(0.2, d_bar).unwrap().summary;
        assert!(s.residual <= 1e-10 && s.cfl_thickness_a.is_finite());
    }
    let mut wide = synthetic::input(17.73, FlowKind::Poiseuille, None);
    wide.element_size = 1.0 / 32.0;
    let s = PreparedTheory::new(&wide)
        .unwrap()
        .predict(0.2, 0.0)
        .unwrap()
        .summary;
    eprintln!(
        "Lz = 17.73 at a/32: l = {:.4} a, {} Newton iterations",
        s.cfl_thickness_a, s.newton_iterations
    );
    assert!(s.residual <= 1e-10);
    let tiny = synthetic::input(
        17.73,
        FlowKind::Poiseuille,
        Some(Trace::Sphere { diameter_um: 0.01 }),
    );
    let p = PreparedTheory::new(&tiny).unwrap();
    eprintln!(
        "10 nm sphere: Pe = D_B⁻¹ ≈ {:.2e}",
        1.0 / p.trace_brownian_diffusivity()
    );
    let s = p.predict(0.1, 0.0).unwrap().summary;
    assert!(s.trace_residual.unwrap() <= 1e-10 && s.trace_wall_ratio.unwrap().is_finite());
}
