//! A closed triangulated surface and its discrete surface quantities: face normals and areas, vertex
//! areas and normals, total area, enclosed volume and volume centroid (divergence theorem), and the
//! quality measures of its triangles. Flat (linear) triangles throughout.

use std::collections::HashMap;

use super::error::GeometryError;
use super::vec3::{add, cross, dot, norm, normalize, scale, sub, Vec3};

/// A closed, consistently and outwardly oriented triangle mesh.
///
/// Invariants (checked by [`TriMesh::new`]): every index is in range, every triangle has positive
/// area, every edge is shared by exactly two triangles that traverse it in opposite directions, and the
/// signed enclosed volume is positive (triangles counter-clockwise seen from outside).
#[derive(Debug, Clone, PartialEq)]
pub struct TriMesh {
    vertices: Vec<Vec3>,
    triangles: Vec<[usize; 3]>,
}

/// Quality measures of a mesh's triangles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeshQuality {
    /// Smallest interior angle of any triangle, in radians (π/3 for an equilateral mesh).
    pub min_angle: f64,
    /// Largest interior angle of any triangle, in radians.
    pub max_angle: f64,
    /// Largest aspect ratio L_max·P/(4√3·A) of any triangle (L_max the longest edge, P the perimeter,
    /// A the area): the longest edge over the inradius, normalized so that an equilateral triangle has 1.
    pub max_aspect_ratio: f64,
    /// Shortest edge, in the mesh's length unit.
    pub min_edge: f64,
    /// Longest edge, in the mesh's length unit.
    pub max_edge: f64,
    /// Mean edge length h, in the mesh's length unit (the h of convergence rates).
    pub mean_edge: f64,
}

impl TriMesh {
    /// Builds a mesh from vertex positions and counter-clockwise (seen from outside) triangles.
    ///
    /// Cost O(V + F) time and memory (one hash map of the edges).
    ///
    /// # Errors
    /// Any violated invariant of [`TriMesh`], as the matching [`GeometryError`] variant.
    pub fn new(vertices: Vec<Vec3>, triangles: Vec<[usize; 3]>) -> Result<Self, GeometryError> {
        let n_vertices = vertices.len();
        for (vertex, x) in vertices.iter().enumerate() {
            if x.iter().any(|c| !c.is_finite()) {
                return Err(GeometryError::NonFiniteVertex { vertex });
            }
        }
        for (triangle, t) in triangles.iter().enumerate() {
            if let Some(&vertex) = t.iter().find(|&&v| v >= n_vertices) {
                return Err(GeometryError::VertexIndexOutOfRange {
                    triangle,
                    vertex,
                    n_vertices,
                });
            }
        }
        let mesh = TriMesh {
            vertices,
            triangles,
        };
        mesh.check_triangles()?;
        // Each directed edge once, its reverse once (closed 2-manifold with consistent orientation).
        let mut directed: HashMap<(usize, usize), usize> = HashMap::new();
        for t in &mesh.triangles {
            for e in 0..3 {
                let (a, b) = (t[e], t[(e + 1) % 3]);
                let count = directed.entry((a, b)).or_insert(0);
                *count += 1;
                if *count > 1 {
                    return Err(GeometryError::InconsistentOrientation { a, b });
                }
            }
        }
        for &(a, b) in directed.keys() {
            if !directed.contains_key(&(b, a)) {
                return Err(GeometryError::NonManifoldEdge {
                    a: a.min(b),
                    b: a.max(b),
                    count: 1,
                });
            }
        }
        let volume = mesh.volume();
        if volume.is_nan() || volume <= 0.0 {
            return Err(GeometryError::InwardOrientation { volume });
        }
        Ok(mesh)
    }

    /// Vertex positions, in the mesh's length unit.
    pub fn vertices(&self) -> &[Vec3] {
        &self.vertices
    }

    /// Triangles as vertex indices, counter-clockwise seen from outside.
    pub fn triangles(&self) -> &[[usize; 3]] {
        &self.triangles
    }

    /// Number of vertices V.
    pub fn n_vertices(&self) -> usize {
        self.vertices.len()
    }

