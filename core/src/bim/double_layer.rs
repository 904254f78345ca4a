//! The double layer's rows over one body's surface, the pieces every rigid-body solver assembles
//! its operator from (free space [`super::rigid`], the periodic box [`super::periodic`], and the
//! wall's coupling [`super::coupling`]): the free-space near-singular rows with the density
//! subtracted at the target, the real-space remainder of Hasimoto's stresslet over the far images,
//! and which images count as near.

#![allow(clippy::needless_range_loop)] // 3-vectors and 3 × 3 blocks, indexed together

use std::f64::consts::PI;

use super::quadrature::rule_into;
use crate::geometry::mesh::TriMesh;
use crate::geometry::vec3::{add, dot, sub, Vec3};
use crate::stokes::ewald::hasimoto_stresslet_real_block;
use crate::stokes::DirectEwald;

/// Images whose bounding box comes within this gap (in a) of the target body's are integrated with
/// the near-singular free-space rules rather than by the point rule.
pub const NEAR_GAP: f64 = 1.5;
/// Subdivision depth for near-singular triangles.
const NEAR_DEPTH: u32 = 4;
/// One rigid body: its surface (positioned in the box) and the point its torque refers to.
#[derive(Debug, Clone)]
pub struct Body {
    /// Surface mesh at its position.
    pub mesh: TriMesh,
    /// Reference point for torques and angular velocities.
    pub center: Vec3,
}

/// The index of the point of `points` nearest `y`.
pub(crate) fn nearest_point(points: &[Vec3], y: Vec3) -> usize {
    let mut best = (0, f64::INFINITY);
    for (k, x) in points.iter().enumerate() {
        let d = dot(sub(*x, y), sub(*x, y));
        if d < best.1 {
            best = (k, d);
        }
    }
    best.0
}

pub(crate) fn bounding_box(mesh: &TriMesh) -> (Vec3, Vec3) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for x in mesh.vertices() {
        for d in 0..3 {
            lo[d] = lo[d].min(x[d]);
            hi[d] = hi[d].max(x[d]);
        }
    }
    (lo, hi)
}

/// Lattice shifts n (the source box moved by n·L) that bring the source's bounding box within
/// [`NEAR_GAP`] of the target's.
pub(crate) fn near_shifts(target: (Vec3, Vec3), source: (Vec3, Vec3), l: Vec3) -> Vec<[i64; 3]> {
    let range: Vec<(i64, i64)> = (0..3)
        .map(|d| {
            // Gap along d is max(0, s_lo + nL − t_hi, t_lo − s_hi − nL).
            let lo = ((target.0[d] - source.1[d] - NEAR_GAP) / l[d]).floor() as i64;
            let hi = ((target.1[d] - source.0[d] + NEAR_GAP) / l[d]).ceil() as i64;
            (lo, hi)
        })
        .collect();
    let mut out = Vec::new();
    for i in range[0].0..=range[0].1 {
        for j in range[1].0..=range[1].1 {
            for k in range[2].0..=range[2].1 {
                let n = [i, j, k];
                let gap2: f64 = (0..3)
                    .map(|d| {
                        let s = n[d] as f64 * l[d];
                        (source.0[d] + s - target.1[d])
                            .max(target.0[d] - source.1[d] - s)
                            .max(0.0)
                            .powi(2)
                    })
                    .sum();
                if gap2 < NEAR_GAP * NEAR_GAP {
                    out.push(n);
                }
            }
        }
    }
    out
}

