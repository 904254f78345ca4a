//! The triply periodic Stokeslet sum by smooth particle-mesh Ewald (SPME): the fast path of
//! docs/design.md "Sums", tested against the direct reference [`super::ewald::DirectEwald`].
//!
//! The split is Hasimoto's (1959), exactly as in the direct sum (docs/references.md "Periodic
//! Stokeslet (Hasimoto split)"):
//! 8π u(x_m) = Σ_{n, images} S_R(r)·f_n + (1/V) Σ_{k≠0} Ŝ_F(k)·f̂(k) e^{ik·x_m} − (4ξ/√π) f_m.
//! - Real space: a cell list of cells no narrower than r_c, so the pair search is O(N) for fixed ξ
//!   and r_c; the scalar factors of S_R are tabulated once (cubic Hermite in ξr, built from the same
//!   erfc the direct sum uses) to keep erfc out of the pair loop.
//! - Fourier space: the smooth particle-mesh Ewald method of Essmann et al., J. Chem. Phys. 103, 8577
//!   (1995), as carried over to the Stokeslet by Saintillan, Darve & Shaqfeh, Phys. Fluids 17, 033301
//!   (2005): the forces are spread onto a uniform grid with cardinal B-splines M_p, the grid is
//!   Fourier transformed, multiplied by Ŝ_F(k)·|b(k)|²/V (|b|² is the B-spline influence function,
//!   Essmann eq. 4.4), transformed back, and interpolated at the points with the same B-splines.
//! - The self term −(4ξ/√π) f_m, as in the direct sum.
//!
//! The 3-D FFT is a small driver over `rustfft`'s 1-D plans: transforms along the contiguous axis, then
//! an out-of-place axis rotation, three times. The three real force components travel in two complex
//! grids (x + iy, and z).
// Vector components and grid axes are clearest as indices (k[a], l[a], u[a]).
#![allow(clippy::needless_range_loop)]

use std::f64::consts::PI;
use std::fmt;
use std::sync::Arc;

use rustfft::num_complex::Complex64;
use rustfft::{Fft, FftPlanner};

use super::error::StokesError;
use super::ewald::{hasimoto_fourier_scalar, hasimoto_self_coefficient, Parallelism, PeriodicBox};
use super::special::erfc;
use crate::geometry::vec3::{dot, Vec3};

/// Most grid points (product over the three axes) [`Spme::new`] accepts: 2²⁴ (each of the four work
/// grids of one apply then takes 256 MiB).
pub const MAX_GRID_POINTS: usize = 1 << 24;
/// Most real-space cells [`Spme::new`] accepts.
pub const MAX_CELLS: usize = 1 << 22;
/// Most neighbour-cell visits per cell (all (2·reach + 1)³ offsets) [`Spme::new`] accepts.
pub const MAX_NEIGHBOUR_CELLS: usize = 4096;
/// Most intervals of the real-space kernel table [`Spme::new`] accepts.
pub const MAX_TABLE_INTERVALS: usize = 1 << 20;
/// The default B-spline order p. Measured at N = 5000, 32 × 9 × 12 a, tolerance 1e-4, one core,
/// each order with its balanced ξ: p = 4 58 ms, 6 28 ms, 8 30 ms, 10 41 ms per apply.
pub const DEFAULT_ORDER: usize = 6;

/// Cost-model constants, in nanoseconds, measured with `cargo bench --bench spme` (release, one
/// core, split timed around the two parts of `apply`): per real-space kernel evaluation (including
/// its share of rejected neighbour candidates: 26 ns with r_c-wide cells, about 20 with half-width
/// ones), per grid point and log₂ of the grid size (four complex 3-D FFTs, four axis rotations and
/// the multiply), and per spline weight and point (spreading plus interpolation, three components).
/// The Fourier part at N = 1000 and 5000 fixes only their sum (7.5 ns per M·log₂M there); the split
/// 6 + 3 is a judgment.
const COST_PAIR_NS: f64 = 20.0;
const COST_GRID_NS: f64 = 6.0;
const COST_SPLINE_NS: f64 = 3.0;

/// Real-space cells are r_c/CELL_SPLIT wide (or wider): with 2 the (2·2 + 1)³ visited cells cover
/// 15.6 r_c³ instead of the 27 r_c³ of r_c-wide cells, for a sphere of 4.19 r_c³.
const CELL_SPLIT: f64 = 2.0;

/// Parameters of one SPME sum.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpmeParams {
    /// Hasimoto splitting parameter ξ, in 1/a: the real-space kernel decays like e^{−ξ²r²}.
    pub xi: f64,
    /// Real-space cutoff r_c, in a: pairs (and images) farther apart are dropped.
    pub r_cut: f64,
    /// Grid points along x, y, z (each at least 2·order). Sizes 2^a 3^b 5^c 7^d are the fast ones.
    pub grid: [usize; 3],
    /// Cardinal B-spline order p (even, 4..=16); the spline of order p is a piecewise polynomial of
    /// degree p − 1 and each point touches p³ grid points. Default [`DEFAULT_ORDER`].
    pub order: usize,
}

impl SpmeParams {
    /// Parameters for splitting parameter `xi` (1/a) and B-spline `order` that aim at a relative
    /// velocity error `tolerance` (max-norm error over |u|max, the measure the tests use).
    ///
    /// The rule: r_c = s/ξ with s = √(ln(2/tolerance)), so the real-space truncation estimate
    /// e^{−ξ²r_c²} is tolerance/2. On each axis of length L the grid size K is the smallest even
    /// 2^a 3^b 5^c 7^d ≥ 2p for which the per-mode Fourier error estimate
    ///   η(u) = e^{−(πKu/(ξL))²} · 2 (u/(1 − u))^p,  u = m/K ∈ (0, ½],
    /// stays below tolerance/4 for every u: the first factor is the Hasimoto Gaussian e^{−k²/4ξ²} at
    /// k = 2πm/L, the second the leading aliasing error of the order-p B-spline approximation of
    /// e^{2πimu/K} at that mode (its j = −1 alias, Essmann et al. 1995 §III). At u = ½ this asks the
    /// Nyquist wavenumber πK/L to exceed 2ξ√(ln(8/tolerance)).
    ///
    /// Why the factors 2 and 4 (measured, 200–1000 random points in a 10³ cube and in the 32 × 9 × 12
    /// box, tolerances 1e-3, 1e-4, 1e-6, against a 1e-13 direct sum): with both estimates set equal
    /// to the tolerance the real-space part alone gave 0.2–0.8 × tol and the Fourier part alone
    /// 0.3–1.7 × tol, and together up to 1.6 × tol. The per-mode estimate undercounts the Fourier
    /// error, which sums the aliasing errors of all modes in the ball |k| ≲ 2ξs, and both errors are
    /// measured against |u|max, which in a dilute random set is set by its closest pair (the same
    /// configuration dependence the direct sum shows). With the factors, on the same configurations,
    /// the real-space part alone is 0.09–0.39 × tol, the Fourier part alone 0.06–0.39 × tol and the
    /// total 0.10–0.53 × tol (`spme_tests` prints the error of every case it checks).
    ///
    /// # Errors
    /// `tolerance` outside (1e-16, 1), `xi` not positive and finite, a bad `order`, or a grid above
    /// [`MAX_GRID_POINTS`].
    pub fn from_tolerance(
        tolerance: f64,
        bx: &PeriodicBox,
        xi: f64,
        order: usize,
    ) -> Result<Self, StokesError> {
        if !(tolerance > 1e-16 && tolerance < 1.0) {
            return Err(StokesError::InvalidTolerance { tolerance });
        }
        check_positive("xi", xi)?;
        check_order(order)?;
        let s = (REAL_SAFETY / tolerance).ln().sqrt();
        let l = bx.lengths();
        let mut grid = [0usize; 3];
        for axis in 0..3 {
            grid[axis] = grid_size_for(tolerance, l[axis], xi, order)?;
        }
        let params = SpmeParams {
            xi,
            r_cut: s / xi,
            grid,
            order,
        };
        params.check_grid_total()?;
        Ok(params)
    }

