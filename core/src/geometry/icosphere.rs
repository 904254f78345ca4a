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

/// The four triangles of `[a, b, c]` split at its edge midpoints, each midpoint projected to the
/// unit sphere and added to `vertices` once, shared through `midpoint` (keyed by the ordered edge).
fn split_in_four(
    [a, b, c]: [usize; 3],
    vertices: &mut Vec<Vec3>,
    midpoint: &mut HashMap<(usize, usize), usize>,
) -> [[usize; 3]; 4] {
    let mut mid = |i: usize, j: usize| -> usize {
        *midpoint.entry((i.min(j), i.max(j))).or_insert_with(|| {
            vertices.push(normalize(add(vertices[i], vertices[j])));
            vertices.len() - 1
        })
    };
    let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
    [[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]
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
        for &t in &triangles {
            refined.extend_from_slice(&split_in_four(t, &mut vertices, &mut midpoint));
        }
        triangles = refined;
    }
    TriMesh::new(vertices, triangles)
}

/// Deepest subdivision [`graded_icosphere`] makes below its base level.
pub const MAX_GRADED_DEPTH: u32 = 10;

/// The level-`level` icosphere refined toward the point `focus` of the unit sphere: a triangle is
/// split into four at its edge midpoints (each projected back to the sphere) while its longest edge
/// exceeds max(`finest`, `grading` · d), d the distance from `focus` to its nearest vertex, so that
/// edges grow from `finest` at the focus by `grading` per unit of distance to the base level's; a
/// triangle two of whose edges carry a neighbour's midpoint, or whose edge a neighbour split twice,
/// is split too, and each triangle left with one neighbour's midpoint on an edge is cut in two
/// there (red–green refinement), so that the mesh is conforming, closed and outward oriented. For a
/// gap between bodies: the surface resolved where the gap is thin without the cost of refining
/// every triangle. Cost O(V) for the V vertices it returns.
///
/// # Errors
/// [`GeometryError::InvalidParameter`] naming `level` (above [`MAX_LEVEL`]), `focus` (zero or not
/// finite), `finest` (not positive and finite) or `grading` (not in (0, 2]).
pub fn graded_icosphere(
    level: u32,
    focus: Vec3,
    finest: f64,
    grading: f64,
) -> Result<TriMesh, GeometryError> {
    let invalid = |parameter, value, reason| {
        Err(GeometryError::InvalidParameter {
            parameter,
            value,
            reason,
        })
    };
    let length = norm(focus);
    if !(length.is_finite() && length > 0.0) {
        return invalid("focus", length, "must be a nonzero finite direction");
    }
    if !(finest.is_finite() && finest > 0.0) {
        return invalid("finest", finest, "must be positive and finite");
    }
    if !(grading.is_finite() && grading > 0.0 && grading <= 2.0) {
        return invalid("grading", grading, "must be in (0, 2]");
    }
    let base = icosphere(level)?;
    let focus = normalize(focus);
    let mut vertices = base.vertices().to_vec();
    let mut leaves = base.triangles().to_vec();
    let key = |i: usize, j: usize| (i.min(j), i.max(j));
    let mut midpoint: HashMap<(usize, usize), usize> = HashMap::new();
    for _ in 0..MAX_GRADED_DEPTH {
        let too_long = |t: &[usize; 3], vertices: &[Vec3]| {
            let edge = (0..3)
                .map(|e| norm(sub(vertices[t[e]], vertices[t[(e + 1) % 3]])))
                .fold(0.0, f64::max);
            let d = t
                .iter()
                .map(|&v| norm(sub(vertices[v], focus)))
                .fold(f64::INFINITY, f64::min);
            edge > finest.max(grading * d)
        };
        let split: Vec<bool> = leaves
            .iter()
            .map(|t| {
                let mut hanging = 0;
                let mut deep = false;
                for e in 0..3 {
                    let (i, j) = (t[e], t[(e + 1) % 3]);
                    if let Some(&m) = midpoint.get(&key(i, j)) {
                        hanging += 1;
                        deep |=
                            midpoint.contains_key(&key(i, m)) || midpoint.contains_key(&key(m, j));
                    }
                }
                hanging >= 2 || deep || too_long(t, &vertices)
            })
            .collect();
        if !split.contains(&true) {
            break;
        }
        let mut next = Vec::with_capacity(leaves.len() + 3 * split.len());
        for (&[a, b, c], split) in leaves.iter().zip(split) {
            if !split {
                next.push([a, b, c]);
                continue;
            }
            next.extend_from_slice(&split_in_four([a, b, c], &mut vertices, &mut midpoint));
        }
        leaves = next;
    }
    // Green closure: the one edge of a triangle that carries a neighbour's midpoint is cut there.
    let mut triangles = Vec::with_capacity(leaves.len() + leaves.len() / 4);
    for t in leaves {
        match (0..3).find_map(|e| midpoint.get(&key(t[e], t[(e + 1) % 3])).map(|&m| (e, m))) {
            Some((e, m)) => {
                let (a, b, c) = (t[e], t[(e + 1) % 3], t[(e + 2) % 3]);
                triangles.push([a, m, c]);
                triangles.push([m, b, c]);
            }
            None => triangles.push(t),
        }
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

    #[test]
    fn graded_icospheres_are_closed_conforming_and_fine_only_at_the_focus() {
        let focus = [1.0, 0.0, 0.0];
        let base = icosphere(3).expect("level 3");
        let graded = graded_icosphere(3, focus, 0.02, 0.5).expect("graded");
        // TriMesh::new checked that every edge has exactly two triangles of opposite orientation (a
        // hanging vertex would leave edges with one), and that the volume is positive.
        assert_eq!(
            graded.n_vertices() + graded.n_triangles() - 3 * graded.n_triangles() / 2,
            2
        );
        for x in graded.vertices() {
            assert!((norm(*x) - 1.0).abs() < 4.0 * f64::EPSILON);
        }
        let edges = |m: &TriMesh, near: bool| {
            let mut longest: f64 = 0.0;
            let mut shortest = f64::INFINITY;
            for t in m.triangles() {
                for e in 0..3 {
                    let (p, q) = (m.vertices()[t[e]], m.vertices()[t[(e + 1) % 3]]);
                    let d = norm(sub(p, focus)).min(norm(sub(q, focus)));
                    if (d < 0.05) == near {
                        let l = norm(sub(p, q));
                        longest = longest.max(l);
                        shortest = shortest.min(l);
                    }
                }
            }
            (shortest, longest)
        };
        // At the focus no edge is longer than `finest` (a green cut halves one edge at most, so
        // none is shorter than a quarter of it); far from it the base level's edges are kept.
        let (_, near_longest) = edges(&graded, true);
        assert!(
            near_longest <= 0.02,
            "longest edge at the focus {near_longest}"
        );
        let (far_shortest, far_longest) = edges(&graded, false);
        let (base_shortest, base_longest) = edges(&base, false);
        assert!(far_shortest >= 0.25 * 0.02 && far_longest <= base_longest + 1e-12);
        assert!(base_shortest > 0.1);
        // Only a small cap is refined: the vertices beyond 0.6 of the focus are the base level's.
        let beyond = |m: &TriMesh| {
            m.vertices()
                .iter()
                .filter(|x| norm(sub(**x, focus)) > 0.6)
                .count()
        };
        assert_eq!(beyond(&graded), beyond(&base));
        assert!(graded.n_vertices() < base.n_vertices() + 600);
        // Refining brings the inscribed surface closer to the sphere.
        assert!(graded.area() > base.area() && graded.area() < 4.0 * std::f64::consts::PI);
        for (parameter, result) in [
            ("focus", graded_icosphere(3, [0.0; 3], 0.02, 0.5)),
            ("finest", graded_icosphere(3, focus, 0.0, 0.5)),
            ("finest", graded_icosphere(3, focus, f64::NAN, 0.5)),
            ("grading", graded_icosphere(3, focus, 0.02, 0.0)),
            ("grading", graded_icosphere(3, focus, 0.02, 3.0)),
        ] {
            match result {
                Err(GeometryError::InvalidParameter { parameter: p, .. }) => {
                    assert_eq!(p, parameter)
                }
                other => panic!("{parameter}: {other:?}"),
            }
        }
    }
}
