//! Rigid bodies coupled to the no-slip wall of the periodic box (docs/design.md "Rigid bodies and
//! the wall"): the wall's traction f is eliminated through the FFT-diagonalized wall operator W, so
//! the unknowns stay the bodies' double-layer densities.
//!
//! With u = u∞ + D[q] + C + S_W[f] (C the completion Stokeslets and rotlets, S_W the wall's single
//! layer) and u∞ = 0 on the wall, no slip on the wall is W f = −(D[q] + C) there, and the bodies'
//! equation becomes the Schur complement
//!
//! A q − S_W[W⁻¹ D[q]] = −C − u∞ + S_W[W⁻¹ C]  on the bodies.
//!
//! The two cross operators are split like the bodies' own (module [`super::periodic`]): a dense part
//! over the wall nodes within the real-space cutoff of a body, holding the real-space Hasimoto
//! kernels by the point rule, the free-space near-singular integrals of the bodies' double layer at
//! wall nodes near a body, and, for body points closer than [`LOCAL_HEIGHT`] wall spacings to the
//! wall, the free-space single layer of the nearby wall cells integrated accurately over the bilinear
//! interpolant of f (minus the point rule it replaces); the wave sums run matrix-free.

#![allow(clippy::needless_range_loop)] // 3-vectors and 3 × 3 blocks, indexed together

use std::collections::HashMap;
use std::f64::consts::PI;
use std::sync::Arc;

use super::double_layer::{
    bounding_box, near_row, near_shifts, nearest_point, subtract_near_free_stresslets, Body,
};
use super::wall::WallOperator;
use crate::geometry::vec3::{norm, sub, Vec3};
use crate::linalg::Dense;
use crate::stokes::ewald::{hasimoto_real_block, hasimoto_real_pair_blocks};
use crate::stokes::kernels::stokeslet;
use crate::stokes::{DirectEwald, Parallelism, StokesError};

/// Body points closer to the wall than this many wall spacings get the accurate local wall integral.
pub const LOCAL_HEIGHT: f64 = 3.0;

/// What the laterally uniform in-plane flow (the k_x = k_y = 0 modes) of the periodic kernels is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LateralMean {
    /// Kept, as Hasimoto's sum has it: the bodies' lateral images form force sheets that drive a
    /// mean shear flow against the wall, and the cell-mean velocity is zero (the flow rate is fixed).
    /// The channel's scenes.
    #[default]
    Kept,
    /// Removed from every kernel: the model of a single body over an unbounded wall, whose force
    /// goes to the wall far away. The removed part is closed-form: with K(z) = z²/2L_z − |z|/2 +
    /// L_z/12 (the zero-mean periodic Green's function of d²/dz²) and A = L_x L_y, the Stokeslet
    /// loses (8π/A)K(z)(I − ẑẑ), the stresslet's in-plane components (8π/A)K′(z)(s_zi + s_iz), the
    /// rotlet's (4π/A)K′(z) ẑ × t, and the wall's mean tractions become null modes. The error left by
    /// the lateral images then falls as (a/L)³ instead of a h/A.
    Excluded,
}

/// K(z) of [`LateralMean::Excluded`], periodic with period `lz`.
pub fn mean_green(z: f64, lz: f64) -> f64 {
    let z = z.rem_euclid(lz);
    z * z / (2.0 * lz) - 0.5 * z + lz / 12.0
}

/// K′(z) of [`LateralMean::Excluded`] (zero at z = 0, where it jumps by −1).
pub fn mean_green_slope(z: f64, lz: f64) -> f64 {
    let z = z.rem_euclid(lz);
    if z == 0.0 {
        0.0
    } else {
        z / lz - 0.5
    }
}

/// The bodies–wall cross operators.
#[derive(Clone)]
pub struct WallCoupling {
    wall: Arc<WallOperator>,
    nodes: Vec<Vec3>,
    /// Wall nodes that interact with a body in real space (global node indices).
    active: Vec<usize>,
    /// (3 · active) × 3n: the bodies' double layer at the active wall nodes (real-space and near).
    dl: Dense,
    /// What happens to the laterally uniform in-plane flow.
    mean: LateralMean,
    /// (3 · active) × 3n: the transpose of the wall's single layer at the body vertices (real space,
    /// local correction), a row per node component.
    sl_t: Dense,
}

