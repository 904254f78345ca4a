//! The single-layer operator against the exact solutions for a rigid sphere in unbounded Stokes flow
//! (docs/references.md "Free space"): with µ = a = 1, a sphere translating with U has the uniform
//! density f = (3/2) U (minus the traction), rotating with Ω the density f = 3 Ω × n; drag 6πU,
//! torque 8πΩ.

use super::single_layer::{apply, apply_local, assemble, moments};
use crate::geometry::shapes::sphere;
use crate::geometry::vec3::{cross, norm, sub, Vec3};

fn max_error(got: &[Vec3], want: impl Fn(usize) -> Vec3) -> f64 {
    got.iter()
        .enumerate()
        .map(|(i, g)| norm(sub(*g, want(i))))
        .fold(0.0, f64::max)
}

fn rates(errors: &[f64]) -> Vec<f64> {
    // Each icosphere level halves the edge length.
    errors.windows(2).map(|w| (w[0] / w[1]).log2()).collect()
}

/// The local-correction operator of time stepping against the same exact solutions: second order, and
/// within a small multiple of the accurate operator's error.
#[test]
fn local_single_layer_reproduces_rigid_motions_of_a_sphere() {
    let u = [0.3, -1.0, 0.5];
    let omega = [0.2, 0.7, -0.4];
    let (mut e_t, mut e_r, mut e_full) = (Vec::new(), Vec::new(), Vec::new());
    for level in 1..=4 {
        let mesh = sphere(level, 1.0).unwrap();
        let xs = mesh.vertices().to_vec();
        let f_t = vec![[1.5 * u[0], 1.5 * u[1], 1.5 * u[2]]; mesh.n_vertices()];
        e_t.push(max_error(&apply_local(&mesh, &f_t), |_| u) / norm(u));
        if level <= 3 {
            e_full.push(max_error(&apply(&mesh, &f_t), |_| u) / norm(u));
        }
        let f_r: Vec<Vec3> = xs
            .iter()
            .map(|x| cross(omega, *x).map(|c| 3.0 * c))
            .collect();
        e_r.push(max_error(&apply_local(&mesh, &f_r), |i| cross(omega, xs[i])) / norm(omega));
    }
    eprintln!(
        "local single layer: translation {e_t:?} (rates {:.2?}; accurate operator {e_full:?}), rotation {e_r:?} (rates {:.2?})",
        rates(&e_t),
        rates(&e_r)
    );
    assert_second_order_and_level_3_within_1_percent(&e_t, &e_r);
    for (local, accurate) in e_t.iter().zip(&e_full) {
        assert!(local <= accurate, "{e_t:?} {e_full:?}");
    }
}

/// Flat triangles and P1 densities: second order in the edge length; the last-but-one level (3)
/// within 1 %.
fn assert_second_order_and_level_3_within_1_percent(e_t: &[f64], e_r: &[f64]) {
    for r in rates(e_t).iter().chain(rates(e_r).iter()) {
        assert!(*r > 1.7, "rates {:?} {:?}", rates(e_t), rates(e_r));
    }
    let (t3, r3) = (e_t[e_t.len() - 2], e_r[e_r.len() - 2]);
    assert!(t3 < 1e-2 && r3 < 1e-2, "level 3: {t3} {r3}");
}

/// The periodic single layer of a uniform traction on a sphere in a cubic box: the images slow it by
/// Hasimoto's (1959) point-force factor 1 − 1.7601 φ^{1/3}, up to terms O(φ) that depend on the
/// traction (measured as the ratio to the free-space operator on the same mesh, so that the
/// discretization cancels).
#[test]
fn periodic_single_layer_of_a_sphere_follows_hasimoto() {
    use super::single_layer::apply_periodic;
    use crate::stokes::{PeriodicBox, Spme, SpmeParams};
    let mesh = sphere(3, 1.0).unwrap();
    let areas = mesh.vertex_areas();
    let f = vec![[1.5, 0.0, 0.0]; mesh.n_vertices()];
    let mean_x = |u: &[Vec3]| {
        u.iter().zip(&areas).map(|(v, a)| v[0] * a).sum::<f64>() / areas.iter().sum::<f64>()
    };
    let free = mean_x(&apply_local(&mesh, &f));
    let mut left = Vec::new();
    for phi in [1e-3, 1.25e-4] {
        let l = (4.0 * std::f64::consts::PI / (3.0 * phi)).cbrt();
        let bx = PeriodicBox::new([l, l, l]).unwrap();
        let spme = Spme::new(
            bx,
            SpmeParams::balanced(1e-6, &bx, mesh.n_vertices()).unwrap(),
        )
        .unwrap();
        let centred = mesh.translated([0.5 * l, 0.3 * l, 0.6 * l]);
        let ratio = mean_x(&apply_periodic(&centred, &f, &spme).unwrap()) / free;
        let want = 1.0 - 1.7601 * phi.cbrt();
        eprintln!(
            "φ = {phi}: U/U_free {ratio:.5} (Hasimoto's leading terms {want:.5}, {:+.2e})",
            ratio / want - 1.0
        );
        assert!(
            (ratio / want - 1.0).abs() < 3e-3,
            "φ = {phi}: {ratio} against {want}"
        );
        left.push(ratio / want - 1.0);
    }
    // What is left is the O(φ) term: it falls with φ (8× smaller φ), far faster than φ^{1/3}.
    assert!(left[0] / left[1] > 3.0, "{left:?}");
}

