//! A rigid body in unbounded Stokes flow by the completed double-layer formulation (Power & Miranda
//! 1987; seed eq. 8b), µ = 1.
//!
//! The flow outside the body is u = D[q] + (1/8π)[S(x − x_c)·F + R(x − x_c)·T], with D the double-layer
//! potential of a density q on the surface, S the Stokeslet and R·T = T × r/r³ the rotlet. On the
//! surface the exterior limit of D[q] is (1/2)q + PV D[q] = (1/8π)∫ T(y − x)·(q(y) − q(x))·n dS_y, so
//! with the rigid-body velocity written as the projection U + Ω × (x − x_c) = −P q onto the six rigid
//! modes (orthonormal on the surface), the mobility problem — F and T given — is the second-kind
//! equation
//!
//! (1/8π)∫ T·(q − q(x))·n dS + P q = −(1/8π)[S·F + R·T],
//!
//! which has no null space (the completion removes the rigid modes that the double layer cannot
//! carry). Densities are piecewise linear, collocated at the vertices; the integral is singularity-
//! subtracted, and flat triangles that touch the target contribute nothing (r·n = 0 on them).

use std::f64::consts::PI;

use crate::geometry::mesh::TriMesh;
use crate::geometry::vec3::{cross, dot, sub, Vec3};
use crate::linalg::{Dense, DenseSystem, GmresError};
use crate::stokes::kernels::stokeslet_apply;

/// The six rigid modes at the vertices, orthonormal for the lumped inner product Σ_k A_k a_k·b_k.
pub(crate) fn rigid_modes(mesh: &TriMesh, center: Vec3) -> (Vec<Vec<Vec3>>, Vec<f64>) {
    let areas = mesh.vertex_areas();
    let xs = mesh.vertices();
    let mut modes: Vec<Vec<Vec3>> = Vec::with_capacity(6);
    for b in 0..6 {
        let mut e = [0.0; 3];
        e[b % 3] = 1.0;
        let mut m: Vec<Vec3> = xs
            .iter()
            .map(|x| if b < 3 { e } else { cross(e, sub(*x, center)) })
            .collect();
        for prev in &modes {
            let p: f64 = (0..m.len()).map(|k| areas[k] * dot(m[k], prev[k])).sum();
            for (mk, pk) in m.iter_mut().zip(prev) {
                for d in 0..3 {
                    mk[d] -= p * pk[d];
                }
            }
        }
        let norm2: f64 = (0..m.len()).map(|k| areas[k] * dot(m[k], m[k])).sum();
        let s = 1.0 / norm2.sqrt();
        m.iter_mut()
            .for_each(|v| v.iter_mut().for_each(|c| *c *= s));
        modes.push(m);
    }
    (modes, areas)
}

/// The completed double-layer operator of one body as a dense 3N × 3N matrix. Rows are assembled on
/// all available cores; the result does not depend on their number.
pub fn assemble(mesh: &TriMesh, center: Vec3) -> Dense {
    let n = mesh.n_vertices();
    let mut a = Dense::zeros(3 * n, 3 * n);
    let threads = crate::threads().get();
    let chunk = n.div_ceil(threads).max(1);
    let normals = mesh.face_normals();
    let normals = &normals;
    crate::par::map(
        a.row_blocks_mut(3 * chunk).collect(),
        |c, rows: &mut [f64]| {
            let first = c * chunk;
            for (di, row) in rows.chunks_mut(9 * n).enumerate() {
                double_layer_row(mesh, normals, first + di, row);
            }
        },
    );
    let (modes, areas) = rigid_modes(mesh, center);
    for m in &modes {
        for i in 0..n {
            for k in 0..n {
                for row in 0..3 {
                    for col in 0..3 {
                        a[(3 * i + row, 3 * k + col)] += m[i][row] * m[k][col] * areas[k];
                    }
                }
            }
        }
    }
    a
}

/// The three rows of target vertex `i` of the singularity-subtracted double layer, row-major
/// (3 × 3N): (1/8π)∫ T(y − x_i)·(q(y) − q(x_i))·n dS_y with P1 densities.
fn double_layer_row(mesh: &TriMesh, normals: &[Vec3], i: usize, row: &mut [f64]) {
    let x = mesh.vertices()[i];
    super::double_layer::near_row(
        mesh,
        normals,
        [0.0; 3],
        0,
        x,
        i,
        Some(i),
        mesh.n_vertices(),
        row,
    );
}

