//! The free-space Stokes single-layer operator on a closed flat-triangle mesh, with a piecewise-linear
//! density f collocated at the vertices (µ = 1):
//!
//! (S f)(x_i) = (1/8π) ∫ S(x_i − y) · f(y) dS_y,  S(r) = I/r + r r/r³.
//!
//! A rigid body translating with U in unbounded fluid is represented by u = S f, f being minus the
//! traction the fluid exerts on it; then ∫ f dS is the drag. Triangles that touch x_i are integrated by
//! Duffy's transform about x_i, triangles within two element sizes by subdivision, the rest by a 7-point
//! rule (see [`super::quadrature::rule`]).
//!
//! [`apply_local`] is the same operator for time stepping: the vertex rule Σ_j A_j S(x_i − x_j) f_j
//! (A_j the barycentric areas) over the far surface and the accurate rules over the triangles near x_i,
//! on all cores; several times cheaper than [`apply`], with the same order of accuracy.

use std::f64::consts::PI;

use super::quadrature::{rule, rule_into, TriPoint};
use crate::geometry::mesh::TriMesh;
use crate::geometry::vec3::{norm, sub, Vec3};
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

/// Triangles closer to a target than this many of their longest edges (from the centroid) are
/// integrated accurately by [`apply_local`]; farther ones by the vertex rule.
pub const LOCAL_RADIUS: f64 = 3.0;

/// (S f)(x_i) at every vertex, for vertex densities `f`: the vertex rule over the triangles farther
/// than [`LOCAL_RADIUS`] of their longest edges from x_i, the rules of [`apply`] over the nearer ones
/// (x_i's own triangles by Duffy's transform), rows spread over all available cores. The result does
/// not depend on their number.
///
/// # Panics
/// If `f` does not have one value per vertex.
#[track_caller]
pub fn apply_local(mesh: &TriMesh, f: &[Vec3]) -> Vec<Vec3> {
    assert_eq!(
        f.len(),
        mesh.n_vertices(),
        "single_layer::apply_local: one density value per vertex"
    );
    local_rows(mesh, f, true)
}

/// The periodic single layer (µ = 1) at every vertex, for vertex densities `f`: the vertex rule by
/// the smooth particle-mesh Ewald sum `spme` (every periodic image, a vertex's own images included),
/// and over the triangles near each vertex the same free-space local correction as [`apply_local`]
/// (the periodic kernel's smooth remainder is left to the vertex rule there).
///
/// # Errors
/// A non-finite vertex or density, or two vertices that coincide modulo the box.
///
/// # Panics
/// If `f` does not have one value per vertex.
#[track_caller]
pub fn apply_periodic(
    mesh: &TriMesh,
    f: &[Vec3],
    spme: &crate::stokes::spme::Spme,
) -> Result<Vec<Vec3>, crate::stokes::StokesError> {
    assert_eq!(
        f.len(),
        mesh.n_vertices(),
        "single_layer::apply_periodic: one density value per vertex"
    );
    let areas = mesh.vertex_areas();
    let forces: Vec<Vec3> = f
        .iter()
        .zip(&areas)
        .map(|(g, a)| g.map(|c| c * a))
        .collect();
    let mut u = vec![[0.0; 3]; f.len()];
    let threads = crate::threads();
    spme.apply(
        mesh.vertices(),
        &forces,
        crate::stokes::Parallelism::Threads(threads),
        &mut u,
    )?;
    for (ui, ci) in u.iter_mut().zip(local_rows(mesh, f, false)) {
        for d in 0..3 {
            ui[d] += ci[d];
        }
    }
    Ok(u)
}

/// Per triangle of `mesh`: its vertices, centroid, a third of its area and the squared radius within
/// which a target gets the accurate rule ([`LOCAL_RADIUS`] longest edges).
type NearGeometry = Vec<([Vec3; 3], Vec3, f64, f64)>;

fn near_geometry(mesh: &TriMesh) -> NearGeometry {
    (0..mesh.n_triangles())
        .map(|t| {
            let v = mesh.triangle_vertices(t);
            let c = [0, 1, 2].map(|d| (v[0][d] + v[1][d] + v[2][d]) / 3.0);
            let edge = (0..3)
                .map(|k| norm(sub(v[(k + 1) % 3], v[k])))
                .fold(0.0, f64::max);
            (v, c, mesh.face_area(t) / 3.0, (LOCAL_RADIUS * edge).powi(2))
        })
        .collect()
}

