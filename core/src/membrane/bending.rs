//! Curvatures of a closed triangle mesh and the Helfrich bending force density, by the cotangent
//! Laplace–Beltrami operator (Meyer et al. 2003), and their closed forms on the Evans–Fung surface.
//!
//! Conventions: n the outward vertex normal; the Laplace–Beltrami of the position is Δ_s x = 2H n, so
//! H = −1/R on a sphere of radius R; K the Gaussian curvature. With the Helfrich energy
//! E = 2κ_b ∫ H² dA (zero spontaneous curvature), the force density the membrane exerts is
//! f = −2κ_b [Δ_s H + 2H(H² − K)] n, zero on a sphere.
//!
//! Discretization (per vertex i, A_i the barycentric area, θ the triangle angles):
//! (Δ_s u)_i = (1/2A_i) Σ_j (cot α_ij + cot β_ij)(u_j − u_i); H_i = ½ (Δ_s x)_i · n_i;
//! K_i = (2π − Σ θ)/A_i (the angle deficit).

use std::f64::consts::PI;

use crate::geometry::mesh::TriMesh;
use crate::geometry::shapes::EvansFung;
use crate::geometry::vec3::{cross, dot, norm, sub, Vec3};

/// Discrete mean curvature, Gaussian curvature, Laplace–Beltrami of H and the bending force density
/// (per area, along the outward normal, for κ_b = 1) at every vertex.
#[derive(Debug, Clone)]
pub struct Curvatures {
    /// Mean curvature H.
    pub mean: Vec<f64>,
    /// Gaussian curvature K.
    pub gaussian: Vec<f64>,
    /// Δ_s H.
    pub laplacian_of_mean: Vec<f64>,
    /// −2[Δ_s H + 2H(H² − K)], the normal component of the bending force density for κ_b = 1.
    pub force: Vec<f64>,
}

impl Curvatures {
    /// Completes H, K and Δ_s H with the bending force density −2[Δ_s H + 2H(H² − K)].
    fn from_parts(mean: Vec<f64>, gaussian: Vec<f64>, laplacian_of_mean: Vec<f64>) -> Self {
        let force = mean
            .iter()
            .zip(&gaussian)
            .zip(&laplacian_of_mean)
            .map(|((h, k), l)| -2.0 * (l + 2.0 * h * (h * h - k)))
            .collect();
        Curvatures {
            mean,
            gaussian,
            laplacian_of_mean,
            force,
        }
    }
}

/// Per vertex, its neighbours j with the weight cot α_ij (one entry per adjacent triangle).
type Weights = Vec<Vec<(usize, f64)>>;

/// Cotangent weights w_ij (cot α_ij + cot β_ij, summed over the two triangles of each edge) as a
/// list per vertex, and the barycentric vertex areas.
fn cotangent_weights(mesh: &TriMesh) -> (Weights, Vec<f64>, Vec<f64>) {
    let xs = mesh.vertices();
    let n = mesh.n_vertices();
    let mut w: Weights = vec![Vec::new(); n];
    let mut angle_sum = vec![0.0; n];
    for tri in mesh.triangles() {
        for k in 0..3 {
            let (i, j, o) = (tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]);
            // The angle at o, opposite the edge (i, j).
            let a = sub(xs[i], xs[o]);
            let b = sub(xs[j], xs[o]);
            let cot = dot(a, b) / norm(cross(a, b));
            w[i].push((j, cot));
            w[j].push((i, cot));
            angle_sum[o] += norm(cross(a, b)).atan2(dot(a, b));
        }
    }
    (w, mesh.vertex_areas(), angle_sum)
}

fn laplacian(w: &[Vec<(usize, f64)>], areas: &[f64], u: &[f64]) -> Vec<f64> {
    (0..u.len())
        .map(|i| w[i].iter().map(|&(j, c)| c * (u[j] - u[i])).sum::<f64>() / (2.0 * areas[i]))
        .collect()
}

/// The discrete curvatures of `mesh`.
pub fn curvatures(mesh: &TriMesh) -> Curvatures {
    let (w, areas, angle_sum) = cotangent_weights(mesh);
    let xs = mesh.vertices();
    let normals = mesh.vertex_normals();
    let mean: Vec<f64> = (0..xs.len())
        .map(|i| {
            let mut l = [0.0; 3];
            for &(j, c) in &w[i] {
                for d in 0..3 {
                    l[d] += c * (xs[j][d] - xs[i][d]);
                }
            }
            0.5 * dot(l, normals[i]) / (2.0 * areas[i])
        })
        .collect();
    let gaussian: Vec<f64> = (0..xs.len())
        .map(|i| (2.0 * PI - angle_sum[i]) / areas[i])
        .collect();
    let laplacian_of_mean = laplacian(&w, &areas, &mean);
    Curvatures::from_parts(mean, gaussian, laplacian_of_mean)
}