    /// Number of triangles F.
    pub fn n_triangles(&self) -> usize {
        self.triangles.len()
    }

    /// The three corner positions of triangle `t`.
    ///
    /// # Panics
    /// If `t` is not a triangle index.
    #[track_caller]
    pub fn triangle_vertices(&self, t: usize) -> [Vec3; 3] {
        let [i, j, k] = self.triangles[t];
        [self.vertices[i], self.vertices[j], self.vertices[k]]
    }

    /// (x1 − x0) × (x2 − x0) of triangle `t`: twice its area times its outward unit normal.
    ///
    /// # Panics
    /// If `t` is not a triangle index.
    #[track_caller]
    pub fn face_area_vector(&self, t: usize) -> Vec3 {
        let [a, b, c] = self.triangle_vertices(t);
        cross(sub(b, a), sub(c, a))
    }

    /// Area of triangle `t`, in length unit squared.
    ///
    /// # Panics
    /// If `t` is not a triangle index.
    #[track_caller]
    pub fn face_area(&self, t: usize) -> f64 {
        0.5 * norm(self.face_area_vector(t))
    }

    /// Outward unit normals of all triangles.
    pub fn face_normals(&self) -> Vec<Vec3> {
        (0..self.n_triangles())
            .map(|t| normalize(self.face_area_vector(t)))
            .collect()
    }

    /// Areas of all triangles, in length unit squared.
    pub fn face_areas(&self) -> Vec<f64> {
        (0..self.n_triangles()).map(|t| self.face_area(t)).collect()
    }

    /// Centroids (x0 + x1 + x2)/3 of all triangles (the one-point quadrature nodes).
    pub fn face_centroids(&self) -> Vec<Vec3> {
        (0..self.n_triangles())
            .map(|t| {
                let [a, b, c] = self.triangle_vertices(t);
                scale(1.0 / 3.0, add(add(a, b), c))
            })
            .collect()
    }

    /// Barycentric vertex areas: one third of the area of every adjacent triangle, in length unit
    /// squared. They sum to [`TriMesh::area`].
    pub fn vertex_areas(&self) -> Vec<f64> {
        let mut areas = vec![0.0; self.n_vertices()];
        for (t, tri) in self.triangles.iter().enumerate() {
            let third = self.face_area(t) / 3.0;
            for &v in tri {
                areas[v] += third;
            }
        }
        areas
    }

    /// Vertex normals: the area-weighted mean of the adjacent face normals (the sum of the adjacent
    /// face area vectors), normalized.
    pub fn vertex_normals(&self) -> Vec<Vec3> {
        let mut normals = vec![[0.0; 3]; self.n_vertices()];
        for (t, tri) in self.triangles.iter().enumerate() {
            let n2a = self.face_area_vector(t);
            for &v in tri {
                normals[v] = add(normals[v], n2a);
            }
        }
        normals.into_iter().map(normalize).collect()
    }

    /// The gradient of the enclosed volume with respect to each vertex, ∂V/∂x_i = Σ_{t ∋ i} A_t n_t / 3
    /// (a third of the adjacent triangles' area vectors; exact for the polyhedron).
    pub fn volume_gradient(&self) -> Vec<Vec3> {
        let mut g = vec![[0.0; 3]; self.n_vertices()];
        for (t, tri) in self.triangles.iter().enumerate() {
            // face_area_vector is 2 A_t n_t.
            let third = scale(1.0 / 6.0, self.face_area_vector(t));
            for &v in tri {
                g[v] = add(g[v], third);
            }
        }
        g
    }

    /// The vertices moved along the volume gradient, one Newton step toward the enclosed volume
    /// `target` (a uniform normal displacement that restores a volume a time step or an iteration
    /// has lost), and the largest displacement of any vertex.
    pub fn volume_restored(&self, target: f64) -> (Vec<Vec3>, f64) {
        let g = self.volume_gradient();
        let g2: f64 = g.iter().map(|v| dot(*v, *v)).sum();
        let s = (target - self.volume()) / g2;
        let largest = g.iter().map(|v| norm(*v)).fold(0.0, f64::max) * s.abs();
        let x = self
            .vertices
            .iter()
            .zip(&g)
            .map(|(x, v)| add(*x, scale(s, *v)))
            .collect();
        (x, largest)
    }

