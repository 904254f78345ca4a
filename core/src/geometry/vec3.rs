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
}
