//! Closed-form checks of the meshes and their convergence under refinement (docs/references.md
//! "RBC rest shape"; docs/design.md "Numerical checks"). Rates are measured from levels 2 to 5
//! against the mean edge length h.

use std::f64::consts::PI;

use super::vec3::{dot, norm, sub};
use super::*;

/// log(e_coarse/e_fine)/log(h_coarse/h_fine).
fn rate(e: (f64, f64), h: (f64, f64)) -> f64 {
    (e.0 / e.1).ln() / (h.0 / h.1).ln()
}

/// Relative errors of area and volume and the mean edge length at levels 2..=5 for `mesh(level)`.
fn errors(mesh: impl Fn(u32) -> TriMesh, area: f64, volume: f64) -> Vec<(u32, f64, f64, f64)> {
    (2..=5)
        .map(|level| {
            let m = mesh(level);
            (
                level,
                m.quality().mean_edge,
                (m.area() - area).abs() / area,
                (m.volume() - volume).abs() / volume,
            )
        })
        .collect()
}

fn print_and_rates(name: &str, rows: &[(u32, f64, f64, f64)]) -> (Vec<f64>, Vec<f64>) {
    let mut ra = Vec::new();
    let mut rv = Vec::new();
    for w in rows.windows(2) {
        ra.push(rate((w[0].2, w[1].2), (w[0].1, w[1].1)));
        rv.push(rate((w[0].3, w[1].3), (w[0].1, w[1].1)));
    }
    for (i, r) in rows.iter().enumerate() {
        eprintln!(
            "{name} level {} h {:.4e}: area err {:.3e}, volume err {:.3e}{}",
            r.0,
            r.1,
            r.2,
            r.3,
            if i > 0 {
                format!(", rates {:.3} {:.3}", ra[i - 1], rv[i - 1])
            } else {
                String::new()
            }
        );
    }
    (ra, rv)
}

/// Inscribed flat triangles lose area and volume at O(h²) (the chord-to-arc gap of a smooth surface).
/// Bound: each observed rate within 0.05 of 2; the level-5 relative errors below 1e-3.
#[test]
fn sphere_area_and_volume_converge_at_second_order() {
    let r = 1.7;
    let rows = errors(
        |l| sphere(l, r).expect("sphere"),
        4.0 * PI * r * r,
        4.0 * PI * r.powi(3) / 3.0,
    );
    let (ra, rv) = print_and_rates("sphere", &rows);
    for x in ra.iter().chain(&rv) {
        assert!((x - 2.0).abs() < 0.05, "rate {x}");
    }
    assert!(rows[3].2 < 1e-3 && rows[3].3 < 1e-3);
}

/// Ellipsoid and the platelet spheroid against 4πabc/3 (volume) and, for the general ellipsoid, the
/// second-order rate. Bounds: rates within 0.1 of 2; level-5 relative volume error below 1e-3.
#[test]
fn ellipsoid_and_platelet_volume() {
    for (name, [a, b, c]) in [
        ("ellipsoid", [1.3, 0.8, 0.5]),
        ("platelet", platelet_semi_axes()),
    ] {
        let volume = 4.0 * PI * a * b * c / 3.0;
        let rows: Vec<_> = (2..=5)
            .map(|l| {
                let m = ellipsoid(l, a, b, c).expect("ellipsoid");
                (l, m.quality().mean_edge, m.volume())
            })
            .collect();
        let errs: Vec<f64> = rows.iter().map(|r| (r.2 - volume).abs() / volume).collect();
        for (i, r) in rows.iter().enumerate() {
            eprintln!(
                "{name} level {} h {:.4e}: volume err {:.3e}",
                r.0, r.1, errs[i]
            );
        }
        for i in 0..3 {
            let p = rate((errs[i], errs[i + 1]), (rows[i].1, rows[i + 1].1));
            eprintln!("{name} volume rate {}→{}: {p:.3}", rows[i].0, rows[i + 1].0);
            assert!((p - 2.0).abs() < 0.1, "{name} rate {p}");
        }
        assert!(errs[3] < 1e-3);
    }
    // The platelet in µm: 2.8 µm across, 0.7 µm thick.
    let [a, _, c] = platelet_semi_axes();
    assert!((2.0 * a * shapes::A_UM - 2.8).abs() < 1e-12);
    assert!((2.0 * c * shapes::A_UM - 0.7).abs() < 1e-12);
    let m = platelet(3).expect("platelet");
    let zmax = m.vertices().iter().map(|x| x[2]).fold(f64::MIN, f64::max);
    assert!((zmax - c).abs() < 1e-14);
    // The graded platelet mesh converges to the spheroid's volume at second order too.
    let volume = 4.0 * PI * a * a * c / 3.0;
    let rows: Vec<(f64, f64)> = (2..=5)
        .map(|l| {
            let m = platelet(l).expect("platelet");
            (m.quality().mean_edge, (m.volume() - volume).abs() / volume)
        })
        .collect();
    for w in rows.windows(2) {
        let p = rate((w[0].1, w[1].1), (w[0].0, w[1].0));
        eprintln!(
            "graded platelet volume error {:.3e} → {:.3e}, rate {p:.3}",
            w[0].1, w[1].1
        );
        assert!((p - 2.0).abs() < 0.1, "graded platelet volume rate {p}");
    }
}