    /// Total area Σ A_t, in length unit squared.
    pub fn area(&self) -> f64 {
        (0..self.n_triangles()).map(|t| self.face_area(t)).sum()
    }

    /// Enclosed volume by the divergence theorem, V = (1/3)∮ x·n dS = Σ_t x0·(x1 × x2)/6 (exact for
    /// the polyhedron), in length unit cubed. Positive for outward orientation.
    pub fn volume(&self) -> f64 {
        (0..self.n_triangles())
            .map(|t| {
                let [a, b, c] = self.triangle_vertices(t);
                dot(a, cross(b, c)) / 6.0
            })
            .sum()
    }

    /// Volume centroid of the enclosed polyhedron, (1/V)∫ x dV, from the signed tetrahedra
    /// (0, x0, x1, x2) with centroids (x0 + x1 + x2)/4 (exact for the polyhedron).
    pub fn centroid(&self) -> Vec3 {
        let mut moment = [0.0; 3];
        let mut volume = 0.0;
        for t in 0..self.n_triangles() {
            let [a, b, c] = self.triangle_vertices(t);
            let v = dot(a, cross(b, c)) / 6.0;
            volume += v;
            moment = add(moment, scale(v / 4.0, add(add(a, b), c)));
        }
        scale(1.0 / volume, moment)
    }

    /// Reduced volume ν = 6√π V / A^{3/2} (seed §II.C: 3√(4π)V/S^{3/2}); 1 for a sphere.
    pub fn reduced_volume(&self) -> f64 {
        6.0 * std::f64::consts::PI.sqrt() * self.volume() / self.area().powf(1.5)
    }

    /// Quality measures of the triangles.
    pub fn quality(&self) -> MeshQuality {
        let mut q = MeshQuality {
            min_angle: f64::INFINITY,
            max_angle: 0.0,
            max_aspect_ratio: 0.0,
            min_edge: f64::INFINITY,
            max_edge: 0.0,
            mean_edge: 0.0,
        };
        let mut edge_sum = 0.0;
        for t in 0..self.n_triangles() {
            let x = self.triangle_vertices(t);
            let mut l = [0.0; 3];
            for e in 0..3 {
                let d = sub(x[(e + 1) % 3], x[e]);
                l[e] = norm(d);
                // angle at corner e between the edges to e+1 and e+2
                let u = sub(x[(e + 1) % 3], x[e]);
                let w = sub(x[(e + 2) % 3], x[e]);
                let angle = norm(cross(u, w)).atan2(dot(u, w));
                q.min_angle = q.min_angle.min(angle);
                q.max_angle = q.max_angle.max(angle);
            }
            let lmax = l[0].max(l[1]).max(l[2]);
            let perimeter = l[0] + l[1] + l[2];
            let ar = lmax * perimeter / (4.0 * 3f64.sqrt() * self.face_area(t));
            q.max_aspect_ratio = q.max_aspect_ratio.max(ar);
            q.min_edge = q.min_edge.min(l[0].min(l[1]).min(l[2]));
            q.max_edge = q.max_edge.max(lmax);
            edge_sum += perimeter;
        }
        // Every edge belongs to two triangles, so the sum over triangles counts it twice; the mean is
        // over triangle-edge incidences, which for a closed mesh equals the mean over edges.
        q.mean_edge = edge_sum / (3 * self.n_triangles()) as f64;
        q
    }

    /// The mesh with every vertex moved by `f` (same connectivity). Used for mapped shapes.
    ///
    /// # Errors
    /// If the moved mesh violates an invariant of [`TriMesh`] (`f` folded or flattened it).
    pub fn mapped(&self, f: impl Fn(Vec3) -> Vec3) -> Result<Self, GeometryError> {
        TriMesh::new(
            self.vertices.iter().map(|&x| f(x)).collect(),
            self.triangles.clone(),
        )
    }