/// Adds to the three rows of global vertex `i` (at `x`) the free-space, density-subtracted double
/// layer of `mesh` shifted by `shift`, whose vertices start at column block `col0`. `own` is the
/// local index of the target in `mesh` when the mesh is the target's own unshifted surface (the
/// triangles touching it contribute nothing then).
#[allow(clippy::too_many_arguments)]
pub(crate) fn near_row(
    mesh: &TriMesh,
    normals: &[Vec3],
    shift: Vec3,
    col0: usize,
    x: Vec3,
    i: usize,
    own: Option<usize>,
    n: usize,
    row: &mut [f64],
) {
    let at = |r: usize, col: usize| r * 3 * n + col;
    // The stresslet's factor −6/(8π) of (r·n) r ⊗ r / r⁵.
    const FACTOR: f64 = -6.0 / (8.0 * PI);
    let mut points = Vec::with_capacity(64);
    // The density subtraction's block at the target: minus the sum of every block added, once.
    let mut subtracted = [[0.0; 3]; 3];
    for (t, tri) in mesh.triangles().iter().enumerate() {
        if own.is_some_and(|k| tri.contains(&k)) {
            continue;
        }
        let v = mesh.triangle_vertices(t).map(|p| add(p, shift));
        let nt = normals[t];
        rule_into(&v, x, None, NEAR_DEPTH, &mut points);
        // The 3 × 3 blocks of the triangle's three vertices, summed over its points in registers
        // (independent of `row`, so the points' divisions and square roots overlap).
        let mut blocks = [[[0.0; 3]; 3]; 3];
        for p in &points {
            let r = sub(p.x, x);
            let r2 = dot(r, r);
            let c = FACTOR * dot(r, nt) * p.w / (r2 * r2 * r2.sqrt());
            for (block, &b) in blocks.iter_mut().zip(&p.bary) {
                let w = c * b;
                for rr in 0..3 {
                    let wr = w * r[rr];
                    for cc in 0..3 {
                        block[rr][cc] += wr * r[cc];
                    }
                }
            }
        }
        for (block, &k) in blocks.iter().zip(tri) {
            for rr in 0..3 {
                for cc in 0..3 {
                    row[at(rr, 3 * (col0 + k) + cc)] += block[rr][cc];
                    subtracted[rr][cc] += block[rr][cc];
                }
            }
        }
    }
    for rr in 0..3 {
        for cc in 0..3 {
            row[at(rr, 3 * i + cc)] -= subtracted[rr][cc];
        }
    }
}

/// Adds to the three rows of a target at `x` the real-space remainder of the double layer of the source
/// vertices `sources` by the point rule: the Hasimoto real-space stresslet over all images within the
/// cutoff minus the free stresslet of the `near` images (both skipped at zero separation, where
/// their difference vanishes).
#[allow(clippy::too_many_arguments)]
pub(crate) fn remainder_row(
    ewald: &DirectEwald,
    points: &[Vec3],
    vector_areas: &[Vec3],
    sources: std::ops::Range<usize>,
    near: &[[i64; 3]],
    l: Vec3,
    x: Vec3,
    n: usize,
    row: &mut [f64],
) {
    let xi = ewald.params().xi;
    let tiny = 1e-12 * l.iter().fold(f64::INFINITY, |a, &b| a.min(b));
    let at = |r: usize, col: usize| r * 3 * n + col;
    for j in sources {
        let d = sub(x, points[j]);
        let m = vector_areas[j];
        // The operator maps q_j to −(1/8π) T(r):(q_j ⊗ m_j), the block −(1/8π) T_ick m_k.
        let mut b = [[0.0; 3]; 3];
        for r in ewald.real_space_separations(d) {
            if dot(r, r).sqrt() <= tiny {
                continue;
            }
            let t = hasimoto_stresslet_real_block(r, xi, m);
            for rr in 0..3 {
                for c in 0..3 {
                    b[rr][c] += t[rr][c];
                }
            }
        }
        subtract_near_free_stresslets(d, m, near, l, tiny, &mut b);
        for rr in 0..3 {
            for c in 0..3 {
                row[at(rr, 3 * j + c)] -= b[rr][c] / (8.0 * PI);
            }
        }
    }
}

/// Subtracts from the real-space stresslet block `b` of the separation `d` (source vector area `m`)
/// the free stresslets of the `near` images, the ones the near-singular rules integrate instead
/// (skipped at separations up to `tiny`, where the difference vanishes).
pub(crate) fn subtract_near_free_stresslets(
    d: Vec3,
    m: Vec3,
    near: &[[i64; 3]],
    l: Vec3,
    tiny: f64,
    b: &mut [[f64; 3]; 3],
) {
    for shift in near {
        let r = sub(d, [0, 1, 2].map(|k| shift[k] as f64 * l[k]));
        let r2 = dot(r, r);
        if r2.sqrt() <= tiny {
            continue;
        }
        let c = -6.0 * dot(r, m) / (r2 * r2 * r2.sqrt());
        for rr in 0..3 {
            for cc in 0..3 {
                b[rr][cc] -= c * r[rr] * r[cc];
            }
        }
    }
}
