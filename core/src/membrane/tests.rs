//! The membrane laws against the uniaxial-tension closed forms of docs/references.md ("Uniaxial
//! tension"), and the discrete forces against the gradient of the discrete energy.

use super::{patch_tensions, Law, Membrane, MembraneError};
use crate::geometry::shapes::rbc;
use crate::geometry::vec3::Vec3;

/// Uniaxial tension T2 = 0 (docs/references.md "Uniaxial tension"): Skalak
/// λ2² = (1 + Cλ1²)/(1 + Cλ1⁴), T1 = Gs(λ1/λ2)[λ1² − 1 + Cλ2²(λ1²λ2² − 1)]; neo-Hookean
/// λ2 = λ1^(−1/2), T1 = Es/(3λ1λ2)(λ1² − 1/(λ1λ2)²). The discrete patch reproduces the closed forms
/// to 1e-12 and the tabulated T1/Gs to their four digits.
#[test]
fn uniaxial_tension_matches_the_closed_forms() {
    let gs = 1.0;
    for (law, e1, table) in [
        (Law::NeoHookean { es: 3.0 * gs }, 0.1, 0.2743),
        (Law::NeoHookean { es: 3.0 * gs }, 0.3, 0.7197),
        (Law::Skalak { gs, c: 1.0 }, 0.1, 0.3160),
        (Law::Skalak { gs, c: 1.0 }, 0.3, 1.0703),
        (Law::Skalak { gs, c: 1.0 }, 0.5, 2.0448),
    ] {
        let l1 = (1.0f64 + 2.0 * e1).sqrt();
        let (l2, closed) = law.uniaxial(l1);
        let (t1, t2) = patch_tensions(law, l1, l2);
        let (lt1, lt2) = law.tensions(l1, l2);
        eprintln!("{law:?} e1 = {e1}: T1/Gs = {t1:.6} (closed form {closed:.6}, table {table}), T2 = {t2:.1e}");
        assert!((t1 / closed - 1.0).abs() < 1e-12 && (lt1 / closed - 1.0).abs() < 1e-12);
        assert!(t2.abs() < 1e-12 && lt2.abs() < 1e-12, "T2 = {t2}, {lt2}");
        assert!((t1 - table).abs() < 5e-5, "{t1} against {table}");
    }
}

/// The forces are minus the gradient of the energy: central differences on a deformed RBC mesh,
/// relative error below 1e-7 for both laws; and the rest shape and its rigid motions are force-free.
#[test]
fn forces_are_the_energy_gradient() {
    let rest = rbc(2).unwrap();
    for law in [
        Law::Skalak { gs: 1.0, c: 10.0 },
        Law::NeoHookean { es: 3.0 },
    ] {
        let m = Membrane::new(&rest, law);
        let x: Vec<Vec3> = rest
            .vertices()
            .iter()
            .map(|p| {
                [
                    p[0] * (1.0 + 0.1 * p[1]),
                    p[1] + 0.05 * p[2] * p[0],
                    0.9 * p[2] + 0.03 * p[0] * p[0],
                ]
            })
            .collect();
        let f = m.forces(&x).unwrap();
        let scale = f.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
        let h = 1e-6;
        let mut worst = 0.0f64;
        for v in (0..x.len()).step_by(7) {
            for d in 0..3 {
                let mut xp = x.clone();
                let mut xm = x.clone();
                xp[v][d] += h;
                xm[v][d] -= h;
                let g = (m.energy(&xp).unwrap() - m.energy(&xm).unwrap()) / (2.0 * h);
                worst = worst.max((f[v][d] + g).abs() / scale);
            }
        }
        eprintln!(
            "{law:?}: forces against −∇E by central differences: {worst:.2e} of the largest force"
        );
        assert!(worst < 1e-7, "{worst}");
        let at_rest = m.forces(rest.vertices()).unwrap();
        assert!(at_rest.iter().flatten().all(|c| c.abs() < 1e-12));
        let (c, s) = (0.6f64, 0.8f64);
        let moved: Vec<Vec3> = rest
            .vertices()
            .iter()
            .map(|p| [c * p[0] - s * p[2] + 3.0, p[1] - 1.0, s * p[0] + c * p[2]])
            .collect();
        let fm = m.forces(&moved).unwrap();
        assert!(
            fm.iter().flatten().all(|c| c.abs() < 1e-10),
            "a rigid motion strains the membrane"
        );
    }
    // An inverted triangle is a typed error.
    let m = Membrane::new(&rest, Law::Skalak { gs: 1.0, c: 1.0 });
    let flat: Vec<Vec3> = rest.vertices().iter().map(|p| [p[0], 0.0, 0.0]).collect();
    assert!(matches!(
        m.forces(&flat),
        Err(MembraneError::Inverted { .. })
    ));
}

