//! Contact of rough rigid bodies (da Cunha & Hinch, J. Fluid Mech. 309, 1996): two surfaces whose
//! gap has closed to the roughness height ε_r are held there by a normal contact force, as large as
//! it must be for the gap not to close further and never pulling, so they are free to separate and
//! free to roll and slide along each other. Smooth bodies in Stokes flow pass reversibly; the contact
//! force only ever pushes, which breaks that symmetry (docs/collision.md "Rough contact").
//!
//! The force follows from linearity: the bodies' velocities with the contact forces F_c are those
//! without them plus Σ F_c times the velocities under a unit force pair at contact c (+n on one
//! body at its contact point, −n on the other at its own, with their torques, in fluid otherwise
//! at rest). Each contact's closing rate w_c = n · (v_a(p) − v_b(q)) is linear in the F, and the
//! forces are those that make every held contact's rate zero; a contact whose force would pull is
//! released and the rest solved again. One more mobility solve per contact, at the evaluations that
//! have one.

use crate::geometry::mesh::TriMesh;
use crate::geometry::vec3::{add, cross, dot, norm, scale, sub, Vec3};

/// A body's translational and angular velocity about its center.
pub type Rigid = (Vec3, Vec3);

/// Where two bodies are closest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Closest {
    /// The two bodies (a < b).
    pub bodies: [usize; 2],
    /// The closest point of each body's surface (of `b`, at the image nearest `a`).
    pub points: [Vec3; 2],
    /// The gap between them, in a.
    pub gap: f64,
    /// The unit vector from `b`'s point to `a`'s: a force along it pushes `a` away from `b`.
    pub normal: Vec3,
    /// The lateral period by which `b`'s image is moved from `b`.
    pub shift: Vec3,
}

