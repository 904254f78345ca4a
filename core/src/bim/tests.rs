//! The single-layer operator against the exact solutions for a rigid sphere in unbounded Stokes flow
//! (VALIDATION.md "Free space"): with µ = a = 1, a sphere translating with U has the uniform density
//! f = (3/2) U (minus the traction), rotating with Ω the density f = 3 Ω × n; drag 6πU, torque 8πΩ.

use super::single_layer::{apply, assemble, moments};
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
    // Flat triangles and P1 densities: second order in the edge length.
    for r in rates(&e_t).iter().chain(rates(&e_r).iter()) {
        assert!(*r > 1.7, "rates {:?} {:?}", rates(&e_t), rates(&e_r));
    }
    assert!(
        e_t[2] < 1e-2 && e_r[2] < 1e-2,
        "level 3: {} {}",
        e_t[2],
        e_r[2]
    );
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