    /// Parameters for `n_points` points in `bx` at `tolerance` with the default order: ξ is chosen
    /// among 64 values with r_c from 0.6 to 8 mean point spacings (V/N)^{1/3} (and at most the
    /// largest box side) to minimize the cost model
    ///   20 ns · N·(4π/3)r_c³N/V + 6 ns · M·log₂M + 3 ns · N·p³
    /// (real-space kernel evaluations, FFT work on the M grid points, spline work), each grid from
    /// [`SpmeParams::from_tolerance`]. The three constants are this module's measured per-unit costs
    /// (release build, one core; `cargo bench --bench spme` prints the split).
    ///
    /// # Errors
    /// As [`SpmeParams::from_tolerance`].
    pub fn balanced(
        tolerance: f64,
        bx: &PeriodicBox,
        n_points: usize,
    ) -> Result<Self, StokesError> {
        Self::balanced_with_order(tolerance, bx, n_points, DEFAULT_ORDER)
    }

    /// [`SpmeParams::balanced`] with a given B-spline order.
    ///
    /// # Errors
    /// As [`SpmeParams::from_tolerance`].
    pub fn balanced_with_order(
        tolerance: f64,
        bx: &PeriodicBox,
        n_points: usize,
        order: usize,
    ) -> Result<Self, StokesError> {
        if !(tolerance > 1e-16 && tolerance < 1.0) {
            return Err(StokesError::InvalidTolerance { tolerance });
        }
        check_order(order)?;
        let n = n_points.max(1) as f64;
        let vol = bx.volume();
        let s = (REAL_SAFETY / tolerance).ln().sqrt();
        let spacing = (vol / n).cbrt();
        let l_max = bx.lengths().iter().fold(0.0f64, |a, &b| a.max(b));
        let (lo, hi) = (0.6 * spacing, (8.0 * spacing).min(l_max));
        let lo = lo.min(hi);
        let mut best: Option<(f64, SpmeParams)> = None;
        for i in 0..64 {
            let r_cut = lo * (hi / lo).powf(i as f64 / 63.0);
            let Ok(p) = Self::from_tolerance(tolerance, bx, s / r_cut, order) else {
                continue;
            };
            let cost = p.cost_model_ns(n_points, vol);
            if best.as_ref().is_none_or(|(c, _)| cost < *c) {
                best = Some((cost, p));
            }
        }
        match best {
            Some((_, p)) => Ok(p),
            // Every candidate grid was too large: report the finest one's error.
            None => Self::from_tolerance(tolerance, bx, s / hi, order),
        }
    }

    /// The cost model of [`SpmeParams::balanced`], in ns, for `n_points` points in volume `volume`.
    pub fn cost_model_ns(&self, n_points: usize, volume: f64) -> f64 {
        let n = n_points as f64;
        let pairs = n * n / volume * 4.0 / 3.0 * PI * self.r_cut.powi(3);
        let m = self.grid_points() as f64;
        COST_PAIR_NS * pairs
            + COST_GRID_NS * m * m.log2()
            + COST_SPLINE_NS * n * (self.order as f64).powi(3)
    }

    /// Total grid points K_x·K_y·K_z.
    pub fn grid_points(&self) -> usize {
        self.grid.iter().product()
    }

    /// The real-space truncation estimate e^{−ξ²r_c²}.
    pub fn real_space_error_estimate(&self) -> f64 {
        (-(self.xi * self.r_cut).powi(2)).exp()
    }

    fn check_grid_total(&self) -> Result<(), StokesError> {
        let total: f64 = self.grid.iter().map(|&k| k as f64).product();
        if total > MAX_GRID_POINTS as f64 {
            return Err(StokesError::TooExpensive {
                what: "grid points",
                count: total.min(usize::MAX as f64) as usize,
                limit: MAX_GRID_POINTS,
            });
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), StokesError> {
        check_positive("xi", self.xi)?;
        check_positive("r_cut", self.r_cut)?;
        check_order(self.order)?;
        for (axis, &size) in self.grid.iter().enumerate() {
            if size < 2 * self.order {
                return Err(StokesError::InvalidGrid {
                    axis,
                    size,
                    min: 2 * self.order,
                });
            }
        }
        self.check_grid_total()
    }
}

fn check_positive(name: &'static str, value: f64) -> Result<(), StokesError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(StokesError::InvalidParameter { name, value })
    }
}

fn check_order(order: usize) -> Result<(), StokesError> {
    if (4..=16).contains(&order) && order % 2 == 0 {
        Ok(())
    } else {
        Err(StokesError::InvalidSplineOrder { order })
    }
}

/// The factor by which the per-mode Fourier estimate of [`SpmeParams::from_tolerance`] is held below
/// the tolerance; see there for why 4.
const GRID_SAFETY: f64 = 4.0;
/// The factor by which the real-space truncation estimate e^{−ξ²r_c²} is held below the tolerance;
/// see [`SpmeParams::from_tolerance`] for why 2.
const REAL_SAFETY: f64 = 2.0;

/// Whether `n` is even and has no prime factor above 7.
fn fft_friendly(n: usize) -> bool {
    if n % 2 != 0 {
        return false;
    }
    let mut m = n;
    for p in [2, 3, 5, 7] {
        while m % p == 0 {
            m /= p;
        }
    }
    m == 1
}