/// 8π times the local correction at `x`: over the triangles within their near radius of `x` (and
/// those touching vertex `own`, when `x` is that vertex), the accurate integral of the linear density
/// minus the vertex rule's share of that triangle.
fn correction_at(
    mesh: &TriMesh,
    geometry: &NearGeometry,
    f: &[Vec3],
    x: Vec3,
    own: Option<usize>,
    u: &mut Vec3,
) {
    let xs = mesh.vertices();
    let mut add = |w: f64, y: Vec3, fy: Vec3| {
        let s = stokeslet(sub(x, y));
        for a in 0..3 {
            u[a] += w * (s[a][0] * fy[0] + s[a][1] * fy[1] + s[a][2] * fy[2]);
        }
    };
    let mut points = Vec::with_capacity(64);
    for (t, tri) in mesh.triangles().iter().enumerate() {
        let (v, c, third, r2) = &geometry[t];
        let d = sub(*c, x);
        let singular = own.and_then(|i| tri.iter().position(|&k| k == i));
        if singular.is_none() && d[0] * d[0] + d[1] * d[1] + d[2] * d[2] > *r2 {
            continue;
        }
        for &k in tri {
            if Some(k) != own {
                add(-third, xs[k], f[k]);
            }
        }
        rule_into(v, x, singular, NEAR_DEPTH, &mut points);
        for p in &points {
            let mut fy = [0.0; 3];
            for (b, &k) in tri.iter().enumerate() {
                for e in 0..3 {
                    fy[e] += p.bary[b] * f[k][e];
                }
            }
            add(p.w, p.x, fy);
        }
    }
}

/// Evaluates `row(k)` for k < n on all available cores, in a fixed assignment of rows to threads.
pub(crate) fn rows_in_parallel(n: usize, row: impl Fn(usize) -> Vec3 + Sync) -> Vec<Vec3> {
    let threads = crate::threads().get();
    let chunk = n.div_ceil(threads).max(1);
    let mut out = vec![[0.0; 3]; n];
    std::thread::scope(|scope| {
        for (c, block) in out.chunks_mut(chunk).enumerate() {
            let row = &row;
            scope.spawn(move || {
                for (k, u) in block.iter_mut().enumerate() {
                    *u = row(c * chunk + k);
                }
            });
        }
    });
    out
}

/// The rows of [`apply_local`]: with `vertex_rule`, the free-space vertex rule plus the local
/// correction, otherwise the local correction alone.
pub(crate) fn local_rows(mesh: &TriMesh, f: &[Vec3], vertex_rule: bool) -> Vec<Vec3> {
    let n = mesh.n_vertices();
    let xs = mesh.vertices();
    let areas = mesh.vertex_areas();
    let geometry = near_geometry(mesh);
    rows_in_parallel(n, |i| {
        let x = xs[i];
        let mut u = [0.0; 3];
        if vertex_rule {
            for j in 0..n {
                if j != i {
                    let s = stokeslet(sub(x, xs[j]));
                    for a in 0..3 {
                        u[a] +=
                            areas[j] * (s[a][0] * f[j][0] + s[a][1] * f[j][1] + s[a][2] * f[j][2]);
                    }
                }
            }
        }
        correction_at(mesh, &geometry, f, x, Some(i), &mut u);
        u.map(|c| c / (8.0 * PI))
    })
}

/// The free-space local correction of the single layer of `mesh` (vertex densities `f`) at points off
/// the surface: at each target, over the triangles within [`LOCAL_RADIUS`] of their longest edges, the
/// accurate integral (near-singular subdivision) minus the vertex rule's share of them, 1/8π
/// included; zero at targets far from every triangle. Added to a vertex-rule sum (free-space or
/// periodic, whose smooth remainder the vertex rule carries) it gives the accurate single layer near
/// the surface. Targets are taken as given: the caller chooses the periodic image.
///
/// # Panics
/// If `f` does not have one value per vertex.
#[track_caller]
pub fn near_correction(mesh: &TriMesh, f: &[Vec3], targets: &[Vec3]) -> Vec<Vec3> {
    assert_eq!(
        f.len(),
        mesh.n_vertices(),
        "single_layer::near_correction: one density value per vertex"
    );
    let geometry = near_geometry(mesh);
    let reach = geometry.iter().map(|g| g.3).fold(0.0, f64::max).sqrt();
    let (lo, hi) = mesh.vertices().iter().fold(
        ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
        |(lo, hi), x| {
            (
                [0, 1, 2].map(|d| lo[d].min(x[d])),
                [0, 1, 2].map(|d| hi[d].max(x[d])),
            )
        },
    );
    let near = |x: &Vec3| (0..3).all(|d| x[d] >= lo[d] - reach && x[d] <= hi[d] + reach);
    rows_in_parallel(targets.len(), |k| {
        let x = targets[k];
        let mut u = [0.0; 3];
        if near(&x) {
            correction_at(mesh, &geometry, f, x, None, &mut u);
        }
        u.map(|c| c / (8.0 * PI))
    })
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
