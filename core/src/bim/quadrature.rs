//! Quadrature over flat triangles for boundary integrals with kernels singular like 1/r: a regular rule
//! for far targets, recursive subdivision for near targets, and the Duffy transform for a target at one of
//! the triangle's vertices. Rules return points with their weights (area included) and the three
//! barycentric coordinates, so that P1 densities can be integrated against them.

use crate::geometry::vec3::{add, norm, scale, sub, Vec3};

/// A quadrature point on a triangle: position, weight (area element included), barycentric
/// coordinates with respect to the triangle's vertices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriPoint {
    /// Position.
    pub x: Vec3,
    /// Weight, including the area.
    pub w: f64,
    /// Barycentric coordinates (sum 1).
    pub bary: [f64; 3],
}

/// Dunavant's 7-point rule, exact for polynomials of degree 5: (barycentric coordinates, weight / area).
const DUNAVANT7: [([f64; 3], f64); 7] = [
    ([1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0], 0.225),
    (
        [
            0.059_715_871_789_770,
            0.470_142_064_105_115,
            0.470_142_064_105_115,
        ],
        0.132_394_152_788_506,
    ),
    (
        [
            0.470_142_064_105_115,
            0.059_715_871_789_770,
            0.470_142_064_105_115,
        ],
        0.132_394_152_788_506,
    ),
    (
        [
            0.470_142_064_105_115,
            0.470_142_064_105_115,
            0.059_715_871_789_770,
        ],
        0.132_394_152_788_506,
    ),
    (
        [
            0.797_426_985_353_087,
            0.101_286_507_323_456,
            0.101_286_507_323_456,
        ],
        0.125_939_180_544_827,
    ),
    (
        [
            0.101_286_507_323_456,
            0.797_426_985_353_087,
            0.101_286_507_323_456,
        ],
        0.125_939_180_544_827,
    ),
    (
        [
            0.101_286_507_323_456,
            0.101_286_507_323_456,
            0.797_426_985_353_087,
        ],
        0.125_939_180_544_827,
    ),
];

/// Gauss–Legendre nodes and weights on [0, 1], 8 points.
const GL8: [(f64, f64); 8] = [
    (0.019_855_071_751_231_8, 0.050_614_268_145_188_1),
    (0.101_666_761_293_186_6, 0.111_190_517_226_687_2),
    (0.237_233_795_041_835_5, 0.156_853_322_938_943_6),
    (0.408_282_678_752_175_1, 0.181_341_891_689_181_1),
    (0.591_717_321_247_825, 0.181_341_891_689_181_1),
    (0.762_766_204_958_164_5, 0.156_853_322_938_943_6),
    (0.898_333_238_706_813_4, 0.111_190_517_226_687_2),
    (0.980_144_928_248_768_2, 0.050_614_268_145_188_1),
];

fn area(v: &[Vec3; 3]) -> f64 {
    let e1 = sub(v[1], v[0]);
    let e2 = sub(v[2], v[0]);
    0.5 * norm(crate::geometry::vec3::cross(e1, e2))
}

fn point(v: &[Vec3; 3], b: [f64; 3]) -> Vec3 {
    add(add(scale(b[0], v[0]), scale(b[1], v[1])), scale(b[2], v[2]))
}

const IDENTITY: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Points for integrating a 1/r-singular kernel centred at `target` over triangle `v`.
///
/// - `target` is vertex `k` of the triangle (`singular_vertex = Some(k)`): Duffy's transform
///   y = x_k + u (x_{k+1} − x_k) + u w (x_{k+2} − x_{k+1}) with Jacobian 2A u cancels the 1/r
///   singularity, and an 8 × 8 Gauss–Legendre rule integrates the smooth remainder.
/// - `target` closer than twice a sub-triangle's longest edge to its centroid: the triangle is split into
///   four at its edge midpoints, recursively (at most `max_depth` levels).
/// - otherwise Dunavant's 7-point rule.
pub fn rule(
    v: &[Vec3; 3],
    target: Vec3,
    singular_vertex: Option<usize>,
    max_depth: u32,
) -> Vec<TriPoint> {
    let mut out = Vec::with_capacity(64);
    rule_into(v, target, singular_vertex, max_depth, &mut out);
    out
}

/// [`rule`] into a caller's buffer (cleared first), for loops over many triangles that would
/// otherwise allocate a vector per triangle.
pub fn rule_into(
    v: &[Vec3; 3],
    target: Vec3,
    singular_vertex: Option<usize>,
    max_depth: u32,
    out: &mut Vec<TriPoint>,
) {
    out.clear();
    for_each_point(v, target, singular_vertex, max_depth, &mut |x, w, bary| {
        out.push(TriPoint { x, w, bary })
    });
}