/// Adds to the three rows of a wall node at `y`, in `dl`, the real-space remainder of the double
/// layer of the source vertices `sources` (as [`super::double_layer::remainder_row`]), and in `sl_t`,
/// the node's rows of the transposed wall single layer at those vertices, h² S_R/8π per pair (the
/// Hasimoto real-space Stokeslet over the same images): one erfc per image pair for both.
#[allow(clippy::too_many_arguments)]
fn remainder_and_single_layer(
    ewald: &DirectEwald,
    points: &[Vec3],
    vector_areas: &[Vec3],
    sources: std::ops::Range<usize>,
    near: &[[i64; 3]],
    y: Vec3,
    area: f64,
    xi: f64,
    (dl, sl_t): (&mut [f64], &mut [f64]),
) {
    let l = ewald.periodic_box().lengths();
    let n = dl.len() / 9;
    let tiny = 1e-12 * l.iter().fold(f64::INFINITY, |a, &b| a.min(b));
    let at = |r: usize, col: usize| r * 3 * n + col;
    for j in sources {
        let d = sub(y, points[j]);
        let m = vector_areas[j];
        let (mut t, mut g) = ([[0.0; 3]; 3], [[0.0; 3]; 3]);
        for r in ewald.real_space_separations(d) {
            if norm(r) <= tiny {
                continue;
            }
            let (tb, gb) = hasimoto_real_pair_blocks(r, xi, m);
            for rr in 0..3 {
                for cc in 0..3 {
                    t[rr][cc] += tb[rr][cc];
                    g[rr][cc] += gb[rr][cc];
                }
            }
        }
        subtract_near_free_stresslets(d, m, near, l, tiny, &mut t);
        for rr in 0..3 {
            for cc in 0..3 {
                dl[at(rr, 3 * j + cc)] -= t[rr][cc] / (8.0 * PI);
                // sl[3j + cc][3a + rr] = h² S_R[cc][rr]/8π, stored transposed.
                sl_t[at(rr, 3 * j + cc)] += area * g[cc][rr] / (8.0 * PI);
            }
        }
    }
}

impl std::fmt::Debug for WallCoupling {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WallCoupling")
            .field("wall", &self.wall)
            .field("active_nodes", &self.active.len())
            .finish_non_exhaustive()
    }
}

impl WallCoupling {
    /// Assembles the dense cross operators for the bodies (vertices `points`, lumped vector areas
    /// `vector_areas`, body `b` owning `offsets[b]..offsets[b + 1]`).
    pub(crate) fn new(
        wall: Arc<WallOperator>,
        ewald: &DirectEwald,
        bodies: &[Body],
        offsets: &[usize],
        points: &[Vec3],
        vector_areas: &[Vec3],
        mean: LateralMean,
    ) -> Self {
        let bx = *ewald.periodic_box();
        let l = bx.lengths();
        let n = points.len();
        let nodes = wall.nodes();
        let h = wall.spacing();
        let area = h * h;
        let rc = ewald.params().r_cut;
        let boxes: Vec<(Vec3, Vec3)> = bodies.iter().map(|b| bounding_box(&b.mesh)).collect();
        // Active nodes: within the cutoff of some vertex (minimum image), or near a body.
        let mut within = vec![false; nodes.len()];
        for x in points {
            for j in nodes_within(&wall, *x, rc) {
                within[j] = within[j] || norm(bx.minimum_image(sub(*x, nodes[j]))) < rc;
            }
        }
        let active: Vec<usize> = (0..nodes.len())
            .filter(|&j| {
                within[j]
                    || boxes
                        .iter()
                        .any(|bb| !near_shifts((nodes[j], nodes[j]), *bb, l).is_empty())
            })
            .collect();
        let na = active.len();
        let normals: Vec<Vec<Vec3>> = bodies.iter().map(|b| b.mesh.face_normals()).collect();
        let mut dl = Dense::zeros(3 * na, 3 * n);
        // The wall's single layer at the vertices is stored by node (its transpose), so that one
        // pass over the node–vertex pairs fills both operators with one erfc per pair.
        let mut sl_t = Dense::zeros(3 * na, 3 * n);
        let threads = crate::threads().get();
        let chunk = na.div_ceil(threads).max(1);
        let xi = ewald.params().xi;
        {
            let (active, nodes, normals, boxes) = (&active, &nodes, &normals, &boxes);
            let blocks: Vec<(&mut [f64], &mut [f64])> = dl
                .row_blocks_mut(3 * chunk)
                .zip(sl_t.row_blocks_mut(3 * chunk))
                .collect();
            crate::par::map(blocks, |c, (rows, sl_rows): (&mut [f64], &mut [f64])| {
                for (di, (row, sl_row)) in rows
                    .chunks_mut(9 * n)
                    .zip(sl_rows.chunks_mut(9 * n))
                    .enumerate()
                {
                    let y = nodes[active[c * chunk + di]];
                    for (b, body) in bodies.iter().enumerate() {
                        let shifts = near_shifts((y, y), boxes[b], l);
                        for shift in &shifts {
                            let s = [0, 1, 2].map(|d| shift[d] as f64 * l[d]);
                            // Subtract the density at the nearest vertex: exact, since
                            // ∫ T·n dS = 0 outside a closed surface.
                            let k = nearest_point(&points[offsets[b]..offsets[b + 1]], sub(y, s));
                            near_row(
                                &body.mesh,
                                &normals[b],
                                s,
                                offsets[b],
                                y,
                                offsets[b] + k,
                                None,
                                n,
                                row,
                            );
                        }
                        remainder_and_single_layer(
                            ewald,
                            points,
                            vector_areas,
                            offsets[b]..offsets[b + 1],
                            &shifts,
                            y,
                            area,
                            xi,
                            (row, sl_row),
                        );
                    }
                }
            });
        }
        let column: HashMap<usize, usize> =
            active.iter().enumerate().map(|(a, &j)| (j, a)).collect();
        let local: Vec<Vec<(usize, [[f64; 3]; 3])>> =
            crate::par::map((0..n).collect(), |_, i: usize| {
                local_correction(&wall, points[i])
            });
        for (i, blocks) in local.into_iter().enumerate() {
            for (j, block) in blocks {
                // Nodes near a body point are within the cutoff, so active.
                let Some(&a) = column.get(&j) else { continue };
                for rr in 0..3 {
                    for cc in 0..3 {
                        sl_t[(3 * a + cc, 3 * i + rr)] += block[rr][cc];
                    }
                }
            }
        }
        WallCoupling {
            wall,
            nodes,
            active,
            dl,
            mean,
            sl_t,
        }
    }