/// The cotangent discretization of the curvatures on the Evans–Fung mesh against the closed forms,
/// levels 2 → 4 (errors relative to the largest exact value), measured:
///
/// | level | H rms | H max | K rms | K max | Δ_s H rms | Δ_s H max | force rms | force max |
/// |---|---|---|---|---|---|---|---|---|
/// | 2 | 5.5e-2 | 0.15 | 5.5e-2 | 0.26 | 0.37 | 0.76 | 0.41 | 0.86 |
/// | 3 | 2.0e-2 | 0.13 | 2.1e-2 | 0.13 | 0.19 | 1.34 | 0.21 | 1.49 |
/// | 4 | 8.2e-3 | 0.14 | 8.7e-3 | 0.13 | 0.31 | 6.07 | 0.36 | 6.93 |
///
/// The mean-square errors of H and K converge (rate ≈ 1.3–1.5), but the pointwise error at the rim
/// (θ = π/2) stays at 13–14 %, and the Laplace–Beltrami of H, hence the bending force, does not
/// converge even in the mean (its maximum diverges): Guckenberger et al.'s (2016) finding for flat-triangle methods, reproduced on our
/// meshes. This discretization is therefore not the one for the bending force; the test pins the
/// finding so that a replacement is measured against it.
#[test]
fn cotangent_curvatures_converge_in_the_mean_but_not_pointwise() {
    use super::bending::curvatures;
    let rows: Vec<[(f64, f64); 4]> = (2..=4).map(|l| evans_fung_errors(l, curvatures)).collect();
    for q in 0..2 {
        assert!(
            rows[0][q].0 > 2.0 * rows[1][q].0 && rows[1][q].0 > 2.0 * rows[2][q].0,
            "{rows:?}"
        );
        assert!(
            rows[2][q].1 > 0.1,
            "the rim error fell: update the finding ({rows:?})"
        );
    }
    assert!(
        rows[2][2].1 > rows[0][2].1,
        "Δ_s H converged: update the finding ({rows:?})"
    );
}

/// The second candidate, local fits over the 2-ring (`curvatures_by_fit`), on the same meshes,
/// measured (relative to the largest exact value). With quadratic fits (height and H):
///
/// | level | H max | K max | Δ_s H rms | Δ_s H max | force max |
/// |---|---|---|---|---|---|
/// | 2 | 0.30 | 0.53 | 0.58 | 0.90 | 1.07 |
/// | 3 | 9.0e-2 | 0.17 | 0.24 | 0.59 | 0.66 |
/// | 4 | 2.8e-2 | 4.5e-2 | 9.8e-2 | 0.29 | 0.32 |
/// | 5 | 1.1e-2 | 1.5e-2 | 5.4e-2 | 0.32 | 0.36 |
///
/// the maximum of Δ_s H stalls near 30 %: a quadratic fit's second derivatives are first-order
/// accurate. With cubic fits (the discretization used):
///
/// | level | H max | K max | Δ_s H rms | Δ_s H max | force rms | force max |
/// |---|---|---|---|---|---|---|
/// | 2 | 0.33 | 0.53 | 0.52 | 0.95 | 0.58 | 1.13 |
/// | 3 | 8.9e-2 | 0.17 | 0.24 | 0.55 | 0.27 | 0.62 |
/// | 4 | 2.5e-2 | 4.5e-2 | 9.4e-2 | 0.25 | 0.11 | 0.28 |
/// | 5 | 6.3e-3 | 1.1e-2 | 2.8e-2 | 8.2e-2 | 3.2e-2 | 9.3e-2 |
///
/// H and K converge pointwise at second order, the rim included, and so, from level 3 on, do Δ_s H
/// and the bending force (max-error ratios 2.2 and 3.1 for Δ_s H).
#[test]
fn cubic_fits_converge_pointwise_for_the_curvatures_and_the_bending_force() {
    use super::bending::curvatures_by_fit;
    let rows: Vec<[(f64, f64); 4]> = (2..=5)
        .map(|l| evans_fung_errors(l, curvatures_by_fit))
        .collect();
    for w in rows.windows(2) {
        for (a, b) in w[0].iter().zip(&w[1]).take(2) {
            assert!(a.1 > 2.3 * b.1, "pointwise: {rows:?}");
        }
        assert!(w[0][2].0 > 1.5 * w[1][2].0, "Δ_s H in the mean: {rows:?}");
    }
    for w in rows[1..].windows(2) {
        assert!(w[0][2].1 > 2.0 * w[1][2].1, "Δ_s H pointwise: {rows:?}");
        assert!(w[0][3].1 > 2.0 * w[1][3].1, "force pointwise: {rows:?}");
    }
}

