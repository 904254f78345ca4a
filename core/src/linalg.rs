//! A small dense matrix and an LU solve with partial pivoting, for systems of a few thousand unknowns at
//! most (the theory's Newton systems, small boundary-integral systems).

use std::ops::{Index, IndexMut};

/// A product [`Dense::mul_add`] with more entries than this is split over threads.
pub const PARALLEL_ENTRIES: usize = 1 << 18;

/// Σ a_k b_k over the common length, in eight interleaved partial sums.
fn row_dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (pa, pb) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += pa[k] * pb[k];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(p, q)| p * q).sum();
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7])) + tail
}

/// Row-major dense matrix.
#[derive(Debug, Clone, PartialEq)]
pub struct Dense {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

impl Dense {
    /// The zero matrix.
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Dense {
            rows,
            cols,
            data: vec![0.0; rows * cols],
        }
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// y += A x. Each row's product is summed in eight interleaved partial sums (so that the
    /// products pipeline instead of waiting on one running sum); rows are split over the crate's
    /// threads when the matrix has more than [`PARALLEL_ENTRIES`] entries. The result does not
    /// depend on the number of threads.
    pub fn mul_add(&self, x: &[f64], y: &mut [f64]) {
        let cols = self.cols;
        let rows = self.rows.min(y.len());
        let threads = crate::threads().get();
        if threads == 1 || rows * cols <= PARALLEL_ENTRIES {
            for (i, yi) in y.iter_mut().enumerate().take(rows) {
                *yi += row_dot(&self.data[i * cols..(i + 1) * cols], x);
            }
            return;
        }
        let chunk = rows.div_ceil(threads).max(1);
        let data = &self.data;
        crate::par::map(
            y[..rows].chunks_mut(chunk).collect(),
            |c, ys: &mut [f64]| {
                for (di, yi) in ys.iter_mut().enumerate() {
                    let i = c * chunk + di;
                    *yi += row_dot(&data[i * cols..(i + 1) * cols], x);
                }
            },
        );
    }

    /// y += Aᵀ x. The columns are split over the crate's threads when the matrix has more than
    /// [`PARALLEL_ENTRIES`] entries; each y_c is summed over the rows in order, so the result does not
    /// depend on the number of threads.
    pub fn mul_transpose_add(&self, x: &[f64], y: &mut [f64]) {
        let (rows, cols) = (self.rows.min(x.len()), self.cols.min(y.len()));
        let data = &self.data;
        let stride = self.cols;
        let columns = |first: usize, ys: &mut [f64]| {
            for (r, &xr) in x.iter().enumerate().take(rows) {
                let row = &data[r * stride + first..r * stride + first + ys.len()];
                for (yc, a) in ys.iter_mut().zip(row) {
                    *yc += a * xr;
                }
            }
        };
        let threads = crate::threads().get();
        if threads == 1 || rows * cols <= PARALLEL_ENTRIES {
            columns(0, &mut y[..cols]);
            return;
        }
        let chunk = cols.div_ceil(threads).max(1);
        crate::par::map(
            y[..cols].chunks_mut(chunk).collect(),
            |c, ys: &mut [f64]| columns(c * chunk, ys),
        );
    }

    /// The rows in consecutive blocks of `rows_per_block` rows (the last may be shorter), each a
    /// row-major slice, for filling a matrix from several threads.
    pub fn row_blocks_mut(&mut self, rows_per_block: usize) -> std::slice::ChunksMut<'_, f64> {
        self.data.chunks_mut((rows_per_block * self.cols).max(1))
    }

    /// Adds `s · other` in place.
    pub fn add_scaled(&mut self, s: f64, other: &Dense) {
        assert_eq!(
            (self.rows, self.cols),
            (other.rows, other.cols),
            "add_scaled: shape mismatch"
        );
        for (a, b) in self.data.iter_mut().zip(&other.data) {
            *a += s * b;
        }
    }

    /// Solves A x = b for square A by LU with partial pivoting, consuming A. `None` if a pivot is zero
    /// or not finite.
    ///
    /// # Panics
    /// If A is not square or b has the wrong length.
    #[track_caller]
    pub fn solve(self, b: &[f64]) -> Option<Vec<f64>> {
        assert_eq!(
            self.rows,
            b.len(),
            "solve: right-hand side has the wrong length"
        );
        let x = self.lu()?.solve(b);
        x.iter().all(|v| v.is_finite()).then_some(x)
    }
}