/// The grid rule of [`SpmeParams::from_tolerance`] on one axis of length `l`.
fn grid_size_for(tol: f64, l: f64, xi: f64, order: usize) -> Result<usize, StokesError> {
    let p = order as i32;
    let meets = |k: usize| {
        (1..=200).all(|i| {
            let u = 0.5 * i as f64 / 200.0;
            let gauss = (-(PI * k as f64 * u / (xi * l)).powi(2)).exp();
            GRID_SAFETY * gauss * 2.0 * (u / (1.0 - u)).powi(p) <= tol
        })
    };
    // At u = ½ the condition needs K ≥ 2ξL√(ln(2·safety/tol))/π; start there.
    let start = ((2.0 * xi * l * (2.0 * GRID_SAFETY / tol).ln().sqrt() / PI).ceil())
        .max(2.0 * order as f64);
    if start > MAX_GRID_POINTS as f64 {
        return Err(StokesError::TooExpensive {
            what: "grid points",
            count: start.min(usize::MAX as f64) as usize,
            limit: MAX_GRID_POINTS,
        });
    }
    let mut k = start as usize;
    loop {
        if fft_friendly(k) && meets(k) {
            return Ok(k);
        }
        k += 1;
        if k > MAX_GRID_POINTS {
            return Err(StokesError::TooExpensive {
                what: "grid points",
                count: k,
                limit: MAX_GRID_POINTS,
            });
        }
    }
}

/// The values M_p(w + j), j = 0..p−1, of the cardinal B-spline of order p (support [0, p]) for
/// w ∈ [0, 1), by the recursion M_n(u) = [u M_{n−1}(u) + (n − u) M_{n−1}(u − 1)]/(n − 1) from
/// M_2(u) = 1 − |u − 1| (Essmann et al. 1995, eqs. 4.1–4.2). They sum to 1.
fn bspline_weights(w: f64, p: usize, out: &mut [f64]) {
    out[0] = w;
    out[1] = 1.0 - w;
    for n in 3..=p {
        let inv = 1.0 / (n - 1) as f64;
        out[n - 1] = (n as f64 - w - (n - 1) as f64) * out[n - 2] * inv;
        for j in (1..n - 1).rev() {
            let u = w + j as f64;
            out[j] = (u * out[j] + (n as f64 - u) * out[j - 1]) * inv;
        }
        out[0] *= w * inv;
    }
}

/// The B-spline influence function |b(m)|² = 1/|Σ_{k=0}^{p−2} M_p(k+1) e^{2πimk/K}|² on one axis
/// (Essmann et al. 1995, eq. 4.4; the phase of b cancels between spreading and interpolation).
fn influence_1d(k_size: usize, p: usize) -> Vec<f64> {
    let mut m_at_int = vec![0.0; p];
    // M_p(k + 1) for k = 0..p−2 are the weights at w = 0: M_p(0 + j).
    bspline_weights(0.0, p, &mut m_at_int);
    (0..k_size)
        .map(|m| {
            let (mut re, mut im) = (0.0, 0.0);
            for k in 0..p - 1 {
                let theta = 2.0 * PI * (m * k) as f64 / k_size as f64;
                re += m_at_int[k + 1] * theta.cos();
                im += m_at_int[k + 1] * theta.sin();
            }
            1.0 / (re * re + im * im)
        })
        .collect()
}

/// The signed frequency of FFT index `i` on an axis of `k` points, and whether it is the Nyquist
/// index of an even grid (which has no unique sign and is dropped).
fn signed_index(i: usize, k: usize) -> (f64, bool) {
    if 2 * i == k {
        (0.0, true)
    } else if 2 * i < k {
        (i as f64, false)
    } else {
        (i as f64 - k as f64, false)
    }
}

/// One real-space neighbour visit: a cell and the lattice shift that brings its points next to the
/// visiting cell's.
#[derive(Debug, Clone, Copy)]
struct Neighbour {
    cell: usize,
    shift: Vec3,
}

/// The smooth particle-mesh Ewald sum for one box and one parameter set.
pub struct Spme {
    bx: PeriodicBox,
    params: SpmeParams,
    /// Real-space cells per axis and their widths (a).
    cells: [usize; 3],
    cell_width: Vec3,
    /// For each cell, its neighbour visits (`reach` cells each way per axis).
    neighbours: Vec<Vec<Neighbour>>,
    /// Cubic coefficients of α(x) = erfc x − (2/√π)x e^{−x²} and β(x) = erfc x + (2/√π)x e^{−x²}
    /// on intervals of width `table_h` in x = ξr: S_R·f = α f/r + β r(r·f)/r³.
    table: Vec<[f64; 8]>,
    table_h: f64,
    /// |b|² Ŝ_F(k)/V per grid mode (a), in the Fourier layout [y][z][x]; 0 at k = 0 and Nyquist.
    fourier: Vec<f64>,
    /// Wave-vector components 2πm/L per FFT index, per axis (1/a).
    kvec: [Vec<f64>; 3],
    forward: [Arc<dyn Fft<f64>>; 3],
    inverse: [Arc<dyn Fft<f64>>; 3],
}

impl fmt::Debug for Spme {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Spme")
            .field("bx", &self.bx)
            .field("params", &self.params)
            .field("cells", &self.cells)
            .field("table_intervals", &self.table.len())
            .finish_non_exhaustive()
    }
}

