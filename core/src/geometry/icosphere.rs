//! Icosphere triangulations of the unit sphere: the regular icosahedron (level 0) refined by splitting
//! every triangle into four at its edge midpoints, each new vertex projected back to the sphere.
//! Level ℓ has V = 10·4^ℓ + 2 vertices and F = 20·4^ℓ triangles (642 and 1280 at level 3).

use std::collections::HashMap;

use super::error::GeometryError;
use super::mesh::TriMesh;
use super::vec3::{add, cross, dot, norm, normalize, sub, Vec3};

/// Finest level [`icosphere`] builds (10 242 vertices, 20 480 triangles).
pub const MAX_LEVEL: u32 = 5;

/// Number of vertices of the level-`level` icosphere, 10·4^ℓ + 2.
pub fn icosphere_vertex_count(level: u32) -> usize {
    10 * 4usize.pow(level) + 2
}

/// The unit icosahedron: vertices (0, ±1, ±φ) and cyclic permutations, normalized; the 20 faces are
/// the vertex triples at mutual distance 2 (the edge length before normalizing), each ordered
/// counter-clockwise seen from outside.
fn icosahedron() -> (Vec<Vec3>, Vec<[usize; 3]>) {
    let phi = 0.5 * (1.0 + 5f64.sqrt());
    let mut raw: Vec<Vec3> = Vec::with_capacity(12);
    for s1 in [-1.0, 1.0] {
        for s2 in [-1.0, 1.0] {
            raw.push([0.0, s1, s2 * phi]);
            raw.push([s1, s2 * phi, 0.0]);
            raw.push([s2 * phi, 0.0, s1]);
        }
    }
    let is_edge = |a: Vec3, b: Vec3| (norm(sub(a, b)) - 2.0).abs() < 1e-9;
    let mut faces = Vec::with_capacity(20);
    for i in 0..12 {
        for j in i + 1..12 {
            for k in j + 1..12 {
                if is_edge(raw[i], raw[j]) && is_edge(raw[j], raw[k]) && is_edge(raw[k], raw[i]) {
                    let n = cross(sub(raw[j], raw[i]), sub(raw[k], raw[i]));
                    let outward = dot(n, add(add(raw[i], raw[j]), raw[k])) > 0.0;
                    faces.push(if outward { [i, j, k] } else { [i, k, j] });
                }
            }
        }
    }
    (raw.into_iter().map(normalize).collect(), faces)
}

/// The level-`level` icosphere on the unit sphere (every vertex at radius 1 to rounding), outward
/// oriented. Cost O(4^ℓ).
///
/// # Errors
/// [`GeometryError::InvalidParameter`] if `level` > [`MAX_LEVEL`].
pub fn icosphere(level: u32) -> Result<TriMesh, GeometryError> {
    if level > MAX_LEVEL {
        return Err(GeometryError::InvalidParameter {
            parameter: "level",
            value: level as f64,
            reason: "icosphere levels 0 to 5 are supported",
        });
    }
    let (mut vertices, mut triangles) = icosahedron();
    for _ in 0..level {
        let mut midpoint: HashMap<(usize, usize), usize> = HashMap::new();
        let mut refined = Vec::with_capacity(4 * triangles.len());
        for &[a, b, c] in &triangles {
            let mut mid = |i: usize, j: usize| -> usize {
                *midpoint.entry((i.min(j), i.max(j))).or_insert_with(|| {
                    vertices.push(normalize(add(vertices[i], vertices[j])));
                    vertices.len() - 1
                })
            };
            let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
            refined.extend_from_slice(&[[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
        }
        triangles = refined;
    }
    TriMesh::new(vertices, triangles)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_radius_and_orientation() {
        for level in 0..=MAX_LEVEL {
            let m = icosphere(level).expect("icosphere");
            assert_eq!(m.n_vertices(), icosphere_vertex_count(level));
            assert_eq!(m.n_triangles(), 20 * 4usize.pow(level));
            // Euler characteristic of the sphere: V − E + F = 2 with E = 3F/2.
            assert_eq!(
                m.n_vertices() + m.n_triangles() - 3 * m.n_triangles() / 2,
                2
            );
            for x in m.vertices() {
                assert!((norm(*x) - 1.0).abs() < 4.0 * f64::EPSILON);
            }
            // Outward: every face normal points away from the center.
            let centroids = m.face_centroids();
            for (n, c) in m.face_normals().iter().zip(&centroids) {
                assert!(dot(*n, *c) > 0.0);
            }
        }
        assert_eq!(icosphere(0).expect("icosahedron").n_vertices(), 12);
        assert_eq!(icosphere(3).expect("level 3").n_vertices(), 642);
        assert!(icosphere(6).is_err());
    }
}
