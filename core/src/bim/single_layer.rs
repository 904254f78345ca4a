//! The free-space Stokes single-layer operator on a closed flat-triangle mesh, with a piecewise-linear
//! density f collocated at the vertices (µ = 1):
//!
//! (S f)(x_i) = (1/8π) ∫ S(x_i − y) · f(y) dS_y,  S(r) = I/r + r r/r³.
//!
//! A rigid body translating with U in unbounded fluid is represented by u = S f, f being minus the
//! traction the fluid exerts on it; then ∫ f dS is the drag. Triangles that touch x_i are integrated by
//! Duffy's transform about x_i, triangles within two element sizes by subdivision, the rest by a 7-point
//! rule (see [`super::quadrature::rule`]).
//!
//! [`apply_local`] is the same operator for time stepping: the vertex rule Σ_j A_j S(x_i − x_j) f_j
//! (A_j the barycentric areas) over the far surface and the accurate rules over the triangles near x_i,
//! on all cores; several times cheaper than [`apply`], with the same order of accuracy.

use std::f64::consts::PI;

use super::quadrature::{for_each_point, rule, TriPoint};
use crate::geometry::mesh::TriMesh;
use crate::geometry::vec3::{norm, sub, Vec3};
use crate::linalg::Dense;
use crate::stokes::kernels::stokeslet;

/// Subdivision depth for near-singular triangles.
const NEAR_DEPTH: u32 = 4;

/// The quadrature points of triangle `t` for target vertex `i`.
fn points(mesh: &TriMesh, t: usize, i: usize) -> Vec<TriPoint> {
    let tri = mesh.triangles()[t];
    let v = mesh.triangle_vertices(t);
    let singular = tri.iter().position(|&k| k == i);
    rule(&v, mesh.vertices()[i], singular, NEAR_DEPTH)
}

/// (S f)(x_i) at every vertex, for vertex densities `f`, without forming the matrix.
///
/// # Panics
/// If `f` does not have one value per vertex.
#[track_caller]
pub fn apply(mesh: &TriMesh, f: &[Vec3]) -> Vec<Vec3> {
    assert_eq!(
        f.len(),
        mesh.n_vertices(),
        "single_layer::apply: one density value per vertex"
    );
    let xs = mesh.vertices();
    (0..mesh.n_vertices())
        .map(|i| {
            let mut u = [0.0; 3];
            for (t, tri) in mesh.triangles().iter().enumerate() {
                for p in points(mesh, t, i) {
                    let mut fy = [0.0; 3];
                    for (c, &k) in tri.iter().enumerate() {
                        for d in 0..3 {
                            fy[d] += p.bary[c] * f[k][d];
                        }
                    }
                    let s = stokeslet(sub(xs[i], p.x));
                    for a in 0..3 {
                        u[a] += p.w * (s[a][0] * fy[0] + s[a][1] * fy[1] + s[a][2] * fy[2])
                            / (8.0 * PI);
                    }
                }
            }
            u
        })
        .collect()
}

/// Triangles closer to a target than this many of their longest edges (from the centroid) are
/// integrated accurately by [`apply_local`]; farther ones by the vertex rule.
pub const LOCAL_RADIUS: f64 = 3.0;

/// (S f)(x_i) at every vertex, for vertex densities `f`: the vertex rule over the triangles farther
/// than [`LOCAL_RADIUS`] of their longest edges from x_i, the rules of [`apply`] over the nearer ones
/// (x_i's own triangles by Duffy's transform), rows spread over all available cores. The result does
/// not depend on their number.
///
/// # Panics
/// If `f` does not have one value per vertex.
#[track_caller]
pub fn apply_local(mesh: &TriMesh, f: &[Vec3]) -> Vec<Vec3> {
    assert_eq!(
        f.len(),
        mesh.n_vertices(),
        "single_layer::apply_local: one density value per vertex"
    );
    local_rows(mesh, f, true)
}

