//! The no-slip wall z = 0 (≡ z = Lz) of the periodic box as a uniform grid of traction nodes, and its
//! single-layer operator diagonalized by 2-D FFTs (docs/design.md "The wall").
//!
//! Nodes sit at (i h, j h, 0), i < N_x = L_x/h, j < N_y = L_y/h (square cells, so both sides must be
//! multiples of h). The traction f exerted by the wall on the fluid enters every velocity as
//! u(x) = (1/8π)∫_W S_per(x − y)·f(y) dS_y. On the wall itself the integral is the punctured
//! trapezoidal rule plus a self weight:
//!
//! - h² S_per(x_i − x_j) for j ≠ i;
//! - h Z diag(3/2, 3/2, 1) + h² (S_per − S)(0) for j = i, with Z = −4 ζ(1/2) β(1/2) = 3.90026…
//!   the regularized sum of 1/|n| over the square lattice (ζ Riemann's, β Dirichlet's): the weight
//!   that makes the trapezoidal rule for a 1/r singularity exact on constants (the in-plane
//!   r_a r_b/r³ part carries half of it, by the lattice's symmetry). With it the rule converges at
//!   O(h³) for smooth densities, instead of O(h) with the cell's own integral of 1/r (3.5255 h).
//!
//! The operator is block circulant (3 × 3 blocks), so its discrete Fourier transform is a real
//! symmetric 3 × 3 matrix per in-plane wave vector: one setup computes and inverts those once, and a
//! solve is three forward and three inverse 2-D FFTs. A uniform normal traction drives no flow in the
//! periodic box (its only Fourier modes have k ∥ e_z, which (k²I − kk) annihilates), so it is the
//! operator's null mode: [`WallOperator::solve`] returns the solution with zero mean normal traction
//! and drops the (equally void) equation for the mean normal velocity.

use std::collections::HashMap;
use std::f64::consts::PI;
use std::sync::{Arc, Mutex};

use rustfft::num_complex::Complex64;

use crate::geometry::vec3::Vec3;
use crate::linalg::Dense;
use crate::stokes::ewald::PlaneGrid;
use crate::stokes::{DirectEwald, EwaldParams, Parallelism, PeriodicBox, StokesError};

/// −4 ζ(1/2) β(1/2): the regularized Σ' 1/|n| over the square lattice Z², with its sign changed.
pub const SQUARE_LATTICE_ZETA: f64 = 3.900_264_920_001_956;

/// Most wall nodes [`WallOperator::new`] accepts (the symbol costs one Ewald evaluation per node).
pub const MAX_WALL_NODES: usize = 1 << 20;

/// Why a wall could not be set up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WallError {
    /// The spacing does not divide both sides of the box into whole cells, or is not positive.
    #[error("wall_spacing: {spacing} must be positive and divide Lx = {lx} and Ly = {ly} into whole cells")]
    Spacing {
        /// Requested spacing.
        spacing: f64,
        /// Box side along x.
        lx: f64,
        /// Box side along y.
        ly: f64,
    },
    /// Too many nodes.
    #[error("wall_spacing: {nodes} nodes exceed the limit of {limit}")]
    TooManyNodes {
        /// Nodes the spacing asks for.
        nodes: usize,
        /// [`MAX_WALL_NODES`].
        limit: usize,
    },
    /// The periodic sums rejected the box or the tolerance.
    #[error("wall kernel: {0}")]
    Stokes(#[from] StokesError),
    /// A thread panicked while holding the [`WallCache`].
    #[error("wall cache: poisoned by a panic in another thread")]
    CachePoisoned,
}

