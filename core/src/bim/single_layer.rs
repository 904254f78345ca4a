//! The free-space Stokes single-layer operator on a closed flat-triangle mesh, with a piecewise-linear
//! density f collocated at the vertices (µ = 1):
//!
//! (S f)(x_i) = (1/8π) ∫ S(x_i − y) · f(y) dS_y,  S(r) = I/r + r r/r³.
//!
//! A rigid body translating with U in unbounded fluid is represented by u = S f, f being minus the
//! traction the fluid exerts on it; then ∫ f dS is the drag. Triangles that touch x_i are integrated by
//! Duffy's transform about x_i, triangles within two element sizes by subdivision, the rest by a 7-point
//! rule (see [`super::quadrature::rule`]).

use std::f64::consts::PI;

use super::quadrature::{rule, TriPoint};
use crate::geometry::mesh::TriMesh;
use crate::geometry::vec3::{sub, Vec3};
use crate::linalg::Dense;
use crate::stokes::kernels::stokeslet;

/// Subdivision depth for near-singular triangles.
const NEAR_DEPTH: u32 = 4;

/// The quadrature points of triangle `t` for target vertex `i`.
fn points(mesh: &TriMesh, t: usize, i: usize) -> Vec<TriPoint> {
    let tri = mesh.triangles()[t];
    let v = mesh.triangle_vertices(t);
    let singular = tri.iter().position(|&k| k == i);
    rule(&v, mesh.vertices()[i], singular, NEAR_DEPTH)
}

/// (S f)(x_i) at every vertex, for vertex densities `f`, without forming the matrix.
///
/// # Panics
/// If `f` does not have one value per vertex.
#[track_caller]
pub fn apply(mesh: &TriMesh, f: &[Vec3]) -> Vec<Vec3> {
    assert_eq!(
        f.len(),
        mesh.n_vertices(),
        "single_layer::apply: one density value per vertex"
    );
    let xs = mesh.vertices();
    (0..mesh.n_vertices())
        .map(|i| {
            let mut u = [0.0; 3];
            for (t, tri) in mesh.triangles().iter().enumerate() {
                for p in points(mesh, t, i) {
                    let mut fy = [0.0; 3];
                    for (c, &k) in tri.iter().enumerate() {
                        for d in 0..3 {
                            fy[d] += p.bary[c] * f[k][d];
                        }
                    }
                    let s = stokeslet(sub(xs[i], p.x));
                    for a in 0..3 {
                        u[a] += p.w * (s[a][0] * fy[0] + s[a][1] * fy[1] + s[a][2] * fy[2])
                            / (8.0 * PI);
                    }
                }
            }
            u
        })
        .collect()
}

/// The operator as a dense 3N × 3N matrix, rows and columns ordered (vertex, component). Cost:
/// O(N²) kernel evaluations and 72 N² bytes.
pub fn assemble(mesh: &TriMesh) -> Dense {
    let n = mesh.n_vertices();
    let xs = mesh.vertices();
    let mut a = Dense::zeros(3 * n, 3 * n);
    for i in 0..n {
        for (t, tri) in mesh.triangles().iter().enumerate() {
            for p in points(mesh, t, i) {
                let s = stokeslet(sub(xs[i], p.x));
                for (c, &k) in tri.iter().enumerate() {
                    let w = p.w * p.bary[c] / (8.0 * PI);
                    for r in 0..3 {
                        for q in 0..3 {
                            a[(3 * i + r, 3 * k + q)] += w * s[r][q];
                        }
                    }
                }
            }
        }
    }
    a
}

/// ∫ f dS and ∫ (y − c) × f dS of a piecewise-linear vertex density: the force and the torque about
/// `c`, exact for the flat mesh (the three-edge-midpoint rule integrates the quadratic integrand).
pub fn moments(mesh: &TriMesh, f: &[Vec3], c: Vec3) -> (Vec3, Vec3) {
    let mut force = [0.0; 3];
    let mut torque = [0.0; 3];
    for (t, tri) in mesh.triangles().iter().enumerate() {
        let v = mesh.triangle_vertices(t);
        let w = mesh.face_area(t) / 3.0;
        for (a, b) in [(0, 1), (1, 2), (2, 0)] {
            let y = crate::geometry::vec3::scale(0.5, crate::geometry::vec3::add(v[a], v[b]));
            let fy =
                crate::geometry::vec3::scale(0.5, crate::geometry::vec3::add(f[tri[a]], f[tri[b]]));
            let tq = crate::geometry::vec3::cross(sub(y, c), fy);
            for d in 0..3 {
                force[d] += w * fy[d];
                torque[d] += w * tq[d];
            }
        }
    }
    (force, torque)
}
