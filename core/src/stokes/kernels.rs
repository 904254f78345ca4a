//! Free-space Stokes kernels as pointwise functions of the separation r = x − x0 (Pozrikidis 1992,
//! §2.2–2.3). With µ = 1 the velocity of a point force f at x0 is u(x) = S(r)·f/(8π), and the
//! double-layer potential of a density q on a surface with normal n is (1/8π)∫ q_i T_ijk n_k dS.
//! Lengths in any unit; S has units 1/length, T units 1/length².

use crate::geometry::vec3::{dot, scale, Vec3};

/// The Stokeslet (Oseen tensor) S_ij(r) = δ_ij/r + r_i r_j/r³.
///
/// # Panics
/// Never; r = 0 gives infinities (the kernel is singular there; callers exclude the self point).
pub fn stokeslet(r: Vec3) -> [[f64; 3]; 3] {
    let r2 = dot(r, r);
    let inv_r = 1.0 / r2.sqrt();
    let inv_r3 = inv_r / r2;
    let mut s = [[0.0; 3]; 3];
    for (i, row) in s.iter_mut().enumerate() {
        for (j, sij) in row.iter_mut().enumerate() {
            *sij = r[i] * r[j] * inv_r3 + if i == j { inv_r } else { 0.0 };
        }
    }
    s
}

/// S(r)·f = f/r + r (r·f)/r³ without forming the tensor.
pub fn stokeslet_apply(r: Vec3, f: Vec3) -> Vec3 {
    let r2 = dot(r, r);
    let inv_r = 1.0 / r2.sqrt();
    let c = dot(r, f) * inv_r / r2;
    [
        f[0] * inv_r + c * r[0],
        f[1] * inv_r + c * r[1],
        f[2] * inv_r + c * r[2],
    ]
}

/// The stresslet T_ijk(r) = −6 r_i r_j r_k/r⁵ (Pozrikidis 1992, eq. 2.3.10), fully symmetric.
pub fn stresslet(r: Vec3) -> [[[f64; 3]; 3]; 3] {
    let r2 = dot(r, r);
    let c = -6.0 / (r2 * r2 * r2.sqrt());
    let mut t = [[[0.0; 3]; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            for k in 0..3 {
                t[i][j][k] = c * r[i] * r[j] * r[k];
            }
        }
    }
    t
}

/// The double-layer contraction q_i T_ijk(r) n_k = −6 (r·q)(r·n) r_j/r⁵, the integrand of seed
/// eq. (10) at one quadrature point.
pub fn stresslet_apply(r: Vec3, q: Vec3, n: Vec3) -> Vec3 {
    let r2 = dot(r, r);
    let c = -6.0 * dot(r, q) * dot(r, n) / (r2 * r2 * r2.sqrt());
    scale(c, r)
}