    /// Wall nodes.
    pub fn nodes(&self) -> &[Vec3] {
        &self.nodes
    }

    /// Wall nodes interacting with a body in real space.
    pub fn active_nodes(&self) -> usize {
        self.active.len()
    }

    /// The wall operator.
    pub fn wall(&self) -> &WallOperator {
        &self.wall
    }

    /// The wall traction that cancels the velocity `g` at the nodes: f = −W⁻¹ g, as nodal values.
    pub fn traction_for(&self, g: &[Vec3]) -> Vec<Vec3> {
        let f = match self.mean {
            LateralMean::Kept => self.wall.solve(g),
            LateralMean::Excluded => self.wall.solve_without_mean(g),
        };
        f.into_iter().map(|v| v.map(|c| -c)).collect()
    }

    /// The treatment of the laterally uniform flow.
    pub fn lateral_mean(&self) -> LateralMean {
        self.mean
    }

    /// Adds to `g` (one vector per wall node) the dense part of the bodies' double layer D[q].
    pub fn add_double_layer(&self, q: &[f64], g: &mut [Vec3]) {
        let mut y = vec![0.0; 3 * self.active.len()];
        self.dl.mul_add(q, &mut y);
        for (a, &j) in self.active.iter().enumerate() {
            for d in 0..3 {
                g[j][d] += y[3 * a + d];
            }
        }
    }

    /// Adds to `y` (3n) the dense part of the wall's single layer of the nodal traction `f` at the
    /// body vertices, and returns the point forces h² f_j for the wave sum.
    pub fn add_single_layer(&self, f: &[Vec3], y: &mut [f64]) -> Vec<Vec3> {
        let fa: Vec<f64> = self.active.iter().flat_map(|&j| f[j]).collect();
        self.sl_t.mul_transpose_add(&fa, y);
        let area = self.wall.spacing().powi(2);
        f.iter().map(|v| v.map(|c| c * area)).collect()
    }