/// The periodic single layer (µ = 1) at every vertex, for vertex densities `f`: the vertex rule by
/// the smooth particle-mesh Ewald sum `spme` (every periodic image, a vertex's own images included),
/// and over the triangles near each vertex the same free-space local correction as [`apply_local`]
/// (the periodic kernel's smooth remainder is left to the vertex rule there).
///
/// # Errors
/// A non-finite vertex or density, or two vertices that coincide modulo the box.
///
/// # Panics
/// If `f` does not have one value per vertex.
#[track_caller]
pub fn apply_periodic(
    mesh: &TriMesh,
    f: &[Vec3],
    spme: &crate::stokes::spme::Spme,
) -> Result<Vec<Vec3>, crate::stokes::StokesError> {
    assert_eq!(
        f.len(),
        mesh.n_vertices(),
        "single_layer::apply_periodic: one density value per vertex"
    );
    let areas = mesh.vertex_areas();
    let forces: Vec<Vec3> = f
        .iter()
        .zip(&areas)
        .map(|(g, a)| g.map(|c| c * a))
        .collect();
    let mut u = vec![[0.0; 3]; f.len()];
    let threads = crate::threads();
    spme.apply(
        mesh.vertices(),
        &forces,
        crate::stokes::Parallelism::Threads(threads),
        &mut u,
    )?;
    for (ui, ci) in u.iter_mut().zip(local_rows(mesh, f, false)) {
        for d in 0..3 {
            ui[d] += ci[d];
        }
    }
    Ok(u)
}

/// Per triangle of `mesh`: its vertices, centroid, a third of its area and the squared radius within
/// which a target gets the accurate rule ([`LOCAL_RADIUS`] longest edges).
type NearGeometry = Vec<([Vec3; 3], Vec3, f64, f64)>;

fn near_geometry(mesh: &TriMesh) -> NearGeometry {
    (0..mesh.n_triangles())
        .map(|t| {
            let v = mesh.triangle_vertices(t);
            let c = [0, 1, 2].map(|d| (v[0][d] + v[1][d] + v[2][d]) / 3.0);
            let edge = (0..3)
                .map(|k| norm(sub(v[(k + 1) % 3], v[k])))
                .fold(0.0, f64::max);
            (v, c, mesh.face_area(t) / 3.0, (LOCAL_RADIUS * edge).powi(2))
        })
        .collect()
}

/// The triangles whose accurate rule a target at `x` gets, each with the corner that is vertex `own`
/// (the target itself, where it is a vertex): those within their near radius of `x`, and those
/// touching `own`.
fn near_triangles<'a>(
    mesh: &'a TriMesh,
    geometry: &'a NearGeometry,
    x: Vec3,
    own: Option<usize>,
) -> impl Iterator<Item = (usize, Option<usize>)> + 'a {
    mesh.triangles()
        .iter()
        .enumerate()
        .filter_map(move |(t, tri)| {
            let d = sub(geometry[t].1, x);
            let singular = own.and_then(|i| tri.iter().position(|&k| k == i));
            let inside = d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= geometry[t].3;
            (singular.is_some() || inside).then_some((t, singular))
        })
}

/// The vertices other than `own` of the triangles `near`, in increasing order, each with the near
/// triangles holding it: `(vertex, first, end)` into the second list. The vertex rule's weight that
/// the local correction removes at a vertex is a third of those triangles' areas.
fn held_vertices(
    mesh: &TriMesh,
    near: impl Iterator<Item = usize> + Clone,
    own: Option<usize>,
) -> (Vec<(usize, usize, usize)>, Vec<usize>) {
    let tris = mesh.triangles();
    let mut vertices: Vec<usize> = near
        .clone()
        .flat_map(|t| tris[t])
        .filter(|&k| Some(k) != own)
        .collect();
    vertices.sort_unstable();
    vertices.dedup();
    let mut removed = Vec::with_capacity(vertices.len());
    let mut holding = Vec::new();
    for k in vertices {
        let first = holding.len();
        holding.extend(near.clone().filter(|&t| tris[t].contains(&k)));
        removed.push((k, first, holding.len()));
    }
    (removed, holding)
}