/// The closest point of the triangle (a, b, c) to p (by the Voronoi regions of its vertices, edges
/// and face).
pub fn closest_on_triangle(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    let (ab, ac, ap) = (sub(b, a), sub(c, a), sub(p, a));
    let (d1, d2) = (dot(ab, ap), dot(ac, ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = sub(p, b);
    let (d3, d4) = (dot(ab, bp), dot(ac, bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return add(a, scale(d1 / (d1 - d3), ab));
    }
    let cp = sub(p, c);
    let (d5, d6) = (dot(ab, cp), dot(ac, cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return add(a, scale(d2 / (d2 - d6), ac));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return add(b, scale(w, sub(c, b)));
    }
    let denom = 1.0 / (va + vb + vc);
    add(a, add(scale(vb * denom, ab), scale(vc * denom, ac)))
}

/// The smallest distance from the vertices of `from` to the triangles of `to` (shifted by `shift`):
/// (distance, the vertex, the point on `to`).
fn vertices_to_surface(from: &TriMesh, to: &TriMesh, shift: Vec3) -> (f64, Vec3, Vec3) {
    let mut best = (f64::INFINITY, [0.0; 3], [0.0; 3]);
    let reach = to_radius(to);
    let center = add(to.centroid(), shift);
    for &p in from.vertices() {
        // No triangle of `to` is closer to p than its centroid's distance less its radius.
        if norm(sub(p, center)) - reach > best.0 {
            continue;
        }
        let (d, q) = nearest_on(to, p, shift);
        if d < best.0 {
            best = (d, p, q);
        }
    }
    best
}

/// The point of `to` (shifted by `shift`) nearest `p`, and its distance.
fn nearest_on(to: &TriMesh, p: Vec3, shift: Vec3) -> (f64, Vec3) {
    let xs = to.vertices();
    let mut best = (f64::INFINITY, [0.0; 3]);
    for t in to.triangles() {
        let [a, b, c] = t.map(|i| add(xs[i], shift));
        let q = closest_on_triangle(p, a, b, c);
        let d = norm(sub(p, q));
        if d < best.0 {
            best = (d, q);
        }
    }
    best
}

/// The largest distance of a vertex of `m` from its centroid.
fn to_radius(m: &TriMesh) -> f64 {
    let c = m.centroid();
    m.vertices()
        .iter()
        .map(|x| norm(sub(*x, c)))
        .fold(0.0, f64::max)
}

/// The lateral period that brings `b` nearest `a`.
fn image_shift(a: &TriMesh, b: &TriMesh, lateral: Option<[f64; 2]>) -> Vec3 {
    let d = sub(a.centroid(), b.centroid());
    match lateral {
        Some(l) => [
            l[0] * (d[0] / l[0]).round(),
            l[1] * (d[1] / l[1]).round(),
            0.0,
        ],
        None => [0.0; 3],
    }
}

/// Whether a vertex of either mesh lies inside the other (`b` at its lateral image nearest `a`):
/// a pass through the surface within one step, which the gap at the step's end does not show.
pub fn interpenetrate(a: &TriMesh, b: &TriMesh, lateral: Option<[f64; 2]>) -> bool {
    let shift = image_shift(a, b, lateral);
    let inside = |from: &TriMesh, to: &TriMesh, by: Vec3| {
        let (c, reach) = (add(to.centroid(), by), to_radius(to));
        from.vertices()
            .iter()
            .any(|x| norm(sub(*x, c)) < reach && to.winding_number(sub(*x, by)) > 0.5)
    };
    inside(a, b, shift) || inside(b, a, scale(-1.0, shift))
}

/// Where the surfaces of `a` and `b` (at the lateral image of `b` nearest `a` when `lateral` gives
/// the box's periods in x and y) are closest: every vertex of each against every triangle of the
/// other. The gap is that of the meshes, not of the smooth surfaces they approximate.
pub fn closest(bodies: [usize; 2], a: &TriMesh, b: &TriMesh, lateral: Option<[f64; 2]>) -> Closest {
    let shift = image_shift(a, b, lateral);
    let back = scale(-1.0, shift);
    let (d_ab, p_ab, q_ab) = vertices_to_surface(a, b, shift);
    let (d_ba, p_ba, q_ba) = vertices_to_surface(b, a, back);
    // The points: on a, then on b's image nearest a.
    let (gap, pa, pb) = if d_ab <= d_ba {
        (d_ab, p_ab, q_ab)
    } else {
        (d_ba, add(q_ba, shift), add(p_ba, shift))
    };
    let along = sub(pa, pb);
    let normal = if gap > 0.0 {
        scale(1.0 / gap, along)
    } else {
        // Touching meshes: the line of centres.
        let c = sub(a.centroid(), add(b.centroid(), shift));
        scale(1.0 / norm(c), c)
    };
    Closest {
        bodies,
        points: [pa, pb],
        gap,
        normal,
        shift,
    }
}

/// Every separate place where the surfaces of `a` and `b` (at `b`'s lateral image nearest `a`)
/// come within `within`: of the vertices of each within that distance of the other's surface, the
/// closest first, then each next one at least `spacing` from every contact taken (so one patch of
/// near points is one contact, and a rim touching at two places is two). At most `most` contacts.
pub fn contacts_within(
    bodies: [usize; 2],
    a: &TriMesh,
    b: &TriMesh,
    lateral: Option<[f64; 2]>,
    within: f64,
    spacing: f64,
    most: usize,
) -> Vec<Closest> {
    let shift = image_shift(a, b, lateral);
    let mut near: Vec<Closest> = Vec::new();
    // (vertex mesh, surface mesh, shift of the surface, vertex on a?)
    for (from, to, by, on_a) in [(a, b, shift, true), (b, a, scale(-1.0, shift), false)] {
        let (c, reach) = (add(to.centroid(), by), to_radius(to));
        for &p in from.vertices() {
            if norm(sub(p, c)) - reach > within {
                continue;
            }
            let best = nearest_on(to, p, by);
            if best.0 <= within && best.0 > 0.0 {
                // Points on a, then on b's image nearest a.
                let (pa, pb) = if on_a {
                    (p, best.1)
                } else {
                    (add(best.1, shift), add(p, shift))
                };
                near.push(Closest {
                    bodies,
                    points: [pa, pb],
                    gap: best.0,
                    normal: scale(1.0 / best.0, sub(pa, pb)),
                    shift,
                });
            }
        }
    }
    near.sort_by(|x, y| x.gap.total_cmp(&y.gap));
    let mut taken: Vec<Closest> = Vec::new();
    for c in near {
        if taken.len() >= most {
            break;
        }
        if taken
            .iter()
            .all(|t| norm(sub(t.points[0], c.points[0])) >= spacing)
        {
            taken.push(c);
        }
    }
    taken
}

/// The rate at which contact `c` closes under the velocities `v` (bodies' centers `centers`):
/// n · (v_a(p_a) − v_b(p_b)), negative while the gap closes.
pub fn closing_rate(c: &Closest, centers: &[Vec3], v: &[Rigid]) -> f64 {
    let [a, b] = c.bodies;
    let at = |k: usize, p: Vec3| add(v[k].0, cross(v[k].1, sub(p, centers[k])));
    // b's image moves as b does: its point, moved back by the period, is a point of b.
    dot(
        c.normal,
        sub(at(a, c.points[0]), at(b, sub(c.points[1], c.shift))),
    )
}

/// The forces and torques (about each center) of a unit contact force pair at `c`: +n on body a at
/// its point, −n on body b at its own.
pub fn unit_loads(c: &Closest, centers: &[Vec3], n_bodies: usize) -> (Vec<Vec3>, Vec<Vec3>) {
    let [a, b] = c.bodies;
    let (mut f, mut t) = (vec![[0.0; 3]; n_bodies], vec![[0.0; 3]; n_bodies]);
    f[a] = c.normal;
    t[a] = cross(sub(c.points[0], centers[a]), c.normal);
    f[b] = scale(-1.0, c.normal);
    t[b] = cross(
        sub(sub(c.points[1], c.shift), centers[b]),
        scale(-1.0, c.normal),
    );
    (f, t)
}

/// What holding the contacts did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Held {
    /// The contact force of each contact passed in (0 where released), in µγ̇c a² units.
    pub forces: Vec<f64>,
    /// The extra mobility solves it took.
    pub solves: usize,
}

/// The velocities `v0` (no contact force) corrected by the contact forces that hold every contact
/// of `contacts` that would close ([`closing_rate`] < 0) at a zero closing rate, never pulling
/// (module documentation). `unit` gives the bodies' velocities under a contact's unit force pair
/// in fluid otherwise at rest (one mobility solve).
///
/// # Errors
/// `unit`'s.
pub fn hold<E>(
    contacts: &[Closest],
    centers: &[Vec3],
    v0: &[Rigid],
    mut unit: impl FnMut(&Closest) -> Result<Vec<Rigid>, E>,
) -> Result<(Vec<Rigid>, Held), E> {
    let mut held = Held {
        forces: vec![0.0; contacts.len()],
        solves: 0,
    };
    let mut active: Vec<usize> = (0..contacts.len())
        .filter(|&k| closing_rate(&contacts[k], centers, v0) < 0.0)
        .collect();
    if active.is_empty() {
        return Ok((v0.to_vec(), held));
    }
    let mut responses: Vec<Option<Vec<Rigid>>> = vec![None; contacts.len()];
    loop {
        for &k in &active {
            if responses[k].is_none() {
                responses[k] = Some(unit(&contacts[k])?);
                held.solves += 1;
            }
        }
        // M F = −w0 on the active contacts: M_ij the closing rate of i under j's unit pair.
        let m = active.len();
        let mut a = vec![vec![0.0; m]; m];
        let mut rhs = vec![0.0; m];
        for (i, &ci) in active.iter().enumerate() {
            rhs[i] = -closing_rate(&contacts[ci], centers, v0);
            for (j, &cj) in active.iter().enumerate() {
                let r = responses[cj].as_ref().expect("solved above");
                a[i][j] = closing_rate(&contacts[ci], centers, r);
            }
        }
        let f = solve_small(a, rhs);
        match f.iter().position(|x| x.is_nan() || *x < 0.0) {
            Some(i) if m > 1 => {
                active.remove(i);
            }
            Some(_) => {
                // One contact whose unit pair does not open it: nothing a push can hold.
                return Ok((v0.to_vec(), held));
            }
            None => {
                let mut v = v0.to_vec();
                for (&c, &fc) in active.iter().zip(&f) {
                    held.forces[c] = fc;
                    let r = responses[c].as_ref().expect("solved above");
                    for (vk, rk) in v.iter_mut().zip(r) {
                        vk.0 = add(vk.0, scale(fc, rk.0));
                        vk.1 = add(vk.1, scale(fc, rk.1));
                    }
                }
                return Ok((v, held));
            }
        }
    }
}

/// Gaussian elimination with partial pivoting of a small dense system; NaN entries where singular.
fn solve_small(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for col in 0..n {
        let pivot = (col..n)
            .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
            .expect("n > 0");
        a.swap(col, pivot);
        b.swap(col, pivot);
        let d = a[col][col];
        if d.abs() < 1e-300 {
            return vec![f64::NAN; n];
        }
        let pivot_row = a[col].clone();
        for row in col + 1..n {
            let factor = a[row][col] / d;
            for (x, p) in a[row].iter_mut().zip(&pivot_row).skip(col) {
                *x -= factor * p;
            }
            b[row] -= factor * b[col];
        }
    }
    let mut x = vec![0.0; n];
    for row in (0..n).rev() {
        let s: f64 = (row + 1..n).map(|k| a[row][k] * x[k]).sum();
        x[row] = (b[row] - s) / a[row][row];
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::icosphere;

    /// The closest point on a triangle, in each of its seven regions, against a brute-force search
    /// over a fine barycentric grid.
    #[test]
    fn the_closest_point_on_a_triangle_is_the_nearest_of_the_triangle() {
        let (a, b, c) = ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.2, 0.9, 0.0]);
        let n = 400;
        for p in [
            [0.3, 0.3, 0.5],
            [-0.5, -0.5, 0.1],
            [1.5, -0.2, -0.3],
            [0.2, 1.5, 0.2],
            [0.5, -0.7, 0.4],
            [0.9, 0.9, -0.1],
            [-0.6, 0.5, 0.0],
        ] {
            let q = closest_on_triangle(p, a, b, c);
            let mut best = f64::INFINITY;
            for i in 0..=n {
                for j in 0..=n - i {
                    let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                    let x = add(a, add(scale(u, sub(b, a)), scale(v, sub(c, a))));
                    best = best.min(norm(sub(p, x)));
                }
            }
            let d = norm(sub(p, q));
            assert!(
                d <= best + 1e-12 && d > best - 3e-3,
                "{p:?}: {d} against {best}"
            );
        }
    }

    /// Two icospheres a gap g apart along x: the mesh gap is g (vertex to vertex at the poles), the
    /// normal the line of centres; across the box's period the nearest image is the one measured.
    #[test]
    fn two_spheres_are_closest_on_their_line_of_centres() {
        let s = icosphere(2).unwrap();
        for g in [0.3, 0.05] {
            let b = s.translated([2.0 + g, 0.0, 0.0]);
            let c = closest([0, 1], &s, &b, None);
            assert!((c.gap - g).abs() < 1e-9, "{c:?}");
            assert!((c.normal[0] + 1.0).abs() < 1e-9, "{c:?}");
            let far = s.translated([2.0 + g - 10.0, 0.0, 0.0]);
            let c = closest([0, 1], &s, &far, Some([10.0, 10.0]));
            assert!((c.gap - g).abs() < 1e-9, "{c:?}");
        }
    }

    /// Two places within reach are two contacts, one patch of near vertices is one: a sphere
    /// between two others, 0.05 from each; and a single neighbour gives one contact, the closest.
    #[test]
    fn separate_places_within_reach_are_separate_contacts() {
        let s = icosphere(2).unwrap();
        let (left, right) = (
            s.translated([-2.05, 0.0, 0.0]),
            s.translated([2.05, 0.0, 0.0]),
        );
        let n = left.n_vertices();
        let pair = TriMesh::new(
            [left.vertices(), right.vertices()].concat(),
            left.triangles()
                .iter()
                .copied()
                .chain(right.triangles().iter().map(|t| t.map(|i| i + n)))
                .collect(),
        )
        .unwrap();
        let c = contacts_within([0, 1], &s, &pair, None, 0.1, 0.5, 4);
        assert_eq!(c.len(), 2, "{c:?}");
        assert!(c.iter().all(|c| (c.gap - 0.05).abs() < 1e-9));
        let one = contacts_within(
            [0, 1],
            &s,
            &s.translated([2.05, 0.0, 0.0]),
            None,
            0.1,
            0.5,
            4,
        );
        assert_eq!(one.len(), 1, "{one:?}");
        assert!((one[0].gap - 0.05).abs() < 1e-9);
    }

    /// A vertex inside the other sphere is seen wherever the gap test would not: two spheres
    /// overlapping by 0.3 (their nearest vertices 0.3 inside), at the image across the period too.
    #[test]
    fn interpenetrating_meshes_are_seen() {
        let s = icosphere(2).unwrap();
        assert!(!interpenetrate(&s, &s.translated([2.05, 0.0, 0.0]), None));
        assert!(interpenetrate(&s, &s.translated([1.7, 0.0, 0.0]), None));
        assert!(interpenetrate(
            &s,
            &s.translated([1.7 - 10.0, 0.0, 0.0]),
            Some([10.0, 10.0])
        ));
        assert!(!interpenetrate(
            &s,
            &s.translated([5.0 - 10.0, 0.0, 0.0]),
            Some([10.0, 10.0])
        ));
    }

    /// Holding a contact: the closing rate of the corrected velocities is zero, the force pushes;
    /// an opening contact is left alone; a force that would pull is released.
    #[test]
    fn a_held_contact_closes_no_further_and_never_pulls() {
        let c = Closest {
            bodies: [0, 1],
            points: [[0.0, 0.0, 0.0], [-0.01, 0.0, 0.0]],
            gap: 0.01,
            normal: [1.0, 0.0, 0.0],
            shift: [0.0; 3],
        };
        let centers = [[1.0, 0.0, 0.0], [-1.01, 0.0, 0.0]];
        // Body 0 moves toward body 1 at 0.3; a unit pair opens the gap at 2 per unit force.
        let closing = vec![([-0.3, 0.1, 0.0], [0.0; 3]), ([0.0; 3], [0.0; 3])];
        let unit = |_: &Closest| -> Result<Vec<Rigid>, ()> {
            Ok(vec![
                ([1.5, 0.0, 0.0], [0.0; 3]),
                ([-0.5, 0.0, 0.0], [0.0; 3]),
            ])
        };
        let (v, held) = hold(&[c], &centers, &closing, unit).unwrap();
        assert!((held.forces[0] - 0.15).abs() < 1e-15 && held.solves == 1);
        assert!(closing_rate(&c, &centers, &v).abs() < 1e-15);
        assert!(
            (v[0].0[1] - 0.1).abs() < 1e-15,
            "the tangential motion is free"
        );
        let opening = vec![([0.3, 0.0, 0.0], [0.0; 3]), ([0.0; 3], [0.0; 3])];
        let (v, held) = hold(&[c], &centers, &opening, unit).unwrap();
        assert_eq!((v, held.solves), (opening, 0));
        let backwards = |_: &Closest| -> Result<Vec<Rigid>, ()> {
            Ok(vec![([-1.0, 0.0, 0.0], [0.0; 3]), ([0.0; 3], [0.0; 3])])
        };
        let (v, held) = hold(&[c], &centers, &closing, backwards).unwrap();
        assert_eq!((v, held.forces[0]), (closing, 0.0));
    }

    /// Two contacts in a row of three bodies: both held while both would close; where holding the
    /// first opens the second, the second's force would pull, so it is released and only the
    /// first is held.
    #[test]
    fn a_contact_whose_force_would_pull_is_released_and_the_rest_held() {
        let contact = |a: usize, x: f64| Closest {
            bodies: [a, a + 1],
            points: [[x, 0.0, 0.0], [x, 0.0, 0.0]],
            gap: 0.01,
            normal: [-1.0, 0.0, 0.0],
            shift: [0.0; 3],
        };
        let contacts = [contact(0, 1.0), contact(1, 3.0)];
        let centers = [[0.0; 3], [2.0, 0.0, 0.0], [4.0, 0.0, 0.0]];
        let along =
            |x: [f64; 3]| -> Vec<Rigid> { x.iter().map(|u| ([*u, 0.0, 0.0], [0.0; 3])).collect() };
        let rates = |v: &[Rigid]| contacts.map(|c| closing_rate(&c, &centers, v));
        // Holding the first opens both at rate 1; holding the second opens only it.
        let unit = |c: &Closest| -> Result<Vec<Rigid>, ()> {
            Ok(if c.bodies[0] == 0 {
                along([0.0, 1.0, 2.0])
            } else {
                along([0.0, 0.0, 1.0])
            })
        };
        let (v, held) = hold(&contacts, &centers, &along([0.5, -0.5, -0.6]), unit).unwrap();
        assert_eq!(held.solves, 2);
        assert!(
            (held.forces[0] - 1.0).abs() < 1e-14 && held.forces[1] == 0.0,
            "{held:?}"
        );
        let [r0, r1] = rates(&v);
        assert!(r0.abs() < 1e-14 && (r1 - 0.9).abs() < 1e-14, "{r0} {r1}");
        // Both closing, the second by more than the first one's push opens it: both held.
        let (v, held) = hold(&contacts, &centers, &along([0.1, 0.0, -0.3]), unit).unwrap();
        assert!(held.forces.iter().all(|f| *f > 0.0), "{held:?}");
        assert!(rates(&v).iter().all(|r| r.abs() < 1e-14));
    }
}