/// The real-space sum's cell layout for a box of sides `l` and cutoff `r_cut`: cells per side, their
/// widths, and for each cell the cells (with the box shift of their unwrapped image) a pair within
/// `r_cut` can reach.
///
/// # Errors
/// More than [`MAX_CELLS`] cells or [`MAX_NEIGHBOUR_CELLS`] visits per cell.
#[allow(clippy::type_complexity)]
fn cell_layout(
    l: [f64; 3],
    r_cut: f64,
) -> Result<([usize; 3], [f64; 3], Vec<Vec<Neighbour>>), StokesError> {
    // Cells at least r_c/CELL_SPLIT wide: every pair within r_c sits in cells at most `reach`
    // apart.
    let cells_f = l.map(|li| (CELL_SPLIT * li / r_cut).floor().max(1.0));
    let n_cells_f: f64 = cells_f.iter().product();
    if n_cells_f > MAX_CELLS as f64 {
        return Err(StokesError::TooExpensive {
            what: "cells",
            count: n_cells_f.min(usize::MAX as f64) as usize,
            limit: MAX_CELLS,
        });
    }
    let cells = cells_f.map(|c| c as usize);
    let cell_width = [l[0] / cells_f[0], l[1] / cells_f[1], l[2] / cells_f[2]];
    let reach_f = cell_width.map(|w| (r_cut / w).ceil());
    let visits_f: f64 = reach_f.iter().map(|r| 2.0 * r + 1.0).product();
    if visits_f > MAX_NEIGHBOUR_CELLS as f64 {
        return Err(StokesError::TooExpensive {
            what: "real-space images",
            count: visits_f.min(usize::MAX as f64) as usize,
            limit: MAX_NEIGHBOUR_CELLS,
        });
    }
    let reach = reach_f.map(|r| r as i64);
    let n_cells = cells.iter().product::<usize>();
    let mut neighbours = Vec::with_capacity(n_cells);
    for c0 in 0..cells[0] {
        for c1 in 0..cells[1] {
            for c2 in 0..cells[2] {
                let home = [c0 as i64, c1 as i64, c2 as i64];
                let mut list = Vec::new();
                for o0 in -reach[0]..=reach[0] {
                    for o1 in -reach[1]..=reach[1] {
                        for o2 in -reach[2]..=reach[2] {
                            let off = [o0, o1, o2];
                            // The unwrapped cell home + off is cell (home + off) mod n, shifted
                            // by floor((home + off)/n) box lengths.
                            let mut cell = 0usize;
                            let mut shift = [0.0; 3];
                            // Skip visits whose nearest point is beyond r_c.
                            let mut gap2 = 0.0;
                            for a in 0..3 {
                                let n = cells[a] as i64;
                                let u = home[a] + off[a];
                                cell = cell * cells[a] + u.rem_euclid(n) as usize;
                                shift[a] = u.div_euclid(n) as f64 * l[a];
                                let g = ((off[a].abs() - 1).max(0)) as f64 * cell_width[a];
                                gap2 += g * g;
                            }
                            if gap2 < r_cut * r_cut {
                                list.push(Neighbour { cell, shift });
                            }
                        }
                    }
                }
                neighbours.push(list);
            }
        }
    }
    Ok((cells, cell_width, neighbours))
}

/// The wave vectors along each axis and the Fourier multiplier (influence function times Hasimoto's
/// scalar over the volume) in the layout [y][z][x], zero at the origin and on the Nyquist planes.
fn fourier_multiplier(bx: &PeriodicBox, params: &SpmeParams) -> ([Vec<f64>; 3], Vec<f64>) {
    let l = bx.lengths();
    // Fourier multiplier in the layout [y][z][x].
    let k = params.grid;
    let vol = bx.volume();
    let kvec: [Vec<f64>; 3] = std::array::from_fn(|a| {
        (0..k[a])
            .map(|i| 2.0 * PI * signed_index(i, k[a]).0 / l[a])
            .collect()
    });
    let infl: [Vec<f64>; 3] = std::array::from_fn(|a| influence_1d(k[a], params.order));
    let mut fourier = vec![0.0; params.grid_points()];
    for iy in 0..k[1] {
        for iz in 0..k[2] {
            for ix in 0..k[0] {
                let nyquist = signed_index(ix, k[0]).1
                    || signed_index(iy, k[1]).1
                    || signed_index(iz, k[2]).1;
                if nyquist || (ix == 0 && iy == 0 && iz == 0) {
                    continue;
                }
                let k2 = kvec[0][ix].powi(2) + kvec[1][iy].powi(2) + kvec[2][iz].powi(2);
                fourier[(iy * k[2] + iz) * k[0] + ix] = infl[0][ix]
                    * infl[1][iy]
                    * infl[2][iz]
                    * hasimoto_fourier_scalar(k2, params.xi)
                    / vol;
            }
        }
    }
    (kvec, fourier)
}

impl Spme {
    /// Does all the setup once: the FFT plans for the three axis lengths, the Fourier multiplier
    /// |b(k)|²Ŝ_F(k)/V on every grid mode, the real-space cell layout with its neighbour visits, and
    /// the real-space kernel table. Cost O(M) time and 8M bytes for M grid points (plus O(K log K)
    /// per plan), O(cells · neighbour visits) for the cell layout, and one erfc per table node
    /// (2·10²–10⁴ nodes). Each [`Spme::apply`] then allocates four complex grids (64M bytes).
    ///
    /// # Errors
    /// Invalid parameters; more than [`MAX_CELLS`] cells, [`MAX_NEIGHBOUR_CELLS`] visits per cell or
    /// [`MAX_TABLE_INTERVALS`] table intervals.
    pub fn new(bx: PeriodicBox, params: SpmeParams) -> Result<Self, StokesError> {
        params.validate()?;
        let l = bx.lengths();
        let r_cut = params.r_cut;

        let (cells, cell_width, neighbours) = cell_layout(l, r_cut)?;

        // Real-space table, accurate to ~1e-2 of the truncation estimate e^{−(ξr_c)²}: the cubic
        // Hermite error is ≤ h⁴/384 · max|f⁗|, with max|α⁗| ≈ 22.7 and max|β⁗| ≈ 14.2 on [0, ∞) (by
        // finite differences); 24 is used.
        let x_cut = params.xi * r_cut;
        let target = 1e-2 * (-(x_cut * x_cut)).exp().max(1e-16);
        let table_h = (384.0 * target / 24.0)
            .powf(0.25)
            .clamp(1.0 / 8192.0, 1.0 / 16.0);
        let intervals_f = (x_cut / table_h).ceil() + 1.0;
        if intervals_f > MAX_TABLE_INTERVALS as f64 {
            return Err(StokesError::TooExpensive {
                what: "table intervals",
                count: intervals_f.min(usize::MAX as f64) as usize,
                limit: MAX_TABLE_INTERVALS,
            });
        }
        let table = real_space_table(table_h, intervals_f as usize);

        let (kvec, fourier) = fourier_multiplier(&bx, &params);
        let mut planner = FftPlanner::<f64>::new();
        let k = params.grid;
        let forward = std::array::from_fn(|a| planner.plan_fft_forward(k[a]));
        let inverse = std::array::from_fn(|a| planner.plan_fft_inverse(k[a]));
        Ok(Spme {
            bx,
            params,
            cells,
            cell_width,
            neighbours,
            table,
            table_h,
            fourier,
            kvec,
            forward,
            inverse,
        })
    }

    /// The box.
    pub fn periodic_box(&self) -> &PeriodicBox {
        &self.bx
    }

    /// The parameters.
    pub fn params(&self) -> &SpmeParams {
        &self.params
    }