/// 8π times the local correction at `x` ([`near_triangles`]): the accurate integral of the linear
/// density over the near triangles minus the vertex rule's share of them (summed per vertex: one
/// kernel per vertex, [`held_vertices`]).
fn correction_at(
    mesh: &TriMesh,
    geometry: &NearGeometry,
    f: &[Vec3],
    x: Vec3,
    own: Option<usize>,
    u: &mut Vec3,
) {
    let xs = mesh.vertices();
    let mut acc = [0.0; 3];
    let mut add = |term: Vec3| {
        for k in 0..3 {
            acc[k] += term[k];
        }
    };
    let near: Vec<(usize, Option<usize>)> = near_triangles(mesh, geometry, x, own).collect();
    for &(t, singular) in &near {
        let tri = mesh.triangles()[t];
        let (f0, f1, f2) = (f[tri[0]], f[tri[1]], f[tri[2]]);
        for_each_point(&geometry[t].0, x, singular, NEAR_DEPTH, &mut |y, w, b| {
            let fy = [0, 1, 2].map(|e| b[0] * f0[e] + b[1] * f1[e] + b[2] * f2[e]);
            add(kernel_term(w, sub(x, y), fy));
        });
    }
    let (removed, holding) = held_vertices(mesh, near.iter().map(|n| n.0), own);
    for (k, first, end) in removed {
        let w: f64 = holding[first..end].iter().map(|&t| geometry[t].2).sum();
        add(kernel_term(-w, sub(x, xs[k]), f[k]));
    }
    for k in 0..3 {
        u[k] += acc[k];
    }
}

/// A rule is rebuilt for a vertex once the squared distance from it to some triangle's centroid,
/// over the triangle's longest edge squared, has moved this fraction from the value its rules were
/// chosen at (triangles nearer than [`DRIFT_REACH`] longest edges, then or now).
pub const RULE_DRIFT: f64 = 0.25;

/// The reach, in longest edges, within which [`RULE_DRIFT`] is watched: beyond [`LOCAL_RADIUS`],
/// so that a triangle cannot enter a rule's radius unseen.
pub const DRIFT_REACH: f64 = 4.0;

/// The accurate rules of one vertex's local correction ([`local_rows`] without the vertex rule),
/// chosen at one shape of the mesh: the triangles within the near radius, each with its points as
/// barycentric coordinates and weights over the triangle's area. An affine rule on a flat triangle
/// is the same rule on the triangle moved: applied to a later shape, only the choice of triangles
/// and subdivisions is the earlier shape's, and [`OwnRules`] rebuilds it past [`RULE_DRIFT`].
#[derive(Debug, Clone, Default)]
struct VertexRules {
    /// |c_t − x_i|² / e_t² per triangle at the shape the rules were chosen at.
    ratios: Vec<f64>,
    /// (triangle, first point, end of its points).
    triangles: Vec<(usize, usize, usize)>,
    /// The points' barycentric coordinates and weights over the triangle's area, one array each.
    bary: [Vec<f64>; 3],
    weight: Vec<f64>,
    /// The vertex rule removed: per vertex other than this one, the near triangles holding it
    /// (`(vertex, first, end)` into `holding`).
    removed: Vec<(usize, usize, usize)>,
    holding: Vec<usize>,
}

/// The local corrections of the membranes' own single layers, with each vertex's rules kept from
/// one evaluation to the next while its neighbourhood keeps its shape (module doc of
/// [`super::channel`]): the same rules [`local_rows`] chooses at every evaluation, chosen again only
/// where the shape has drifted.
#[derive(Debug, Clone, Default)]
pub struct OwnRules {
    triangles: Vec<[usize; 3]>,
    vertices: Vec<VertexRules>,
    /// Vertex rules rebuilt so far, over all evaluations (the first build included).
    pub rebuilt: usize,
}