#[cfg(test)]
// Tensor components are clearest as indices (S_ij, T_ijk).
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use crate::geometry::{sphere, vec3::add};
    use std::f64::consts::PI;

    const R: Vec3 = [0.7, -0.4, 1.1];

    /// ∂_i S_ij = 0 (incompressibility) by central differences; bound from the O(h²) truncation.
    #[test]
    fn stokeslet_is_divergence_free_and_symmetric() {
        let h = 1e-4;
        for j in 0..3 {
            let mut div = 0.0;
            for i in 0..3 {
                let mut rp = R;
                let mut rm = R;
                rp[i] += h;
                rm[i] -= h;
                div += (stokeslet(rp)[i][j] - stokeslet(rm)[i][j]) / (2.0 * h);
            }
            assert!(div.abs() < 1e-7, "div S column {j}: {div}");
        }
        let s = stokeslet(R);
        let f = [0.3, 2.0, -1.0];
        let sf = stokeslet_apply(R, f);
        for i in 0..3 {
            for j in 0..3 {
                assert_eq!(s[i][j], s[j][i]);
            }
            let row: f64 = (0..3).map(|j| s[i][j] * f[j]).sum();
            assert!((row - sf[i]).abs() < 1e-15);
        }
    }

    /// T_ijk = −δ_ik p_j + ∂_k S_ij + ∂_i S_kj with the Stokeslet pressure p_j = 2 r_j/r³
    /// (Pozrikidis 1992, eq. 2.3.9 with the stress of the Stokeslet), by central differences.
    #[test]
    fn stresslet_is_the_stokeslet_stress() {
        let h = 1e-4;
        let ds = |k: usize| {
            let mut rp = R;
            let mut rm = R;
            rp[k] += h;
            rm[k] -= h;
            let (sp, sm) = (stokeslet(rp), stokeslet(rm));
            let mut d = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    d[i][j] = (sp[i][j] - sm[i][j]) / (2.0 * h);
                }
            }
            d
        };
        let d: Vec<_> = (0..3).map(ds).collect();
        let r3 = dot(R, R).powf(1.5);
        let t = stresslet(R);
        let q = [1.0, -0.5, 0.25];
        let n = [0.2, 0.9, -0.3];
        let tqn = stresslet_apply(R, q, n);
        for j in 0..3 {
            let mut contracted = 0.0;
            for i in 0..3 {
                for k in 0..3 {
                    let p = if i == k { 2.0 * R[j] / r3 } else { 0.0 };
                    let fd = -p + d[k][i][j] + d[i][k][j];
                    assert!((t[i][j][k] - fd).abs() < 1e-7, "T[{i}][{j}][{k}]");
                    assert!((t[i][j][k] - t[j][k][i]).abs() <= 1e-15 * t[i][j][k].abs());
                    contracted += q[i] * t[i][j][k] * n[k];
                }
            }
            assert!((contracted - tqn[j]).abs() < 1e-14);
        }
    }

    /// Surface identities on a closed surface D with outward normal (Pozrikidis 1992, eqs. 2.3.19 and
    /// 2.3.4), r = x − x0: ∮ T_ijk n_k dS = −8π δ_ij for x0 inside and 0 outside; ∮ S_ij n_j dS = 0 for
    /// both. One-point (centroid) quadrature on the level-4 unit icosphere; the error is set by the
    /// O(h²) chord error of the flat faces, whose relative area error at this level is 1.2e-3: bound
    /// 2e-3·8π.
    #[test]
    fn closed_surface_identities_on_a_sphere_mesh() {
        let m = sphere(4, 1.0).expect("sphere");
        let normals = m.face_normals();
        let areas = m.face_areas();
        let centroids = m.face_centroids();
        for (x0, inside) in [([0.1, -0.2, 0.15], true), ([2.0, 0.5, -1.0], false)] {
            let mut t_int = [[0.0; 3]; 3];
            let mut s_int = [0.0; 3];
            for ((x, n), a) in centroids.iter().zip(&normals).zip(&areas) {
                let r = add(*x, scale(-1.0, x0));
                for (j, row) in t_int.iter_mut().enumerate() {
                    let mut e = [0.0; 3];
                    e[j] = 1.0;
                    let v = stresslet_apply(r, e, *n);
                    for i in 0..3 {
                        row[i] += v[i] * a;
                    }
                }
                let sn = stokeslet_apply(r, *n);
                for i in 0..3 {
                    s_int[i] += sn[i] * a;
                }
            }
            let want = if inside { -8.0 * PI } else { 0.0 };
            let mut err: f64 = 0.0;
            for (j, row) in t_int.iter().enumerate() {
                for (i, v) in row.iter().enumerate() {
                    err = err.max((v - if i == j { want } else { 0.0 }).abs());
                }
            }
            let s_err = s_int.iter().fold(0.0f64, |e, v| e.max(v.abs()));
            eprintln!("x0 inside = {inside}: |∮T·n − want| = {err:.3e}, |∮S·n| = {s_err:.3e}");
            assert!(err < 2e-3 * 8.0 * PI && s_err < 2e-3 * 8.0 * PI);
        }
    }
}