    /// The wall's single layer of the nodal traction `f` at any points `targets`: the point rule
    /// h² f_j with the Hasimoto split (real space over the nodes within the cutoff, the wave sum),
    /// and the accurate local integral of the cells under targets closer than [`LOCAL_HEIGHT`]
    /// spacings to the wall (as at the body vertices).
    ///
    /// # Errors
    /// A target that is not finite or lies on a wall node (where the point rule is singular).
    pub fn single_layer_at(
        &self,
        ewald: &DirectEwald,
        f: &[Vec3],
        targets: &[Vec3],
    ) -> Result<Vec<Vec3>, StokesError> {
        let h = self.wall.spacing();
        let (nx, ny) = self.wall.shape();
        let bx = *ewald.periodic_box();
        for (index, x) in targets.iter().enumerate() {
            if x.iter().any(|c| !c.is_finite()) {
                return Err(StokesError::NonFinite {
                    what: "target",
                    index,
                });
            }
            let (i, j) = ((x[0] / h).round(), (x[1] / h).round());
            let d = bx.minimum_image(sub(*x, [i * h, j * h, 0.0]));
            if norm(d) < 1e-9 * h {
                let node = (i as i64).rem_euclid(nx as i64) as usize * ny
                    + (j as i64).rem_euclid(ny as i64) as usize;
                return Err(StokesError::Coincident {
                    target_index: index,
                    source_index: node,
                    distance: norm(d),
                });
            }
        }
        let area = h * h;
        let xi = ewald.params().xi;
        let rc = ewald.params().r_cut;
        let near = |x: Vec3| -> Vec3 {
            let mut u = [0.0; 3];
            for j in nodes_within(&self.wall, x, rc) {
                let (y, fj) = (self.nodes[j], f[j]);
                for r in ewald.real_space_separations(sub(x, y)) {
                    let b = hasimoto_real_block(r, xi);
                    for rr in 0..3 {
                        u[rr] += area * (b[rr][0] * fj[0] + b[rr][1] * fj[1] + b[rr][2] * fj[2])
                            / (8.0 * PI);
                    }
                }
            }
            for (j, block) in local_correction(&self.wall, x) {
                for rr in 0..3 {
                    u[rr] +=
                        block[rr][0] * f[j][0] + block[rr][1] * f[j][1] + block[rr][2] * f[j][2];
                }
            }
            u
        };
        let mut u = super::single_layer::rows_in_parallel(targets.len(), |t| near(targets[t]));
        let forces: Vec<Vec3> = f.iter().map(|v| v.map(|c| c * area)).collect();
        let mut far = vec![[0.0; 3]; targets.len()];
        self.fourier_single_layer(ewald, &forces, targets, &mut far)?;
        for (a, b) in u.iter_mut().zip(&far) {
            for d in 0..3 {
                a[d] += b[d];
            }
        }
        Ok(u)
    }

    /// The wave sum of the wall's point forces (one per node) at `targets`, the nodes' structure
    /// factors by FFT ([`DirectEwald::fourier_part_from_plane`]).
    pub(crate) fn fourier_single_layer(
        &self,
        ewald: &DirectEwald,
        forces: &[Vec3],
        targets: &[Vec3],
        out: &mut [Vec3],
    ) -> Result<(), StokesError> {
        ewald.fourier_part_from_plane(
            self.wall.plane(),
            forces,
            targets,
            Parallelism::Threads(crate::threads()),
            out,
        )
    }
}

/// In increasing order, the wall nodes whose lateral offset from `x` (periodically) is within
/// `r` along both axes, and one more on each side: every node that can lie within a distance r
/// of x.
fn nodes_within(wall: &WallOperator, x: Vec3, r: f64) -> Vec<usize> {
    let [lx, ly, _] = wall.periodic_box().lengths();
    let (nx, ny) = wall.shape();
    let h = wall.spacing();
    let window = |p: f64, l: f64, n: usize| -> Vec<usize> {
        let p = p.rem_euclid(l);
        let (lo, hi) = (((p - r) / h).floor() as i64, ((p + r) / h).ceil() as i64);
        if hi - lo + 1 >= n as i64 {
            return (0..n).collect();
        }
        let mut v: Vec<usize> = (lo..=hi).map(|i| i.rem_euclid(n as i64) as usize).collect();
        v.sort_unstable();
        v
    };
    let (is, js) = (window(x[0], lx, nx), window(x[1], ly, ny));
    is.iter()
        .flat_map(|&i| js.iter().map(move |&j| i * ny + j))
        .collect()
}