impl OwnRules {
    /// The local correction (1/8π included) at every vertex of `mesh` for vertex densities `f`,
    /// rebuilding the rules of the vertices whose neighbourhood drifted (all of them at the first
    /// call, or for a mesh of another connectivity). Rows spread over the cores; the result does
    /// not depend on their number.
    ///
    /// # Panics
    /// If `f` does not have one value per vertex.
    #[track_caller]
    pub fn rows(&mut self, mesh: &TriMesh, f: &[Vec3]) -> Vec<Vec3> {
        assert_eq!(f.len(), mesh.n_vertices(), "one density value per vertex");
        if self.triangles != mesh.triangles() || self.vertices.len() != mesh.n_vertices() {
            self.triangles = mesh.triangles().to_vec();
            self.vertices = vec![VertexRules::default(); mesh.n_vertices()];
        }
        let geometry = near_geometry(mesh);
        let areas = &mesh.face_areas();
        // Per triangle: the centroid and the longest edge squared (near_geometry holds 9 e²).
        let scale2 = LOCAL_RADIUS * LOCAL_RADIUS;
        let shapes: Vec<(Vec3, f64)> = geometry.iter().map(|g| (g.1, g.3 / scale2)).collect();
        let xs = mesh.vertices();
        let n = mesh.n_vertices();
        // Vertices dealt to the threads in turn: the costly ones (where the surface folds near
        // itself) sit together.
        let threads = crate::threads().get().min(n.max(1));
        let mut piles: Vec<Vec<(usize, &mut VertexRules)>> =
            (0..threads).map(|_| Vec::new()).collect();
        for (i, r) in self.vertices.iter_mut().enumerate() {
            piles[i % threads].push((i, r));
        }
        let mut out = vec![[0.0; 3]; n];
        let mut rebuilt = 0;
        let (geometry, shapes) = (&geometry, &shapes);
        let done = crate::par::map(piles, |_, pile: Vec<(usize, &mut VertexRules)>| {
            let mut count = 0;
            let rows: Vec<(usize, Vec3)> = pile
                .into_iter()
                .map(|(i, r)| {
                    if r.drifted(xs[i], shapes) {
                        *r = VertexRules::build(mesh, geometry, shapes, i);
                        count += 1;
                    }
                    (i, r.correction(mesh, areas, f, i).map(|c| c / (8.0 * PI)))
                })
                .collect();
            (rows, count)
        });
        for (rows, count) in done {
            for (i, u) in rows {
                out[i] = u;
            }
            rebuilt += count;
        }
        self.rebuilt += rebuilt;
        out
    }
}