/// Velocity and angular velocity of a rigid body under force `force` and torque `torque` (about
/// `center`) in unbounded fluid at rest, with the operator `op` of [`assemble`].
///
/// # Errors
/// The iterative solve did not converge.
pub fn mobility(
    mesh: &TriMesh,
    center: Vec3,
    op: &DenseSystem,
    force: Vec3,
    torque: Vec3,
) -> Result<(Vec3, Vec3), GmresError> {
    let xs = mesh.vertices();
    let rhs: Vec<f64> = xs
        .iter()
        .flat_map(|x| completion(sub(*x, center), force, torque).map(|c| -c))
        .collect();
    let (q, _) = op.solve(&rhs)?;
    // The rigid velocity −P q, then U and Ω by least squares over the vertices.
    let (modes, areas) = rigid_modes(mesh, center);
    let n = mesh.n_vertices();
    let mut v = vec![[0.0; 3]; n];
    for m in &modes {
        let c: f64 = (0..n)
            .map(|k| {
                areas[k] * (m[k][0] * q[3 * k] + m[k][1] * q[3 * k + 1] + m[k][2] * q[3 * k + 2])
            })
            .sum();
        for k in 0..n {
            for d in 0..3 {
                v[k][d] -= c * m[k][d];
            }
        }
    }
    Ok(rigid_fit(xs, &areas, center, &v))
}

/// The free-space completion flow (1/8π)[S(r)·F + T × r/r³] at separation r from the body's
/// reference point.
pub(crate) fn completion(r: Vec3, force: Vec3, torque: Vec3) -> Vec3 {
    let s = stokeslet_apply(r, force);
    let rot = cross(torque, r);
    let r3 = dot(r, r).powf(1.5);
    [0, 1, 2].map(|d| (s[d] + rot[d] / r3) / (8.0 * PI))
}

/// U and Ω minimizing Σ A_k |v_k − U − Ω × (x_k − c)|².
pub(crate) fn rigid_fit(xs: &[Vec3], areas: &[f64], center: Vec3, v: &[Vec3]) -> (Vec3, Vec3) {
    let mut m = Dense::zeros(6, 6);
    let mut b = vec![0.0; 6];
    for ((x, a), vk) in xs.iter().zip(areas).zip(v) {
        let r = sub(*x, center);
        // Columns of the map (U, Ω) ↦ U + Ω × r.
        let mut cols = [[0.0; 3]; 6];
        for d in 0..3 {
            cols[d][d] = 1.0;
            let mut e = [0.0; 3];
            e[d] = 1.0;
            cols[3 + d] = cross(e, r);
        }
        for p in 0..6 {
            b[p] += a * dot(cols[p], *vk);
            for q in 0..6 {
                m[(p, q)] += a * dot(cols[p], cols[q]);
            }
        }
    }
    let s = m.solve(&b).unwrap_or_else(|| vec![0.0; 6]);
    ([s[0], s[1], s[2]], [s[3], s[4], s[5]])
}

/// The 6 × 6 resistance matrix (force and torque for unit velocities) by inverting the mobility;
/// `None` if a solve fails (a singular or non-convergent system, a degenerate mesh).
pub fn resistance(mesh: &TriMesh, center: Vec3) -> Option<[[f64; 6]; 6]> {
    let op = DenseSystem::new(assemble(mesh, center))?;
    let mut mob = Dense::zeros(6, 6);
    for col in 0..6 {
        let mut f = [0.0; 3];
        let mut t = [0.0; 3];
        if col < 3 {
            f[col] = 1.0;
        } else {
            t[col - 3] = 1.0;
        }
        let (u, w) = mobility(mesh, center, &op, f, t).ok()?;
        for row in 0..3 {
            mob[(row, col)] = u[row];
            mob[(row + 3, col)] = w[row];
        }
    }
    let mut r = [[0.0; 6]; 6];
    for col in 0..6 {
        let mut e = vec![0.0; 6];
        e[col] = 1.0;
        let x = mob.clone().solve(&e)?;
        for row in 0..6 {
            r[row][col] = x[row];
        }
    }
    Some(r)
}