    /// The same triangles on new vertex positions `x` (a membrane's current shape), checked only for
    /// what motion can break: finite positions, no degenerate triangle, positive volume. O(V + F), no
    /// allocation beyond the copy of the triangles.
    ///
    /// # Errors
    /// [`GeometryError::NonFiniteVertex`], [`GeometryError::DegenerateTriangle`] or
    /// [`GeometryError::InwardOrientation`]; a wrong vertex count as
    /// [`GeometryError::VertexIndexOutOfRange`].
    pub fn moved(&self, x: Vec<Vec3>) -> Result<Self, GeometryError> {
        if x.len() != self.vertices.len() {
            return Err(GeometryError::VertexIndexOutOfRange {
                triangle: 0,
                vertex: self.vertices.len().saturating_sub(1),
                n_vertices: x.len(),
            });
        }
        if let Some(vertex) = x.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
            return Err(GeometryError::NonFiniteVertex { vertex });
        }
        let mesh = TriMesh {
            vertices: x,
            triangles: self.triangles.clone(),
        };
        mesh.check_triangles()?;
        let volume = mesh.volume();
        if volume.is_nan() || volume <= 0.0 {
            return Err(GeometryError::InwardOrientation { volume });
        }
        Ok(mesh)
    }

    /// No degenerate triangle: a repeated vertex gives an exactly zero cross product; anything
    /// below a relative ε of the squared longest edge is numerically degenerate.
    fn check_triangles(&self) -> Result<(), GeometryError> {
        for triangle in 0..self.triangles.len() {
            let [a, b, c] = self.triangle_vertices(triangle);
            let area = self.face_area(triangle);
            let lmax = norm(sub(b, a)).max(norm(sub(c, b))).max(norm(sub(a, c)));
            if area.is_nan() || area <= 1e-14 * lmax * lmax {
                return Err(GeometryError::DegenerateTriangle { triangle, area });
            }
        }
        Ok(())
    }

    /// The second moment of the enclosed volume about its centroid, ∫ (x − c)(x − c)ᵀ dV, exact for
    /// the polyhedron (signed tetrahedra (0, x0, x1, x2): ∫ x xᵀ dV = (V/20)(Σ_a p_a p_aᵀ + s sᵀ), s
    /// the sum of the four corners). An ellipsoid with semi-axes a_k has (V/5) a_k² on its axes.
    pub fn second_moment(&self) -> [[f64; 3]; 3] {
        let mut m = [[0.0; 3]; 3];
        let mut volume = 0.0;
        let mut first = [0.0; 3];
        for t in 0..self.n_triangles() {
            let p = self.triangle_vertices(t);
            let v = dot(p[0], cross(p[1], p[2])) / 6.0;
            let s = add(add(p[0], p[1]), p[2]);
            volume += v;
            first = add(first, scale(v / 4.0, s));
            for i in 0..3 {
                for j in 0..3 {
                    let corners: f64 = p.iter().map(|q| q[i] * q[j]).sum();
                    m[i][j] += v / 20.0 * (corners + s[i] * s[j]);
                }
            }
        }
        let c = scale(1.0 / volume, first);
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] -= volume * c[i] * c[j];
            }
        }
        m
    }

    /// max − min of the vertices' coordinate `axis` (0, 1, 2 for x, y, z): the body's extent
    /// along that axis. A red blood cell rolling with its symmetry axis along y is thin in y
    /// (0.91 a at rest) and as tall as its diameter in z (2.77 a); one tumbling or tank-treading
    /// in the x–z plane is as wide as its diameter in y.
    pub fn extent(&self, axis: usize) -> f64 {
        let (lo, hi) = self
            .vertices
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                (lo.min(x[axis]), hi.max(x[axis]))
            });
        hi - lo
    }

    /// The winding number of the surface about `p`: Σ_t Ω_t(p)/4π, with each triangle's solid angle
    /// from Van Oosterom & Strackee's formula (IEEE Trans. Biomed. Eng. 30, 1983). For a closed,
    /// outward-oriented surface it is 1 inside, 0 outside (to rounding), and between on the surface.
    pub fn winding_number(&self, p: Vec3) -> f64 {
        let omega: f64 = (0..self.n_triangles())
            .map(|t| {
                let [a, b, c] = self.triangle_vertices(t).map(|x| sub(x, p));
                let (la, lb, lc) = (norm(a), norm(b), norm(c));
                let numerator = dot(a, cross(b, c));
                let denominator = la * lb * lc + dot(a, b) * lc + dot(a, c) * lb + dot(b, c) * la;
                2.0 * numerator.atan2(denominator)
            })
            .sum();
        omega / (4.0 * std::f64::consts::PI)
    }

    /// The mesh translated by `d` (same connectivity; never fails).
    pub fn translated(&self, d: Vec3) -> Self {
        TriMesh {
            vertices: self.vertices.iter().map(|&x| add(x, d)).collect(),
            triangles: self.triangles.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The winding number is 1 inside and 0 outside a closed surface, also close to it.
    #[test]
    fn winding_number_tells_inside_from_outside() {
        let sphere = crate::geometry::shapes::sphere(2, 1.0).unwrap();
        for (p, inside) in [
            ([0.0, 0.0, 0.0], true),
            ([0.0, 0.0, 0.9], true),
            ([0.3, -0.5, 0.2], true),
            ([0.0, 0.0, 1.1], false),
            ([2.0, 1.0, 0.0], false),
            ([0.0, 0.0, 40.0], false),
        ] {
            let w = sphere.winding_number(p);
            let expected = f64::from(u8::from(inside));
            assert!((w - expected).abs() < 1e-9, "{p:?}: {w}");
        }
    }

    fn tetrahedron() -> (Vec<Vec3>, Vec<[usize; 3]>) {
        let v = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        let t = vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
        (v, t)
    }

    /// The unit right tetrahedron: volume 1/6, area 3/2 + √3/2, centroid (1/4, 1/4, 1/4) exactly.
    #[test]
    fn tetrahedron_closed_forms() {
        let (v, t) = tetrahedron();
        let m = TriMesh::new(v, t).expect("valid tetrahedron");
        assert!((m.volume() - 1.0 / 6.0).abs() < 1e-15);
        assert!((m.area() - (1.5 + 0.75f64.sqrt())).abs() < 1e-15);
        let c = m.centroid();
        for ci in c {
            assert!((ci - 0.25).abs() < 1e-15);
        }
        let sum: f64 = m.vertex_areas().iter().sum();
        assert!((sum - m.area()).abs() < 1e-15);
    }

    #[test]
    fn bad_meshes_are_typed_errors() {
        let (v, mut t) = tetrahedron();
        let inward: Vec<[usize; 3]> = t.iter().map(|&[a, b, c]| [a, c, b]).collect();
        assert!(matches!(
            TriMesh::new(v.clone(), inward),
            Err(GeometryError::InwardOrientation { .. })
        ));
        let mut flipped = t.clone();
        flipped[0] = [0, 1, 2];
        assert!(matches!(
            TriMesh::new(v.clone(), flipped),
            Err(GeometryError::InconsistentOrientation { .. })
        ));
        let open = t[..3].to_vec();
        assert!(matches!(
            TriMesh::new(v.clone(), open),
            Err(GeometryError::NonManifoldEdge { count: 1, .. })
        ));
        let mut bad = t.clone();
        bad[0] = [0, 2, 7];
        assert!(matches!(
            TriMesh::new(v.clone(), bad),
            Err(GeometryError::VertexIndexOutOfRange { vertex: 7, .. })
        ));
        t[3] = [1, 2, 2];
        assert!(matches!(
            TriMesh::new(v.clone(), t),
            Err(GeometryError::DegenerateTriangle { triangle: 3, .. })
        ));
        let (mut v2, t2) = tetrahedron();
        v2[1][0] = f64::NAN;
        assert!(matches!(
            TriMesh::new(v2, t2),
            Err(GeometryError::NonFiniteVertex { vertex: 1 })
        ));
    }
}