/// The closed-form curvatures of the Evans–Fung surface at polar angle θ of its meridian, for the
/// shape scaled to volume-equivalent radius 1 (the mesh of [`EvansFung::mesh`]): (H, K, Δ_s H,
/// −2[Δ_s H + 2H(H² − K)]), from the analytic derivatives of (r, z)(θ) and the Laplace–Beltrami of a
/// surface of revolution, Δ_s f = (1/(r s′)) d/dθ (r f′/s′), s′ = |(r′, z′)|; the last derivative by
/// a fourth-order central difference.
pub fn evans_fung_curvatures(shape: &EvansFung, theta: f64) -> (f64, f64, f64, f64) {
    // At the poles r = 0: the surface is umbilic there and the formulas' limits are taken at
    // θ = 5e-3 from them (an O(θ²) ≈ 3e-5 error), clear of the nested stencils' reach (4e-3).
    let theta = theta.clamp(5e-3, PI - 5e-3);
    let scale = shape.equivalent_radius();
    let hk = |t: f64| -> (f64, f64, f64, f64) {
        // Returns (H, K, r, s′) in units of the equivalent radius.
        let (s, c) = t.sin_cos();
        let r0 = shape.r0 / scale;
        let p = shape.c0 + shape.c2 * s * s + shape.c4 * s.powi(4);
        let dp = shape.c2 + 2.0 * shape.c4 * s * s;
        let ddp = 2.0 * shape.c4;
        let q = p;
        let dq = dp * 2.0 * s * c;
        let ddq = ddp * (2.0 * s * c).powi(2) + dp * 2.0 * (c * c - s * s);
        let (r, dr, ddr) = (r0 * s, r0 * c, -r0 * s);
        let dz = 0.5 * r0 * (-s * q + c * dq);
        let ddz = 0.5 * r0 * (-c * q - 2.0 * s * dq + c * ddq);
        let sp = (dr * dr + dz * dz).sqrt();
        let k1 = (dr * ddz - dz * ddr) / sp.powi(3);
        let k2 = dz / (r * sp);
        (0.5 * (k1 + k2), k1 * k2, r, sp)
    };
    let (h, k, r, sp) = hk(theta);
    // Δ_s H = (1/(r s′)) d/dθ g, g = r H′/s′; H′ and g′ by fourth-order central differences.
    let e = 1e-3;
    let dh = |t: f64| {
        (-hk(t + 2.0 * e).0 + 8.0 * hk(t + e).0 - 8.0 * hk(t - e).0 + hk(t - 2.0 * e).0)
            / (12.0 * e)
    };
    let g = |t: f64| {
        let (_, _, r, sp) = hk(t);
        r * dh(t) / sp
    };
    let dg = (-g(theta + 2.0 * e) + 8.0 * g(theta + e) - 8.0 * g(theta - e) + g(theta - 2.0 * e))
        / (12.0 * e);
    let lap = dg / (r * sp);
    (h, k, lap, -2.0 * (lap + 2.0 * h * (h * h - k)))
}

/// The curvatures by local cubic fits (the discretization chosen by measurement; docs/membrane.md): at
/// each vertex, the 2-ring is written in the tangent frame of the vertex normal and fitted by least
/// squares with w = a u² + b uv + c v² + d u + e v + (the four cubic monomials), whose fundamental
/// forms at the origin give H and K; Δ_s H is then 2(α + γ) of the same cubic fit
/// H − h₀ ≈ p u + q v + α u² + β uv + γ v² + … of the neighbours' H, exact at the origin to the fit's
/// order because the tangent-plane metric is stationary there.
pub fn curvatures_by_fit(mesh: &TriMesh) -> Curvatures {
    curvatures_by_fit_on(mesh, &TwoRings::new(mesh))
}

/// Each vertex's 2-ring (its neighbours and theirs, itself excluded): topology only, so a moving
/// mesh builds it once.
#[derive(Debug, Clone)]
pub struct TwoRings(Vec<Vec<usize>>);