/// The wall's grid and its diagonalized single-layer operator.
pub struct WallOperator {
    bx: PeriodicBox,
    nx: usize,
    ny: usize,
    h: f64,
    /// The 3 × 3 block weights w(m) (row-major m = i·N_y + j), 1/8π included: u_i = Σ_j w(i − j) f_j.
    weights: Vec<[[f64; 3]; 3]>,
    /// The inverse of the transformed blocks, per wave vector (same ordering); the mean normal mode
    /// is pinned (its row and column zero).
    inverse: Vec<[[f64; 3]; 3]>,
    /// The transformed blocks themselves.
    symbol: Vec<[[f64; 3]; 3]>,
    /// The nodes as a plane of points, with its 2-D FFT plans.
    plane: PlaneGrid,
}

impl std::fmt::Debug for WallOperator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WallOperator")
            .field("box", &self.bx)
            .field("nx", &self.nx)
            .field("ny", &self.ny)
            .field("h", &self.h)
            .finish_non_exhaustive()
    }
}

impl WallOperator {
    /// Builds the grid, evaluates the periodic Stokeslet from one node to all others by the direct
    /// Ewald sum at `tolerance`, transforms and inverts the blocks. O(N (images + waves)) time.
    ///
    /// # Errors
    /// A spacing that does not fit the box, too many nodes, or an invalid box or tolerance.
    pub fn new(bx: PeriodicBox, spacing: f64, tolerance: f64) -> Result<Self, WallError> {
        let [lx, ly, _] = bx.lengths();
        let (Some(nx), Some(ny)) = (cells_along(lx, spacing), cells_along(ly, spacing)) else {
            return Err(WallError::Spacing { spacing, lx, ly });
        };
        if nx * ny > MAX_WALL_NODES {
            return Err(WallError::TooManyNodes {
                nodes: nx * ny,
                limit: MAX_WALL_NODES,
            });
        }
        let h = spacing;
        let nodes: Vec<Vec3> = (0..nx * ny)
            .map(|m| [(m / ny) as f64 * h, (m % ny) as f64 * h, 0.0])
            .collect();
        let params = EwaldParams::balanced(tolerance, &bx, nodes.len())?;
        let ewald = DirectEwald::new(bx, params)?;
        let threads = Parallelism::Threads(crate::threads());
        // Column c of every block: velocities at all other nodes from a unit force e_c at node 0,
        // and the regular part at node 0 itself.
        let others = &nodes[1..];
        let mut weights = vec![[[0.0; 3]; 3]; nodes.len()];
        let area = h * h;
        for c in 0..3 {
            let mut e = [0.0; 3];
            e[c] = 1.0;
            let mut u = vec![[0.0; 3]; others.len()];
            ewald.evaluate(&[nodes[0]], &[e], others, threads, &mut u)?;
            for (w, v) in weights[1..].iter_mut().zip(&u) {
                for r in 0..3 {
                    w[r][c] = area * v[r];
                }
            }
            let mut u0 = [[0.0; 3]];
            ewald.apply(&[nodes[0]], &[e], Parallelism::Sequential, &mut u0)?;
            let singular = h * SQUARE_LATTICE_ZETA * if c == 2 { 1.0 } else { 1.5 };
            for r in 0..3 {
                weights[0][r][c] =
                    area * u0[0][r] + if r == c { singular / (8.0 * PI) } else { 0.0 };
            }
        }
        let mut op = WallOperator {
            bx,
            nx,
            ny,
            h,
            weights,
            inverse: Vec::new(),
            symbol: Vec::new(),
            plane: PlaneGrid::new(nx, ny, [h, h], 0.0),
        };
        // The blocks are even in m and symmetric, so their transforms are real and symmetric.
        let mut symbol = vec![[[0.0; 3]; 3]; nx * ny];
        for r in 0..3 {
            for c in 0..3 {
                let mut data: Vec<Complex64> = op
                    .weights
                    .iter()
                    .map(|w| Complex64::new(w[r][c], 0.0))
                    .collect();
                op.plane.transform(&mut data, false);
                for (s, d) in symbol.iter_mut().zip(&data) {
                    s[r][c] = d.re;
                }
            }
        }
        let inverse = symbol
            .iter()
            .enumerate()
            .map(|(m, s)| {
                if m == 0 {
                    // Pin the mean normal traction: invert the in-plane block only.
                    let mut a = *s;
                    a[2] = [0.0; 3];
                    for row in a.iter_mut() {
                        row[2] = 0.0;
                    }
                    let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
                    let mut inv = [[0.0; 3]; 3];
                    inv[0][0] = a[1][1] / det;
                    inv[1][1] = a[0][0] / det;
                    inv[0][1] = -a[0][1] / det;
                    inv[1][0] = -a[1][0] / det;
                    inv
                } else {
                    invert3(s)
                }
            })
            .collect();
        op.symbol = symbol;
        op.inverse = inverse;
        Ok(op)
    }

