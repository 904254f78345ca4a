//! Plain `[f64; 3]` vector algebra shared by the geometry and the Stokes kernels. Pointwise, no
//! allocation, no units of its own (the caller's lengths).

/// A point or vector in R³, components (x, y, z).
pub type Vec3 = [f64; 3];

/// a + b.
#[inline]
pub fn add(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// a − b.
#[inline]
pub fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// s·a.
#[inline]
pub fn scale(s: f64, a: Vec3) -> Vec3 {
    [s * a[0], s * a[1], s * a[2]]
}

/// a·b.
#[inline]
pub fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// a × b.
#[inline]
pub fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Euclidean norm |a|.
#[inline]
pub fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

/// a/|a|; the zero vector maps to itself (callers that can meet it check the norm first).
#[inline]
pub fn normalize(a: Vec3) -> Vec3 {
    let n = norm(a);
    if n > 0.0 {
        scale(1.0 / n, a)
    } else {
        a
    }
}

/// Eigenvalues (ascending) and unit eigenvectors of a symmetric 3 × 3 matrix (nalgebra's
/// symmetric eigensolver: Householder tridiagonalization and implicit QR).
pub fn symmetric_eigen(m: [[f64; 3]; 3]) -> ([f64; 3], [Vec3; 3]) {
    let eigen = nalgebra::Matrix3::from_fn(|i, j| m[i][j]).symmetric_eigen();
    let mut order = [0, 1, 2];
    order.sort_by(|&i, &j| eigen.eigenvalues[i].total_cmp(&eigen.eigenvalues[j]));
    let values = order.map(|k| eigen.eigenvalues[k]);
    let vectors = order.map(|k| {
        let v = eigen.eigenvectors.column(k);
        [v[0], v[1], v[2]]
    });
    (values, vectors)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cross_is_right_handed_and_orthogonal() {
        let e = cross([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        assert_eq!(e, [0.0, 0.0, 1.0]);
        let a = [0.25, -1.25, 2.0];
        let b = [1.5, 0.75, -0.5];
        let c = cross(a, b);
        assert!(dot(a, c).abs() < 1e-14 && dot(b, c).abs() < 1e-14);
        assert!((norm(normalize(a)) - 1.0).abs() < 1e-15);
        assert_eq!(add(sub(a, b), b), a);
        assert_eq!(scale(2.0, a), add(a, a));
    }

    #[test]
    fn the_eigensolver_recovers_the_eigenpairs_of_a_rotated_diagonal_matrix() {
        // R diag(3, −1, 0.5) Rᵀ with R a rotation by 0.7 about (1, 2, 2)/3.
        let k = [1.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0];
        let (c, s) = (0.7f64.cos(), 0.7f64.sin());
        let r: [[f64; 3]; 3] = std::array::from_fn(|i| {
            std::array::from_fn(|j| {
                let eps = cross(
                    k,
                    [
                        (j == 0) as u8 as f64,
                        (j == 1) as u8 as f64,
                        (j == 2) as u8 as f64,
                    ],
                );
                c * ((i == j) as u8 as f64) + s * eps[i] + (1.0 - c) * k[i] * k[j]
            })
        });
        let d = [3.0, -1.0, 0.5];
        let m: [[f64; 3]; 3] = std::array::from_fn(|i| {
            std::array::from_fn(|j| (0..3).map(|q| r[i][q] * d[q] * r[j][q]).sum())
        });
        let (values, vectors) = symmetric_eigen(m);
        assert!(
            (values[0] + 1.0).abs() < 1e-13
                && (values[1] - 0.5).abs() < 1e-13
                && (values[2] - 3.0).abs() < 1e-13,
            "{values:?}"
        );
        for (value, v) in values.iter().zip(vectors) {
            let mv: Vec3 = std::array::from_fn(|i| (0..3).map(|j| m[i][j] * v[j]).sum());
            assert!(norm(sub(mv, scale(*value, v))) < 1e-13 && (norm(v) - 1.0).abs() < 1e-14);
        }
    }
}