    /// Velocities at the forcing points: `velocities[m]` = u(x_m) from all forces (every periodic
    /// image, the point's own images included, its own singular term excluded), with µ = 1: u in
    /// units of force/(µa), points in a (wrapped into the box). Cost O(N·(pairs per point + p³) +
    /// M log M). Every phase is split by target, grid line or grid plane, each summed by one thread
    /// in a fixed order, so every [`Parallelism`] gives bitwise the same result.
    ///
    /// # Errors
    /// A non-finite point or force, or two points that coincide modulo the box.
    ///
    /// # Panics
    /// If the three slices differ in length.
    #[track_caller]
    pub fn apply(
        &self,
        points: &[Vec3],
        forces: &[Vec3],
        par: Parallelism,
        velocities: &mut [Vec3],
    ) -> Result<(), StokesError> {
        assert_eq!(points.len(), forces.len(), "one force per point");
        let all = 0..points.len();
        self.apply_between(points, forces, all.clone(), all, par, velocities)
    }

    /// [`Spme::apply`] with the forces of the points outside `sources` taken as zero, evaluated at
    /// the points of `targets` only (`velocities[m]` at `points[targets.start + m]`): the same
    /// sums, bitwise, without the pairs, spreading and interpolation whose result would be zero
    /// or unused.
    ///
    /// # Errors
    /// A non-finite point or force (of a source), or a target that coincides modulo the box with a
    /// source other than itself.
    ///
    /// # Panics
    /// If `forces` and `points` differ in length, a range leaves the points, or `velocities` is not
    /// one per target.
    #[track_caller]
    pub fn apply_between(
        &self,
        points: &[Vec3],
        forces: &[Vec3],
        sources: std::ops::Range<usize>,
        targets: std::ops::Range<usize>,
        par: Parallelism,
        velocities: &mut [Vec3],
    ) -> Result<(), StokesError> {
        assert_eq!(points.len(), forces.len(), "one force per point");
        assert!(
            sources.end <= points.len() && targets.end <= points.len(),
            "ranges within the points"
        );
        assert_eq!(targets.len(), velocities.len(), "one velocity per target");
        if let Some(index) = points.iter().position(|x| x.iter().any(|c| !c.is_finite())) {
            return Err(StokesError::NonFinite {
                what: "point",
                index,
            });
        }
        if let Some(index) = forces[sources.clone()]
            .iter()
            .position(|x| x.iter().any(|c| !c.is_finite()))
        {
            return Err(StokesError::NonFinite {
                what: "force",
                index: sources.start + index,
            });
        }
        let l = self.bx.lengths();
        let wrapped: Vec<Vec3> = points
            .iter()
            .map(|x| std::array::from_fn(|a| wrap(x[a], l[a])))
            .collect();
        self.real_space(&wrapped, forces, &sources, &targets, par, velocities)?;
        let fourier = self.fourier_space(&wrapped, forces, &sources, &targets, par);
        let self_coefficient = hasimoto_self_coefficient(self.params.xi);
        let inv_8pi = 1.0 / (8.0 * PI);
        for (m, (v, uf)) in velocities.iter_mut().zip(&fourier).enumerate() {
            let i = targets.start + m;
            let own = if sources.contains(&i) {
                forces[i]
            } else {
                [0.0; 3]
            };
            for a in 0..3 {
                v[a] = (v[a] + uf[a] + self_coefficient * own[a]) * inv_8pi;
            }
        }
        Ok(())
    }