/// The local correction of the wall's single layer at a point `x` closer than [`LOCAL_HEIGHT`]
/// spacings to the wall: for the cells around its foot, ∫ S(x − y)·f̃(y) dA over the bilinear
/// interpolant f̃ of the nodal tractions (in closed form, [`bilinear_cell_integrals`]) minus the
/// trapezoidal rule that the point sum applies to the same cells, both free-space, 1/8π
/// included. Returns one 3 × 3 block per wall node, in increasing node order.
pub fn local_correction(wall: &WallOperator, x: Vec3) -> Vec<(usize, [[f64; 3]; 3])> {
    let [lx, ly, lz] = wall.periodic_box().lengths();
    let h = wall.spacing();
    let (nx, ny) = wall.shape();
    let zt = x[2].rem_euclid(lz);
    let (delta, dz) = if zt <= 0.5 * lz {
        (zt, zt)
    } else {
        (lz - zt, zt - lz)
    };
    if delta >= LOCAL_HEIGHT * h {
        return Vec::new();
    }
    let px = x[0].rem_euclid(lx);
    let py = x[1].rem_euclid(ly);
    let i0 = (px / h).floor() as i64;
    let j0 = (py / h).floor() as i64;
    let p = (LOCAL_HEIGHT * h.max(delta) / h).ceil() as i64 + 1;
    // The window's nodes, local (li, lj) from the corner (i0 − p, j0 − p): the cells' exact
    // integrals summed per node, and how many of the window's cells hold each node (the point rule
    // gives each of its cells h²/4 of the node's value).
    let m = (2 * p + 2) as usize;
    // The antiderivatives at every node of the window, each shared by up to four cells.
    let d = height_floor(dz, h);
    let offset = |l: usize, i0: i64, q: f64| (i0 - p + l as i64) as f64 * h - q;
    let at_nodes: Vec<[f64; 17]> = (0..m * m)
        .map(|k| antiderivatives(offset(k / m, i0, px), offset(k % m, j0, py), d))
        .collect();
    let mut exact_sum = vec![[[0.0; 3]; 3]; m * m];
    let mut cells_of = vec![0u8; m * m];
    for li in 0..m - 1 {
        for lj in 0..m - 1 {
            let corners =
                [(1, 1), (1, 0), (0, 1), (0, 0)].map(|(a, b)| at_nodes[(li + a) * m + lj + b]);
            let (u0, v0) = (offset(li, i0, px), offset(lj, j0, py));
            let exact = cell_from_antiderivatives(&corners, u0, v0, h, dz);
            for (c, (a, b)) in [(0, 0), (1, 0), (0, 1), (1, 1)].into_iter().enumerate() {
                let k = (li + a) * m + lj + b;
                cells_of[k] += 1;
                for aa in 0..3 {
                    for bb in 0..3 {
                        exact_sum[k][aa][bb] += exact[c][aa][bb];
                    }
                }
            }
        }
    }
    let scale = 1.0 / (8.0 * PI);
    let mut blocks: Vec<(usize, [[f64; 3]; 3])> = Vec::with_capacity(m * m);
    for li in 0..m {
        for lj in 0..m {
            let k = li * m + lj;
            let (ci, cj) = (i0 - p + li as i64, j0 - p + lj as i64);
            let g = stokeslet([px - ci as f64 * h, py - cj as f64 * h, dz]);
            let point = 0.25 * h * h * f64::from(cells_of[k]);
            let mut block = [[0.0; 3]; 3];
            for aa in 0..3 {
                for bb in 0..3 {
                    block[aa][bb] = scale * (exact_sum[k][aa][bb] - point * g[aa][bb]);
                }
            }
            let node = ci.rem_euclid(nx as i64) as usize * ny + cj.rem_euclid(ny as i64) as usize;
            blocks.push((node, block));
        }
    }
    // Ordered by node, so that sums over the blocks are the same in every process; a window wider
    // than the wall holds a node twice, merged in window order.
    blocks.sort_by_key(|&(node, _)| node);
    blocks.dedup_by(|later, kept| {
        if later.0 != kept.0 {
            return false;
        }
        for aa in 0..3 {
            for bb in 0..3 {
                kept.1[aa][bb] += later.1[aa][bb];
            }
        }
        true
    });
    blocks
}

/// ln(s + ρ) for ρ = √(s² + q²), without the cancellation of s + ρ at s < 0: there it is
/// ln(q²/(ρ − s)).
fn log_sum(s: f64, rho: f64, q2: f64) -> f64 {
    if s >= 0.0 {
        (s + rho).ln()
    } else {
        (q2 / (rho - s)).ln()
    }
}