#[test]
fn single_layer_reproduces_rigid_motions_of_a_sphere() {
    let u = [0.3, -1.0, 0.5];
    let omega = [0.2, 0.7, -0.4];
    let (mut e_t, mut e_r) = (Vec::new(), Vec::new());
    for level in 1..=4 {
        let mesh = sphere(level, 1.0).unwrap();
        let n = mesh.n_vertices();
        let xs = mesh.vertices().to_vec();
        let f_t = vec![[1.5 * u[0], 1.5 * u[1], 1.5 * u[2]]; n];
        e_t.push(max_error(&apply(&mesh, &f_t), |_| u) / norm(u));
        let f_r: Vec<Vec3> = xs
            .iter()
            .map(|x| {
                let c = cross(omega, *x);
                [3.0 * c[0], 3.0 * c[1], 3.0 * c[2]]
            })
            .collect();
        e_r.push(max_error(&apply(&mesh, &f_r), |i| cross(omega, xs[i])) / norm(omega));
    }
    eprintln!(
        "single layer, translation: max errors {e_t:?}, rates {:.2?}",
        rates(&e_t)
    );
    eprintln!(
        "single layer, rotation: max errors {e_r:?}, rates {:.2?}",
        rates(&e_r)
    );
    assert_second_order_and_level_3_within_1_percent(&e_t, &e_r);
}

#[test]
fn resistance_of_a_sphere_from_the_single_layer() {
    let (mut e_f, mut e_t) = (Vec::new(), Vec::new());
    for level in 1..=3 {
        let mesh = sphere(level, 1.0).unwrap();
        let n = mesh.n_vertices();
        let xs = mesh.vertices().to_vec();
        // Translation along x: S f = e_x.
        let a = assemble(&mesh);
        let rhs: Vec<f64> = (0..n).flat_map(|_| [1.0, 0.0, 0.0]).collect();
        let f = a.clone().solve(&rhs).unwrap();
        let fv: Vec<Vec3> = f.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
        let (force, _) = moments(&mesh, &fv, [0.0; 3]);
        e_f.push((force[0] / (6.0 * std::f64::consts::PI) - 1.0).abs());
        // Rotation about z: S f = e_z × x.
        let rhs: Vec<f64> = xs.iter().flat_map(|x| cross([0.0, 0.0, 1.0], *x)).collect();
        let f = a.solve(&rhs).unwrap();
        let fv: Vec<Vec3> = f.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
        let (_, torque) = moments(&mesh, &fv, [0.0; 3]);
        e_t.push((torque[2] / (8.0 * std::f64::consts::PI) - 1.0).abs());
    }
    eprintln!("single-layer resistance: drag errors {e_f:?} (rates {:.2?}), torque errors {e_t:?} (rates {:.2?})", rates(&e_f), rates(&e_t));
    assert!(
        e_f[2] < 0.01 && e_t[2] < 0.01,
        "level 3: drag {} torque {}",
        e_f[2],
        e_t[2]
    );
    for r in rates(&e_f).iter().chain(rates(&e_t).iter()) {
        assert!(*r > 1.5, "{e_f:?} {e_t:?}");
    }
}