/// An LU factorization with partial pivoting, for many right-hand sides: faer's blocked, vectorized
/// factorization of the matrix's own storage, on the numerics' threads (results bitwise the same
/// on any thread count: the parallel parts split the updates' rows and columns, never a sum; a
/// test checks it), docs/benchmarks.md "Dense LU".
///
/// The rows of a [`Dense`] matrix read column by column are its transpose, so the factorization is
/// of Aᵀ, in place with no copy: P Aᵀ = L U, and A x = b is solved as Aᵀᵀ x = b by faer's
/// transposed solve (Uᵀ, then Lᵀ, then Pᵀ). Pivoting on Aᵀ's rows is pivoting on A's columns.
#[derive(Debug, Clone)]
pub struct Lu {
    n: usize,
    /// L (strictly below the diagonal, unit diagonal implied) and U (on and above it) of Aᵀ, column
    /// major.
    factors: Vec<f64>,
    /// The row permutation P of Aᵀ, forward and inverse.
    forward: Vec<usize>,
    inverse: Vec<usize>,
}

/// faer's parallelism for `threads` workers.
fn faer_par(threads: usize) -> faer::Par {
    if threads <= 1 {
        faer::Par::Seq
    } else {
        faer::Par::rayon(threads)
    }
}

impl Dense {
    /// Factorizes a square matrix once (O(n³)); `None` if a pivot is zero or not finite.
    ///
    /// # Panics
    /// If the matrix is not square.
    #[track_caller]
    pub fn lu(self) -> Option<Lu> {
        self.lu_on(crate::threads().get())
    }

    /// [`Dense::lu`] on `threads` workers.
    #[track_caller]
    pub fn lu_on(self, threads: usize) -> Option<Lu> {
        use faer::dyn_stack::{MemBuffer, MemStack};
        use faer::linalg::lu::partial_pivoting::factor;
        let n = self.rows;
        assert_eq!(n, self.cols, "lu: matrix is not square");
        if self.data.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let mut factors = self.data;
        let mut forward = vec![0usize; n];
        let mut inverse = vec![0usize; n];
        let par = faer_par(threads);
        crate::par::install(threads, || {
            let at = faer::MatMut::from_column_major_slice_mut(&mut factors, n, n);
            let scratch = factor::lu_in_place_scratch::<usize, f64>(n, n, par, Default::default());
            factor::lu_in_place(
                at,
                &mut forward,
                &mut inverse,
                par,
                MemStack::new(&mut MemBuffer::new(scratch)),
                Default::default(),
            );
        });
        (0..n)
            .all(|k| {
                let p = factors[k * n + k];
                p != 0.0 && p.is_finite()
            })
            .then_some(Lu {
                n,
                factors,
                forward,
                inverse,
            })
    }
}

impl Lu {
    /// Solves A x = b with the factorization.
    ///
    /// # Panics
    /// If b has the wrong length.
    #[track_caller]
    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        use faer::dyn_stack::{MemBuffer, MemStack};
        use faer::linalg::lu::partial_pivoting::solve;
        let n = self.n;
        assert_eq!(
            b.len(),
            n,
            "Lu::solve: right-hand side has the wrong length"
        );
        let factors = faer::MatRef::from_column_major_slice(&self.factors, n, n);
        // `forward` and `inverse` are the inverse pair the factorization wrote (checked again).
        let perm = faer::perm::PermRef::new_checked(&self.forward, &self.inverse, n);
        let mut x = b.to_vec();
        let rhs = faer::MatMut::from_column_major_slice_mut(&mut x, n, 1);
        let scratch = solve::solve_transpose_in_place_scratch::<usize, f64>(n, 1, faer::Par::Seq);
        solve::solve_transpose_in_place(
            factors,
            factors,
            perm,
            rhs,
            faer::Par::Seq,
            MemStack::new(&mut MemBuffer::new(scratch)),
        );
        x
    }
}

impl Index<(usize, usize)> for Dense {
    type Output = f64;
    #[inline]
    fn index(&self, (i, j): (usize, usize)) -> &f64 {
        &self.data[i * self.cols + j]
    }
}