/// ∫ N_c(y) S(x − y) dA_y over the square wall cell [x₀, x₀ + h] × [y₀, y₀ + h] at height `dz` below
/// the target (`dz` = x_z − y_z, either sign), in closed form, for the cell's four bilinear shape
/// functions N_c (corners (0, 0), (1, 0), (0, 1), (1, 1)), S = I/ρ + r r/ρ³ without the 1/8π;
/// `u0`, `v0` are the cell's lower corner minus the target's lateral position.
///
/// With (u, v) = y − x laterally and ρ² = u² + v² + δ², every entry is a sum of
/// J(i, j, k) = ∫∫ uⁱ vʲ ρ⁻ᵏ du dv (i, j ≤ 3, k = 1, 3), each the corner sum of an antiderivative
/// F with ∂²F/∂u∂v = uⁱvʲρ⁻ᵏ built from A = asinh(u/√(v² + δ²)), B = asinh(v/√(u² + δ²)),
/// T = atan(uv/(δρ)) and ρ (terms of one variable alone cancel in the corner sum and are left out).
pub fn bilinear_cell_integrals(u0: f64, v0: f64, h: f64, dz: f64) -> [[[f64; 3]; 3]; 4] {
    let d = height_floor(dz, h);
    let corners = [(u0 + h, v0 + h), (u0 + h, v0), (u0, v0 + h), (u0, v0)]
        .map(|(u, v)| antiderivatives(u, v, d));
    cell_from_antiderivatives(&corners, u0, v0, h, dz)
}

/// |dz|, floored: a target on the wall's plane is a wall penetration, which the scenes stop
/// before; the floor keeps the closed forms finite (their limit δ → 0 exists).
fn height_floor(dz: f64, h: f64) -> f64 {
    dz.abs().max(1e-12 * h)
}

/// The antiderivatives F of [`bilinear_cell_integrals`] at one corner (u, v), height δ = `d`: J(0, 0,
/// 1), J(1, 0, 1), J(0, 1, 1), J(1, 1, 1), δ² J(0, 0, 3), then J(i, j, 3) for (i, j) = (1, 0), (0,
/// 1), (1, 1), (2, 0), (0, 2), (3, 0), (0, 3), (2, 1), (1, 2), (3, 1), (1, 3), (2, 2).
fn antiderivatives(u: f64, v: f64, d: f64) -> [f64; 17] {
    let d2 = d * d;
    let (u2, v2) = (u * u, v * v);
    let rho = (u2 + v2 + d2).sqrt();
    let a = log_sum(u, rho, v2 + d2);
    let b = log_sum(v, rho, u2 + d2);
    let t = (u * v / (d * rho)).atan();
    let rho3 = rho * rho * rho;
    [
        u * b + v * a - d * t,
        0.5 * ((u2 + d2) * b + v * rho),
        0.5 * ((v2 + d2) * a + u * rho),
        rho3 / 3.0,
        d * t,
        -b,
        -a,
        -rho,
        v * a - d * t,
        u * b - d * t,
        d2 * b + v * rho,
        d2 * a + u * rho,
        0.5 * (v2 + d2) * a - 0.5 * u * rho,
        0.5 * (u2 + d2) * b - 0.5 * v * rho,
        (v2 + d2) * rho - rho3 / 3.0,
        (u2 + d2) * rho - rho3 / 3.0,
        (v2 * v * a + u2 * u * b - u * v * rho + d2 * d * t) / 3.0,
    ]
}