/// (rms, max) errors of H, K, Δ_s H and the force of a discretization on the level-`level`
/// Evans–Fung mesh against the closed forms, relative to the largest exact value; printed.
fn evans_fung_errors(
    level: u32,
    method: fn(&crate::geometry::mesh::TriMesh) -> super::bending::Curvatures,
) -> [(f64, f64); 4] {
    use super::bending::evans_fung_curvatures;
    use crate::geometry::icosphere::icosphere;
    use crate::geometry::shapes::EvansFung;
    let shape = EvansFung::default();
    let mesh = shape.mesh(level).unwrap();
    let ico = icosphere(level).unwrap();
    let c = method(&mesh);
    let exact: Vec<(f64, f64, f64, f64)> = ico
        .vertices()
        .iter()
        .map(|p| evans_fung_curvatures(&shape, p[0].hypot(p[1]).atan2(p[2])))
        .collect();
    let err = |got: &[f64], pick: fn(&(f64, f64, f64, f64)) -> f64| {
        let scale = exact.iter().map(|e| pick(e).abs()).fold(0.0, f64::max);
        let d: Vec<f64> = got
            .iter()
            .zip(&exact)
            .map(|(g, e)| (g - pick(e)).abs())
            .collect();
        let max = d.iter().fold(0.0f64, |a, v| a.max(*v));
        let rms = (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt();
        (rms / scale, max / scale)
    };
    let row = [
        err(&c.mean, |e| e.0),
        err(&c.gaussian, |e| e.1),
        err(&c.laplacian_of_mean, |e| e.2),
        err(&c.force, |e| e.3),
    ];
    eprintln!(
        "level {level}: (rms, max) H {:?}, K {:?}, ΔH {:?}, force {:?}",
        row[0], row[1], row[2], row[3]
    );
    assert!(row.iter().all(|(r, m)| r.is_finite() && m.is_finite()));
    row
}

/// Stretching: no force leaves the rest shape in balance at once; pulling lengthens the cell along
/// the pull and narrows it across, monotonically, at the rest volume and nearly the rest area (C = 100).
#[test]
fn stretching_lengthens_and_narrows_the_cell_at_fixed_volume() {
    use super::stretch::Stretch;
    let at = |force_pn| {
        Stretch {
            force_pn,
            level: 2,
            ..Stretch::default()
        }
        .run()
        .unwrap()
    };
    let rest = at(0.0);
    assert_eq!(rest.iterations, 0);
    assert!((rest.axial_um - rest.rest_axial_um).abs() < 1e-12);
    let mut last = rest;
    for f in [16.0, 47.0, 88.0] {
        let s = at(f);
        eprintln!(
            "{f} pN: axial {:.3} µm, transverse {:.3} µm, ΔA/A {:.1e}, ΔV/V {:.1e}, {} iterations",
            s.axial_um, s.transverse_um, s.area_change, s.volume_change, s.iterations
        );
        assert!(s.axial_um > last.axial_um && s.transverse_um < last.transverse_um);
        assert!(s.volume_change.abs() < 1e-12 && s.area_change.abs() < 5e-3);
        last = s;
    }
}

/// The seed's bending modulus in the stretch: at 16 pN the cell is wider across the pull than with
/// the shear membrane alone (level 2: +0.07 µm; level 3: +0.27 µm, and 0.17 µm shorter along it,
/// docs/membrane.md), at the rest volume.
#[test]
fn bending_widens_the_stretched_cell() {
    use super::stretch::Stretch;
    let at = |bending| {
        Stretch {
            force_pn: 16.0,
            level: 2,
            bending,
            ..Stretch::default()
        }
        .run()
        .unwrap()
    };
    let (plain, bent) = (at(0.0), at(3.3e-3));
    eprintln!(
        "16 pN, level 2: axial {:.3} / {:.3} µm, transverse {:.3} / {:.3} µm without / with bending",
        plain.axial_um, bent.axial_um, plain.transverse_um, bent.transverse_um
    );
    assert!(bent.transverse_um > plain.transverse_um + 0.05);
    assert!(bent.volume_change.abs() < 1e-12);
}

#[test]
fn a_bad_stretch_names_the_field() {
    use super::stretch::{Stretch, StretchError};
    for (s, field) in [
        (
            Stretch {
                force_pn: -1.0,
                ..Stretch::default()
            },
            "force_pn",
        ),
        (
            Stretch {
                force_pn: f64::NAN,
                ..Stretch::default()
            },
            "force_pn",
        ),
        (
            Stretch {
                c: -2.0,
                ..Stretch::default()
            },
            "c",
        ),
        (
            Stretch {
                level: 9,
                ..Stretch::default()
            },
            "level",
        ),
        (
            Stretch {
                bending: f64::NAN,
                ..Stretch::default()
            },
            "bending",
        ),
    ] {
        match s.run() {
            Err(StretchError::Input { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {other:?}"),
        }
    }
}