    /// The real-space sum Σ S_R·f over the pairs (target, source) within r_c (times 8π), into
    /// `out` (one per target).
    fn real_space(
        &self,
        x: &[Vec3],
        f: &[Vec3],
        sources: &std::ops::Range<usize>,
        targets: &std::ops::Range<usize>,
        par: Parallelism,
        out: &mut [Vec3],
    ) -> Result<(), StokesError> {
        let n_cells = self.neighbours.len();
        let cell_of = |p: &Vec3| {
            let mut c = 0usize;
            for a in 0..3 {
                let i = ((p[a] / self.cell_width[a]) as usize).min(self.cells[a] - 1);
                c = c * self.cells[a] + i;
            }
            c
        };
        // Counting sort of the sources by cell, in index order within a cell.
        let cell: Vec<usize> = x[sources.clone()].iter().map(cell_of).collect();
        let mut start = vec![0usize; n_cells + 1];
        for &c in &cell {
            start[c + 1] += 1;
        }
        for c in 0..n_cells {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut order = vec![0usize; cell.len()];
        for (i, &c) in cell.iter().enumerate() {
            order[fill[c]] = sources.start + i;
            fill[c] += 1;
        }
        let xs: Vec<Vec3> = order.iter().map(|&i| x[i]).collect();
        let fs: Vec<Vec3> = order.iter().map(|&i| f[i]).collect();
        // Targets by cell too, then dealt to the threads' chunks in turn: neighbouring targets
        // share their cells' sources, and the costly ones (where the sources crowd) are shared.
        let target_cell: Vec<usize> = x[targets.clone()].iter().map(cell_of).collect();
        let mut by_cell: Vec<usize> = (0..targets.len()).collect();
        by_cell.sort_by_key(|&t| target_cell[t]);
        let threads = thread_count(par).min(targets.len()).max(1);
        let target_order: Vec<usize> = (0..threads)
            .flat_map(|c| by_cell.iter().skip(c).step_by(threads).copied())
            .collect();

        let xi = self.params.xi;
        let rc2 = self.params.r_cut * self.params.r_cut;
        let lmin = self
            .bx
            .lengths()
            .iter()
            .fold(f64::INFINITY, |a, &b| a.min(b));
        let tiny2 = (1e-12 * lmin).powi(2);
        let inv_h = 1.0 / self.table_h;
        let table = &self.table;
        let mut u_sorted = vec![[0.0; 3]; targets.len()];
        par_chunks(par, &mut u_sorted, 1, |first, chunk| {
            for (dt, ut) in chunk.iter_mut().enumerate() {
                let t = target_order[first + dt];
                let own = targets.start + t;
                let xt = x[own];
                let mut acc = [0.0; 3];
                for nb in &self.neighbours[target_cell[t]] {
                    let base = [
                        xt[0] - nb.shift[0],
                        xt[1] - nb.shift[1],
                        xt[2] - nb.shift[2],
                    ];
                    for s in start[nb.cell]..start[nb.cell + 1] {
                        let r = [base[0] - xs[s][0], base[1] - xs[s][1], base[2] - xs[s][2]];
                        let r2 = dot(r, r);
                        if r2 >= rc2 {
                            continue;
                        }
                        if r2 <= tiny2 {
                            if order[s] == own {
                                continue;
                            }
                            let (a, b) = (own.max(order[s]), own.min(order[s]));
                            return Err(StokesError::Coincident {
                                target_index: a,
                                source_index: b,
                                distance: r2.sqrt(),
                            });
                        }
                        let rn = r2.sqrt();
                        let xr = xi * rn;
                        let tt = xr * inv_h;
                        let i = tt as usize;
                        let tau = tt - i as f64;
                        let c = &table[i];
                        let alpha = c[0] + tau * (c[1] + tau * (c[2] + tau * c[3]));
                        let beta = c[4] + tau * (c[5] + tau * (c[6] + tau * c[7]));
                        let inv_r = 1.0 / rn;
                        let fsv = fs[s];
                        let a = alpha * inv_r;
                        let b = beta * inv_r * inv_r * inv_r * dot(r, fsv);
                        for k in 0..3 {
                            acc[k] += a * fsv[k] + b * r[k];
                        }
                    }
                }
                *ut = acc;
            }
            Ok(())
        })?;
        for (s, &t) in target_order.iter().enumerate() {
            out[t] = u_sorted[s];
        }
        Ok(())
    }

    /// The Fourier part (1/V) Σ_{k≠0} Ŝ_F·f̂ e^{ik·x} (times 8π) of the sources' forces at every
    /// target, by SPME: spread, forward FFT, multiply, inverse FFT, interpolate.
    fn fourier_space(
        &self,
        x: &[Vec3],
        f: &[Vec3],
        sources: &std::ops::Range<usize>,
        targets: &std::ops::Range<usize>,
        par: Parallelism,
    ) -> Vec<Vec3> {
        let k = self.params.grid;
        let m = self.params.grid_points();
        let (first, weights) = self.stencils(x, par);
        let (mut g1, mut g2) = self.spread(&first, &weights, f, sources, par);
        let zero = Complex64::new(0.0, 0.0);
        // Forward 3-D FFT: z lines, rotate to [z][x][y], y lines, rotate to [y][z][x], x lines.
        let mut h1 = vec![zero; m];
        let mut h2 = vec![zero; m];
        for (g, h) in [(&mut g1, &mut h1), (&mut g2, &mut h2)] {
            fft_lines(par, g, &self.forward[2]);
            rotate_forward(par, g, h, [k[0], k[1], k[2]]);
            fft_lines(par, h, &self.forward[1]);
            rotate_forward(par, h, g, [k[2], k[0], k[1]]);
            fft_lines(par, g, &self.forward[0]);
        }

        self.multiply(&g1, &g2, &mut h1, &mut h2, par);

        // Inverse 3-D FFT: x lines, rotate back to [z][x][y], y lines, rotate back to [x][y][z], z.
        for (h, g) in [(&mut h1, &mut g1), (&mut h2, &mut g2)] {
            fft_lines(par, h, &self.inverse[0]);
            rotate_back(par, h, g, [k[1], k[2], k[0]]);
            fft_lines(par, g, &self.inverse[1]);
            rotate_back(par, g, h, [k[2], k[0], k[1]]);
            fft_lines(par, h, &self.inverse[2]);
        }

        self.interpolate(&first, &weights, &h1, &h2, targets, par)
    }

    /// Spline stencils: per point and axis, the first grid index and p weights (ascending index).
    fn stencils(&self, x: &[Vec3], par: Parallelism) -> (Vec<[usize; 3]>, Vec<f64>) {
        let k = self.params.grid;
        let p = self.params.order;
        let l = self.bx.lengths();
        let n = x.len();
        let mut first = vec![[0usize; 3]; n];
        let mut weights = vec![0.0; n * 3 * p];
        par_chunks2(par, &mut first, &mut weights, 1, 3 * p, |i0, firsts, ws| {
            let mut tmp = vec![0.0; p];
            for (j, (fst, w)) in firsts.iter_mut().zip(ws.chunks_mut(3 * p)).enumerate() {
                let xp = x[i0 + j];
                for a in 0..3 {
                    let u = xp[a] / l[a] * k[a] as f64;
                    let fl = u.floor();
                    let base = (fl as i64).rem_euclid(k[a] as i64);
                    bspline_weights(u - fl, p, &mut tmp);
                    // Grid index base − j carries M_p(w + j): store ascending from base − (p−1).
                    fst[a] = (base - (p as i64 - 1)).rem_euclid(k[a] as i64) as usize;
                    for q in 0..p {
                        w[a * p + q] = tmp[p - 1 - q];
                    }
                }
            }
            Ok(())
        })
        .expect("spline stencils cannot fail");

        (first, weights)
    }

    /// The sources' forces spread on the grid in the layout [x][y][z]: (f_x + i f_y, f_z).
    fn spread(
        &self,
        first: &[[usize; 3]],
        weights: &[f64],
        f: &[Vec3],
        sources: &std::ops::Range<usize>,
        par: Parallelism,
    ) -> (Vec<Complex64>, Vec<Complex64>) {
        let k = self.params.grid;
        let p = self.params.order;
        let m = self.params.grid_points();
        // Each thread owns whole x planes and takes every point's share of them, in point order.
        let zero = Complex64::new(0.0, 0.0);
        let mut g1 = vec![zero; m];
        let mut g2 = vec![zero; m];
        let plane = k[1] * k[2];
        par_chunks2(par, &mut g1, &mut g2, plane, plane, |x0, c1, c2| {
            let x1 = x0 + c1.len() / plane;
            for j in sources.clone() {
                let fst = &first[j];
                let w = &weights[j * 3 * p..(j + 1) * 3 * p];
                let fj = f[j];
                for a in 0..p {
                    let ix = wrap_index(fst[0] + a, k[0]);
                    if ix < x0 || ix >= x1 {
                        continue;
                    }
                    let wx = w[a];
                    for b in 0..p {
                        let iy = wrap_index(fst[1] + b, k[1]);
                        let wxy = wx * w[p + b];
                        let row = ((ix - x0) * k[1] + iy) * k[2];
                        for c in 0..p {
                            let iz = wrap_index(fst[2] + c, k[2]);
                            let wt = wxy * w[2 * p + c];
                            let g = &mut c1[row + iz];
                            g.re += wt * fj[0];
                            g.im += wt * fj[1];
                            c2[row + iz].re += wt * fj[2];
                        }
                    }
                }
            }
            Ok(())
        })
        .expect("spreading cannot fail");
        (g1, g2)
    }

    /// The transformed grids (layout [y][z][x]) times the multiplier, into `h1`, `h2`.
    fn multiply(
        &self,
        g1: &[Complex64],
        g2: &[Complex64],
        h1: &mut [Complex64],
        h2: &mut [Complex64],
        par: Parallelism,
    ) {
        let k = self.params.grid;
        let zero = Complex64::new(0.0, 0.0);
        // Multiply in [y][z][x]: unpack Q̂x, Q̂y from Z = Q̂x + iQ̂y with Q̂(−m) = conj Q̂(m), apply
        // c(m)(k²I − kk), pack φ̂x + iφ̂y.
        let fourier = &self.fourier;
        let kv = &self.kvec;
        let zplane = k[2] * k[0];
        par_chunks2(par, h1, h2, zplane, zplane, |y0, o1, o2| {
            for (dy, (p1, p2)) in o1.chunks_mut(zplane).zip(o2.chunks_mut(zplane)).enumerate() {
                let iy = y0 + dy;
                let ny = (k[1] - iy) % k[1];
                for iz in 0..k[2] {
                    let nz = (k[2] - iz) % k[2];
                    for ix in 0..k[0] {
                        let idx = (iy * k[2] + iz) * k[0] + ix;
                        let local = iz * k[0] + ix;
                        let c = fourier[idx];
                        if c == 0.0 {
                            p1[local] = zero;
                            p2[local] = zero;
                            continue;
                        }
                        let nx = (k[0] - ix) % k[0];
                        let z = g1[idx];
                        let zn = g1[(ny * k[2] + nz) * k[0] + nx].conj();
                        let qx = (z + zn) * 0.5;
                        let qy = (z - zn) * Complex64::new(0.0, -0.5);
                        let qz = g2[idx];
                        let kk = [kv[0][ix], kv[1][iy], kv[2][iz]];
                        let k2 = kk[0] * kk[0] + kk[1] * kk[1] + kk[2] * kk[2];
                        let kq = qx * kk[0] + qy * kk[1] + qz * kk[2];
                        let px = (qx * k2 - kq * kk[0]) * c;
                        let py = (qy * k2 - kq * kk[1]) * c;
                        let pz = (qz * k2 - kq * kk[2]) * c;
                        p1[local] = px + py * Complex64::new(0.0, 1.0);
                        p2[local] = pz;
                    }
                }
            }
            Ok(())
        })
        .expect("the Fourier multiply cannot fail");
    }

    /// The velocities at the targets from the back-transformed grids, with the same stencils:
    /// u = Σ_g W(x − g) φ(g).
    fn interpolate(
        &self,
        first: &[[usize; 3]],
        weights: &[f64],
        h1: &[Complex64],
        h2: &[Complex64],
        targets: &std::ops::Range<usize>,
        par: Parallelism,
    ) -> Vec<Vec3> {
        let k = self.params.grid;
        let p = self.params.order;
        let mut u = vec![[0.0; 3]; targets.len()];
        par_chunks(par, &mut u, 1, |i0, chunk| {
            for (j, uj) in chunk.iter_mut().enumerate() {
                let i = targets.start + i0 + j;
                let fst = first[i];
                let w = &weights[i * 3 * p..(i + 1) * 3 * p];
                let mut acc = [0.0; 3];
                for a in 0..p {
                    let ix = wrap_index(fst[0] + a, k[0]);
                    for b in 0..p {
                        let iy = wrap_index(fst[1] + b, k[1]);
                        let wxy = w[a] * w[p + b];
                        let row = (ix * k[1] + iy) * k[2];
                        let (mut s0, mut s1, mut s2) = (0.0, 0.0, 0.0);
                        for c in 0..p {
                            let iz = wrap_index(fst[2] + c, k[2]);
                            let wz = w[2 * p + c];
                            let g = h1[row + iz];
                            s0 += wz * g.re;
                            s1 += wz * g.im;
                            s2 += wz * h2[row + iz].re;
                        }
                        acc[0] += wxy * s0;
                        acc[1] += wxy * s1;
                        acc[2] += wxy * s2;
                    }
                }
                *uj = acc;
            }
            Ok(())
        })
        .expect("interpolation cannot fail");
        u
    }
}

/// x wrapped into [0, L).
#[inline]
fn wrap(x: f64, l: f64) -> f64 {
    let w = x.rem_euclid(l);
    // rem_euclid of a tiny negative number can round to l itself.
    if w >= l {
        0.0
    } else {
        w
    }
}

/// `i` mod `k` for i < 2k.
#[inline]
fn wrap_index(i: usize, k: usize) -> usize {
    if i >= k {
        i - k
    } else {
        i
    }
}

/// Cubic Hermite coefficients of α and β (see [`Spme`]) on `n` intervals of width `h` in x = ξr.
fn real_space_table(h: f64, n: usize) -> Vec<[f64; 8]> {
    let c = std::f64::consts::FRAC_2_SQRT_PI;
    // Values and x-derivatives: α' = (4/√π)(x² − 1)e^{−x²}, β' = −(4/√π)x²e^{−x²}.
    let node = |x: f64| {
        let e = (-x * x).exp();
        let erfc_x = erfc(x);
        let g = c * x * e;
        (
            erfc_x - g,
            2.0 * c * (x * x - 1.0) * e,
            erfc_x + g,
            -2.0 * c * x * x * e,
        )
    };
    let hermite = |y0: f64, d0: f64, y1: f64, d1: f64| {
        let (d0, d1) = (d0 * h, d1 * h);
        [
            y0,
            d0,
            3.0 * (y1 - y0) - 2.0 * d0 - d1,
            2.0 * (y0 - y1) + d0 + d1,
        ]
    };
    let mut prev = node(0.0);
    (0..n)
        .map(|i| {
            let next = node((i + 1) as f64 * h);
            let a = hermite(prev.0, prev.1, next.0, next.1);
            let b = hermite(prev.2, prev.3, next.2, next.3);
            prev = next;
            [a[0], a[1], a[2], a[3], b[0], b[1], b[2], b[3]]
        })
        .collect()
}

/// In-place 1-D FFTs of every contiguous line of `plan.len()` points in `data`.
fn fft_lines(par: Parallelism, data: &mut [Complex64], plan: &Arc<dyn Fft<f64>>) {
    let len = plan.len();
    par_chunks(par, data, len, |_, chunk| {
        let mut scratch = vec![Complex64::new(0.0, 0.0); plan.get_inplace_scratch_len()];
        plan.process_with_scratch(chunk, &mut scratch);
        Ok(())
    })
    .expect("FFT lines cannot fail");
}

/// Out-of-place axis rotation [a][b][c] → [c][a][b] (the fastest axis becomes the slowest):
/// out[(ic·na + ia)·nb + ib] = in[(ia·nb + ib)·nc + ic].
fn rotate_forward(par: Parallelism, src: &[Complex64], dst: &mut [Complex64], n: [usize; 3]) {
    let [na, nb, nc] = n;
    const BLOCK: usize = 8;
    par_chunks(par, dst, na * nb, |c0, chunk| {
        let c1 = c0 + chunk.len() / (na * nb);
        let mut cb = c0;
        while cb < c1 {
            let ce = (cb + BLOCK).min(c1);
            for ia in 0..na {
                for ib in 0..nb {
                    let row = &src[(ia * nb + ib) * nc..][cb..ce];
                    for (j, v) in row.iter().enumerate() {
                        chunk[((cb - c0 + j) * na + ia) * nb + ib] = *v;
                    }
                }
            }
            cb = ce;
        }
        Ok(())
    })
    .expect("rotation cannot fail");
}

/// Out-of-place axis rotation [a][b][c] → [b][c][a] (the slowest axis becomes the fastest):
/// out[(ib·nc + ic)·na + ia] = in[(ia·nb + ib)·nc + ic].
fn rotate_back(par: Parallelism, src: &[Complex64], dst: &mut [Complex64], n: [usize; 3]) {
    let [na, nb, nc] = n;
    const BLOCK: usize = 8;
    par_chunks(par, dst, nc * na, |b0, chunk| {
        for (db, out_plane) in chunk.chunks_mut(nc * na).enumerate() {
            let ib = b0 + db;
            let mut ab = 0;
            while ab < na {
                let ae = (ab + BLOCK).min(na);
                for ic in 0..nc {
                    for ia in ab..ae {
                        out_plane[ic * na + ia] = src[(ia * nb + ib) * nc + ic];
                    }
                }
                ab = ae;
            }
        }
        Ok(())
    })
    .expect("rotation cannot fail");
}

fn thread_count(par: Parallelism) -> usize {
    match par {
        Parallelism::Sequential => 1,
        Parallelism::Threads(n) => n.get(),
    }
}

/// Runs `work(first_unit, chunk)` on contiguous chunks of whole units (`unit` elements each) of
/// `data`, one chunk per thread (scoped threads), or on all of it for one thread. The first error by
/// chunk order is returned.
fn par_chunks<T: Send>(
    par: Parallelism,
    data: &mut [T],
    unit: usize,
    work: impl Fn(usize, &mut [T]) -> Result<(), StokesError> + Sync,
) -> Result<(), StokesError> {
    let mut none: [u8; 0] = [];
    par_chunks2(par, data, &mut none, unit, 0, |i, a, _| work(i, a))
}

/// [`par_chunks`] over two slices with the same number of units, split alike.
fn par_chunks2<A: Send, B: Send>(
    par: Parallelism,
    a: &mut [A],
    b: &mut [B],
    unit_a: usize,
    unit_b: usize,
    work: impl Fn(usize, &mut [A], &mut [B]) -> Result<(), StokesError> + Sync,
) -> Result<(), StokesError> {
    let units = a.len() / unit_a.max(1);
    let threads = thread_count(par).min(units);
    if threads <= 1 {
        return work(0, a, b);
    }
    let per = units.div_ceil(threads);
    let parts: Vec<(&mut [A], &mut [B])> = a
        .chunks_mut(per * unit_a.max(1))
        .zip(
            b.chunks_mut((per * unit_b).max(1))
                .chain(std::iter::repeat_with(|| &mut [][..])),
        )
        .collect();
    crate::par::map_with(threads, parts, |c, (ca, cb)| work(c * per, ca, cb))
        .into_iter()
        .collect::<Result<Vec<()>, StokesError>>()
        .map(|_| ())
}

#[cfg(test)]
mod unit_tests {
    use super::*;