/// The blocks of [`bilinear_cell_integrals`] from the antiderivatives at the cell's corners (u₀ +
/// h, v₀ + h), (u₀ + h, v₀), (u₀, v₀ + h), (u₀, v₀).
fn cell_from_antiderivatives(
    corners: &[[f64; 17]; 4],
    u0: f64,
    v0: f64,
    h: f64,
    dz: f64,
) -> [[[f64; 3]; 3]; 4] {
    let d = height_floor(dz, h);
    let d2 = d * d;
    let j: [f64; 17] =
        std::array::from_fn(|k| corners[0][k] - corners[1][k] - corners[2][k] + corners[3][k]);
    // J[k][i][j] for the needed (i, j), k = 0 for ρ⁻¹, 1 for ρ⁻³ (δ² J(0, 0, 3) is held as jzz0).
    let j1 = [[j[0], j[2]], [j[1], j[3]]];
    let jzz0 = j[4];
    let mut j3 = [[0.0; 4]; 4];
    j3[1][0] = j[5];
    j3[0][1] = j[6];
    j3[1][1] = j[7];
    j3[2][0] = j[8];
    j3[0][2] = j[9];
    j3[3][0] = j[10];
    j3[0][3] = j[11];
    j3[2][1] = j[12];
    j3[1][2] = j[13];
    j3[3][1] = j[14];
    j3[1][3] = j[15];
    j3[2][2] = j[16];
    // The four shape functions as c₀ + c_u u + c_v v + c_uv uv, over h².
    let (u1, v1) = (u0 + h, v0 + h);
    let shapes = [
        [u1 * v1, -v1, -u1, 1.0],
        [-u0 * v1, v1, u0, -1.0],
        [-u1 * v0, v0, u1, -1.0],
        [u0 * v0, -v0, -u0, 1.0],
    ];
    let inv_h2 = 1.0 / (h * h);
    // Moments over the monomials (1, u, v, uv) of each kernel entry: ρ⁻¹, u²ρ⁻³, v²ρ⁻³, δ²ρ⁻³,
    // uvρ⁻³, uρ⁻³, vρ⁻³.
    let m = |i: usize, j: usize| [j3[i][j], j3[i + 1][j], j3[i][j + 1], j3[i + 1][j + 1]];
    let inv = [j1[0][0], j1[1][0], j1[0][1], j1[1][1]];
    let xx = m(2, 0);
    let yy = m(0, 2);
    let zz = [jzz0, d2 * j3[1][0], d2 * j3[0][1], d2 * j3[1][1]];
    let xy = m(1, 1);
    let xz = m(1, 0);
    let yz = m(0, 1);
    let mut out = [[[0.0; 3]; 3]; 4];
    for (c, shape) in shapes.iter().enumerate() {
        let w = |moment: &[f64; 4]| {
            inv_h2
                * (shape[0] * moment[0]
                    + shape[1] * moment[1]
                    + shape[2] * moment[2]
                    + shape[3] * moment[3])
        };
        let scalar = w(&inv);
        // r = x − y = (−u, −v, dz): r_x r_y = uv, r_x r_z = −u dz, r_y r_z = −v dz.
        let e = &mut out[c];
        e[0][0] = scalar + w(&xx);
        e[1][1] = scalar + w(&yy);
        e[2][2] = scalar + w(&zz);
        e[0][1] = w(&xy);
        e[0][2] = -dz * w(&xz);
        e[1][2] = -dz * w(&yz);
        e[1][0] = e[0][1];
        e[2][0] = e[0][2];
        e[2][1] = e[1][2];
    }
    out
}

#[cfg(test)]
mod cell_integral_tests {
    use super::*;

    /// 4-point Gauss–Legendre on [0, 1]: (node, weight).
    const GL4: [(f64, f64); 4] = [
        (0.069_431_844_202_973_71, 0.173_927_422_568_726_93),
        (0.330_009_478_207_571_87, 0.326_072_577_431_273_07),
        (0.669_990_521_792_428_1, 0.326_072_577_431_273_07),
        (0.930_568_155_797_026_3, 0.173_927_422_568_726_93),
    ];

    /// The same integrals by Gauss–Legendre 4 × 4 on n × n subcells.
    fn by_quadrature(u0: f64, v0: f64, h: f64, dz: f64, n: usize) -> [[[f64; 3]; 3]; 4] {
        let mut out = [[[0.0; 3]; 3]; 4];
        let hs = h / n as f64;
        for si in 0..n {
            for sj in 0..n {
                for &(a, wa) in &GL4 {
                    for &(b, wb) in &GL4 {
                        let s = (si as f64 + a) / n as f64;
                        let t = (sj as f64 + b) / n as f64;
                        let g = stokeslet([-(u0 + s * h), -(v0 + t * h), dz]);
                        let w = wa * wb * hs * hs;
                        let shape = [(1.0 - s) * (1.0 - t), s * (1.0 - t), (1.0 - s) * t, s * t];
                        for c in 0..4 {
                            for i in 0..3 {
                                for j in 0..3 {
                                    out[c][i][j] += w * shape[c] * g[i][j];
                                }
                            }
                        }
                    }
                }
            }
        }
        out
    }

    fn largest_difference(a: &[[[f64; 3]; 3]; 4], b: &[[[f64; 3]; 3]; 4]) -> (f64, f64) {
        let mut diff: f64 = 0.0;
        let mut size: f64 = 0.0;
        for c in 0..4 {
            for i in 0..3 {
                for j in 0..3 {
                    diff = diff.max((a[c][i][j] - b[c][i][j]).abs());
                    size = size.max(a[c][i][j].abs());
                }
            }
        }
        (diff, size)
    }