impl IndexMut<(usize, usize)> for Dense {
    #[inline]
    fn index_mut(&mut self, (i, j): (usize, usize)) -> &mut f64 {
        &mut self.data[i * self.cols + j]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The product of a matrix large enough to be split over threads equals, bitwise, the rows'
    /// products taken one by one, and the plain sum to rounding.
    #[test]
    fn a_large_product_is_split_without_changing_a_bit() {
        let (rows, cols) = (600, 601);
        let mut a = Dense::zeros(rows, cols);
        for i in 0..rows {
            for j in 0..cols {
                a[(i, j)] = ((i * 31 + j * 17) % 97) as f64 / 97.0 - 0.5;
            }
        }
        let x: Vec<f64> = (0..cols).map(|j| (j as f64 * 0.37).sin()).collect();
        let mut y = vec![1.0; rows];
        a.mul_add(&x, &mut y);
        for (i, (yi, row)) in y.iter().zip(a.data.chunks(cols)).enumerate() {
            assert_eq!(yi.to_bits(), (1.0 + row_dot(row, &x)).to_bits());
            let plain: f64 = row.iter().zip(&x).map(|(p, q)| p * q).sum();
            assert!((yi - 1.0 - plain).abs() < 1e-12, "row {i}");
        }
    }

    #[test]
    fn lu_solves_a_pivoting_system() {
        let mut a = Dense::zeros(3, 3);
        let vals = [[0.0, 2.0, 1.0], [1.0, 1.0, 0.0], [3.0, 0.0, 1.0]];
        for (i, r) in vals.iter().enumerate() {
            for (j, v) in r.iter().enumerate() {
                a[(i, j)] = *v;
            }
        }
        let x_true = [1.0, -2.0, 0.5];
        let mut b = vec![0.0; 3];
        a.mul_add(&x_true, &mut b);
        let x = a.clone().solve(&b).unwrap();
        for (u, v) in x.iter().zip(x_true) {
            assert!((u - v).abs() < 1e-14);
        }
        assert!(Dense::zeros(2, 2).solve(&[1.0, 1.0]).is_none());
        let lu = a.clone().lu().unwrap();
        for (u, v) in lu.solve(&b).iter().zip(x_true) {
            assert!((u - v).abs() < 1e-14);
        }
    }

    /// A factorization large enough for faer's blocked, parallel updates gives bitwise the same
    /// factors and solution on one, two and three threads, and solves to rounding.
    #[test]
    fn the_lu_is_bitwise_the_same_on_any_thread_count() {
        let n = 1100;
        let mut a = Dense::zeros(n, n);
        for i in 0..n {
            for j in 0..n {
                a[(i, j)] = ((i * 131 + j * 71) % 199) as f64 / 199.0 - 0.5
                    + if i == j { 2.0 } else { 0.0 };
            }
        }
        let x_true: Vec<f64> = (0..n).map(|j| (j as f64 * 0.37).sin()).collect();
        let mut b = vec![0.0; n];
        a.mul_add(&x_true, &mut b);
        let one = a.clone().lu_on(1).unwrap();
        let x = one.solve(&b);
        let err = x
            .iter()
            .zip(&x_true)
            .fold(0.0f64, |m, (u, v)| m.max((u - v).abs()));
        assert!(err < 1e-10, "error {err:e}");
        for threads in [2, 3] {
            let many = a.clone().lu_on(threads).unwrap();
            assert_eq!(many.forward, one.forward, "{threads} threads: the pivots");
            assert!(
                many.factors
                    .iter()
                    .zip(&one.factors)
                    .all(|(p, q)| p.to_bits() == q.to_bits()),
                "{threads} threads: the factors"
            );
            let y = many.solve(&b);
            assert!(y.iter().zip(&x).all(|(p, q)| p.to_bits() == q.to_bits()));
        }
    }
}

/// A square dense system solved by LU when it is small and by GMRES on the matrix otherwise (for
/// second-kind operators, whose iteration counts stay small as the matrix grows).
#[derive(Debug, Clone)]
pub enum DenseSystem {
    /// Factorized once; every solve is a forward and a back substitution.
    Factored(Lu),
    /// Each solve runs GMRES with matrix–vector products.
    Iterative(Dense),
}

/// Largest order [`DenseSystem::new`] factorizes; above it the O(n³) factorization costs more than
/// the handful of GMRES solves a caller makes.
pub const DIRECT_LIMIT: usize = 3000;
/// Relative residual at which [`DenseSystem::solve`] stops GMRES.
pub const GMRES_TOLERANCE: f64 = 1e-10;

impl DenseSystem {
    /// Factorizes `a` if its order is at most [`DIRECT_LIMIT`], else keeps it for GMRES. `None` if
    /// the factorization meets a zero or non-finite pivot.
    pub fn new(a: Dense) -> Option<Self> {
        if a.rows() <= DIRECT_LIMIT {
            a.lu().map(DenseSystem::Factored)
        } else {
            Some(DenseSystem::Iterative(a))
        }
    }