#[test]
fn completed_double_layer_gives_the_mobility_of_a_sphere() {
    use super::rigid::{assemble as assemble_dl, mobility};
    let pi = std::f64::consts::PI;
    let (mut e_u, mut e_w) = (Vec::new(), Vec::new());
    for level in 1..=3 {
        let mesh = sphere(level, 1.0).unwrap();
        let op = crate::linalg::DenseSystem::new(assemble_dl(&mesh, [0.0; 3])).unwrap();
        let (u, w) = mobility(&mesh, [0.0; 3], &op, [1.0, 0.0, 0.0], [0.0; 3]).unwrap();
        e_u.push(norm(sub(u, [1.0 / (6.0 * pi), 0.0, 0.0])) * 6.0 * pi);
        assert!(norm(w) < 1e-10, "a force alone rotates the sphere: {w:?}");
        let (u, w) = mobility(&mesh, [0.0; 3], &op, [0.0; 3], [0.0, 0.0, 1.0]).unwrap();
        e_w.push(norm(sub(w, [0.0, 0.0, 1.0 / (8.0 * pi)])) * 8.0 * pi);
        assert!(
            norm(u) < 1e-10,
            "a torque alone translates the sphere: {u:?}"
        );
    }
    eprintln!("completed double layer: translation errors {e_u:?} (rates {:.2?}), rotation errors {e_w:?} (rates {:.2?})", rates(&e_u), rates(&e_w));
    assert!(e_u[2] < 0.01 && e_w[2] < 0.01);
}

#[test]
fn platelet_resistance_matches_the_ellipsoid_closed_forms() {
    use crate::geometry::shapes::{platelet, platelet_semi_axes};
    let a = platelet_semi_axes();
    let drag = |i: usize| super::reference::ellipsoid_drag(a, i);
    let torque = |i: usize| super::reference::ellipsoid_torque(a, i);
    let mut rows = Vec::new();
    for level in 2..=4 {
        let mesh = platelet(level).unwrap();
        let r = super::rigid::resistance(&mesh, [0.0; 3]).unwrap();
        let err = |got: f64, want: f64| (got / want - 1.0).abs();
        let e = [
            err(r[0][0], drag(0)),
            err(r[2][2], drag(2)),
            err(r[3][3], torque(0)),
            err(r[5][5], torque(2)),
        ];
        eprintln!("platelet level {level}: drag across {:.4} (exact {:.4}), along the axis {:.4} ({:.4}); torque about x {:.4} ({:.4}), about the axis {:.4} ({:.4}); errors {e:?}", r[0][0], drag(0), r[2][2], drag(2), r[3][3], torque(0), r[5][5], torque(2));
        rows.push(e);
    }
    // Measured on the graded mesh, level 3 → 4: edgewise drag 0.14 % → 0.035 %, broadside drag
    // 2.1 % → 0.56 %, torques 2.6 % → 0.67 % (across the axis) and 0.17 % → 0.050 % (about it).
    // Both drags are within 1 % at level 4 (2562 vertices, solved by GMRES on the dense operator), and
    // every component falls at about second order.
    assert!(
        rows[2][0] < 0.01 && rows[2][1] < 0.01,
        "drags at level 4 {rows:?}"
    );
    for c in 0..4 {
        let rate = (rows[1][c] / rows[2][c]).log2();
        assert!(rate > 1.5, "component {c}: rate {rate} ({rows:?})");
    }
}

#[test]
fn closed_forms_reduce_to_the_sphere() {
    use super::reference::{ellipsoid_drag, ellipsoid_torque};
    let pi = std::f64::consts::PI;
    for i in 0..3 {
        assert!((ellipsoid_drag([1.0; 3], i) / (6.0 * pi) - 1.0).abs() < 1e-10);
        assert!((ellipsoid_torque([1.0; 3], i) / (8.0 * pi) - 1.0).abs() < 1e-10);
    }
    // Oblate spheroids (Happel & Brenner 1965, with e² = 1 − c²/a²): broadside
    // F = 8πa e³/(e√(1−e²) − (1 − 2e²) asin e), edgewise F = 16πa e³/((2e² + 1) asin e − e√(1−e²)).
    for c in [0.8, 0.25, 0.1] {
        let e = (1.0f64 - c * c).sqrt();
        let broadside =
            8.0 * pi * e.powi(3) / (e * (1.0 - e * e).sqrt() - (1.0 - 2.0 * e * e) * e.asin());
        let edgewise =
            16.0 * pi * e.powi(3) / ((2.0 * e * e + 1.0) * e.asin() - e * (1.0 - e * e).sqrt());
        assert!(
            (ellipsoid_drag([1.0, 1.0, c], 2) / broadside - 1.0).abs() < 1e-9,
            "c = {c}"
        );
        assert!(
            (ellipsoid_drag([1.0, 1.0, c], 0) / edgewise - 1.0).abs() < 1e-9,
            "c = {c}"
        );
    }
}