    #[test]
    fn closed_form_cell_integrals_match_refined_quadrature() {
        let h = 0.5;
        // Feet inside the cell, on its edge, at a corner and outside; heights from 0.02 h to 3 h,
        // the wall below and above.
        let cases = [
            (-0.2, -0.3, 0.5),
            (-0.25, 0.0, 0.1),
            (0.0, 0.0, 0.25),
            (0.3, -0.1, 0.05),
            (-1.2, 0.7, 0.01),
            (-0.4, -0.1, -0.3),
            (1.0, 1.5, 1.5),
            (-0.49, -0.01, 0.02),
        ];
        for (u0, v0, dz) in cases {
            let exact = bilinear_cell_integrals(u0, v0, h, dz);
            // Subcells of at most a tenth of the height resolve the kernel to round-off.
            let n = ((10.0 * h / f64::abs(dz)).ceil() as usize).clamp(8, 400);
            let (diff, size) = largest_difference(&exact, &by_quadrature(u0, v0, h, dz, n));
            assert!(
                diff <= 1e-10 * size,
                "cell at ({u0}, {v0}), dz {dz}: closed form against {n}² subcells differs by {diff:.2e} of {size:.2e}"
            );
        }
    }

    #[test]
    fn closed_form_cell_integrals_are_finite_on_the_plane_and_symmetric() {
        let h = 0.5;
        for dz in [1e-9, 1e-6, 1e-3] {
            let e = bilinear_cell_integrals(-0.25, -0.25, h, dz);
            for c in 0..4 {
                for i in 0..3 {
                    for j in 0..3 {
                        assert!(e[c][i][j].is_finite());
                        assert_eq!(e[c][i][j], e[c][j][i]);
                    }
                }
            }
            // The foot at the cell's center: the four corners carry the same xx + yy by symmetry.
            let trace = |c: usize| e[c][0][0] + e[c][1][1];
            for c in 1..4 {
                assert!((trace(c) / trace(0) - 1.0).abs() < 1e-12);
            }
        }
        // Toward the plane the integral tends to the in-plane single layer of the cell (finite).
        let near = bilinear_cell_integrals(-0.25, -0.25, h, 1e-7);
        let nearer = bilinear_cell_integrals(-0.25, -0.25, h, 1e-9);
        let (diff, size) = largest_difference(&near, &nearer);
        assert!(diff < 1e-5 * size, "{diff:.2e} of {size:.2e}");
    }
}

#[cfg(test)]
mod coupling_tests {
    use super::*;
    use crate::bim::periodic::RigidSystem;
    use crate::geometry::shapes::sphere;
    use crate::stokes::{EwaldParams, PeriodicBox};

    /// The wall's single layer as the coupling applies it in the mobility solves (the transposed
    /// real-space and local blocks filled in the same pass as the double layer, plus the wave sum)
    /// is the one evaluated point by point at the body's vertices ([`WallCoupling::single_layer_at`],
    /// which sums the real-space pairs and the local integrals afresh): a sphere 0.3 a above the
    /// wall, so that the local correction acts, and a traction that varies from node to node.
    #[test]
    fn the_coupled_single_layer_is_the_pointwise_one() {
        let bx = PeriodicBox::new([8.0, 8.0, 8.0]).unwrap();
        let ewald = DirectEwald::new(bx, EwaldParams::from_tolerance(1e-6, 0.6).unwrap()).unwrap();
        let wall = Arc::new(WallOperator::new(bx, 0.5, 1e-10).unwrap());
        let c = [4.0, 4.0, 1.3];
        let mesh = sphere(2, 1.0).unwrap().translated(c);
        let points = mesh.vertices().to_vec();
        let sys = RigidSystem::with_wall(
            vec![Body { mesh, center: c }],
            ewald.clone(),
            wall.clone(),
            LateralMean::Kept,
        )
        .unwrap();
        let coupling = sys.wall().unwrap();
        let f: Vec<Vec3> = (0..wall.nodes().len())
            .map(|j| {
                let t = j as f64;
                [(0.37 * t).sin(), (0.11 * t).cos(), 0.5 + (0.05 * t).sin()]
            })
            .collect();
        let mut y = vec![0.0; 3 * points.len()];
        let forces = coupling.add_single_layer(&f, &mut y);
        let mut waves = vec![[0.0; 3]; points.len()];
        coupling
            .fourier_single_layer(&ewald, &forces, &points, &mut waves)
            .unwrap();
        let pointwise = coupling.single_layer_at(&ewald, &f, &points).unwrap();
        let (mut worst, mut largest) = (0.0f64, 0.0f64);
        for (i, p) in pointwise.iter().enumerate() {
            for d in 0..3 {
                worst = worst.max((y[3 * i + d] + waves[i][d] - p[d]).abs());
                largest = largest.max(p[d].abs());
            }
        }
        eprintln!(
            "coupled against pointwise single layer: {:.1e} of the largest",
            worst / largest
        );
        assert!(worst < 1e-12 * largest, "{worst:e} of {largest:e}");
    }
}