    /// Solves A x = b; returns x and the GMRES iterations (0 for a direct solve).
    ///
    /// # Errors
    /// GMRES did not reach [`GMRES_TOLERANCE`] in 1000 iterations.
    pub fn solve(&self, b: &[f64]) -> Result<(Vec<f64>, usize), GmresError> {
        match self {
            DenseSystem::Factored(lu) => Ok((lu.solve(b), 0)),
            DenseSystem::Iterative(a) => {
                let apply = |x: &[f64], out: &mut [f64]| {
                    out.iter_mut().for_each(|o| *o = 0.0);
                    a.mul_add(x, out);
                };
                gmres(apply, b, GMRES_TOLERANCE, 60, 1000)
            }
        }
    }
}

/// Why GMRES stopped without reaching its tolerance.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GmresError {
    /// The iteration budget ran out.
    #[error(
        "GMRES did not converge in {iterations} iterations (relative residual {residual:.3e})"
    )]
    NotConverged {
        /// Iterations done.
        iterations: usize,
        /// Relative residual reached.
        residual: f64,
    },
    /// The right-hand side or the operator's output is not finite (NaN or infinite): stopped at
    /// once rather than iterating on it.
    #[error("GMRES stopped after {iterations} iterations: the residual is not finite (NaN or infinity in the right-hand side or the operator)")]
    NonFinite {
        /// Iterations done.
        iterations: usize,
    },
}

/// Restarted GMRES(m) for A x = b with A given by its action `apply(x, out)` (out = A x), from x = 0.
/// Stops when ‖b − A x‖ ≤ `tol` ‖b‖; returns x and the iterations used. Arnoldi with modified
/// Gram–Schmidt and Givens rotations (Saad & Schultz 1986). A residual or a Krylov vector that is
/// not finite stops it at once ([`GmresError::NonFinite`]).
pub fn gmres(
    apply: impl Fn(&[f64], &mut [f64]),
    b: &[f64],
    tol: f64,
    restart: usize,
    max_iterations: usize,
) -> Result<(Vec<f64>, usize), GmresError> {
    let n = b.len();
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let b_norm = norm(b);
    let mut x = vec![0.0; n];
    if !b_norm.is_finite() {
        return Err(GmresError::NonFinite { iterations: 0 });
    }
    if b_norm == 0.0 {
        return Ok((x, 0));
    }
    let m = restart.max(1);
    let mut iterations = 0;
    let mut r = vec![0.0; n];
    let mut ax = vec![0.0; n];
    loop {
        apply(&x, &mut ax);
        for i in 0..n {
            r[i] = b[i] - ax[i];
        }
        let beta = norm(&r);
        if !beta.is_finite() {
            return Err(GmresError::NonFinite { iterations });
        }
        if beta <= tol * b_norm {
            return Ok((x, iterations));
        }
        if iterations >= max_iterations {
            return Err(GmresError::NotConverged {
                iterations,
                residual: beta / b_norm,
            });
        }
        let mut v: Vec<Vec<f64>> = vec![r.iter().map(|ri| ri / beta).collect()];
        let mut h = vec![vec![0.0; m]; m + 1];
        let (mut cs, mut sn) = (vec![0.0; m], vec![0.0; m]);
        let mut g = vec![0.0; m + 1];
        g[0] = beta;
        let mut k_used = 0;
        for k in 0..m {
            let mut w = vec![0.0; n];
            apply(&v[k], &mut w);
            iterations += 1;
            for (j, vj) in v.iter().enumerate() {
                let hjk: f64 = w.iter().zip(vj).map(|(a, b)| a * b).sum();
                h[j][k] = hjk;
                for (wi, vji) in w.iter_mut().zip(vj) {
                    *wi -= hjk * vji;
                }
            }
            let hk1 = norm(&w);
            if !hk1.is_finite() {
                return Err(GmresError::NonFinite { iterations });
            }
            h[k + 1][k] = hk1;
            for j in 0..k {
                let t = cs[j] * h[j][k] + sn[j] * h[j + 1][k];
                h[j + 1][k] = -sn[j] * h[j][k] + cs[j] * h[j + 1][k];
                h[j][k] = t;
            }
            let d = (h[k][k] * h[k][k] + h[k + 1][k] * h[k + 1][k]).sqrt();
            let (c, s) = if d == 0.0 {
                (1.0, 0.0)
            } else {
                (h[k][k] / d, h[k + 1][k] / d)
            };
            cs[k] = c;
            sn[k] = s;
            h[k][k] = d;
            h[k + 1][k] = 0.0;
            g[k + 1] = -s * g[k];
            g[k] *= c;
            k_used = k + 1;
            if g[k + 1].abs() <= tol * b_norm || hk1 == 0.0 || iterations >= max_iterations {
                break;
            }
            v.push(w.iter().map(|wi| wi / hk1).collect());
        }
        // Back substitution for the Krylov coefficients, then the update.
        let mut y = vec![0.0; k_used];
        for i in (0..k_used).rev() {
            let s: f64 = (i + 1..k_used).map(|j| h[i][j] * y[j]).sum();
            y[i] = (g[i] - s) / h[i][i];
        }
        for (j, yj) in y.iter().enumerate() {
            for (xi, vji) in x.iter_mut().zip(&v[j]) {
                *xi += yj * vji;
            }
        }
    }
}

