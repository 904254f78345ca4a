//! A small dense matrix and an LU solve with partial pivoting, for systems of a few thousand unknowns at
//! most (the theory's Newton systems, small boundary-integral systems).

use std::ops::{Index, IndexMut};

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

    /// y += A x.
    pub fn mul_add(&self, x: &[f64], y: &mut [f64]) {
        for (i, yi) in y.iter_mut().enumerate().take(self.rows) {
            let row = &self.data[i * self.cols..(i + 1) * self.cols];
            *yi += row.iter().zip(x).map(|(a, b)| a * b).sum::<f64>();
        }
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
    pub fn solve(mut self, b: &[f64]) -> Option<Vec<f64>> {
        let n = self.rows;
        assert_eq!(n, self.cols, "solve: matrix is not square");
        assert_eq!(n, b.len(), "solve: right-hand side has the wrong length");
        let mut x = b.to_vec();
        for k in 0..n {
            let (p, pivot) = (k..n)
                .map(|i| (i, self.data[i * n + k].abs()))
                .fold((k, -1.0), |best, c| if c.1 > best.1 { c } else { best });
            if !(pivot > 0.0 && pivot.is_finite()) {
                return None;
            }
            if p != k {
                for c in 0..n {
                    self.data.swap(k * n + c, p * n + c);
                }
                x.swap(k, p);
            }
            let akk = self.data[k * n + k];
            for i in k + 1..n {
                let f = self.data[i * n + k] / akk;
                if f != 0.0 {
                    for c in k + 1..n {
                        self.data[i * n + c] -= f * self.data[k * n + c];
                    }
                    x[i] -= f * x[k];
                }
            }
        }
        for k in (0..n).rev() {
            let s: f64 = (k + 1..n).map(|c| self.data[k * n + c] * x[c]).sum();
            x[k] = (x[k] - s) / self.data[k * n + k];
        }
        x.iter().all(|v| v.is_finite()).then_some(x)
    }
}

/// An LU factorization with partial pivoting, for many right-hand sides.
#[derive(Debug, Clone)]
pub struct Lu {
    n: usize,
    lu: Vec<f64>,
    perm: Vec<usize>,
}

impl Dense {
    /// Factorizes a square matrix once (O(n³)); `None` if a pivot is zero or not finite.
    ///
    /// # Panics
    /// If the matrix is not square.
    #[track_caller]
    pub fn lu(mut self) -> Option<Lu> {
        let n = self.rows;
        assert_eq!(n, self.cols, "lu: matrix is not square");
        let mut perm: Vec<usize> = (0..n).collect();
        for k in 0..n {
            let (p, pivot) = (k..n)
                .map(|i| (i, self.data[i * n + k].abs()))
                .fold((k, -1.0), |best, c| if c.1 > best.1 { c } else { best });
            if !(pivot > 0.0 && pivot.is_finite()) {
                return None;
            }
            if p != k {
                for c in 0..n {
                    self.data.swap(k * n + c, p * n + c);
                }
                perm.swap(k, p);
            }
            let akk = self.data[k * n + k];
            let (top, rest) = self.data.split_at_mut((k + 1) * n);
            let row_k = &top[k * n..(k + 1) * n];
            for i in 0..n - k - 1 {
                let row_i = &mut rest[i * n..(i + 1) * n];
                let f = row_i[k] / akk;
                row_i[k] = f;
                if f != 0.0 {
                    for c in k + 1..n {
                        row_i[c] -= f * row_k[c];
                    }
                }
            }
        }
        Some(Lu {
            n,
            lu: self.data,
            perm,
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
        let n = self.n;
        assert_eq!(
            b.len(),
            n,
            "Lu::solve: right-hand side has the wrong length"
        );
        let mut x: Vec<f64> = self.perm.iter().map(|&p| b[p]).collect();
        for i in 0..n {
            let s: f64 = (0..i).map(|c| self.lu[i * n + c] * x[c]).sum();
            x[i] -= s;
        }
        for i in (0..n).rev() {
            let s: f64 = (i + 1..n).map(|c| self.lu[i * n + c] * x[c]).sum();
            x[i] = (x[i] - s) / self.lu[i * n + i];
        }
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
}