    /// Nodes per side (N_x, N_y).
    pub fn shape(&self) -> (usize, usize) {
        (self.nx, self.ny)
    }

    /// Grid spacing h, in a.
    pub fn spacing(&self) -> f64 {
        self.h
    }

    /// The box.
    pub fn periodic_box(&self) -> &PeriodicBox {
        &self.bx
    }

    /// Node positions, row-major (i·N_y + j).
    pub fn nodes(&self) -> Vec<Vec3> {
        self.plane.points()
    }

    /// The block w(m) between nodes whose index difference is m (1/8π included).
    pub fn weight(&self, m: usize) -> [[f64; 3]; 3] {
        self.weights[m]
    }

    /// The transformed block at wave vector index (p, s): the operator's eigenvalues on
    /// e^{i(2πp x/L_x + 2πs y/L_y)}.
    pub fn symbol(&self, p: usize, s: usize) -> [[f64; 3]; 3] {
        self.symbol[p * self.ny + s]
    }

    /// Wall velocities u = W f from nodal tractions f, by FFT.
    ///
    /// # Panics
    /// If `f` does not have one entry per node.
    #[track_caller]
    pub fn apply(&self, f: &[Vec3]) -> Vec<Vec3> {
        self.diagonal(f, &self.symbol)
    }

    /// The traction f with W f = g − ⟨g_z⟩ e_z and ⟨f_z⟩ = 0 (the null mode pinned), by FFT.
    ///
    /// # Panics
    /// If `g` does not have one entry per node.
    #[track_caller]
    pub fn solve(&self, g: &[Vec3]) -> Vec<Vec3> {
        self.diagonal(g, &self.inverse)
    }

    /// As [`WallOperator::solve`] with every mean traction component pinned to zero and the mean
    /// velocity equations dropped: the wall of [`LateralMean::Excluded`](super::coupling::LateralMean),
    /// where the kernels carry no laterally uniform in-plane flow.
    ///
    /// # Panics
    /// If `g` does not have one entry per node.
    #[track_caller]
    pub fn solve_without_mean(&self, g: &[Vec3]) -> Vec<Vec3> {
        let mut blocks = self.inverse.clone();
        blocks[0] = [[0.0; 3]; 3];
        self.diagonal(g, &blocks)
    }

    /// The dense 3N × 3N matrix of W, for tests on small grids.
    pub fn dense(&self) -> Dense {
        let n = self.nx * self.ny;
        let mut a = Dense::zeros(3 * n, 3 * n);
        for i in 0..n {
            let (ix, iy) = (i / self.ny, i % self.ny);
            for j in 0..n {
                let (jx, jy) = (j / self.ny, j % self.ny);
                let m = ((ix + self.nx - jx) % self.nx) * self.ny + (iy + self.ny - jy) % self.ny;
                for r in 0..3 {
                    for c in 0..3 {
                        a[(3 * i + r, 3 * j + c)] = self.weights[m][r][c];
                    }
                }
            }
        }
        a
    }