impl TwoRings {
    /// The 2-rings of `mesh`.
    pub fn new(mesh: &TriMesh) -> Self {
        let n = mesh.n_vertices();
        let mut ring1: Vec<Vec<usize>> = vec![Vec::new(); n];
        for t in mesh.triangles() {
            for k in 0..3 {
                let (i, j) = (t[k], t[(k + 1) % 3]);
                if !ring1[i].contains(&j) {
                    ring1[i].push(j);
                }
                if !ring1[j].contains(&i) {
                    ring1[j].push(i);
                }
            }
        }
        let ring2: Vec<Vec<usize>> = (0..n)
            .map(|i| {
                let mut r: Vec<usize> = ring1[i].clone();
                for &j in &ring1[i] {
                    for &k in &ring1[j] {
                        if k != i && !r.contains(&k) {
                            r.push(k);
                        }
                    }
                }
                r
            })
            .collect();
        TwoRings(ring2)
    }
}

/// [`curvatures_by_fit`] with the 2-rings built beforehand.
///
/// # Panics
/// If `rings` belongs to a mesh with another vertex count.
pub fn curvatures_by_fit_on(mesh: &TriMesh, rings: &TwoRings) -> Curvatures {
    let xs = mesh.vertices();
    let n = xs.len();
    assert_eq!(
        rings.0.len(),
        n,
        "curvatures_by_fit_on: rings of another mesh"
    );
    let ring2 = &rings.0;
    let normals = mesh.vertex_normals();
    let frames: Vec<(Vec3, Vec3, Vec3)> = normals
        .iter()
        .map(|&nv| {
            let seed = if nv[0].abs() < 0.9 {
                [1.0, 0.0, 0.0]
            } else {
                [0.0, 1.0, 0.0]
            };
            let t1 = crate::geometry::vec3::normalize(cross(seed, nv));
            let t2 = cross(nv, t1);
            (t1, t2, nv)
        })
        .collect();
    let local = |i: usize, j: usize| {
        let d = sub(xs[j], xs[i]);
        let (t1, t2, nv) = frames[i];
        (dot(d, t1), dot(d, t2), dot(d, nv))
    };
    let mut mean = vec![0.0; n];
    let mut gaussian = vec![0.0; n];
    for i in 0..n {
        let rows: Vec<([f64; 9], f64)> = ring2[i]
            .iter()
            .map(|&j| {
                let (u, v, w) = local(i, j);
                (cubic_monomials(u, v), w)
            })
            .collect();
        let [a, b, c, d, e, ..] = least_squares(&rows);
        let (ee, ff, gg) = (1.0 + d * d, d * e, 1.0 + e * e);
        let s = (1.0 + d * d + e * e).sqrt();
        let (l, m, nn) = (2.0 * a / s, b / s, 2.0 * c / s);
        let det = ee * gg - ff * ff;
        mean[i] = (ee * nn - 2.0 * ff * m + gg * l) / (2.0 * det);
        gaussian[i] = (l * nn - m * m) / det;
    }
    let laplacian_of_mean: Vec<f64> = (0..n)
        .map(|i| {
            let rows: Vec<([f64; 9], f64)> = ring2[i]
                .iter()
                .map(|&j| {
                    let (u, v, _) = local(i, j);
                    (cubic_monomials(u, v), mean[j] - mean[i])
                })
                .collect();
            let [alpha, _, gamma, ..] = least_squares(&rows);
            2.0 * (alpha + gamma)
        })
        .collect();
    Curvatures::from_parts(mean, gaussian, laplacian_of_mean)
}

/// The fits' monomials: u², uv, v², u, v, then the cubic ones (the order the coefficients come in).
fn cubic_monomials(u: f64, v: f64) -> [f64; 9] {
    [
        u * u,
        u * v,
        v * v,
        u,
        v,
        u * u * u,
        u * u * v,
        u * v * v,
        v * v * v,
    ]
}

/// Least squares for N coefficients by the normal equations (well conditioned for a 2-ring
/// written in a tangent frame).
fn least_squares<const N: usize>(rows: &[([f64; N], f64)]) -> [f64; N] {
    let mut a = crate::linalg::Dense::zeros(N, N);
    let mut b = vec![0.0; N];
    for (r, y) in rows {
        for p in 0..N {
            b[p] += r[p] * y;
            for q in 0..N {
                a[(p, q)] += r[p] * r[q];
            }
        }
    }
    let x = a.solve(&b).unwrap_or_else(|| vec![0.0; N]);
    std::array::from_fn(|k| x[k])
}