/// Exact Evans–Fung quantities against docs/references.md "RBC rest shape" (stated there to the
/// digits given: V = 94.1 µm³, A = 134.1 µm², a_eq = 2.8215 µm, ν = 0.644, center thickness
/// 0.81 µm, maximum thickness 2.57 µm at ρ ≈ 0.70): each within half a unit of its last digit.
#[test]
fn evans_fung_closed_forms_match_validation() {
    let ef = EvansFung::default();
    let v = ef.volume();
    let a = ef.area();
    let nu = ef.reduced_volume();
    let aeq = ef.equivalent_radius();
    eprintln!("Evans–Fung: V = {v:.4} µm³, A = {a:.4} µm², ν = {nu:.5}, a_eq = {aeq:.5} µm");
    assert!((v - 94.1).abs() < 0.05);
    assert!((a - 134.1).abs() < 0.05);
    assert!((nu - 0.644).abs() < 0.0005);
    assert!((aeq - 2.8215).abs() < 0.00005);
    let thickness = |rho: f64| ef.r0 * (1.0 - rho * rho).sqrt() * ef.p(rho * rho);
    assert!((thickness(0.0) - 0.81).abs() < 0.005);
    // Maximum thickness on a fine grid of ρ.
    let (rho_max, t_max) = (0..=100_000)
        .map(|i| {
            let rho = i as f64 / 100_000.0;
            (rho, thickness(rho))
        })
        .fold((0.0, 0.0), |b, x| if x.1 > b.1 { x } else { b });
    eprintln!(
        "Evans–Fung: center thickness {:.4} µm, max {t_max:.4} µm at ρ = {rho_max:.4}",
        thickness(0.0)
    );
    assert!((t_max - 2.57).abs() < 0.005);
    assert!((rho_max - 0.70).abs() < 0.005);
}

/// The RBC mesh (volume-equivalent radius 1) converges to the exact area and volume at second order,
/// and its reduced volume to 0.644. Bounds: rates within 0.15 of 2 (the rim's curvature is large, so
/// the coarse levels are not yet asymptotic); level-5 relative errors below 2e-3.
#[test]
fn rbc_mesh_converges_to_evans_fung() {
    let ef = EvansFung::default();
    let s = 1.0 / ef.equivalent_radius();
    let area = ef.area() * s * s;
    let rows = errors(|l| rbc(l).expect("rbc"), area, 4.0 * PI / 3.0);
    let (ra, rv) = print_and_rates("rbc", &rows);
    for x in ra.iter().chain(&rv) {
        assert!((x - 2.0).abs() < 0.15, "rate {x}");
    }
    assert!(rows[3].2 < 2e-3 && rows[3].3 < 2e-3);
    let m = rbc(5).expect("rbc");
    let nu = m.reduced_volume();
    eprintln!("rbc level 5 reduced volume {nu:.5}");
    assert!((nu - ef.reduced_volume()).abs() < 1e-3);
    let c = m.centroid();
    assert!(norm(c) < 1e-12, "centroid {c:?}");
}

