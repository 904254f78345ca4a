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

/// The closest points of the segments [p0, p1] and [q0, q1] (one on each): the unconstrained
/// closest points of the two lines, clamped to the segments one parameter at a time.
pub fn closest_on_segments(p0: Vec3, p1: Vec3, q0: Vec3, q1: Vec3) -> (Vec3, Vec3) {
    let (d1, d2, r) = (sub(p1, p0), sub(q1, q0), sub(p0, q0));
    let (a, e) = (dot(d1, d1), dot(d2, d2));
    let (b, c, f) = (dot(d1, d2), dot(d1, r), dot(d2, r));
    let clamp = |x: f64| x.clamp(0.0, 1.0);
    let denom = a * e - b * b;
    // Parallel segments (or a point): any s; take the start of [p0, p1].
    let mut s = if denom > 1e-14 * a * e {
        clamp((b * f - c * e) / denom)
    } else {
        0.0
    };
    let mut t = if e > 0.0 { (b * s + f) / e } else { 0.0 };
    if t < 0.0 {
        t = 0.0;
        s = if a > 0.0 { clamp(-c / a) } else { 0.0 };
    } else if t > 1.0 {
        t = 1.0;
        s = if a > 0.0 { clamp((b - c) / a) } else { 0.0 };
    }
    (add(p0, scale(s, d1)), add(q0, scale(t, d2)))
}

/// Whether the segment [p, q] meets the triangle (a, b, c) (its closed surface, not its plane).
fn segment_meets_triangle(p: Vec3, q: Vec3, a: Vec3, b: Vec3, c: Vec3) -> bool {
    let n = cross(sub(b, a), sub(c, a));
    let (sp, sq) = (dot(n, sub(p, a)), dot(n, sub(q, a)));
    if (sp > 0.0 && sq > 0.0) || (sp < 0.0 && sq < 0.0) || sp == sq {
        return false;
    }
    let x = add(p, scale(sp / (sp - sq), sub(q, p)));
    // Inside when x is on the inner side of every edge.
    let side = |u: Vec3, v: Vec3| dot(n, cross(sub(v, u), sub(x, u)));
    side(a, b) >= 0.0 && side(b, c) >= 0.0 && side(c, a) >= 0.0
}

/// Each edge of `m` once, its vertices' indices in increasing order.
fn edges(m: &TriMesh) -> Vec<[usize; 2]> {
    let mut e: Vec<[usize; 2]> = m
        .triangles()
        .iter()
        .flat_map(|t| [[t[0], t[1]], [t[1], t[2]], [t[2], t[0]]])
        .map(|[i, j]| [i.min(j), i.max(j)])
        .collect();
    e.sort_unstable();
    e.dedup();
    e
}

/// The edges of `m` (moved by `shift`) that may come within `reach` of the ball around `center`
/// of radius `radius`: each as its end points, its midpoint and half its length.
fn edges_near(
    m: &TriMesh,
    shift: Vec3,
    center: Vec3,
    radius: f64,
    reach: f64,
) -> Vec<(Vec3, Vec3, Vec3, f64)> {
    let xs = m.vertices();
    edges(m)
        .into_iter()
        .filter_map(|[i, j]| {
            let (p, q) = (add(xs[i], shift), add(xs[j], shift));
            let mid = scale(0.5, add(p, q));
            let half = 0.5 * norm(sub(q, p));
            (norm(sub(mid, center)) - half - radius <= reach).then_some((p, q, mid, half))
        })
        .collect()
}

/// Every pair of an edge of `a` and an edge of `b` (shifted by `shift`) whose closest points are
/// at most `within` apart, with those points (on `a`, on `b`'s image) and their distance. Where
/// two meshes touch edge to edge (two rims crossing), no vertex is near the other's surface and
/// only these pairs see the gap.
fn edge_pairs_within(a: &TriMesh, b: &TriMesh, shift: Vec3, within: f64) -> Vec<(f64, Vec3, Vec3)> {
    let mut out = Vec::new();
    edge_pairs(a, b, shift, within, |d, x, y| {
        out.push((d, x, y));
        within
    });
    out
}