    /// The B-spline weights form a partition of unity and match M_4 in closed form.
    #[test]
    fn bspline_weights_partition_unity_and_closed_form() {
        let mut w = vec![0.0; 8];
        for p in [4, 6, 8] {
            for &t in &[0.0, 0.1, 0.5, 0.93] {
                bspline_weights(t, p, &mut w);
                let s: f64 = w[..p].iter().sum();
                assert!((s - 1.0).abs() < 1e-14, "p {p}, w {t}: sum {s}");
            }
        }
        // M_4(u) = u³/6 on [0, 1], (−3u³ + 12u² − 12u + 4)/6 on [1, 2].
        let t = 0.3;
        bspline_weights(t, 4, &mut w);
        assert!((w[0] - t * t * t / 6.0).abs() < 1e-15);
        let u = t + 1.0;
        let m4 = (-3.0 * u * u * u + 12.0 * u * u - 12.0 * u + 4.0) / 6.0;
        assert!((w[1] - m4).abs() < 1e-15);
    }

    /// The tabulated real-space kernel matches [`super::super::ewald::hasimoto_real_apply`] to
    /// 1e-2 of the real-space truncation estimate, relative to |S·f| (the free Stokeslet), for the
    /// table spacings of tolerances 1e-3 … 1e-12.
    #[test]
    fn real_space_table_matches_hasimoto_kernel() {
        use super::super::ewald::hasimoto_real_apply;
        use super::super::kernels::stokeslet_apply;
        use crate::geometry::vec3::norm;
        let bx = PeriodicBox::new([10.0, 10.0, 10.0]).expect("box");
        // Order 6 would need a 480³ grid at 1e-12 (the aliasing term (u/(1−u))^p must reach 1e-13):
        // tight tolerances take high orders.
        for (tol, order) in [(1e-3, 6), (1e-6, 6), (1e-9, 12), (1e-12, 16)] {
            let params = SpmeParams::from_tolerance(tol, &bx, 1.0, order).expect("params");
            let sp = Spme::new(bx, params).expect("spme");
            let xi = params.xi;
            let mut worst: f64 = 0.0;
            for i in 1..2000 {
                let rn = params.r_cut * i as f64 / 2000.0;
                let dir = [0.6, -0.48, 0.64];
                let r = dir.map(|c| c * rn);
                let f = [0.3, 0.9, -0.2];
                let t = xi * rn / sp.table_h;
                let j = t as usize;
                let tau = t - j as f64;
                let c = &sp.table[j];
                let alpha = c[0] + tau * (c[1] + tau * (c[2] + tau * c[3]));
                let beta = c[4] + tau * (c[5] + tau * (c[6] + tau * c[7]));
                let rf = dot(r, f);
                let got: Vec3 =
                    std::array::from_fn(|k| alpha * f[k] / rn + beta * rf * r[k] / rn.powi(3));
                let want = hasimoto_real_apply(r, xi, f);
                let d: Vec3 = std::array::from_fn(|k| got[k] - want[k]);
                worst = worst.max(norm(d) / norm(stokeslet_apply(r, f)));
            }
            let bound = 1e-2 * params.real_space_error_estimate();
            eprintln!(
                "tol {tol:.0e}: h {:.2e}, worst {worst:.2e}, bound {bound:.2e}",
                sp.table_h
            );
            assert!(worst <= bound, "tol {tol:e}: {worst:e} > {bound:e}");
        }
    }

    #[test]
    fn fft_friendly_sizes() {
        assert!(fft_friendly(64) && fft_friendly(90) && fft_friendly(98));
        assert!(!fft_friendly(62) && !fft_friendly(45) && !fft_friendly(22));
    }
}