/// The points of [`rule_into`], handed to `visit(x, w, bary)` one by one instead of collected: the
/// same points and weights, in the same order.
pub fn for_each_point(
    v: &[Vec3; 3],
    target: Vec3,
    singular_vertex: Option<usize>,
    max_depth: u32,
    visit: &mut impl FnMut(Vec3, f64, [f64; 3]),
) {
    match singular_vertex {
        Some(k) => {
            let (i, j) = ((k + 1) % 3, (k + 2) % 3);
            let a2 = 2.0 * area(v);
            for &(u, wu) in &GL8 {
                for &(s, ws) in &GL8 {
                    let mut bary = [0.0; 3];
                    bary[k] = 1.0 - u;
                    bary[i] = u * (1.0 - s);
                    bary[j] = u * s;
                    visit(point(v, bary), wu * ws * a2 * u, bary);
                }
            }
        }
        None => subdivided_visit(v, &IDENTITY, target, max_depth, visit),
    }
}

fn subdivided_visit(
    v: &[Vec3; 3],
    map: &[[f64; 3]; 3],
    target: Vec3,
    depth: u32,
    visit: &mut impl FnMut(Vec3, f64, [f64; 3]),
) {
    let c = point(v, [1.0 / 3.0; 3]);
    if depth == 0 || norm(sub(c, target)) > 2.0 * longest_edge(v) {
        let a = area(v);
        for (b, w) in DUNAVANT7 {
            let mut bary = [0.0; 3];
            for (k, bk) in b.iter().enumerate() {
                for c in 0..3 {
                    bary[c] += bk * map[k][c];
                }
            }
            visit(point(v, b), w * a, bary);
        }
        return;
    }
    let mid = |a: usize, b: usize| scale(0.5, add(v[a], v[b]));
    let mid_map = |a: usize, b: usize| {
        let mut m = [0.0; 3];
        for c in 0..3 {
            m[c] = 0.5 * (map[a][c] + map[b][c]);
        }
        m
    };
    let (m01, m12, m20) = (mid(0, 1), mid(1, 2), mid(2, 0));
    let (b01, b12, b20) = (mid_map(0, 1), mid_map(1, 2), mid_map(2, 0));
    let children = [
        ([v[0], m01, m20], [map[0], b01, b20]),
        ([m01, v[1], m12], [b01, map[1], b12]),
        ([m20, m12, v[2]], [b20, b12, map[2]]),
        ([m01, m12, m20], [b01, b12, b20]),
    ];
    for (cv, cm) in children {
        subdivided_visit(&cv, &cm, target, depth - 1, visit);
    }
}

fn longest_edge(v: &[Vec3; 3]) -> f64 {
    (0..3)
        .map(|k| norm(sub(v[(k + 1) % 3], v[k])))
        .fold(0.0, f64::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri() -> [Vec3; 3] {
        [[0.0, 0.0, 0.0], [1.0, 0.2, 0.0], [0.3, 0.9, 0.1]]
    }

    #[test]
    fn rules_integrate_polynomials_and_reproduce_barycentrics() {
        let v = tri();
        let a = area(&v);
        for pts in [
            rule(&v, [10.0, 10.0, 10.0], None, 4),
            rule(&v, v[1], Some(1), 4),
            rule(&v, [0.4, 0.4, 0.2], None, 4),
        ] {
            let total: f64 = pts.iter().map(|p| p.w).sum();
            assert!((total / a - 1.0).abs() < 1e-12, "area {total} vs {a}");
            for p in &pts {
                let x = point(&v, p.bary);
                assert!(norm(sub(x, p.x)) < 1e-12);
            }
            // ∫ λ_0 dA = A/3.
            let m: f64 = pts.iter().map(|p| p.w * p.bary[0]).sum();
            assert!((m / (a / 3.0) - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn duffy_integrates_the_inverse_distance_from_a_vertex() {
        // ∫ 1/|y − x0| over the right triangle (0,0), (1,0), (0,1) from its right-angle vertex:
        // ∫_0^{π/2} dθ ∫_0^{1/(cos θ + sin θ)} dr = ∫ dθ/(cos θ + sin θ) = √2 ln(1 + √2).
        let v = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let got: f64 = rule(&v, v[0], Some(0), 0)
            .iter()
            .map(|p| p.w / norm(p.x))
            .sum();
        let want = 2f64.sqrt() * (1.0 + 2f64.sqrt()).ln();
        // The remaining angular integrand 1/√(1 − 2s + 2s²) has poles at s = (1 ± i)/2, which limits
        // 8-point Gauss–Legendre to about 2.5e-7 here.
        assert!((got / want - 1.0).abs() < 1e-6, "{got} vs {want}");
    }
}