/// The nearest pair of an edge of `a` and an edge of `b` (shifted by `shift`) if nearer than
/// `bound`: (distance, point on `a`, point on `b`'s image).
fn nearest_edge_pair(
    a: &TriMesh,
    b: &TriMesh,
    shift: Vec3,
    bound: f64,
) -> Option<(f64, Vec3, Vec3)> {
    let mut best = None;
    edge_pairs(a, b, shift, bound, |d, x, y| {
        if best.is_none_or(|(e, _, _)| d < e) {
            best = Some((d, x, y));
        }
        d
    });
    best
}

/// Visits the pairs of an edge of `a` and an edge of `b` (shifted by `shift`) whose closest
/// points are at most `within` apart; `visit` gets their distance and points and returns the
/// reach for the pairs after it (the nearest so far, for a search of the nearest).
fn edge_pairs(
    a: &TriMesh,
    b: &TriMesh,
    shift: Vec3,
    within: f64,
    mut visit: impl FnMut(f64, Vec3, Vec3) -> f64,
) {
    let (ca, cb) = (a.centroid(), add(b.centroid(), shift));
    let ea = edges_near(a, [0.0; 3], cb, to_radius(b), within);
    let eb = edges_near(b, shift, ca, to_radius(a), within);
    let mut reach = within;
    for &(p0, p1, pm, ph) in &ea {
        for &(q0, q1, qm, qh) in &eb {
            if norm(sub(pm, qm)) - ph - qh > reach {
                continue;
            }
            let (x, y) = closest_on_segments(p0, p1, q0, q1);
            let d = norm(sub(x, y));
            if d <= reach {
                reach = visit(d, x, y).min(within);
            }
        }
    }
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

/// Whether a vertex of either mesh lies inside the other, or an edge of either passes through a
/// face of the other (`b` at its lateral image nearest `a`): a pass through the surface within one
/// step, which the gap at the step's end does not show.
pub fn interpenetrate(a: &TriMesh, b: &TriMesh, lateral: Option<[f64; 2]>) -> bool {
    let shift = image_shift(a, b, lateral);
    let inside = |from: &TriMesh, to: &TriMesh, by: Vec3| {
        let (c, reach) = (add(to.centroid(), by), to_radius(to));
        from.vertices()
            .iter()
            .any(|x| norm(sub(*x, c)) < reach && to.winding_number(sub(*x, by)) > 0.5)
    };
    // An edge of one through a face of the other: the surfaces cross with no vertex inside (two
    // rims cut through each other edge to edge).
    let crossing = |from: &TriMesh, to: &TriMesh, by: Vec3| {
        let (c, reach) = (add(to.centroid(), by), to_radius(to));
        let es = edges_near(from, [0.0; 3], c, reach, 0.0);
        if es.is_empty() {
            return false;
        }
        let (cf, rf) = (from.centroid(), to_radius(from));
        let xs = to.vertices();
        to.triangles().iter().any(|t| {
            let [p, q, w] = t.map(|i| add(xs[i], by));
            let mid = scale(1.0 / 3.0, add(p, add(q, w)));
            let size = [p, q, w]
                .iter()
                .map(|x| norm(sub(*x, mid)))
                .fold(0.0, f64::max);
            norm(sub(mid, cf)) - size <= rf
                && es
                    .iter()
                    .any(|&(e0, e1, _, _)| segment_meets_triangle(e0, e1, p, q, w))
        })
    };
    let back = scale(-1.0, shift);
    inside(a, b, shift) || inside(b, a, back) || crossing(a, b, shift) || crossing(b, a, back)
}

/// Where the surfaces of `a` and `b` (at the lateral image of `b` nearest `a` when `lateral` gives
/// the box's periods in x and y) are closest: every vertex of each against every triangle of the
/// other, and every edge of each against every edge of the other. The gap is that of the meshes,
/// not of the smooth surfaces they approximate.
pub fn closest(bodies: [usize; 2], a: &TriMesh, b: &TriMesh, lateral: Option<[f64; 2]>) -> Closest {
    let shift = image_shift(a, b, lateral);
    let back = scale(-1.0, shift);
    let (d_ab, p_ab, q_ab) = vertices_to_surface(a, b, shift);
    let (d_ba, p_ba, q_ba) = vertices_to_surface(b, a, back);
    // The points: on a, then on b's image nearest a.
    let (mut gap, mut pa, mut pb) = if d_ab <= d_ba {
        (d_ab, p_ab, q_ab)
    } else {
        (d_ba, add(q_ba, shift), add(p_ba, shift))
    };
    // Edge against edge, where two rims cross closer than any vertex comes to a face.
    if let Some((d, x, y)) = nearest_edge_pair(a, b, shift, gap) {
        if d < gap {
            (gap, pa, pb) = (d, x, y);
        }
    }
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

/// The contact at the points `points` (on `a`, on `b`'s image) a positive `gap` apart, its normal
/// from `b`'s point to `a`'s.
fn apart(bodies: [usize; 2], points: [Vec3; 2], gap: f64, shift: Vec3) -> Closest {
    Closest {
        bodies,
        points,
        gap,
        normal: scale(1.0 / gap, sub(points[0], points[1])),
        shift,
    }
}

/// Every separate place where the surfaces of `a` and `b` (at `b`'s lateral image nearest `a`)
/// come within `within`: of the vertices of each within that distance of the other's surface and
/// the pairs of edges within it of each other, the closest first, then each next one at least
/// `spacing` from every contact taken (so one patch of near points is one contact, and a rim
/// touching at two places is two). At most `most` contacts.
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
                near.push(apart(bodies, [pa, pb], best.0, shift));
            }
        }
    }
    for (d, x, y) in edge_pairs_within(a, b, shift, within) {
        if d > 0.0 {
            near.push(apart(bodies, [x, y], d, shift));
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

/// A contact not held closes when its rate under the held velocities is below this times the
/// largest closing or opening rate without contact forces (the unit solves' tolerance is 1e-6).
const HOLD_TOLERANCE: f64 = 1e-6;

/// What holding the contacts did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Held {
    /// The contact force of each contact passed in (0 where released), in µγ̇c a² units.
    pub forces: Vec<f64>,
    /// The extra mobility solves it took.
    pub solves: usize,
}

/// The velocities `v0` (no contact force) corrected by the contact forces that hold every contact
/// of `contacts` that would close ([`closing_rate`] < 0), and every one that the forces holding
/// those would close, at a zero closing rate, never pulling (module documentation). `unit` gives
/// the bodies' velocities under a contact's unit force pair in fluid otherwise at rest (one
/// mobility solve).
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
    // The closing rates' scale, for what counts as still closing; and the contacts added because
    // the forces closed them (each once, so the loop ends).
    let scale_w = contacts
        .iter()
        .map(|c| closing_rate(c, centers, v0).abs())
        .fold(0.0, f64::max);
    let mut tried: Vec<usize> = Vec::new();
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
                    let r = responses[c].as_ref().expect("solved above");
                    for (vk, rk) in v.iter_mut().zip(r) {
                        vk.0 = add(vk.0, scale(fc, rk.0));
                        vk.1 = add(vk.1, scale(fc, rk.1));
                    }
                }
                // The forces may turn a contact that was opening into one that closes (a push at
                // one end of a rim tips the other end down): hold it too, and solve again.
                let closing = (0..contacts.len()).find(|k| {
                    !active.contains(k)
                        && !tried.contains(k)
                        && closing_rate(&contacts[*k], centers, &v) < -HOLD_TOLERANCE * scale_w
                });
                match closing {
                    Some(k) => {
                        active.push(k);
                        tried.push(k);
                    }
                    None => {
                        for (&c, &fc) in active.iter().zip(&f) {
                            held.forces[c] = fc;
                        }
                        return Ok((v, held));
                    }
                }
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

    /// The closest points of two segments against a brute-force search over both parameters, for
    /// skew, crossing, parallel and end-to-end pairs.
    #[test]
    fn the_closest_points_of_two_segments_are_the_nearest_pair() {
        let n = 600;
        for (p0, p1, q0, q1) in [
            (
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.5, -1.0, 0.2],
                [0.5, 1.0, 0.2],
            ),
            (
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.5, -1.0, 0.3],
                [1.6, 1.0, -0.1],
            ),
            (
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.3, 0.4, 0.0],
                [1.8, 0.4, 0.0],
            ),
            (
                [0.0, 0.0, 0.0],
                [1.0, 0.2, 0.0],
                [-0.9, -0.5, 0.4],
                [-0.2, -0.3, 0.1],
            ),
            (
                [0.0, 0.0, 0.0],
                [0.0, 0.0, 1.0],
                [0.2, 0.1, 1.7],
                [-0.3, 0.6, 2.4],
            ),
        ] {
            let (x, y) = closest_on_segments(p0, p1, q0, q1);
            let d = norm(sub(x, y));
            let at = |a: Vec3, b: Vec3, s: f64| add(a, scale(s, sub(b, a)));
            let mut best = f64::INFINITY;
            for i in 0..=n {
                for j in 0..=n {
                    let (s, t) = (i as f64 / n as f64, j as f64 / n as f64);
                    best = best.min(norm(sub(at(p0, p1, s), at(q0, q1, t))));
                }
            }
            assert!(
                d <= best + 1e-12 && d > best - 5e-3,
                "{p0:?}–{p1:?} against {q0:?}–{q1:?}: {d} against {best}"
            );
        }
    }

    /// Two platelets in random poses, rim to rim: the gap `closest` reports is the smallest over
    /// every vertex–triangle and every edge–edge pair counted without any culling, and in some
    /// poses the closest pair is edge against edge, nearer than any vertex comes to the other's
    /// surface. Pushed into each other, some poses cut through before any vertex of either enters
    /// the other, and `interpenetrate` sees them from the first crossing.
    #[test]
    fn rims_crossing_edge_to_edge_are_closest_there_and_seen_cutting_through() {
        let flat = crate::geometry::shapes::platelet(2).unwrap();
        let mut seed = 12345u64;
        let mut uniform = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let all_edges = |a: &TriMesh, b: &TriMesh| {
            let (xa, xb) = (a.vertices(), b.vertices());
            let mut best = f64::INFINITY;
            for [i, j] in edges(a) {
                for [k, l] in edges(b) {
                    let (x, y) = closest_on_segments(xa[i], xa[j], xb[k], xb[l]);
                    best = best.min(norm(sub(x, y)));
                }
            }
            best
        };
        let vertex_inside =
            |p: &TriMesh, q: &TriMesh| p.vertices().iter().any(|x| q.winding_number(*x) > 0.5);
        let (mut edge_closer, mut largest, mut cut_without_vertex, mut deepest) =
            (0, 0.0f64, 0, 0.0f64);
        for _ in 0..40 {
            let angles = [uniform(), uniform(), uniform()].map(|u| u * std::f64::consts::TAU);
            let turned = flat
                .mapped(|[x, y, z]| {
                    let (c, s) = (angles[0].cos(), angles[0].sin());
                    let (x, y) = (c * x - s * y, s * x + c * y);
                    let (c, s) = (angles[1].cos(), angles[1].sin());
                    let (y, z) = (c * y - s * z, s * y + c * z);
                    let (c, s) = (angles[2].cos(), angles[2].sin());
                    [c * x - s * y, s * x + c * y, z]
                })
                .unwrap();
            let (dy, dz) = (uniform() - 0.5, 0.3 * (uniform() - 0.5));
            // Rim to rim: the nearest along x that the two are 0.02 apart, then 0.03 beyond
            // that, or 0.02 inside it.
            let at = |x: f64| turned.translated([x, dy, dz]);
            let mut x = 0.0;
            while closest([0, 1], &flat, &at(x), None).gap < 0.02
                || interpenetrate(&flat, &at(x), None)
            {
                x += 0.01;
            }
            let b = at(x + 0.03);
            let c = closest([0, 1], &flat, &b, None);
            let vertices = vertices_to_surface(&flat, &b, [0.0; 3])
                .0
                .min(vertices_to_surface(&b, &flat, [0.0; 3]).0);
            let brute = vertices.min(all_edges(&flat, &b));
            assert!((c.gap - brute).abs() < 1e-12, "{c:?} against {brute}");
            largest = largest.max(vertices - c.gap);
            if c.gap < vertices - 1e-3 {
                edge_closer += 1;
            }
            // In steps of 0.005 a: where the surfaces first cross, and where a vertex first enters.
            let mut y = x;
            while !interpenetrate(&flat, &at(y), None) {
                y -= 0.005;
            }
            let mut v = y;
            while !vertex_inside(&flat, &at(v)) && !vertex_inside(&at(v), &flat) {
                v -= 0.005;
            }
            if v < y - 1e-9 {
                cut_without_vertex += 1;
                deepest = deepest.max(y - v);
            }
        }
        eprintln!(
            "edge to edge closest in {edge_closer} of 40 poses (at most {largest:.4} nearer than \
             the vertices); cut through with no vertex inside in {cut_without_vertex} (up to \
             {deepest:.3} deep)"
        );
        assert!(
            edge_closer >= 3 && largest > 2e-3,
            "{edge_closer}, {largest}"
        );
        assert!(
            cut_without_vertex >= 3 && deepest >= 0.01,
            "{cut_without_vertex}, {deepest}"
        );
    }

    /// A rod lying on a fixed plane, touching it at both ends, its right end closing and its left
    /// end opening: the push that holds the right end tips the rod so that the left end closes
    /// (here the rod turns three times as easily as it translates), and both are held, at the
    /// forces of the 2 × 2 system (1/12 and 5/12), with no pull.
    #[test]
    fn a_contact_that_the_held_ones_would_close_is_held_too() {
        let centers = [[0.0, 0.0, 0.0], [0.0, 0.0, -5.0]];
        let contact = |x: f64| Closest {
            bodies: [0, 1],
            points: [[x, 0.0, 0.0], [x, 0.0, -0.01]],
            gap: 0.01,
            normal: [0.0, 0.0, 1.0],
            shift: [0.0; 3],
        };
        let contacts = [contact(-1.0), contact(1.0)];
        let v0: Vec<Rigid> = vec![([0.0, 0.0, -0.5], [0.0, 1.0, 0.0]), ([0.0; 3], [0.0; 3])];
        assert!(closing_rate(&contacts[0], &centers, &v0) > 0.0);
        assert!(closing_rate(&contacts[1], &centers, &v0) < 0.0);
        let unit = |c: &Closest| -> Result<Vec<Rigid>, ()> {
            let (f, t) = unit_loads(c, &centers, 2);
            Ok(vec![(f[0], scale(3.0, t[0])), ([0.0; 3], [0.0; 3])])
        };
        let (v, held) = hold(&contacts, &centers, &v0, unit).unwrap();
        for c in &contacts {
            let w = closing_rate(c, &centers, &v);
            assert!(w.abs() < 1e-12, "{w}");
        }
        assert!(
            (held.forces[0] - 1.0 / 12.0).abs() < 1e-12,
            "{:?}",
            held.forces
        );
        assert!(
            (held.forces[1] - 5.0 / 12.0).abs() < 1e-12,
            "{:?}",
            held.forces
        );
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