/// Every face normal of every shape points outward (away from the body's axis point at the same
/// height for the RBC, whose dimples make the centroid test ambiguous; away from the center otherwise).
#[test]
fn all_shapes_are_outward_oriented() {
    for level in 1..=4 {
        let shapes = [
            sphere(level, 0.5).expect("sphere"),
            ellipsoid(level, 1.3, 0.8, 0.5).expect("ellipsoid"),
            platelet(level).expect("platelet"),
        ];
        for m in &shapes {
            for (n, x) in m.face_normals().iter().zip(m.face_centroids()) {
                assert!(dot(*n, x) > 0.0);
            }
            for (n, x) in m.vertex_normals().iter().zip(m.vertices()) {
                assert!(dot(*n, *x) > 0.0);
            }
        }
        // RBC: the outward normal has the sign of z in its z component away from the rim, and points
        // radially outward at the rim.
        let m = rbc(level).expect("rbc");
        for (n, x) in m.vertex_normals().iter().zip(m.vertices()) {
            let r = x[0].hypot(x[1]);
            if x[2].abs() > 1e-9 {
                assert!(n[2] * x[2] > 0.0 || n[0] * x[0] + n[1] * x[1] > 0.0);
            } else {
                assert!(n[0] * x[0] + n[1] * x[1] > 0.0, "rim vertex at r = {r}");
            }
        }
    }
}

/// Vertex areas sum to the total area (an identity, to rounding), and on the sphere the vertex normals
/// converge to the exact normal x/|x|. The area-weighted normal is first order here (the valence-5
/// and valence-6 neighbourhoods of the icosphere are not symmetric about every vertex): bound, rates
/// from level 3 on within 0.1 of 1.
#[test]
fn vertex_areas_and_normals() {
    let mut prev: Option<(f64, f64)> = None;
    for level in 2..=5 {
        let m = sphere(level, 2.0).expect("sphere");
        let sum: f64 = m.vertex_areas().iter().sum();
        assert!((sum - m.area()).abs() < 1e-13 * m.area());
        let err = m
            .vertex_normals()
            .iter()
            .zip(m.vertices())
            .map(|(n, x)| norm(sub(*n, [x[0] / 2.0, x[1] / 2.0, x[2] / 2.0])))
            .fold(0.0, f64::max);
        let h = m.quality().mean_edge;
        if let Some((e0, h0)) = prev {
            let p = rate((e0, err), (h0, h));
            eprintln!("sphere level {level}: vertex normal err {err:.3e}, rate {p:.3}");
            assert!((p - 1.0).abs() < 0.1, "normal rate {p}");
        }
        prev = Some((err, h));
    }
    // Ellipsoid: exact normal ∝ (x/a², y/b², z/c²); the area-weighted normal is first order on a
    // mesh without symmetry, bound 2h at level 4.
    let (a, b, c) = (1.3, 0.8, 0.5);
    let m = ellipsoid(4, a, b, c).expect("ellipsoid");
    let err = m
        .vertex_normals()
        .iter()
        .zip(m.vertices())
        .map(|(n, x)| {
            norm(sub(
                *n,
                vec3::normalize([x[0] / (a * a), x[1] / (b * b), x[2] / (c * c)]),
            ))
        })
        .fold(0.0, f64::max);
    let h = m.quality().mean_edge;
    eprintln!("ellipsoid level 4: vertex normal err {err:.3e}, h {h:.3e}");
    assert!(err < 2.0 * h);
}

/// Translating a mesh moves its centroid by the same vector and leaves area and volume unchanged.
#[test]
fn centroid_follows_translation() {
    let m = ellipsoid(3, 1.3, 0.8, 0.5).expect("ellipsoid");
    let d = [3.0, -2.0, 0.25];
    let t = m.translated(d);
    let c0 = m.centroid();
    let c1 = t.centroid();
    for i in 0..3 {
        assert!(c0[i].abs() < 1e-14);
        assert!((c1[i] - d[i]).abs() < 1e-13);
    }
    assert!((t.volume() - m.volume()).abs() < 1e-13);
    assert!((t.area() - m.area()).abs() < 1e-13);
}