#[cfg(test)]
mod gmres_tests {
    use super::*;

    #[test]
    fn gmres_stops_at_once_on_a_non_finite_residual() {
        let calls = std::cell::Cell::new(0);
        // diag(1, …, 8), which needs eight iterations, turning NaN at its third application.
        let apply = |x: &[f64], out: &mut [f64]| {
            calls.set(calls.get() + 1);
            for (k, (o, v)) in out.iter_mut().zip(x).enumerate() {
                *o = if calls.get() >= 3 {
                    f64::NAN
                } else {
                    (k + 1) as f64 * v
                };
            }
        };
        let b = vec![1.0; 8];
        match gmres(apply, &b, 1e-12, 20, 1000) {
            Err(GmresError::NonFinite { iterations }) => assert!(iterations <= 3, "{iterations}"),
            other => panic!("expected NonFinite, got {other:?}"),
        }
        assert!(calls.get() <= 3, "{} applications", calls.get());
        let nan_rhs = vec![f64::NAN; 8];
        assert_eq!(
            gmres(|x, out| out.copy_from_slice(x), &nan_rhs, 1e-12, 20, 1000),
            Err(GmresError::NonFinite { iterations: 0 })
        );
    }

    #[test]
    fn gmres_solves_a_nonsymmetric_second_kind_system() {
        // A = I + K with a smooth nonsymmetric K: well conditioned, like a second-kind integral operator.
        let n = 60;
        let k =
            |i: usize, j: usize| 0.5 * ((i as f64 - 2.0 * j as f64) / n as f64).sin() / n as f64;
        let mut a = Dense::zeros(n, n);
        for i in 0..n {
            for j in 0..n {
                a[(i, j)] = k(i, j) + if i == j { 1.0 } else { 0.0 };
            }
        }
        let x_true: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).cos()).collect();
        let mut b = vec![0.0; n];
        a.mul_add(&x_true, &mut b);
        let apply = |x: &[f64], out: &mut [f64]| {
            out.iter_mut().for_each(|o| *o = 0.0);
            a.mul_add(x, out);
        };
        let (x, its) = gmres(apply, &b, 1e-12, 20, 200).unwrap();
        let err = x
            .iter()
            .zip(&x_true)
            .map(|(u, v)| (u - v).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-10 && its < 20, "error {err}, {its} iterations");
        // Restarts still converge.
        let (x, _) = gmres(apply, &b, 1e-12, 3, 500).unwrap();
        let err = x
            .iter()
            .zip(&x_true)
            .map(|(u, v)| (u - v).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-10, "restarted: error {err}");
        assert!(gmres(apply, &b, 1e-14, 2, 3).is_err());
    }
}