impl VertexRules {
    fn ratio(x: Vec3, shape: &(Vec3, f64)) -> f64 {
        let d = sub(shape.0, x);
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) / shape.1
    }

    /// Whether the rules are missing or some near triangle's distance ratio moved past
    /// [`RULE_DRIFT`].
    fn drifted(&self, x: Vec3, shapes: &[(Vec3, f64)]) -> bool {
        if self.ratios.len() != shapes.len() {
            return true;
        }
        let reach2 = DRIFT_REACH * DRIFT_REACH;
        shapes.iter().zip(&self.ratios).any(|(shape, &then)| {
            let now = Self::ratio(x, shape);
            (now < reach2 || then < reach2) && (now - then).abs() > RULE_DRIFT * then
        })
    }

    /// The rules of vertex `i` at the shape of `mesh`: those of [`correction_at`].
    fn build(mesh: &TriMesh, geometry: &NearGeometry, shapes: &[(Vec3, f64)], i: usize) -> Self {
        let x = mesh.vertices()[i];
        let mut rules = VertexRules {
            ratios: shapes.iter().map(|s| Self::ratio(x, s)).collect(),
            ..Self::default()
        };
        for (t, singular) in near_triangles(mesh, geometry, x, Some(i)) {
            let area = 3.0 * geometry[t].2;
            let first = rules.weight.len();
            for_each_point(&geometry[t].0, x, singular, NEAR_DEPTH, &mut |_, w, b| {
                for (list, c) in rules.bary.iter_mut().zip(b) {
                    list.push(c);
                }
                rules.weight.push(w / area);
            });
            rules.triangles.push((t, first, rules.weight.len()));
        }
        (rules.removed, rules.holding) =
            held_vertices(mesh, rules.triangles.iter().map(|r| r.0), Some(i));
        rules
    }

    /// 8π times the local correction at vertex `i` of `mesh` by these rules, `areas` the
    /// triangles' areas. The points go four at a time into four partial sums (in a fixed order),
    /// written lane by lane so that the compiler can run the lanes side by side.
    fn correction(&self, mesh: &TriMesh, areas: &[f64], f: &[Vec3], i: usize) -> Vec3 {
        const LANES: usize = 4;
        let xs = mesh.vertices();
        let x = xs[i];
        let mut acc = [[0.0; LANES]; 3];
        let [b0, b1, b2] = &self.bary;
        for &(t, first, end) in &self.triangles {
            let tri = mesh.triangles()[t];
            let area = areas[t];
            // Offsets from the target: r = x − y = Σ_c b_c (x − x_c).
            let d = [0, 1, 2].map(|c| sub(x, xs[tri[c]]));
            let g = [0, 1, 2].map(|c| f[tri[c]]);
            let full = first + (end - first) / LANES * LANES;
            for p in (first..full).step_by(LANES) {
                let c0: [f64; LANES] = b0[p..p + LANES].try_into().expect("four lanes");
                let c1: [f64; LANES] = b1[p..p + LANES].try_into().expect("four lanes");
                let c2: [f64; LANES] = b2[p..p + LANES].try_into().expect("four lanes");
                let wt: [f64; LANES] = self.weight[p..p + LANES].try_into().expect("four lanes");
                let mut r = [[0.0; LANES]; 3];
                let mut fy = [[0.0; LANES]; 3];
                for e in 0..3 {
                    for l in 0..LANES {
                        r[e][l] = c0[l] * d[0][e] + c1[l] * d[1][e] + c2[l] * d[2][e];
                        fy[e][l] = c0[l] * g[0][e] + c1[l] * g[1][e] + c2[l] * g[2][e];
                    }
                }
                let mut a = [0.0; LANES];
                let mut b = [0.0; LANES];
                for l in 0..LANES {
                    let r2 = r[0][l] * r[0][l] + r[1][l] * r[1][l] + r[2][l] * r[2][l];
                    let inv_r = 1.0 / r2.sqrt();
                    a[l] = wt[l] * area * inv_r;
                    let rf = r[0][l] * fy[0][l] + r[1][l] * fy[1][l] + r[2][l] * fy[2][l];
                    b[l] = a[l] * inv_r * inv_r * rf;
                }
                for e in 0..3 {
                    for l in 0..LANES {
                        acc[e][l] += a[l] * fy[e][l] + b[l] * r[e][l];
                    }
                }
            }
            for p in full..end {
                let (c0, c1, c2) = (b0[p], b1[p], b2[p]);
                let r = [0, 1, 2].map(|e| c0 * d[0][e] + c1 * d[1][e] + c2 * d[2][e]);
                let fy = [0, 1, 2].map(|e| c0 * g[0][e] + c1 * g[1][e] + c2 * g[2][e]);
                let term = kernel_term(self.weight[p] * area, r, fy);
                for e in 0..3 {
                    acc[e][0] += term[e];
                }
            }
        }
        let mut u = [0, 1, 2].map(|e| acc[e].iter().sum::<f64>());
        for &(k, first, end) in &self.removed {
            let w: f64 = self.holding[first..end]
                .iter()
                .map(|&t| areas[t])
                .sum::<f64>()
                / 3.0;
            let term = kernel_term(w, sub(x, xs[k]), f[k]);
            for a in 0..3 {
                u[a] -= term[a];
            }
        }
        u
    }
}