/// Quality bounds. Icosphere: the projected midpoint refinement keeps every angle within
/// [0.3π, 0.4π] rad and the aspect ratio below 1.3 at every level. Spheroid and RBC are stretched
/// icospheres: their bounds record the measured values (RBC: 31.4°, 1.65 at level 5) with a 10 % margin;
/// the platelet, graded toward its poles, measured 23.5° and 2.10 at level 4, bounded likewise.
#[test]
fn quality_bounds() {
    for level in 0..=5 {
        let q = icosphere(level).expect("icosphere").quality();
        eprintln!(
            "icosphere level {level}: angles [{:.2}°, {:.2}°], max aspect {:.4}, edges [{:.4e}, {:.4e}]",
            q.min_angle.to_degrees(),
            q.max_angle.to_degrees(),
            q.max_aspect_ratio,
            q.min_edge,
            q.max_edge
        );
        assert!(q.min_angle > 0.3 * PI && q.max_angle < 0.4 * PI);
        assert!(q.max_aspect_ratio < 1.3);
    }
    for level in 1..=5 {
        let qp = platelet(level).expect("platelet").quality();
        let qr = rbc(level).expect("rbc").quality();
        eprintln!(
            "level {level}: platelet min angle {:.2}°, max aspect {:.3}; rbc min angle {:.2}°, max aspect {:.3}",
            qp.min_angle.to_degrees(),
            qp.max_aspect_ratio,
            qr.min_angle.to_degrees(),
            qr.max_aspect_ratio
        );
        assert!(qp.min_angle.to_degrees() > 21.0 && qp.max_aspect_ratio < 2.5);
        assert!(qr.min_angle.to_degrees() > 28.0 && qr.max_aspect_ratio < 1.85);
    }
}

/// The volume's second moment of an ellipsoid mesh tends to (V/5) diag(a², b², c²) at second order,
/// and its eigenvectors are the axes (the equivalent ellipsoid of Taylor's deformation parameter).
#[test]
fn second_moment_of_an_ellipsoid_converges_to_its_closed_form() {
    let (a, b, c) = (1.3, 1.0, 0.6);
    let exact_v = 4.0 / 3.0 * PI * a * b * c;
    let mut errors = Vec::new();
    for level in 2..=4 {
        let mesh = shapes::ellipsoid(level, a, b, c)
            .unwrap()
            .translated([0.4, -2.0, 1.0]);
        let m = mesh.second_moment();
        let want = [a * a, b * b, c * c].map(|s| exact_v / 5.0 * s);
        let e = (0..3)
            .map(|i| (m[i][i] / want[i] - 1.0).abs())
            .fold(0.0, f64::max);
        let off = m[0][1].abs().max(m[0][2].abs()).max(m[1][2].abs());
        assert!(off < 1e-12, "level {level}: off-diagonal {off}");
        errors.push(e);
    }
    eprintln!("second moment of an ellipsoid: relative errors {errors:?}");
    for w in errors.windows(2) {
        assert!((w[0] / w[1]).log2() > 1.8, "{errors:?}");
    }
}

/// A box-aligned ellipsoid's extents are its diameters (the icosphere has a vertex on each
/// axis, at every level); turned by 45° about z its extent in x approaches the closed form
/// 2√((a² + b²)/2) from below as vertices come nearer the extreme point; the red blood cell's
/// extents are its thickness along its axis and its diameter across.
#[test]
fn a_mesh_extent_is_its_diameter() {
    let (a, b, c) = (1.3, 1.0, 0.6);
    let mut shortfall = Vec::new();
    for level in 2..=5 {
        let mesh = shapes::ellipsoid(level, a, b, c)
            .unwrap()
            .translated([0.4, -2.0, 1.0]);
        for (axis, want) in [(0, 2.0 * a), (1, 2.0 * b), (2, 2.0 * c)] {
            assert!(
                (mesh.extent(axis) - want).abs() < 1e-12,
                "level {level} axis {axis}"
            );
        }
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let turned = mesh
            .mapped(|x| [h * (x[0] - x[1]), h * (x[0] + x[1]), x[2]])
            .unwrap();
        let want = 2.0 * (0.5 * (a * a + b * b)).sqrt();
        let e = 1.0 - turned.extent(0) / want;
        assert!(e > -1e-12, "level {level}: {e}");
        shortfall.push(e);
    }
    eprintln!("extent of a turned ellipsoid, relative shortfall at levels 2-5: {shortfall:?}");
    // A finer icosphere keeps the coarser one's vertices, so its extent can only grow.
    assert!(
        shortfall[1] < 5e-3 && shortfall.windows(2).all(|w| w[1] <= w[0]),
        "{shortfall:?}"
    );
    let cell = shapes::rbc(3).unwrap();
    let (thickness, diameter) = (cell.extent(2), cell.extent(0));
    eprintln!("red blood cell at rest: thickness {thickness:.4} a, diameter {diameter:.4} a");
    assert!((0.85..0.95).contains(&thickness) && (2.7..2.8).contains(&diameter));
}