#[test]
fn completed_double_layer_is_second_kind_for_gmres() {
    use super::rigid::assemble as assemble_dl;
    use crate::linalg::gmres;
    let mesh = sphere(3, 1.0).unwrap();
    let op = assemble_dl(&mesh, [0.0; 3]);
    let b: Vec<f64> = mesh
        .vertices()
        .iter()
        .flat_map(|x| [x[1], -0.5 * x[0], 0.2 + x[2] * x[2]])
        .collect();
    let apply = |x: &[f64], out: &mut [f64]| {
        out.iter_mut().for_each(|o| *o = 0.0);
        op.mul_add(x, out);
    };
    let (x, its) = gmres(apply, &b, 1e-10, 50, 200).unwrap();
    let direct = op.clone().lu().unwrap().solve(&b);
    let err = x
        .iter()
        .zip(&direct)
        .map(|(u, v)| (u - v).abs())
        .fold(0.0, f64::max);
    eprintln!("GMRES on the completed double layer, level 3 (1926 unknowns): {its} iterations, max difference from LU {err:.2e}");
    assert!(
        its <= 30 && err < 1e-8,
        "{its} iterations, difference {err}"
    );
}

/// Simple cubic arrays (docs/references.md "Simple cubic arrays"): K(0.001) = 1.2121 (the dilute
/// series), K(0.027) = 2.008, K(0.125) = 4.292 within 1 % at level 3; the dense array of Zick &
/// Homsy (1982, Table 2) K(0.343) = 15.4 (gap 0.30 a between neighbours) within 2 % at level 4.
///
/// Measured (release build, `hemoflux validate rigid`): level 3 errors 0.28 %, 0.44 %, 0.89 %; at
/// φ = 0.125 the error falls 3.4 % → 0.89 % → 0.22 % from level 2 to 4 (rates 1.95, 2.02), at
/// φ = 0.343 12.4 % → 3.1 % → 0.78 %, at φ = 0.45 23 % → 5.2 % → 1.25 %. The large constant at high φ
/// is the flat mesh's volume deficit, which the frame correction (3 to 5 times U_s there) carries;
/// Richardson extrapolation of levels 3 and 4 gives 4.292, 15.40 and 28.08.
#[test]
fn cubic_array_drag_matches_hasimoto_and_zick_homsy() {
    use super::periodic::cubic_array_drag;
    for (phi, want, bound, level) in [
        (0.001, 1.2121, 0.01, 3),
        (0.027, 2.008, 0.01, 3),
        (0.125, 4.292, 0.01, 3),
        (0.343, 15.4, 0.02, 4),
    ] {
        let (k, its) = cubic_array_drag(phi, level, 1e-6).unwrap();
        let e = (k / want - 1.0).abs();
        eprintln!("cubic array φ = {phi}, level {level}: K = {k:.4} (reference {want}), error {e:.2e}, {its} iterations");
        assert!(e < bound, "φ = {phi}: K = {k}, reference {want}");
        assert!(its < 40, "φ = {phi}: {its} iterations");
    }
    let errors: Vec<f64> = [2, 3]
        .iter()
        .map(|&level| (cubic_array_drag(0.125, level, 1e-6).unwrap().0 / 4.292 - 1.0).abs())
        .collect();
    let rate = (errors[0] / errors[1]).log2();
    eprintln!("cubic array φ = 0.125, levels 2, 3: errors {errors:?}, rate {rate:.2}");
    assert!(rate > 1.7, "rate {rate}: {errors:?}");
}

