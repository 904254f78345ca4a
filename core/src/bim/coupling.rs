//! Rigid bodies coupled to the no-slip wall of the periodic box (DESIGN.md §3): the wall's traction f
//! is eliminated through the FFT-diagonalized wall operator W, so the unknowns stay the bodies'
//! double-layer densities.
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

use std::collections::{BTreeMap, HashMap};
use std::f64::consts::PI;
use std::sync::Arc;

use super::periodic::{bounding_box, near_row, near_shifts, nearest_point, remainder_row, Body};
use super::wall::WallOperator;
use crate::geometry::vec3::{norm, sub, Vec3};
use crate::linalg::Dense;
use crate::stokes::ewald::hasimoto_real_block;
use crate::stokes::kernels::stokeslet;
use crate::stokes::{DirectEwald, Parallelism, StokesError};

/// Body points closer to the wall than this many wall spacings get the accurate local wall integral.
pub const LOCAL_HEIGHT: f64 = 3.0;

/// 4-point Gauss–Legendre on [0, 1]: (node, weight).
const GL4: [(f64, f64); 4] = [
    (0.069_431_844_202_973_71, 0.173_927_422_568_726_93),
    (0.330_009_478_207_571_87, 0.326_072_577_431_273_07),
    (0.669_990_521_792_428_1, 0.326_072_577_431_273_07),
    (0.930_568_155_797_026_3, 0.173_927_422_568_726_93),
];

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
    /// 3n × (3 · active): the wall's single layer at the body vertices (real space, local correction).
    sl: Dense,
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
        let threads = crate::threads().get();
        let chunk = na.div_ceil(threads).max(1);
        {
            let (active, nodes, normals, boxes) = (&active, &nodes, &normals, &boxes);
            std::thread::scope(|scope| {
                for (c, rows) in dl.row_blocks_mut(3 * chunk).enumerate() {
                    scope.spawn(move || {
                        for (di, row) in rows.chunks_mut(9 * n).enumerate() {
                            let y = nodes[active[c * chunk + di]];
                            for (b, body) in bodies.iter().enumerate() {
                                let shifts = near_shifts((y, y), boxes[b], l);
                                for shift in &shifts {
                                    let s = [0, 1, 2].map(|d| shift[d] as f64 * l[d]);
                                    // Subtract the density at the nearest vertex: exact, since
                                    // ∫ T·n dS = 0 outside a closed surface.
                                    let k = nearest_point(
                                        &points[offsets[b]..offsets[b + 1]],
                                        sub(y, s),
                                    );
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
                                remainder_row(
                                    ewald,
                                    points,
                                    vector_areas,
                                    offsets[b]..offsets[b + 1],
                                    &shifts,
                                    l,
                                    y,
                                    n,
                                    row,
                                );
                            }
                        }
                    });
                }
            });
        }
        let column: HashMap<usize, usize> =
            active.iter().enumerate().map(|(a, &j)| (j, a)).collect();
        let xi = ewald.params().xi;
        let mut sl = Dense::zeros(3 * n, 3 * na);
        let chunk = n.div_ceil(threads).max(1);
        {
            let (active, nodes, column, wall) = (&active, &nodes, &column, &wall);
            std::thread::scope(|scope| {
                for (c, rows) in sl.row_blocks_mut(3 * chunk).enumerate() {
                    scope.spawn(move || {
                        for (di, row) in rows.chunks_mut(9 * na).enumerate() {
                            let x = points[c * chunk + di];
                            let at = |r: usize, col: usize| r * 3 * na + col;
                            for (a, &j) in active.iter().enumerate() {
                                for r in ewald.real_space_separations(sub(x, nodes[j])) {
                                    let block = hasimoto_real_block(r, xi);
                                    for cc in 0..3 {
                                        for rr in 0..3 {
                                            row[at(rr, 3 * a + cc)] +=
                                                area * block[rr][cc] / (8.0 * PI);
                                        }
                                    }
                                }
                            }
                            for (j, block) in local_correction(wall, x) {
                                // Nodes near a body point are within the cutoff, so active.
                                let Some(&a) = column.get(&j) else { continue };
                                for rr in 0..3 {
                                    for cc in 0..3 {
                                        row[at(rr, 3 * a + cc)] += block[rr][cc];
                                    }
                                }
                            }
                        }
                    });
                }
            });
        }
        WallCoupling {
            wall,
            nodes,
            active,
            dl,
            mean,
            sl,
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
        self.sl.mul_add(&fa, y);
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
/// interpolant f̃ of the nodal tractions (Gauss rules on subcells no larger than half the distance)
/// minus the trapezoidal rule that the point sum applies to the same cells, both free-space, 1/8π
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
    // Ordered by node, so that sums over the blocks are the same in every process.
    let mut acc: BTreeMap<usize, [[f64; 3]; 3]> = BTreeMap::new();
    let scale = 1.0 / (8.0 * PI);
    for ci in i0 - p..=i0 + p {
        for cj in j0 - p..=j0 + p {
            let x0 = ci as f64 * h;
            let y0 = cj as f64 * h;
            let corner_nodes: [usize; 4] = [(0, 0), (1, 0), (0, 1), (1, 1)].map(|(a, b)| {
                let i = (ci + a).rem_euclid(nx as i64) as usize;
                let j = (cj + b).rem_euclid(ny as i64) as usize;
                i * ny + j
            });
            // Distance from x to the cell.
            let ddx = (x0 - px).max(px - x0 - h).max(0.0);
            let ddy = (y0 - py).max(py - y0 - h).max(0.0);
            let dist = (ddx * ddx + ddy * ddy + delta * delta).sqrt();
            let sub_n = ((2.0 * h / dist.max(1e-3 * h)).ceil() as usize).clamp(1, 64);
            let hs = h / sub_n as f64;
            let mut exact = [[[0.0; 3]; 3]; 4];
            for si in 0..sub_n {
                for sj in 0..sub_n {
                    for &(u, wu) in &GL4 {
                        for &(v, wv) in &GL4 {
                            let s = (si as f64 + u) / sub_n as f64;
                            let t = (sj as f64 + v) / sub_n as f64;
                            let r = [px - (x0 + s * h), py - (y0 + t * h), dz];
                            let g = stokeslet(r);
                            let w = wu * wv * hs * hs;
                            let shape =
                                [(1.0 - s) * (1.0 - t), s * (1.0 - t), (1.0 - s) * t, s * t];
                            for c in 0..4 {
                                for a in 0..3 {
                                    for b in 0..3 {
                                        exact[c][a][b] += w * shape[c] * g[a][b];
                                    }
                                }
                            }
                        }
                    }
                }
            }
            for (c, &(a, b)) in [(0, 0), (1, 0), (0, 1), (1, 1)].iter().enumerate() {
                let r = [px - (x0 + a as f64 * h), py - (y0 + b as f64 * h), dz];
                let g = stokeslet(r);
                let e = acc.entry(corner_nodes[c]).or_insert([[0.0; 3]; 3]);
                for aa in 0..3 {
                    for bb in 0..3 {
                        e[aa][bb] += scale * (exact[c][aa][bb] - 0.25 * h * h * g[aa][bb]);
                    }
                }
            }
        }
    }
    acc.into_iter().collect()
}