    fn diagonal(&self, x: &[Vec3], blocks: &[[[f64; 3]; 3]]) -> Vec<Vec3> {
        let n = self.nx * self.ny;
        assert_eq!(x.len(), n, "one vector per wall node");
        let mut hat: [Vec<Complex64>; 3] = std::array::from_fn(|c| {
            let mut d: Vec<Complex64> = x.iter().map(|v| Complex64::new(v[c], 0.0)).collect();
            self.plane.transform(&mut d, false);
            d
        });
        let mut out_hat: [Vec<Complex64>; 3] =
            std::array::from_fn(|_| vec![Complex64::new(0.0, 0.0); n]);
        for m in 0..n {
            let b = &blocks[m];
            for r in 0..3 {
                out_hat[r][m] = (0..3).map(|c| hat[c][m] * b[r][c]).sum();
            }
        }
        for h in hat.iter_mut() {
            h.clear();
        }
        let scale = 1.0 / n as f64;
        let mut out = vec![[0.0; 3]; n];
        for (r, data) in out_hat.iter_mut().enumerate() {
            self.plane.transform(data, true);
            for (o, d) in out.iter_mut().zip(data.iter()) {
                o[r] = d.re * scale;
            }
        }
        out
    }

    /// The nodes as a plane of points (the wave sums to and from them by FFT,
    /// [`DirectEwald::fourier_part_on_plane`]).
    pub fn plane(&self) -> &PlaneGrid {
        &self.plane
    }
}

/// The number of whole cells of `spacing` along a side of `length`, if the spacing is positive and
/// divides the side (to 1e-9 of a cell).
pub fn cells_along(length: f64, spacing: f64) -> Option<usize> {
    if !(spacing.is_finite() && spacing > 0.0) {
        return None;
    }
    let n = (length / spacing).round();
    (n >= 1.0 && (length / spacing - n).abs() < 1e-9 * n).then_some(n as usize)
}

fn invert3(a: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let cof = |r: usize, c: usize| {
        let (r1, r2) = ((r + 1) % 3, (r + 2) % 3);
        let (c1, c2) = ((c + 1) % 3, (c + 2) % 3);
        a[r1][c1] * a[r2][c2] - a[r1][c2] * a[r2][c1]
    };
    let det = a[0][0] * cof(0, 0) + a[0][1] * cof(0, 1) + a[0][2] * cof(0, 2);
    std::array::from_fn(|r| std::array::from_fn(|c| cof(c, r) / det))
}

/// Key of a cached wall: box sides, spacing and tolerance, bit for bit.
type WallKey = [u64; 5];

/// Walls built once per (L_x, L_y, L_z, spacing, tolerance) and shared: every simulation of a sweep
/// in the same box reuses the same factorization.
#[derive(Debug, Default)]
pub struct WallCache {
    walls: Mutex<HashMap<WallKey, Arc<WallOperator>>>,
}

impl WallCache {
    /// An empty cache.
    pub fn new() -> Self {
        Self::default()
    }

    /// The wall for these parameters, built on first use.
    ///
    /// # Errors
    /// As [`WallOperator::new`].
    pub fn get(
        &self,
        bx: PeriodicBox,
        spacing: f64,
        tolerance: f64,
    ) -> Result<Arc<WallOperator>, WallError> {
        let l = bx.lengths();
        let key = [l[0], l[1], l[2], spacing, tolerance].map(f64::to_bits);
        if let Some(w) = self
            .walls
            .lock()
            .map_err(|_| WallError::CachePoisoned)?
            .get(&key)
        {
            return Ok(Arc::clone(w));
        }
        // Built outside the lock: two threads asking at once both build, one result is kept.
        let wall = Arc::new(WallOperator::new(bx, spacing, tolerance)?);
        let mut map = self.walls.lock().map_err(|_| WallError::CachePoisoned)?;
        Ok(Arc::clone(map.entry(key).or_insert(wall)))
    }

    /// Number of distinct walls held.
    pub fn len(&self) -> usize {
        self.walls.lock().map(|m| m.len()).unwrap_or(0)
    }

    /// Whether no wall is held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}