/// A freely suspended sphere in unbounded simple shear u∞ = γ̇ z e_x (docs/references.md "Free
/// space") rotates at Ω = (γ̇/2) e_y and translates with the fluid at its center (exactly, to
/// rounding: linear flows are in the range of the discretization). Two spheres sedimenting along
/// their line of centres at distance d fall faster than one, U/U₁ = 1 + 3/(2d) − 1/d³ − 15/(4d⁴) +
/// O(d⁻⁶) (method of reflections; Batchelor 1976, the mobility functions A₁₁ + A₁₂), with U₁ the
/// single sphere's velocity on the same mesh (so the mesh's own drag error cancels). Measured at
/// d = 6, level 3: 6.2e-4.
#[test]
fn free_bodies_in_shear_and_sedimenting_pairs() {
    use super::periodic::{Body, Domain, RigidSystem};
    let pi = std::f64::consts::PI;
    let c = [0.3, -0.2, 1.5];
    let mesh = sphere(3, 1.0).unwrap().translated(c);
    let sys = RigidSystem::new(vec![Body { mesh, center: c }], Domain::Free).unwrap();
    let m = sys
        .mobility(&[[0.0; 3]], &[[0.0; 3]], &|x| [x[2], 0.0, 0.0])
        .unwrap();
    let (u, w) = m.bodies[0];
    eprintln!(
        "free sphere in shear at z = 1.5: U = {u:?}, Ω = {w:?}, {} iterations",
        m.iterations
    );
    assert!(norm(sub(u, [1.5, 0.0, 0.0])) < 5e-3 * 1.5, "{u:?}");
    assert!(norm(sub(w, [0.0, 0.5, 0.0])) < 5e-3 * 0.5, "{w:?}");

    let d = 6.0;
    let alone = RigidSystem::new(
        vec![Body {
            mesh: sphere(3, 1.0).unwrap(),
            center: [0.0; 3],
        }],
        Domain::Free,
    )
    .unwrap()
    .mobility(&[[0.0, 0.0, -1.0]], &[[0.0; 3]], &|_| [0.0; 3])
    .unwrap()
    .bodies[0]
        .0[2];
    let bodies: Vec<Body> = [[0.0, 0.0, 0.0], [0.0, 0.0, d]]
        .iter()
        .map(|&c| Body {
            mesh: sphere(3, 1.0).unwrap().translated(c),
            center: c,
        })
        .collect();
    let sys = RigidSystem::new(bodies, Domain::Free).unwrap();
    let f = [0.0, 0.0, -1.0];
    let m = sys
        .mobility(&[f, f], &[[0.0; 3]; 2], &|_| [0.0; 3])
        .unwrap();
    let want = 1.0 + 1.5 / d - 1.0 / d.powi(3) - 15.0 / (4.0 * d.powi(4));
    eprintln!(
        "single sphere: U = {alone:.6} against −1/6π = {:.6}",
        -1.0 / (6.0 * pi)
    );
    for (u, _) in &m.bodies {
        let got = u[2] / alone;
        eprintln!("pair at d = {d}: U/U1 = {got:.6} (reflections {want:.6})");
        assert!((got / want - 1.0).abs() < 1e-3, "{got}");
    }
}

/// The flow a rigid sphere induces off its surface ([`RigidSystem::velocity_at`]) against Stokes's
/// exact fields in free space: for the force F, u = (F/8π)·[(I + r̂r̂)/r + (a²/3r³)(I − 3r̂r̂)]; for
/// the torque T, the rotlet T × r/(8π r³). At points 0.02, 0.1, 0.5 and 2 a from the surface in six
/// directions; the worst error relative to the field's size falls under refinement (levels 2 → 3:
/// measured 1.5e-2 → 4.3e-3, the worst at 0.02 a) and is below 1 % at level 3.
#[test]
fn the_flow_off_a_rigid_sphere_is_stokes_exact_field() {
    use super::periodic::{Body, Domain, RigidSystem};
    let pi = std::f64::consts::PI;
    let force = [0.3, -1.0, 0.5];
    let torque = [0.2, 0.4, -1.0];
    let dirs = [
        [1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.6, 0.8, 0.0],
        [0.0, 0.6, -0.8],
        [-0.48, 0.6, 0.64],
    ];
    let targets: Vec<Vec3> = [1.02, 1.1, 1.5, 3.0]
        .into_iter()
        .flat_map(|r| dirs.iter().map(move |d| d.map(|c| c * r)))
        .collect();
    let exact = |y: Vec3| -> Vec3 {
        let r = norm(y);
        let e = y.map(|c| c / r);
        let fe = e[0] * force[0] + e[1] * force[1] + e[2] * force[2];
        let rot = cross(torque, y);
        [0, 1, 2].map(|d| {
            let stokes =
                (force[d] + e[d] * fe) / r + (force[d] - 3.0 * e[d] * fe) / (3.0 * r * r * r);
            (stokes + rot[d] / (r * r * r)) / (8.0 * pi)
        })
    };
    let mut errors = Vec::new();
    for level in [2, 3] {
        let sys = RigidSystem::new(
            vec![Body {
                mesh: sphere(level, 1.0).unwrap(),
                center: [0.0; 3],
            }],
            Domain::Free,
        )
        .unwrap();
        let m = sys.mobility(&[force], &[torque], &|_| [0.0; 3]).unwrap();
        let got = sys
            .velocity_at(&m.density, &[force], &[torque], &targets)
            .unwrap();
        let worst = targets
            .iter()
            .zip(&got)
            .map(|(y, u)| norm(sub(*u, exact(*y))) / norm(exact(*y)))
            .fold(0.0, f64::max);
        errors.push(worst);
    }
    eprintln!(
        "flow off a sphere: worst relative errors {:.2e} (level 2), {:.2e} (level 3)",
        errors[0], errors[1]
    );
    assert!(
        errors[1] < 0.01 && errors[1] < 0.5 * errors[0],
        "{errors:?}"
    );
}