/// w S(r)·f without the 1/8π: w (f/|r| + r (r·f)/|r|³).
#[inline(always)]
fn kernel_term(w: f64, r: Vec3, f: Vec3) -> Vec3 {
    let inv_r = 1.0 / (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    let a = w * inv_r;
    let b = a * inv_r * inv_r * (r[0] * f[0] + r[1] * f[1] + r[2] * f[2]);
    [
        a * f[0] + b * r[0],
        a * f[1] + b * r[1],
        a * f[2] + b * r[2],
    ]
}

/// Evaluates `row(k)` for k < n on all available cores, thread c of T taking rows c, c + T, …
/// (dealt, so that rows of unequal cost that sit together, such as the targets near one body, are
/// shared); each row is one thread's, so the result does not depend on T.
pub(crate) fn rows_in_parallel(n: usize, row: impl Fn(usize) -> Vec3 + Sync) -> Vec<Vec3> {
    let threads = crate::threads().get().min(n.max(1));
    if threads == 1 {
        return (0..n).map(row).collect();
    }
    let mut out = vec![[0.0; 3]; n];
    let dealt = crate::par::map((0..threads).collect(), |_, c: usize| {
        (c..n).step_by(threads).map(&row).collect::<Vec<Vec3>>()
    });
    for (c, rows) in dealt.into_iter().enumerate() {
        for (k, u) in (c..n).step_by(threads).zip(rows) {
            out[k] = u;
        }
    }
    out
}

/// The rows of [`apply_local`]: with `vertex_rule`, the free-space vertex rule plus the local
/// correction, otherwise the local correction alone.
pub(crate) fn local_rows(mesh: &TriMesh, f: &[Vec3], vertex_rule: bool) -> Vec<Vec3> {
    let n = mesh.n_vertices();
    let xs = mesh.vertices();
    let areas = mesh.vertex_areas();
    let geometry = near_geometry(mesh);
    rows_in_parallel(n, |i| {
        let x = xs[i];
        let mut u = [0.0; 3];
        if vertex_rule {
            for j in 0..n {
                if j != i {
                    let s = stokeslet(sub(x, xs[j]));
                    for a in 0..3 {
                        u[a] +=
                            areas[j] * (s[a][0] * f[j][0] + s[a][1] * f[j][1] + s[a][2] * f[j][2]);
                    }
                }
            }
        }
        correction_at(mesh, &geometry, f, x, Some(i), &mut u);
        u.map(|c| c / (8.0 * PI))
    })
}

/// The free-space local correction of the single layer of `mesh` (vertex densities `f`) at points off
/// the surface: at each target, over the triangles within [`LOCAL_RADIUS`] of their longest edges, the
/// accurate integral (near-singular subdivision) minus the vertex rule's share of them, 1/8π
/// included; zero at targets far from every triangle. Added to a vertex-rule sum (free-space or
/// periodic, whose smooth remainder the vertex rule carries) it gives the accurate single layer near
/// the surface. Targets are taken as given: the caller chooses the periodic image.
///
/// # Panics
/// If `f` does not have one value per vertex.
#[track_caller]
pub fn near_correction(mesh: &TriMesh, f: &[Vec3], targets: &[Vec3]) -> Vec<Vec3> {
    assert_eq!(
        f.len(),
        mesh.n_vertices(),
        "single_layer::near_correction: one density value per vertex"
    );
    let geometry = near_geometry(mesh);
    let reach = geometry.iter().map(|g| g.3).fold(0.0, f64::max).sqrt();
    let (lo, hi) = mesh.vertices().iter().fold(
        ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
        |(lo, hi), x| {
            (
                [0, 1, 2].map(|d| lo[d].min(x[d])),
                [0, 1, 2].map(|d| hi[d].max(x[d])),
            )
        },
    );
    let near = |x: &Vec3| (0..3).all(|d| x[d] >= lo[d] - reach && x[d] <= hi[d] + reach);
    rows_in_parallel(targets.len(), |k| {
        let x = targets[k];
        let mut u = [0.0; 3];
        if near(&x) {
            correction_at(mesh, &geometry, f, x, None, &mut u);
        }
        u.map(|c| c / (8.0 * PI))
    })
}

/// The operator as a dense 3N × 3N matrix, rows and columns ordered (vertex, component). Cost:
/// O(N²) kernel evaluations and 72 N² bytes.
pub fn assemble(mesh: &TriMesh) -> Dense {
    let n = mesh.n_vertices();
    let xs = mesh.vertices();
    let mut a = Dense::zeros(3 * n, 3 * n);
    for i in 0..n {
        for (t, tri) in mesh.triangles().iter().enumerate() {
            for p in points(mesh, t, i) {
                let s = stokeslet(sub(xs[i], p.x));
                for (c, &k) in tri.iter().enumerate() {
                    let w = p.w * p.bary[c] / (8.0 * PI);
                    for r in 0..3 {
                        for q in 0..3 {
                            a[(3 * i + r, 3 * k + q)] += w * s[r][q];
                        }
                    }
                }
            }
        }
    }
    a
}

/// ∫ f dS and ∫ (y − c) × f dS of a piecewise-linear vertex density: the force and the torque about
/// `c`, exact for the flat mesh (the three-edge-midpoint rule integrates the quadratic integrand).
pub fn moments(mesh: &TriMesh, f: &[Vec3], c: Vec3) -> (Vec3, Vec3) {
    let mut force = [0.0; 3];
    let mut torque = [0.0; 3];
    for (t, tri) in mesh.triangles().iter().enumerate() {
        let v = mesh.triangle_vertices(t);
        let w = mesh.face_area(t) / 3.0;
        for (a, b) in [(0, 1), (1, 2), (2, 0)] {
            let y = crate::geometry::vec3::scale(0.5, crate::geometry::vec3::add(v[a], v[b]));
            let fy =
                crate::geometry::vec3::scale(0.5, crate::geometry::vec3::add(f[tri[a]], f[tri[b]]));
            let tq = crate::geometry::vec3::cross(sub(y, c), fy);
            for d in 0..3 {
                force[d] += w * fy[d];
                torque[d] += w * tq[d];
            }
        }
    }
    (force, torque)
}

#[cfg(test)]
mod own_rules_tests {
    use super::*;
    use crate::bim::cell::{rest_shape, Shape};

    fn largest(a: &[Vec3], b: &[Vec3]) -> (f64, f64) {
        let diff = a
            .iter()
            .zip(b)
            .flat_map(|(x, y)| (0..3).map(move |d| (x[d] - y[d]).abs()))
            .fold(0.0, f64::max);
        let size = b.iter().flatten().fold(0.0f64, |m, c| m.max(c.abs()));
        (diff, size)
    }

    /// Kept rules give the local correction that fresh rules give: at the shape they were chosen
    /// at, after a rigid motion (no rule rebuilt, rules depend on distances only), and after a
    /// deformation past the drift (the drifted vertices rebuilt).
    #[test]
    fn kept_rules_match_fresh_rules_and_rebuild_only_past_the_drift() {
        let mesh = rest_shape(Shape::Rbc, 2).unwrap();
        let f: Vec<Vec3> = mesh
            .vertices()
            .iter()
            .map(|x| [x[2] + 0.3, 0.5 * x[0], -x[1] * x[0]])
            .collect();
        let mut kept = OwnRules::default();
        let first = kept.rows(&mesh, &f);
        assert_eq!(kept.rebuilt, mesh.n_vertices());
        let (diff, size) = largest(&first, &local_rows(&mesh, &f, false));
        assert!(diff <= 1e-13 * size, "{diff:.2e} of {size:.2e}");

        // A rotation about x by 0.7 rad and a shift: the density rotates with the shape.
        let (c, s) = (0.7f64.cos(), 0.7f64.sin());
        let turn = |v: &Vec3| [v[0], c * v[1] - s * v[2], s * v[1] + c * v[2]];
        let moved = mesh
            .moved(
                mesh.vertices()
                    .iter()
                    .map(|x| {
                        let r = turn(x);
                        [r[0] + 3.0, r[1] - 1.0, r[2] + 2.0]
                    })
                    .collect(),
            )
            .unwrap();
        let g: Vec<Vec3> = f.iter().map(turn).collect();
        let again = kept.rows(&moved, &g);
        assert_eq!(kept.rebuilt, mesh.n_vertices(), "no rule rebuilt");
        let (diff, size) = largest(&again, &local_rows(&moved, &g, false));
        assert!(diff <= 1e-12 * size, "{diff:.2e} of {size:.2e}");

        // Stretched 40 % along x: every vertex's neighbourhood drifts past 25 % in d²/e².
        let stretched = mesh
            .moved(
                mesh.vertices()
                    .iter()
                    .map(|x| [1.4 * x[0], x[1], x[2]])
                    .collect(),
            )
            .unwrap();
        let before = kept.rebuilt;
        let third = kept.rows(&stretched, &f);
        assert!(kept.rebuilt > before, "the drifted vertices are rebuilt");
        let (diff, size) = largest(&third, &local_rows(&stretched, &f, false));
        assert!(diff <= 1e-13 * size, "{diff:.2e} of {size:.2e}");
    }
}
